"""The README's library example runs as printed and prints what the README says it prints."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def _section(title: str) -> str:
    text = README.read_text(encoding="utf-8")
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 3)
    return text[start : end if end > 0 else None]


def test_library_example_runs_and_prints_its_comment() -> None:
    section = _section("Library example")
    code = re.search(r"```python\n(.*?)```", section, re.S)
    assert code is not None, "no python block in the Library example"
    source = code.group(1)
    assert "import analysis" not in source and "from analysis" not in source
    assert "dynamics" not in source  # the method alone, as the README promises
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(source, "README-example", "exec"), {})
    expected = re.search(r"# (True [0-9.]+)\s*$", source.strip())
    assert expected is not None
    assert out.getvalue().strip() == expected.group(1)
