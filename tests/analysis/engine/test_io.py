"""Output folders lose nothing: own files only, atomic moves, refusal of foreign files, umask,
strict JSON (analysis.engine.io and the commands that write through it)."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from analysis.engine.io import (
    MANIFEST,
    OutputConflictError,
    OutputDir,
    OutputNotWritableError,
    check_writable,
    dumps_json,
    strict_json,
)

ROOT = Path(__file__).resolve().parents[3]


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-standard JSON constant {name}")


def strict_load(text: str) -> object:
    """``json.loads`` that fails on NaN, Infinity and -Infinity, as strict parsers do."""
    return json.loads(text, parse_constant=_reject_constant)


def _snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (relative path -> content)."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()
    }


def _user_files(folder: Path) -> dict[str, bytes]:
    (folder / "data").mkdir(parents=True, exist_ok=True)
    (folder / "thesis.tex").write_text("\\documentclass{article}\n")
    (folder / "data" / "flight.csv").write_text("t,z\n0,1\n")
    return _snapshot(folder)


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "analysis", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        env=env,
    )


@pytest.fixture
def umask_022() -> Iterator[None]:
    old = os.umask(0o022)
    try:
        yield
    finally:
        os.umask(old)


# --- strict JSON ------------------------------------------------------------------------


def test_strict_json_replaces_non_finite_values_by_null() -> None:
    value = {"inf": float("inf"), "ninf": -np.inf, "nan": np.float64("nan"), "ok": np.int64(3),
             "nested": [1.5, (float("nan"), 2)], "arr": np.array([1.0, np.inf])}
    text = dumps_json(value)
    back = strict_load(text)
    assert back == {"inf": None, "ninf": None, "nan": None, "ok": 3, "nested": [1.5, [None, 2]],
                    "arr": [1.0, None]}
    assert strict_json({"a": 1.0}) == {"a": 1.0}


def test_the_strict_loader_rejects_what_plain_json_dumps_writes() -> None:
    """The check used below can fail: Python's default output does not pass it."""
    with pytest.raises(ValueError, match="Infinity"):
        strict_load(json.dumps({"max_range": float("inf")}))


# --- OutputDir -------------------------------------------------------------------------


def test_refuses_a_user_file_at_a_planned_path_and_creates_nothing(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("my notes")
    before = _snapshot(tmp_path)
    with pytest.raises(OutputConflictError, match=r"summary\.json holds a file .* --force"):
        OutputDir(out, command="t", planned=["report.md", "summary.json"])
    assert _snapshot(tmp_path) == before
    assert not (out / MANIFEST).exists()


def test_checks_create_nothing(tmp_path: Path) -> None:
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(OutputConflictError, match="not a folder"):
        OutputDir(tmp_path, command="t", planned=["a_file/b.txt"])
    with pytest.raises(NotADirectoryError, match="is not a directory"):
        OutputDir(tmp_path / "a_file", command="t")
    OutputDir(tmp_path / "new", command="t", planned=["a/b.txt"], planned_dirs=["c"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_force_overwrites_exactly_the_own_paths(tmp_path: Path) -> None:
    user = _user_files(tmp_path)
    (tmp_path / "summary.json").write_text("my notes")
    out = OutputDir(tmp_path, command="t", force=True, planned=["summary.json"])
    out.write_json("summary.json", {"x": 1})
    assert strict_load((tmp_path / "summary.json").read_text()) == {"x": 1}
    after = _snapshot(tmp_path)
    assert {k: after[k] for k in user} == user


def test_own_files_are_rewritten_edited_ones_become_foreign(tmp_path: Path) -> None:
    OutputDir(tmp_path, command="t").write_text("report.md", "first")
    out = OutputDir(tmp_path, command="t", planned=["report.md"])  # ours, unchanged: fine
    out.write_text("report.md", "second")
    assert (tmp_path / "report.md").read_text() == "second"
    (tmp_path / "report.md").write_text("second, with my comments")
    with pytest.raises(OutputConflictError, match=r"report\.md holds a file"):
        OutputDir(tmp_path, command="t", planned=["report.md"])
    with pytest.raises(OutputConflictError):
        OutputDir(tmp_path, command="t").write_text("report.md", "third")
    assert (tmp_path / "report.md").read_text() == "second, with my comments"


def test_a_folder_or_file_in_the_way_is_refused_even_with_force(tmp_path: Path) -> None:
    (tmp_path / "report.md").mkdir()
    (tmp_path / "figures").write_text("not a folder")
    for planned in (["report.md"], ["figures/a.png"]):
        with pytest.raises(OutputConflictError, match="move it away"):
            OutputDir(tmp_path, command="t", force=True, planned=planned)
    assert (tmp_path / "report.md").is_dir() and (tmp_path / "figures").read_text()


def test_staging_moves_files_in_and_removes_only_itself(tmp_path: Path) -> None:
    user = _user_files(tmp_path)
    out = OutputDir(tmp_path, command="t")
    with out.staging() as stage:
        assert stage.parent == tmp_path and stage.name.startswith(".")
        (stage / "figures").mkdir()
        (stage / "figures" / "a.png").write_bytes(b"png")
        (stage / "summary.json").write_text("{}")
    after = _snapshot(tmp_path)
    assert after["figures/a.png"] == b"png" and after["summary.json"] == b"{}"
    assert {k: after[k] for k in user} == user
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert leftovers == [MANIFEST]
    manifest = strict_load((tmp_path / MANIFEST).read_text())
    assert isinstance(manifest, dict)
    assert set(manifest["files"]) == {"figures/a.png", "summary.json"}


def test_staging_that_fails_changes_nothing(tmp_path: Path) -> None:
    OutputDir(tmp_path, command="t").write_text("summary.json", "old")
    before = _snapshot(tmp_path)
    out = OutputDir(tmp_path, command="t")
    with pytest.raises(RuntimeError, match="boom"), out.staging() as stage:
        (stage / "summary.json").write_text("half")
        raise RuntimeError("boom")
    assert _snapshot(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([MANIFEST, "summary.json"])


def test_staging_with_keep_on_error_keeps_what_was_finished(tmp_path: Path) -> None:
    out = OutputDir(tmp_path, command="t")
    with pytest.raises(KeyboardInterrupt), out.staging(keep_on_error=True) as stage:
        (stage / "evaluations.jsonl").write_text('{"i": 0}\n')
        raise KeyboardInterrupt
    assert (tmp_path / "evaluations.jsonl").read_text() == '{"i": 0}\n'


def test_a_file_appearing_during_the_run_is_not_overwritten(tmp_path: Path) -> None:
    out = OutputDir(tmp_path, command="t", planned=["result.csv"])
    with pytest.raises(OutputConflictError, match="kept in"), out.staging() as stage:
        (stage / "result.csv").write_text("ours")
        (tmp_path / "result.csv").write_text("theirs")  # the user saves a file meanwhile
    assert (tmp_path / "result.csv").read_text() == "theirs"
    (kept,) = [p for p in tmp_path.iterdir() if p.name.startswith(".ephemeral-staging")]
    assert (kept / "result.csv").read_text() == "ours"  # nothing lost either


def test_retire_removes_only_own_unchanged_files(tmp_path: Path) -> None:
    out = OutputDir(tmp_path, command="t")
    out.write_text("old_00.toml", "ours")
    out.write_text("old_01.toml", "ours too")
    (tmp_path / "old_01.toml").write_text("edited by the user")
    (tmp_path / "old_02.toml").write_text("the user's")
    assert out.retire("old_00.toml") is True
    assert out.retire("old_01.toml") is False and out.retire("old_02.toml") is False
    assert sorted(p.name for p in tmp_path.glob("old_*")) == ["old_01.toml", "old_02.toml"]


def test_claim_dir_resumes_own_and_refuses_foreign_folders(tmp_path: Path) -> None:
    (tmp_path / "sweeps" / "mine").mkdir(parents=True)
    (tmp_path / "sweeps" / "mine" / "notes.txt").write_text("keep")
    out = OutputDir(tmp_path, command="t")
    cache = out.claim_dir("sweeps/abc")
    (cache / "points.json").write_text("{}")
    again = OutputDir(tmp_path, command="t", planned_dirs=["sweeps/abc"])
    assert again.claim_dir("sweeps/abc") == cache and (cache / "points.json").exists()
    with pytest.raises(OutputConflictError, match="folder this command did not create"):
        OutputDir(tmp_path, command="t", planned_dirs=["sweeps/mine"])
    adopted = OutputDir(tmp_path, command="t", force=True).claim_dir("sweeps/mine")
    assert (adopted / "notes.txt").read_text() == "keep"


def test_a_foreign_manifest_is_not_overwritten(tmp_path: Path) -> None:
    (tmp_path / MANIFEST).write_text("my own file of that name")
    with pytest.raises(OutputConflictError, match="not this toolkit's manifest"):
        OutputDir(tmp_path, command="t")
    assert (tmp_path / MANIFEST).read_text() == "my own file of that name"


def test_paths_outside_the_folder_are_rejected(tmp_path: Path) -> None:
    out = OutputDir(tmp_path / "o", command="t")
    for bad in ("../escape.txt", "/etc/passwd"):
        with pytest.raises(ValueError, match="relative and inside"):
            out.write_text(bad, "x")
    assert not (tmp_path / "escape.txt").exists()


def test_files_and_folders_follow_the_umask(tmp_path: Path, umask_022: None) -> None:
    out = OutputDir(tmp_path / "o", command="t")
    out.write_text("a.txt", "x")
    with out.staging() as stage:
        (stage / "sub").mkdir()
        (stage / "sub" / "b.txt").write_text("y")
    for rel, mode in (("a.txt", 0o644), ("sub/b.txt", 0o644), ("sub", 0o755), (MANIFEST, 0o644)):
        assert stat.S_IMODE((tmp_path / "o" / rel).stat().st_mode) == mode, rel
    assert stat.S_IMODE((tmp_path / "o").stat().st_mode) == 0o755
    os.umask(0o077)
    OutputDir(tmp_path / "p", command="t").write_text("c.txt", "z")
    assert stat.S_IMODE((tmp_path / "p" / "c.txt").stat().st_mode) == 0o600
    assert stat.S_IMODE((tmp_path / "p").stat().st_mode) == 0o700


# --- the commands -----------------------------------------------------------------------

_SIM = ["simulate", "--scenario", "aerial-a", "--drones", "2", "--duration", "1",
        "--set", "timing.hover_time=0.2", "--no-progress"]


@pytest.mark.slow
def test_simulate_with_out_dot_keeps_a_users_folder(tmp_path: Path) -> None:
    """``--out .`` in a folder with a thesis and data: they survive, the run is written."""
    os.chmod(tmp_path, 0o755)
    user = _user_files(tmp_path)
    proc = _cli([*_SIM, "--out", "."], tmp_path)
    assert proc.returncode == 0, proc.stderr
    after = _snapshot(tmp_path)
    assert {k: after[k] for k in user} == user
    own = {"run.npz", "run.json", "summary.json", MANIFEST,
           *(f"aerial-a_{k}.png" for k in ("metrics", "top", "3d"))}
    assert set(after) == set(user) | own
    for name in ("summary.json", "run.json", MANIFEST):
        strict_load((tmp_path / name).read_text())  # no NaN or Infinity anywhere
    for line in proc.stdout.splitlines():
        strict_load(line)
    config = json.loads((tmp_path / "summary.json").read_text())["config"]
    assert config["altimeter"]["max_range"] is None  # unlimited, written as null
    # a second run rewrites its own files and still touches nothing else
    assert _cli([*_SIM, "--out", "."], tmp_path).returncode == 0
    assert set(_snapshot(tmp_path)) == set(after)


@pytest.mark.slow
def test_simulate_refuses_to_overwrite_a_users_file(tmp_path: Path) -> None:
    out = tmp_path / "o"
    out.mkdir()
    (out / "summary.json").write_text("the user's summary")
    proc = _cli([*_SIM, "--out", str(out)], tmp_path)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: ") and "--force" in err
    assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]
    assert (out / "summary.json").read_text() == "the user's summary"
    proc = _cli([*_SIM, "--out", str(out), "--force"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "runs" in strict_load((out / "summary.json").read_text())  # type: ignore[operator]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("command", "victim"),
    [
        (["reproduce", "--quick"], "report.md"),
        (["reproduce", "--quick"], "figures/literal_n9_3d.png"),
        (["curves", "--quick", "--executor", "serial"], "consistency.csv"),
        (["mitigations", "--quick", "--executor", "serial"], "mitigations.md"),
        (["falsify", "--spec", "safety", "--budget", "1"], "counterexample_03.toml"),
        (["paper", "--quick", "--only", "bench,proofs"], "figures/proofs.json"),
        (["paper", "--quick", "--only", "reproduce"], "reproduction.md"),
        (["proofs"], "proofs.json"),
    ],
)
def test_every_output_command_refuses_before_working(
    tmp_path: Path, command: list[str], victim: str
) -> None:
    """A foreign file where the command's own would go: one-line error at once, no change."""
    user = _user_files(tmp_path)
    (tmp_path / victim).parent.mkdir(parents=True, exist_ok=True)
    (tmp_path / victim).write_text("the user's")
    before = _snapshot(tmp_path)
    assert set(before) == set(user) | {victim}
    proc = _cli([*command, "--out", ".", "--no-progress"], tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("error: ") and proc.stderr.count("\n") == 1
    assert victim in proc.stderr and "--force" in proc.stderr
    assert _snapshot(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({"data", "thesis.tex",
                                                                 victim.split("/")[0]})


def _refuse_access(monkeypatch: pytest.MonkeyPatch, folder: Path) -> None:
    """``os.access`` says no for ``folder`` (what a read-only folder reads as for a user who
    is not root; root passes every access check, so chmod alone cannot show it there)."""
    real = os.access

    def access(path: str | os.PathLike[str], mode: int, **kwargs: object) -> bool:
        if Path(path).resolve() == folder.resolve():
            return False
        return real(path, mode, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(os, "access", access)


def _read_only(folder: Path) -> Iterator[Path]:
    folder.mkdir()
    folder.chmod(0o500)
    try:
        if os.access(folder, os.W_OK):
            pytest.skip("running as root: a read-only mode does not stop this user writing")
        yield folder
    finally:
        folder.chmod(0o700)


@pytest.fixture
def read_only_dir(tmp_path: Path) -> Iterator[Path]:
    """A folder with mode 0o500 (skips where that mode does not stop writing)."""
    yield from _read_only(tmp_path / "ro")


@pytest.mark.parametrize("sub", ["", "out", "out/deeper"])
def test_an_unwritable_output_folder_is_refused_at_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, sub: str
) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    _refuse_access(monkeypatch, ro)
    root = ro / sub if sub else ro
    with pytest.raises(OutputNotWritableError, match=r"is not writable \(permission denied\)"):
        OutputDir(root, command="demo", planned=["summary.json"])
    with pytest.raises(PermissionError, match="choose another --out") as exc:
        check_writable(root)
    assert "Errno" not in str(exc.value) and str(root) in str(exc.value)
    assert (str(ro) in str(exc.value)) and list(ro.iterdir()) == []  # nothing created
    check_writable(tmp_path / "elsewhere" / "out")  # a writable parent: no error


def test_a_file_above_the_output_folder_is_refused(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("the user's")
    with pytest.raises(NotADirectoryError, match=r"afile is a file"):
        OutputDir(tmp_path / "afile" / "out", command="demo")
    assert (tmp_path / "afile").read_text() == "the user's"


def test_a_read_only_folder_is_refused(read_only_dir: Path) -> None:
    """The same with a real read-only folder (skipped when running as root)."""
    with pytest.raises(OutputNotWritableError, match="not writable"):
        OutputDir(read_only_dir / "out", command="demo", planned=["summary.json"])


def _simulate_into(out: Path, monkeypatch: pytest.MonkeyPatch,
                   capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:  # fmt: skip
    import analysis.engine.loop
    from analysis.cli import main

    def no_flight(*args: object, **kwargs: object) -> None:
        raise AssertionError("simulated before the output folder was checked")

    monkeypatch.setattr(analysis.engine.loop, "simulate", no_flight)
    capsys.readouterr()
    code = main(["simulate", "--scenario", "aerial-a", "--drones", "2", "--duration", "1",
                 "--out", str(out), "--no-progress"])  # fmt: skip
    return code, capsys.readouterr().err


def test_simulate_into_an_unwritable_folder_fails_before_flying(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    _refuse_access(monkeypatch, ro)
    code, err = _simulate_into(ro / "sim", monkeypatch, capsys)
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: cannot write to ")
    assert "not writable (permission denied); choose another --out" in err
    assert "Errno" not in err and "Traceback" not in err
    assert list(ro.iterdir()) == []


def test_simulate_into_a_read_only_folder_fails_before_flying(
    read_only_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The same with a real read-only folder (skipped when running as root)."""
    code, err = _simulate_into(read_only_dir / "sim", monkeypatch, capsys)
    assert code == 2 and "not writable" in err and "Errno" not in err
    assert list(read_only_dir.iterdir()) == []
