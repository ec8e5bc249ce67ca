"""What a newcomer meets first: the README's Quick start, CI doing the same, the command list.

These read files of the repository (README.md, .ci/run) and the argument parser; nothing runs.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from analysis.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
CI_RUN = ROOT / ".ci" / "run"
NEWCOMER_ORDER = ["demo", "simulate", "reproduce", "curves", "predictors", "mitigations",
                  "falsify", "bench", "scaling", "paper", "realdata", "notes", "proofs", "api",
                  "gps-free", "authors-clock", "realdata-flock", "predictor-diagnostics",
                  "shield-cost", "large-flock", "shield-diagnostics",
                  "speed-diagnostics", "stop-paths", "vehicle-sets",
                  "shield-assumptions", "shield-risk", "packing",
                  "predictor-honesty", "shield-local"]  # fmt: skip


def _section(text: str, title: str) -> str:
    """The body of the ``## title`` section of a Markdown text."""
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", text, re.M | re.S)
    if match is None:
        raise AssertionError(f"README.md has no '## {title}' section")
    return match.group(1)


def _quick_start_commands() -> list[str]:
    body = _section(README.read_text(encoding="utf-8"), "Quick start")
    block = re.search(r"```bash\n(.*?)```", body, re.S)
    assert block is not None, "the Quick start has no bash block"
    return [line.strip() for line in block.group(1).splitlines() if line.strip()]


def _parser_commands() -> list[str]:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    return list(sub.choices)  # type: ignore[arg-type]


def test_quick_start_begins_with_a_virtual_environment() -> None:
    commands = _quick_start_commands()
    assert commands[0] == "python3 -m venv .venv && . .venv/bin/activate"
    # through the lock: the versions the suite and the stored results were checked with
    assert commands[1] == 'python -m pip install -c constraints.txt -e ".[dev]"'
    assert "python -m analysis reproduce --quick --out out/reproduce" in commands
    assert commands[-1].startswith("python -m pytest")


def test_ci_runs_the_quick_start_line_for_line_in_order() -> None:
    ci_lines = [line.strip() for line in CI_RUN.read_text(encoding="utf-8").splitlines()]
    position = -1
    for command in _quick_start_commands():
        assert command in ci_lines, f".ci/run does not run the Quick start line {command!r}"
        index = ci_lines.index(command)
        assert index > position, f".ci/run runs {command!r} out of the README's order"
        position = index
    assert "ruff check ." in ci_lines and "mypy" in ci_lines
    assert any(line.startswith("python -m pytest -m slow") for line in ci_lines)  # slow tier


def test_ci_also_installs_the_newest_versions_in_a_second_environment() -> None:
    """The second leg: a fresh environment, the plain install (no lock), after the first."""
    ci_lines = [line.strip() for line in CI_RUN.read_text(encoding="utf-8").splitlines()]
    first = ci_lines.index('python -m pip install -c constraints.txt -e ".[dev]"')
    second = ci_lines.index('python -m pip install -e ".[dev]"')
    assert second > first
    venvs = [k for k, line in enumerate(ci_lines) if line.startswith("python3 -m venv ")]
    assert len(venvs) == 2 and first > venvs[0] and venvs[0] < venvs[1] < second


@pytest.mark.skipif(os.name != "posix", reason="file modes are a POSIX notion")
def test_ci_script_is_executable() -> None:
    assert os.access(CI_RUN, os.X_OK)


def test_help_lists_the_commands_in_the_newcomer_order() -> None:
    assert _parser_commands() == NEWCOMER_ORDER
    text = build_parser().format_help()
    positions = [text.index(f"    {name}") for name in NEWCOMER_ORDER]
    assert positions == sorted(positions)


def test_readme_commands_table_follows_the_help_and_says_time_and_output() -> None:
    body = _section(README.read_text(encoding="utf-8"), "Commands")
    rows = [line for line in body.splitlines() if line.startswith("| `python -m analysis ")]
    named = [re.match(r"\| `python -m analysis ([\w-]+)", row).group(1) for row in rows]  # type: ignore[union-attr]
    assert list(dict.fromkeys(named)) == NEWCOMER_ORDER
    header = next(line for line in body.splitlines() if line.startswith("| command"))
    columns = [c.strip() for c in header.strip().strip("|").split("|")]
    assert columns == ["command", "what it does", "writes", "time"]
    for row in rows:
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        assert len(cells) == len(columns) and all(cells), row
        assert re.search(r"\d+ (s|min)\b", cells[-1]), f"no measured time in {row!r}"
    assert "2-core" in body  # the machine the times were measured on
