"""The command line on good and bad input (issue: one-line errors, exit 2, nothing half-written)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from analysis.cli import build_parser, main

ROOT = Path(__file__).resolve().parent.parent


def _main(
    args: list[str], cwd: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> tuple[int, str, str]:
    """``python -m analysis ARGS`` in this process (what its ``__main__`` calls): the exit
    status, stdout and stderr. An exception that the command line does not turn into a
    one-line error propagates and fails the test, as a traceback would."""
    from analysis.cli import main

    monkeypatch.chdir(cwd)
    capsys.readouterr()
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    # this checkout's package, whatever is installed (cwd is a temporary folder)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "analysis", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        env=env,
    )


def test_every_command_has_help() -> None:
    parser = build_parser()
    for cmd in ("demo", "simulate", "reproduce", "bench", "curves", "mitigations", "falsify"):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args([cmd, "--help"])
        assert exc.value.code == 0


def test_demo_prints_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--seed", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ready"] is True and out["n_candidates"] == 157


def test_simulate_writes_run_summary_and_figures(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    code = main(
        [
            "simulate",
            "--scenario",
            "aerial-a",
            "--drones",
            "3",
            "--duration",
            "3",
            "--runs",
            "2",
            "--set",
            "cost.w_sep=120",
            "--set",
            "timing.hover_time=0.5",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [r["seed"] for r in summary["runs"]] == [1, 2]
    assert summary["config"]["cost"]["w_sep"] == 120.0
    assert summary["config"]["flock"]["n_drones"] == 3
    assert (out / "run.npz").exists() and (out / "aerial-a_metrics.png").exists()


def test_simulate_with_monitors_says_where_each_assumption_held(tmp_path: Path) -> None:
    out = tmp_path / "mon"
    args = ["simulate", "--scenario", "aerial-a", "--drones", "4", "--duration", "4",
            "--set", "range.sigma=0.2", "--set", "timing.hover_time=0.5", "--monitors",
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(args) == 0
    row = json.loads((out / "summary.json").read_text())["runs"][0]
    held = row["assumptions_held"]
    assert set(held) == {"A1", "A2g", "A3", "A4", "A5", "cap"}
    # 3 sigma of 0.2 m noise: some readings of 4 x 3 channels x 69 ticks are beyond it
    assert 0.0 < held["A1"] < 1.0 and held["A4"] == 1.0
    assert held["A1"] == row["monitors"]["a1_readings"]["ticks_held"]
    assert row["shield_stop_fraction"] == pytest.approx(row["monitors"]["shield_stop_fraction"])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["simulate", "--scenario", "nope", "--out", "{tmp}/o"], "unknown scenario 'nope'"),
        (
            ["simulate", "--scenario", "aerial-a", "--set", "cost.nope=1", "--out", "{tmp}/o"],
            "unknown config key 'cost.nope'; did you mean cost.",
        ),
        (
            ["simulate", "--scenario", "aerial-a", "--duration", "0", "--out", "{tmp}/o"],
            "--duration must be > 0",
        ),
        (
            ["simulate", "--scenario", "aerial-a", "--duration", "-3", "--out", "{tmp}/o"],
            "--duration must be > 0",
        ),
        (["simulate", "--scenario", "{tmp}/bad.toml", "--out", "{tmp}/o"], "malformed TOML"),
        (["simulate", "--scenario", "{tmp}/empty.toml", "--out", "{tmp}/o"], "sets nothing"),
        (
            ["simulate", "--scenario", "aerial-a", "--set", "cost.w_sepp=1", "--set",
             "flock.n_drone=3", "--out", "{tmp}/o"],
            "unknown config keys 'cost.w_sepp' (did you mean cost.w_sep",
        ),
        (["simulate", "--scenario", "aerial-a", "--out", "{tmp}/afile"], "is not a directory"),
        (["reproduce", "--quick", "--out", "{tmp}/afile"], "is not a directory"),
        (["mitigations", "--variants", "nope", "--out", "{tmp}/o"], "variants must be"),
        (["mitigations", "--drones", "5,x", "--out", "{tmp}/o"], "--drones expects"),
        (["mitigations", "--seeds", "0", "--out", "{tmp}/o"], "--seeds must be an integer >= 1"),
        (["mitigations", "--duration", "-1", "--out", "{tmp}/o"], "duration must be"),
        (
            [
                "simulate",
                "--scenario",
                "aerial-a",
                "--set",
                "flock.n_drones=two",
                "--out",
                "{tmp}/o",
            ],
            "expects an integer",
        ),
    ],
)
def test_bad_input_one_line_error_no_traceback(
    tmp_path: Path, args: list[str], message: str, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    (tmp_path / "bad.toml").write_text("[flock\n")
    (tmp_path / "empty.toml").write_text("# nothing set here\n")
    (tmp_path / "afile").write_text("x")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    code, _, stderr = _main(argv, tmp_path, capsys, monkeypatch)
    assert code == 2
    err = stderr.strip()
    assert "Traceback" not in stderr
    assert len(err.splitlines()) == 1 and err.startswith("error: ")
    assert message in err
    assert not (tmp_path / "o").exists()  # nothing half-written


def test_the_entry_point_gives_the_same_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``python -m analysis`` in a process of its own ends as :func:`analysis.cli.main` does in
    this one (the tests above call main for speed): exit status 2, the same single line."""
    argv = ["simulate", "--scenario", "nope", "--out", str(tmp_path / "o")]
    proc = _run(argv, tmp_path)
    code, _, err = _main(argv, tmp_path, capsys, monkeypatch)
    assert (proc.returncode, proc.stderr) == (code, err) == (2, err)
    assert "Traceback" not in proc.stderr and proc.stderr.startswith("error: ")


def test_mitigations_options_replace_parts_of_the_plan() -> None:
    from analysis.studies.mitigations import STUDY

    _study_plan = STUDY.plan
    args = build_parser().parse_args(
        ["mitigations", "--quick", "--variants", "default,-fresh", "--drones", "5",
         "--seeds", "3", "--first-seed", "13", "--duration", "12", "--out", "o"]
    )  # fmt: skip
    plan = _study_plan(args)
    assert plan.variants == ("default", "-fresh") and plan.drones == (5,)
    assert plan.seeds == [13, 14, 15] and plan.duration == 12.0
    assert plan.noises == _study_plan(build_parser().parse_args(
        ["mitigations", "--quick", "--out", "o"])).noises


def _no_constants(name: str) -> float:
    raise ValueError(f"non-standard JSON constant {name}")


@pytest.mark.slow
def test_quick_reproduce_end_to_end(tmp_path: Path) -> None:
    """The README's main job, in the form CI can afford: every case, figures, summary, report."""
    out = tmp_path / "rep"
    (out / "data").mkdir(parents=True)
    (out / "thesis.tex").write_text("my thesis")  # the user's files stay where they are
    (out / "data" / "flight.csv").write_text("t,z\n")
    assert main(["reproduce", "--quick", "--out", str(out), "--no-progress"]) == 0
    assert (out / "thesis.tex").read_text() == "my thesis"
    assert (out / "data" / "flight.csv").read_text() == "t,z\n"
    assert not [p for p in out.iterdir() if p.name.startswith(".ephemeral-staging")]
    summary = json.loads((out / "summary.json").read_text(), parse_constant=_no_constants)
    runs = summary["runs"]
    assert {(r["scenario"], r["n_drones"]) for r in runs} == {
        ("aerial-a", 5),
        ("aerial-a", 9),
        ("aerial-a", 15),
        ("aerial-a-white", 5),
        ("aerial-a-white", 9),
        ("aerial-a-white", 15),
        ("aerial-g", 5),
        ("maritime", 5),
        ("literal", 5),
        ("literal", 9),
        ("authors-code", 5),
        ("authors-code", 9),
        ("authors", 5),
        ("authors", 9),
        ("aerial-a-imu", 9),
        ("aerial-a-flow", 5),
        ("aerial-a-flow", 9),
        ("aerial-a-flow", 15),
        ("flocking", 9),
        ("flocking-flow", 9),
    }
    keys = {
        "scenario",
        "odometry",
        "n_drones",
        "seed",
        "dist_thr",
        "radius_thr",
        "dist_ok_fraction",
        "radius_ok_fraction",
        "min_distance",
        "max_radius_settled",
        "settle_time",
        "centroid_target_error",
        "explore_fraction",
        "config",
    }
    for r in runs:
        assert keys <= set(r)
        assert 0.0 <= r["dist_ok_fraction"] <= 1.0
    assert "provenance" in summary
    report = (out / "report.md").read_text()
    assert "| aerial-a | truth | 15 |" in report
    assert "| aerial-a-flow | flowdeck | 15 |" in report
    for r in runs:
        stem = f"{r['scenario']}_n{r['n_drones']}"
        for kind in ("metrics", "top", "3d"):
            assert (out / "figures" / f"{stem}_{kind}.png").stat().st_size > 1000
    assert not list(tmp_path.glob(".rep.*"))  # nothing is written beside the output folder
    for r in runs:  # crashes into the ground are reported, consistently with the altitude
        assert r["n_crashed"] == len(r["crash_times"]) and r["crashed"] == (r["n_crashed"] > 0)
        assert (r["n_crashed"] > 0) == (r["min_altitude"] <= 0.0)
        assert all(0.0 <= t <= 40.0 for _, t in r["crash_times"])
        if r["scenario"] == "aerial-a":
            assert r["n_crashed"] == 0  # the default method keeps the flock in the air


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["simulate", "--scenario", "aerial-a", "--seed", "-1", "--out", "{tmp}/o"],
         "--seed must be an integer >= 0, got -1"),
        (["demo", "--seed", "-1"], "--seed must be an integer >= 0, got -1"),
        (["falsify", "--spec", "safety", "--seed", "-1", "--out", "{tmp}/o"],
         "--seed must be an integer >= 0, got -1"),
        (["mitigations", "--first-seed", "-1", "--out", "{tmp}/o"],
         "--first-seed must be an integer >= 0, got -1"),
        (["simulate", "--scenario", "aerial-a", "--runs", "0", "--out", "{tmp}/o"],
         "--runs must be an integer >= 1"),
        (["bench", "--repeats", "0"], "--repeats must be an integer >= 1"),
        (["simulate", "--scenario", "aerial-a", "--duration", "1e6", "--drones", "200",
          "--out", "{tmp}/o"], "log fewer samples with --log-every"),
        (["simulate", "--scenario", "aerial-a", "--log-every", "0", "--out", "{tmp}/o"],
         "--log-every must be an integer >= 1"),
    ],
)
def test_option_errors_name_the_option(
    tmp_path: Path, args: list[str], message: str, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    code, _, stderr = _main(argv, tmp_path, capsys, monkeypatch)
    assert code == 2 and "Traceback" not in stderr
    assert stderr.count("\n") == 1 and stderr.startswith("error: ")
    assert message in stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_run_shorter_than_the_settle_window_warns_in_one_line(tmp_path: Path) -> None:
    proc = _run(["simulate", "--scenario", "aerial-a", "--drones", "2", "--duration", "2",
                 "--set", "timing.hover_time=0.2", "--out", "o", "--no-progress"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    warned = [ln for ln in proc.stderr.splitlines() if ln.startswith("warning: ")]
    assert len(warned) == 1 and "metrics.settle_window" in warned[0]
    assert "radius_ok_fraction" in warned[0] and "undefined" in warned[0]
    assert json.loads(proc.stdout.splitlines()[0])["radius_ok_fraction"] is None


def test_version_is_the_single_sourced_one(capsys: pytest.CaptureFixture[str]) -> None:
    """``python -m analysis --version`` prints ``ephemeral.__version__`` and exits 0; the
    other packages re-export that same version and the metadata reads it from there."""
    import tomllib

    import analysis
    import dynamics
    import ephemeral

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == ephemeral.__version__
    assert analysis.__version__ == dynamics.__version__ == ephemeral.__version__
    assert re.fullmatch(r"\d+\.\d+\.\d+", ephemeral.__version__)
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "ephemeral.__version__"
    }
    assert project["project"]["authors"] == [{"name": "the ephemeral-flocking authors"}]
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert f"## {ephemeral.__version__}" in changelog
    licence = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert licence.startswith("MIT License") and "the ephemeral-flocking authors" in licence
    assert project["project"]["license"] == {"text": "MIT"}


def test_the_entry_point_prints_the_version(tmp_path: Path) -> None:
    """In a process of its own too (the issue's ``--version`` ended with status 2), and the
    installed distribution's metadata carries the same version."""
    from importlib import metadata

    import ephemeral

    proc = _run(["--version"], tmp_path)
    assert (proc.returncode, proc.stdout.strip(), proc.stderr) == (0, ephemeral.__version__, "")
    assert metadata.version("ephemeral-flocking") == ephemeral.__version__
