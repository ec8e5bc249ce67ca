"""Tests of analysis.studies.curves: curve 5 (closed loop) on a tiny grid, CSV/PNG, resumption."""

from __future__ import annotations

import csv
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from analysis.engine.sweep import SweepResult, run_sweep
from analysis.report.openloop_figures import Row, write_csv
from analysis.studies.curves import (
    FULL,
    METRICS,
    QUICK,
    ClosedLoopGrid,
    closed_loop_point,
    code_tag,
    paired_shield_rows,
    plot_closed_loop,
    run_noise_sweep,
    run_predictor_sweep,
    run_shield_sweep,
    source_files,
    summarise,
    supported_predictors,
)

Tiny = tuple[Path, list[Row], SweepResult]

TINY = ClosedLoopGrid(
    sizes=(5,),
    sigmas=(0.0, 0.2),
    noises=("white",),
    seeds=(0,),
    duration=6.0,
    settle_window=3.0,
    predictor_size=5,
    predictor_sigmas=(0.1,),
    predictor_seeds=(0,),
    shield_sizes=(5,),
    shield_sigmas=(0.0, 0.2),
    shield_seeds=(0,),
)


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory: pytest.TempPathFactory) -> Tiny:
    out = tmp_path_factory.mktemp("curves") / "sweeps" / "noise"
    rows, res = run_noise_sweep(out, TINY, executor="serial")
    return out, rows, res


def test_tiny_noise_sweep_rows(tiny_sweep: Tiny) -> None:
    _, rows, res = tiny_sweep
    assert res.ok and res.n_total == 2 and res.n_computed == 2
    assert [(r["n_drones"], r["noise"], r["sigma"]) for r in rows] == [
        (5, "white", 0.0),
        (5, "white", 0.2),
    ]
    for row in rows:
        assert row["n_seeds"] == 1 and row["n_failed"] == 0
        for name, _ in METRICS:
            lo, med, hi = (float(row[f"{name}_{q}"]) for q in ("p10", "median", "p90"))
            assert lo <= med <= hi
        assert 0.0 <= float(row["dist_ok_fraction_median"]) <= 1.0
        assert 0.0 <= float(row["radius_ok_fraction_median"]) <= 1.0
        assert float(row["centroid_error_mean_median"]) >= 0.0


def test_point_records_the_run_settings(tiny_sweep: Tiny) -> None:
    _, _, res = tiny_sweep
    for rec in res.rows:
        result = rec["result"]
        assert result["n_drones"] == 5 and result["seed"] == rec["seed"]
        assert rec["overrides"]["timing.duration"] == TINY.duration
        assert rec["overrides"]["search.predictor"] == "estimator"


def test_resume_does_not_recompute(tiny_sweep: Tiny) -> None:
    out, rows, _ = tiny_sweep
    mtimes = {p.name: p.stat().st_mtime_ns for p in (out / "points").glob("*.json")}
    rows2, res2 = run_noise_sweep(out, TINY, executor="serial")
    assert res2.n_skipped == 2 and res2.n_computed == 0
    assert rows2 == rows
    assert {p.name: p.stat().st_mtime_ns for p in (out / "points").glob("*.json")} == mtimes


def test_resume_after_an_interrupted_sweep_computes_only_the_missing_point(
    tiny_sweep: Tiny, tmp_path: Path
) -> None:
    out, rows, _ = tiny_sweep
    copy = tmp_path / "noise"
    (copy / "points").mkdir(parents=True)
    files = sorted((out / "points").glob("*.json"))
    (copy / "points" / files[0].name).write_bytes(files[0].read_bytes())  # one point survived
    rows2, res2 = run_noise_sweep(copy, TINY, executor="serial")
    assert (res2.n_skipped, res2.n_computed) == (1, 1)
    assert rows2 == rows  # deterministic in (overrides, seed)


def test_csv_columns_and_png(tiny_sweep: Tiny, tmp_path: Path) -> None:
    _, rows, _ = tiny_sweep
    path = write_csv(rows, tmp_path / "closed_loop_quality_vs_range_noise.csv")
    with path.open() as fh:
        header = next(csv.reader(fh))
    for col in ("n_drones", "noise", "sigma", "n_seeds", "n_failed"):
        assert col in header
    for name in ("dist_ok_fraction", "radius_ok_fraction", "centroid_error_mean"):
        assert {f"{name}_median", f"{name}_p10", f"{name}_p90"} <= set(header)
    png = plot_closed_loop(rows, tmp_path / "c5.png", series=("n_drones", "noise"), title="t")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_summarise_quantiles_against_numpy_reference() -> None:
    vals = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]
    recs = [
        {"overrides": {"flock.n_drones": 5}, "status": "ok", "result": {"dist_ok_fraction": v}}
        for v in vals
    ]
    recs.append({"overrides": {"flock.n_drones": 5}, "status": "failed", "error": {}})
    recs.append(
        {"overrides": {"flock.n_drones": 9}, "status": "ok", "result": {"dist_ok_fraction": None}}
    )
    row5, row9 = summarise(recs, ["flock.n_drones"])
    # for 0..10 the linear-interpolation quantiles are exactly 1, 5 and 9
    assert (row5["dist_ok_fraction_p10"], row5["dist_ok_fraction_median"]) == (1.0, 5.0)
    assert row5["dist_ok_fraction_p90"] == 9.0
    assert (row5["n_seeds"], row5["n_failed"]) == (11, 1)
    assert np.isnan(float(row9["dist_ok_fraction_median"])) and row9["n_seeds"] == 1


def test_a_rejected_override_is_a_failed_point(tmp_path: Path) -> None:
    res = run_sweep(
        closed_loop_point, {"range.sigma": [-1.0]}, [0], tmp_path, executor="serial", progress=False
    )
    assert res.n_failed == 1
    assert res.rows[0]["error"]["type"] == "ConfigError"
    record = json.loads(next((tmp_path / "points").glob("*.json")).read_text())
    assert record["status"] == "failed"


def test_supported_predictors_split() -> None:
    accepted, rejected = supported_predictors(["estimator", "oracle", "no-such-predictor"])
    assert accepted == ["estimator", "oracle"]
    assert list(rejected) == ["no-such-predictor"]
    assert "search.predictor" in rejected["no-such-predictor"]


def test_predictor_sweep_skips_rejected_predictors(tmp_path: Path) -> None:
    rows, res, skipped = run_predictor_sweep(
        tmp_path, TINY, predictors=("estimator", "no-such-predictor"), executor="serial"
    )
    assert list(skipped) == ["no-such-predictor"]
    assert res is not None and res.ok and res.n_total == 1
    assert [(r["predictor"], r["sigma"], r["n_drones"]) for r in rows] == [("estimator", 0.1, 5)]
    rows, res, skipped = run_predictor_sweep(
        tmp_path / "none", TINY, predictors=("no-such-predictor",), executor="serial"
    )
    assert rows == [] and res is None and list(skipped) == ["no-such-predictor"]


def test_grids_cover_the_issue_and_are_validated() -> None:
    for grid in (QUICK, FULL):
        assert set(grid.sizes) == {5, 9, 15}
        assert set(grid.noises) == {"white", "pink"}
    assert min(FULL.sigmas) == 0.0 and max(FULL.sigmas) == pytest.approx(0.3)
    with pytest.raises(ValueError, match="settle_window"):
        ClosedLoopGrid(**{**TINY.__dict__, "settle_window": 6.0})
    with pytest.raises(ValueError, match="sigmas"):
        ClosedLoopGrid(**{**TINY.__dict__, "sigmas": (-0.1,)})
    with pytest.raises(ValueError, match="sigmas"):
        ClosedLoopGrid(**{**TINY.__dict__, "shield_sigmas": (-0.1,)})
    with pytest.raises(ValueError, match="sizes"):
        ClosedLoopGrid(**{**TINY.__dict__, "shield_sizes": (1,)})
    with pytest.raises(ValueError, match="shield_seeds"):
        ClosedLoopGrid(**{**TINY.__dict__, "shield_seeds": ()})
    assert len(FULL.shield_seeds) >= 10  # claims rest on at least 10 seeds


def test_code_tag_is_a_stable_hash_of_the_source() -> None:
    tag = code_tag()
    assert tag == code_tag()
    assert len(tag) == 10 and int(tag, 16) >= 0
    assert tag != hashlib.sha256(b"").hexdigest()[:10]  # the tag of no file at all


def test_code_tag_covers_the_code_a_run_depends_on() -> None:
    """The files hashed are the packages' sources and the scenarios: a change to the shield,
    the estimator, the dynamics or a scenario names a new sweep folder."""
    import analysis.studies.curves as curves_module
    import dynamics.quadrotor
    import ephemeral.shield.inferred

    files = set(source_files())
    for module in (ephemeral.shield.inferred, dynamics.quadrotor, curves_module):
        assert Path(str(module.__file__)).resolve() in files
    assert any(p.name == "aerial-a.toml" for p in files)


def test_the_band_caption_says_how_many_seeds() -> None:
    from analysis.studies.curves import band_caption, summarise

    recs = [
        {"overrides": {"range.sigma": s}, "seed": seed, "status": "ok",
         "result": {"dist_ok_fraction": 1.0, "radius_ok_fraction": 1.0,
                    "centroid_error_mean": 0.1}}
        for s in (0.0, 0.1) for seed in (0, 1)
    ]
    rows = summarise(recs, ["range.sigma"])
    assert band_caption(rows) == "median and 10-90 % quantile band over 2 seeds"
    assert "over 1-2 seeds" in band_caption(summarise(recs[:3], ["range.sigma"]))



def _without_wall_time(result: dict) -> str:
    return json.dumps({k: v for k, v in result.items() if k != "wall_seconds"}, sort_keys=True)


@pytest.mark.slow
def test_shield_sweep_flies_each_seed_off_and_on(tiny_sweep: Tiny, tmp_path: Path) -> None:
    """Off is the noise sweep's run of the same cell and seed; on, with exact ranges (its
    error bound 0 then holds), no sample comes closer than dist_thr (the shield's theorem)."""
    _, _, noise = tiny_sweep
    rows, paired, res = run_shield_sweep(tmp_path / "shield", TINY, executor="serial")
    assert res.ok and res.n_computed == 4
    assert [(r["n_drones"], r["sigma"], r["shield"]) for r in rows] == [
        (5, 0.0, "off"), (5, 0.0, "on"), (5, 0.2, "off"), (5, 0.2, "on"),
    ]  # fmt: skip
    assert [(r["n_drones"], r["sigma"], r["n_pairs"]) for r in paired] == [(5, 0.0, 1), (5, 0.2, 1)]
    same_cell = {(r["overrides"]["range.sigma"], r["seed"]): r["result"] for r in noise.rows}
    for rec in res.rows:
        cell = (rec["overrides"]["range.sigma"], rec["seed"])
        if not rec["overrides"]["shield.enabled"]:
            assert _without_wall_time(rec["result"]) == _without_wall_time(same_cell[cell])
        elif cell[0] == 0.0:
            assert rec["result"]["min_distance"] >= rec["result"]["dist_thr"]
            assert rec["result"]["dist_ok_fraction"] == 1.0
    png = plot_closed_loop(rows, tmp_path / "s.png", series=("n_drones", "shield"), title="t")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_paired_shield_rows_against_a_hand_computation() -> None:
    """Differences 0.1, 0.2, 0.6 over seeds 0-2: mean 0.3, sample std sqrt(0.07), and the
    t quantile 4.302653 (2 degrees of freedom, 97.5 %, from a t table); seed 3 has no run
    with the shield that is ok, so it is not a pair."""
    off = {0: 0.5, 1: 0.6, 2: 0.2, 3: 0.9}
    on = {0: 0.6, 1: 0.8, 2: 0.8}
    recs = []
    for seed, value in off.items():
        recs.append({"seed": seed, "status": "ok", "overrides": {"flock.n_drones": 9,
                     "range.sigma": 0.1, "shield.enabled": False},
                     "result": {"radius_ok_fraction": value, "dist_ok_fraction": 1.0,
                                "min_distance": 0.3}})  # fmt: skip
    for seed, value in [*on.items(), (3, 0.0)]:
        recs.append({"seed": seed, "status": "ok" if seed in on else "failed",
                     "overrides": {"flock.n_drones": 9, "range.sigma": 0.1,
                                   "shield.enabled": True},
                     "result": {"radius_ok_fraction": value, "dist_ok_fraction": 1.0,
                                "min_distance": 0.5 + seed}})  # fmt: skip
    (row,) = paired_shield_rows(recs)
    assert row["n_pairs"] == 3
    half = 4.302653 * np.sqrt(0.07) / np.sqrt(3)
    assert row["radius_ok_fraction_diff_mean"] == pytest.approx(0.3)
    assert row["radius_ok_fraction_diff_lo"] == pytest.approx(0.3 - half, abs=1e-6)
    assert row["radius_ok_fraction_diff_hi"] == pytest.approx(0.3 + half, abs=1e-6)
    assert row["radius_ok_fraction_off_mean"] == pytest.approx(1.3 / 3)
    assert (row["radius_ok_fraction_on_worst"], row["radius_ok_fraction_on_worst_seed"]) == (0.6, 0)
    # a constant difference has a zero-width interval; the closest pair's worst seed is 0
    assert row["dist_ok_fraction_diff_lo"] == row["dist_ok_fraction_diff_hi"] == 0.0
    assert row["min_distance_diff_mean"] == pytest.approx(1.2)
    assert row["min_distance_on_worst_seed"] == 0
