"""An interrupted commit of an output folder leaves the previous run's files as they were."""

from __future__ import annotations

import json
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from analysis.engine import io
from analysis.engine.io import MANIFEST, OutputDir

NAMES = ("a.txt", "b.txt", "sub/c.txt")


def _write_run(root: Path, tag: str, names: tuple[str, ...] = NAMES) -> OutputDir:
    out = OutputDir(root, command="test", planned=list(names))
    with out.staging() as stage:
        for name in names:
            (stage / name).parent.mkdir(parents=True, exist_ok=True)
            (stage / name).write_text(f"{tag} {name}", encoding="utf-8")
    return out


def _snapshot(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


def _failing_move(monkeypatch: pytest.MonkeyPatch, at: int, action: Callable[[], None]) -> None:
    """Make the ``at``-th file move (1-based) of a commit call ``action`` before moving."""
    real = OutputDir._move
    calls = {"n": 0}

    def move(self: OutputDir, src: Path, full: str) -> None:
        calls["n"] += 1
        if calls["n"] == at:
            action()
        real(self, src, full)

    monkeypatch.setattr(OutputDir, "_move", move)


def _raise(exc: BaseException) -> Callable[[], None]:
    def action() -> None:
        raise exc

    return action


@pytest.mark.parametrize("exc", [KeyboardInterrupt(), OSError(28, "No space left on device")])
def test_an_interrupt_during_the_moves_restores_the_previous_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, exc: BaseException
) -> None:
    _write_run(tmp_path, "old")
    before = _snapshot(tmp_path)
    manifest = json.loads((tmp_path / MANIFEST).read_text(encoding="utf-8"))
    _failing_move(monkeypatch, 3, _raise(exc))  # two files already moved in
    with pytest.raises(type(exc)):
        _write_run(tmp_path, "new", (*NAMES, "d.txt"))
    assert _snapshot(tmp_path) == before  # old contents, d.txt (new) not left behind
    assert json.loads((tmp_path / MANIFEST).read_text(encoding="utf-8")) == manifest
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".ephemeral-staging-")]
    # and the folder still belongs to the toolkit: the next run replaces it whole
    monkeypatch.undo()
    _write_run(tmp_path, "new")
    assert (tmp_path / "a.txt").read_text(encoding="utf-8") == "new a.txt"


def test_a_new_file_of_an_interrupted_first_run_is_removed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _failing_move(monkeypatch, 2, _raise(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        _write_run(tmp_path, "new")
    assert _snapshot(tmp_path) == {MANIFEST: (tmp_path / MANIFEST).read_bytes()}
    assert json.loads((tmp_path / MANIFEST).read_text(encoding="utf-8"))["files"] == {}


def test_ctrl_c_during_the_swap_lands_after_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _write_run(tmp_path, "old")
    _failing_move(monkeypatch, 1, lambda: signal.raise_signal(signal.SIGINT))
    with pytest.raises(KeyboardInterrupt):
        _write_run(tmp_path, "new")
    files = _snapshot(tmp_path)
    assert {k: v for k, v in files.items() if k != MANIFEST} == {
        name: f"new {name}".encode() for name in NAMES}  # the whole new run, no mix
    entries = json.loads(files[MANIFEST])["files"]
    assert sorted(entries) == sorted(NAMES)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored


def test_interrupt_deferred_passes_through_without_a_signal() -> None:
    seen: list[Any] = []
    with io._interrupt_deferred():
        seen.append(1)
    assert seen == [1] and signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_ctrl_c_while_writing_the_stage_changes_nothing(tmp_path: Path) -> None:
    _write_run(tmp_path, "old")
    before = _snapshot(tmp_path)
    out = OutputDir(tmp_path, command="test", planned=list(NAMES))
    with pytest.raises(KeyboardInterrupt), out.staging() as stage:
        (stage / "a.txt").write_text("half", encoding="utf-8")
        raise KeyboardInterrupt
    assert _snapshot(tmp_path) == before
