"""The README's testing example prints what the README shows, and the demo fails as documented."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def _fresh_python(*args: str) -> str:
    """Run in a fresh interpreter, as a reader would: the search depends on the modules loaded
    (Hypothesis also draws on the literal constants of imported code), and this test process
    has loaded the whole toolkit."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("CI", None)  # the example passes its own settings; no profile is involved
    done = subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=600, check=True)
    return done.stdout


def _section(title: str) -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 3)
    return text[start : end if end > 0 else None]


def _stable(lines: str) -> list[str]:
    # the replay blob is specific to the Hypothesis version; everything else must match
    return [ln.rstrip() for ln in lines.strip().splitlines() if "replay exactly" not in ln]


@pytest.mark.slow
def test_readme_testing_example_prints_the_counterexample_it_shows() -> None:
    section = _section("Testing your own predictor or policy")
    code = re.search(r"```python\n(.*?)```", section, re.S)
    shown = re.search(r"prints[^\n]*\n\n```text\n(.*?)```", section, re.S)
    assert code is not None and shown is not None
    out = _fresh_python("-c", code.group(1))
    assert _stable(out) == _stable(shown.group(1))
    assert "[FAIL]" in out  # the broken predictor is caught


def _verdicts(lines: list[str]) -> list[str]:
    """The summary and the per-property verdict lines (not the shrunk values)."""
    return [ln for ln in lines if ln.startswith("IgnoresLastChannel") or "[FAIL]" in ln
            or "[PASS]" in ln]


@pytest.mark.slow
def test_demo_fails_exactly_the_channel_properties() -> None:
    """The demo fails the same properties as the notes say, each with a counterexample that
    names a channel. The shrunk values themselves are not compared: Hypothesis seeds its
    search with literals of the imported modules, so the same seed can shrink to another
    equally small example when the code base changes."""
    notes = (ROOT / "papers" / "testing_notes.md").read_text(encoding="utf-8")
    printed = re.search(r"```text\n(IgnoresLastChannel: .*?)```", notes, re.S)
    assert printed is not None
    out = _stable(_fresh_python("-m", "ephemeral.testing.demo"))
    assert _verdicts(out) == _verdicts(_stable(printed.group(1)))
    assert sum("counterexample:" in ln for ln in out) == 2
    assert any("channel" in ln and "predicted" in ln for ln in out)
