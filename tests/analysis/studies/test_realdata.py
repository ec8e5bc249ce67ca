"""End to end: ``python -m analysis realdata`` on the shipped MILUV segment and on a part of it.

The noise figures are recomputed here from the loader's errors, the skill from each row's
own rmse; the oracle (told the motion-capture geometry) must predict the true range changes
almost exactly, which checks that samples, streams and geometry agree.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from analysis.cli import main
from analysis.studies.realdata import FIGURES, predictor_names, time_split
from dynamics.range_noise import NOISE_FAMILIES
from dynamics.uwb_data import load_flight, shipped_file


@pytest.fixture(scope="module")
def result(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("realdata")
    assert main(["realdata", "--out", str(out), "--sim-seeds", "2"]) == 0
    return out, json.loads((out / "realdata.json").read_text())


@pytest.mark.slow
def test_writes_json_markdown_and_figures(result: tuple[Path, dict[str, Any]]) -> None:
    out, _ = result
    for name in ("realdata.json", "realdata.md", *FIGURES):
        assert (out / name).is_file(), name
    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "realdata.md").read_text()
    assert "| oracle | static |" in md and "Robust variants on simulated readings" in md


@pytest.mark.slow
def test_noise_figures_are_the_loaders_errors(result: tuple[Path, dict[str, Any]]) -> None:
    _, res = result
    f = load_flight()
    for kind, mask in (("robot_robot", f.robot_robot), ("robot_anchor", ~f.robot_robot)):
        e = f.error[mask]
        got = res["noise"][kind]
        assert got["n"] == e.size
        assert got["mean"] == pytest.approx(np.mean(e), abs=1e-12)
        assert got["std"] == pytest.approx(np.std(e), abs=1e-12)
        assert got["median_abs"] == pytest.approx(np.median(np.abs(e)), abs=1e-12)
        assert got["p95_abs"] == pytest.approx(np.percentile(np.abs(e), 95), abs=1e-12)
    assert res["split"]["n_fit"] == int(time_split(f.times, 2.0).sum())


@pytest.mark.slow
def test_every_model_is_scored_and_the_best_beats_the_gaussian(
    result: tuple[Path, dict[str, Any]],
) -> None:
    _, res = result
    keys = {(m["name"], m["link"]) for m in res["models"]}
    assert keys == {(n, k) for n in NOISE_FAMILIES for k in ("robot_robot", "robot_anchor")}
    for kind in ("robot_robot", "robot_anchor"):
        ll = {m["name"]: m["loglik_per_reading"] for m in res["models"] if m["link"] == kind}
        assert max(ll.values()) > ll["white"] + 0.3  # nats per held-back reading
        tail = res["tails"][kind]
        assert len(tail["heldback"]) == len(res["tails"]["x"]) == 10
        assert all(a >= b for a, b in zip(tail["heldback"], tail["heldback"][1:], strict=False))


@pytest.mark.slow
def test_every_predictor_is_scored_on_the_same_samples(result: tuple[Path, dict[str, Any]]) -> None:
    _, res = result
    rows = res["predictors"]
    assert {(r["name"], r["channels"]) for r in rows} == {
        # the default run leaves out point-fit-held (--held-variant adds it)
        (n, c) for n in predictor_names(held_variant=False) for c in ("static", "moving")
    }
    for channels in ("static", "moving"):
        zero = {r["rmse_zero"] for r in rows if r["channels"] == channels}
        assert len(zero) == 1  # the same samples for every predictor
    for r in rows:
        assert r["skill"] == pytest.approx(1.0 - r["rmse"] / r["rmse_zero"], abs=1e-12)
        assert 0.0 <= r["coverage"] <= 1.0
        lo, hi = r["skill_ci"]
        assert lo <= r["skill"] + 1e-9 and r["skill"] - 1e-9 <= hi
        if r["coverage"] == 0.0:
            assert r["rmse"] == pytest.approx(r["rmse_zero"])  # not ready: scored as zero
    oracle = next(r for r in rows if r["name"] == "oracle" and r["channels"] == "static")
    assert oracle["coverage"] == 1.0 and oracle["skill"] > 0.95
    meta = res["predictors_meta"]
    assert meta["n_static"] + meta["n_moving"] == meta["n_samples"]
    assert meta["n_blocks_static"] >= 10


def _subset(tmp_path: Path, rows: slice) -> Path:
    with shipped_file("flight_ranges.csv").open(newline="") as fh:
        lines = fh.read().splitlines()
    path = tmp_path / "part.csv"
    path.write_text("\n".join([lines[0], *lines[1:][rows]]) + "\n")
    return path


@pytest.mark.slow
def test_any_file_in_the_format(tmp_path: Path) -> None:
    data = _subset(tmp_path, slice(600, 1400))
    out = tmp_path / "out"
    assert main(["realdata", "--out", str(out), "--data", str(data), "--sim-seeds", "0"]) == 0
    res = json.loads((out / "realdata.json").read_text())
    n = sum(v["n"] for v in res["noise"].values())
    assert n == 800 and "simulated" not in res
    assert res["data"] == str(data)


def test_bad_file_gives_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with shipped_file("flight_ranges.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    rows[4][1] = "77"  # data row 4: an unknown from_id
    bad = tmp_path / "bad.csv"
    with bad.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows[:20])
    out = tmp_path / "out"
    assert main(["realdata", "--out", str(out), "--data", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("error: ")
    assert "row 4" in err and "unknown from_id 77" in err
    assert not (out / "realdata.json").exists()
    assert main(["realdata", "--out", str(out), "--data", str(tmp_path / "none.csv")]) == 2
    assert "no such file" in capsys.readouterr().err
