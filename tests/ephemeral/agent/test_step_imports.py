"""The agent's tick takes its pre-checked fast paths from the internal ``_fastpath`` modules
of their packages, not private names of other modules."""

from __future__ import annotations

import ast
from pathlib import Path

import ephemeral.agent.step

FASTPATHS = {"ephemeral.decision._fastpath", "ephemeral.estimator._fastpath",
             "ephemeral.shield._fastpath"}  # fmt: skip


def _imports(path: Path) -> list[tuple[str, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [(node.module or "", alias.name) for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) for alias in node.names]  # fmt: skip


def test_the_tick_imports_no_private_name() -> None:
    found = _imports(Path(str(ephemeral.agent.step.__file__)))
    private = [(m, n) for m, n in found if n.startswith("_")]
    assert private == []
    assert FASTPATHS & {m for m, _ in found} == {
        "ephemeral.decision._fastpath", "ephemeral.estimator._fastpath",
    }  # the shield's fast path is reached through ephemeral.shield.tick
    assert ("ephemeral.shield.tick", "shield_tick") in found


def test_the_check_finds_a_private_import(tmp_path: Path) -> None:
    """The scan itself: the former tick's import of a private name is found."""
    old = tmp_path / "step.py"
    old.write_text("from ephemeral.estimator.predict import _predict_checked\n")
    assert _imports(old) == [("ephemeral.estimator.predict", "_predict_checked")]
