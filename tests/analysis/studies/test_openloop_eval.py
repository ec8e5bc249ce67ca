"""Tests of the fair open-loop comparison (analysis.studies.openloop_eval).

The bounds inside the runner against an explicit computation from the reading positions, the
bound check itself (no estimator of the toolkit beats the Cramer-Rao bounds beyond Monte
Carlo error, fixed seed), the summary statistics against hand-built sums, and the coverage
of the bootstrap intervals.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.engine.openloop_sim import SceneParams, candidate_grid, make_scene
from analysis.studies.openloop_eval import (
    BOUNDS,
    ESTIMATORS,
    FairResult,
    _PosteriorBound,
    _prefix_geometry,
    _static_bounds,
    bootstrap_ratio,
    judged_bound,
    run_fair,
    summary_rows,
)
from analysis.studies.openloop_motion import make_motion_scene, scene_motion
from ephemeral.bounds import static_change_crlb
from ephemeral.estimator import EstimatorParams, init_state, observe
from ephemeral.motion_bound import motion_change_crlb, motion_posterior_covariance

SCENE = SceneParams(duration=14.0, warmup=5.0, eval_every=25)
PARAMS = EstimatorParams(s_thr=0.35, t_thr=1.4, replacement="fresh", max_age=30.0)


def test_runner_bounds_match_explicit_reading_sets() -> None:
    rng = np.random.default_rng(30)
    scene = SceneParams(duration=8.0, warmup=4.0)
    traj = make_scene(rng, 3, scene)
    state = init_state(3, 4)
    n_end = traj.p_self.shape[0] - 1
    for n in range(n_end + 1):
        ranges = np.linalg.norm(traj.p_nb[n] - traj.p_self[n][:, None, :], axis=-1)
        du = traj.p_self[n] - traj.p_self[n - 1] if n else np.zeros((3, 3))
        state, _ = observe(state, PARAMS, n * scene.dt, ranges, du)
    assert np.all(np.isfinite(state.row_time))
    U = candidate_grid()[::7]
    sigma = np.array([0.05, 0.1, 0.2])
    rel = traj.p_nb[n_end] - traj.p_self[n_end][:, None, :]
    got = _static_bounds(
        _prefix_geometry(traj), state.row_start, state.row_end, rel, n_end, U, sigma
    )
    for b in range(3):
        start, end = state.row_start[b], state.row_end[b]
        sets = {
            "same_readings": sorted(set(start) | set(end)),
            "window_readings": sorted(
                {i for s, e in zip(start, end, strict=True) for i in range(s, e + 1)}
            ),
            "history": list(range(n_end + 1)),
        }
        for name, idx in sets.items():
            for k in range(4):
                x = traj.p_nb[n_end, b, k]
                want = static_change_crlb(
                    x, traj.p_self[idx, b], traj.p_self[n_end, b], U, sigma[b]
                )
                np.testing.assert_allclose(got[name][b, :, k], want, rtol=1e-6, err_msg=name)


@pytest.fixture(scope="module")
def static_run() -> tuple[FairResult, np.ndarray]:
    rng = np.random.default_rng(31)
    sig = np.full(16, 0.1)
    traj = make_scene(rng, 16, SCENE)
    return run_fair(rng, traj, SCENE, PARAMS, sig), sig


def test_no_estimator_beats_the_bounds_beyond_monte_carlo_error(
    static_run: tuple[FairResult, np.ndarray],
) -> None:
    """Static neighbours, 0.1 m noise: the upper end of every estimator's 95 % interval is
    above the whole-history bound; the seed's difference rows stay above the bound of their
    end-point readings and least-squares rows above the bound of their windows' readings."""
    res, sig = static_run
    rows = {
        r["estimator"]: r
        for r in summary_rows(np.random.default_rng(0), res, sig > 0, {"sigma_range": 0.1})
    }
    assert set(rows) == set(ESTIMATORS)
    for name, r in rows.items():
        assert float(r["rmse_ci_high"]) >= float(r["crlb_history"]) > 0, name
        assert float(r["crlb_history"]) < float(r["crlb_window_readings"])
        assert float(r["crlb_window_readings"]) < float(r["crlb_same_readings"])
    assert float(rows["mp-difference"]["rmse_ci_high"]) >= float(
        rows["mp-difference"]["crlb_same_readings"]
    )
    assert float(rows["mp-lsq"]["rmse_ci_high"]) >= float(rows["mp-lsq"]["crlb_window_readings"])


def test_known_motion_bound_holds_with_moving_neighbours() -> None:
    """Neighbours at half the agent's speed: the bound of an estimator that is given the
    neighbours' motion (only their offset unknown) is below every estimator's interval."""
    rng = np.random.default_rng(34)
    sig = np.full(12, 0.1)
    traj = make_scene(rng, 12, SCENE, speed_ratio=0.5)
    res = run_fair(rng, traj, SCENE, PARAMS, sig, speed_ratio=0.5)
    for r in summary_rows(np.random.default_rng(0), res, sig > 0, {}):
        assert float(r["rmse_ci_high"]) >= float(r["crlb_history"]) > 0, r["estimator"]
        assert np.isfinite(float(r["pcrlb_cv"]))


def test_every_estimator_is_scored_on_the_same_samples(
    static_run: tuple[FairResult, np.ndarray],
) -> None:
    res, sig = static_run
    rows = summary_rows(np.random.default_rng(0), res, sig > 0, {})
    assert len({r["n_samples"] for r in rows}) == 1
    assert len({r["rmse_zero"] for r in rows}) == 1
    assert all(r["n_independent"] == 16 for r in rows)
    assert all(0.0 < float(r["coverage"]) <= 1.0 for r in rows)


def test_summary_statistics_from_hand_built_sums() -> None:
    res = FairResult()
    res.count = {ring: np.array([4.0, 4.0, 0.0]) for ring in ("all", "q0.07", "q0.42")}
    res.sse_zero = {ring: np.array([6.0, 2.0, 0.0]) for ring in res.count}
    res.sse = {("a", ring): np.array([1.0, 1.0, 0.0]) for ring in res.count}
    res.ready = {"a": np.array([2.0, 4.0, 0.0])}
    res.bound = {(b, ring): np.array([0.04, 0.04, 0.0]) for b in BOUNDS for ring in res.count}
    res.nees_sum = {"a": np.array([3.0, 5.0, 0.0])}
    res.nees_n = {"a": np.array([4.0, 4.0, 0.0])}
    res.sse_ready = {"a": np.array([0.5, 1.0, 0.0])}
    res.bound_ready = {("a", b): np.array([0.02, 0.04, 0.0]) for b in BOUNDS}
    (row,) = summary_rows(np.random.default_rng(0), res, np.ones(3, bool), {"scene": "x"})
    assert row["rmse"] == pytest.approx(np.sqrt(2 / 8))
    assert row["rmse_zero"] == pytest.approx(1.0)
    assert row["skill"] == pytest.approx(1 - 0.5)
    assert row["coverage"] == pytest.approx(6 / 8)
    assert row["crlb_history"] == pytest.approx(0.1)
    assert row["nees"] == pytest.approx(1.0)
    assert row["n_independent"] == 2 and row["n_samples"] == 8
    assert row["rmse_ready"] == pytest.approx(np.sqrt(1.5 / 6))
    assert row["judged_by"] == "history"
    assert row["crlb_judged"] == pytest.approx(np.sqrt(0.06 / 6))
    assert row["ratio_judged"] == pytest.approx(np.sqrt(1.5 / 0.06))


def test_judged_bounds_name_the_information_each_estimator_uses() -> None:
    assert judged_bound("mp-difference", moving=False) == "same_readings"
    assert judged_bound("mp-unit", moving=False) == "window_readings"
    for name in ("wls-transported", "field", "rls", "ekf"):
        assert judged_bound(name, moving=False) == "history"
    assert {judged_bound(n, moving=True) for n in ESTIMATORS} == {"posterior"}
    assert set(ESTIMATORS) >= {"mp-difference", "mp-lsq", "mp-unit", "mp-unit-curved"}


def test_runner_posterior_bound_matches_the_offline_recursion() -> None:
    """The bound the runner steps with the readings equals
    :func:`ephemeral.motion_bound.motion_posterior_covariance` of the whole path."""
    sc = SceneParams(duration=6.0, warmup=5.5, eval_every=1000)
    motion = scene_motion(1.0)
    traj = make_motion_scene(np.random.default_rng(35), 2, sc, motion)
    sigma = np.array([0.1, 0.2])
    post = _PosteriorBound(motion, 2, 4, sc.dt)
    rel = traj.p_nb - traj.p_self[:, :, None, :]
    for n in range(rel.shape[0]):
        post.step(rel[n], sigma, first=n == 0)
    want = motion_posterior_covariance(rel, sc.dt, sigma[:, None], motion)
    np.testing.assert_allclose(post.P, want, rtol=1e-9, atol=1e-15)
    U = candidate_grid()[::9]
    np.testing.assert_allclose(
        post.change(rel[-1], U), np.swapaxes(motion_change_crlb(want, rel[-1], U), 1, 2)
    )


def test_no_estimator_beats_the_posterior_bound_among_moving_neighbours() -> None:
    """Neighbours moving by the flock's law, 0.1 m noise: every estimator's 95 % interval
    (all samples and ready samples) reaches the posterior bound of that law, and the
    posterior bound (motion unknown) is above the known-motion history bound."""
    rng = np.random.default_rng(36)
    sig = np.full(12, 0.1)
    motion = scene_motion(1.0)
    traj = make_motion_scene(rng, 12, SCENE, motion)
    res = run_fair(rng, traj, SCENE, PARAMS, sig, speed_ratio=1.0, motion=motion)
    for r in summary_rows(np.random.default_rng(0), res, sig > 0, {}):
        assert float(r["crlb_posterior"]) > float(r["crlb_history"]) > 0, r["estimator"]
        assert float(r["rmse_ci_high"]) >= float(r["crlb_posterior"]), r["estimator"]
        assert r["judged_by"] == "posterior"
        assert float(r["ratio_judged_ci_high"]) >= 1.0, r["estimator"]


def test_bootstrap_interval_covers_the_true_rms() -> None:
    """300 data sets of 40 independent agents (10 samples each, N(0, 1) errors): the 95 %
    interval contains the true RMS 1 in 88-99 % of them."""
    rng = np.random.default_rng(32)
    hits = 0
    for _ in range(300):
        sse = np.sum(rng.normal(size=(40, 10)) ** 2, axis=1)
        _, lo, hi = bootstrap_ratio(rng, sse, np.full(40, 10.0), n_boot=500)
        hits += lo <= 1.0 <= hi
    assert 0.88 <= hits / 300 <= 0.99


def test_same_seed_same_result_and_unknown_estimator() -> None:
    def once() -> FairResult:
        rng = np.random.default_rng(33)
        sc = SceneParams(duration=7.0, warmup=5.0, eval_every=25)
        traj = make_scene(rng, 2, sc)
        return run_fair(rng, traj, sc, PARAMS, 0.05, estimators=("mp-lsq", "wls-drift"))

    a, b = once(), once()
    for key in a.sse:
        np.testing.assert_array_equal(a.sse[key], b.sse[key])
    with pytest.raises(ValueError, match="unknown estimators"):
        run_fair(
            np.random.default_rng(0),
            make_scene(np.random.default_rng(0), 1, SCENE),
            SCENE,
            PARAMS,
            0.1,
            estimators=("nope",),
        )


def _committed_rows() -> list[dict[str, str]]:
    """Rows of the committed curve files that carry the posterior bound."""
    import csv
    from pathlib import Path

    root = Path(__file__).resolve().parents[3] / "papers" / "figures"
    rows: list[dict[str, str]] = []
    for path in (root / "curves" / "estimator_error_vs_range_noise.csv",
                 root / "moving_bound" / "estimator_error_cells.csv"):  # fmt: skip
        if path.is_file():
            with path.open(encoding="utf-8", newline="") as fh:
                found = list(csv.DictReader(fh))
            if found and "crlb_posterior" in found[0]:
                rows += found
    return rows


def test_committed_rows_are_not_below_the_bounds_they_are_judged_against() -> None:
    """Every committed row with noise: no estimator's 95 % interval (all samples) lies below
    the posterior bound among moving neighbours, and no ready-sample ratio's interval lies
    below 1 against the bound it is judged by (static or moving)."""
    rows = [r for r in _committed_rows() if float(r["sigma_range"]) > 0]
    assert rows, "no committed curve rows with crlb_posterior"
    moving = [r for r in rows if r["scene"].startswith("moving")]
    assert moving and {r["judged_by"] for r in moving} == {"posterior"}
    for r in moving:
        assert float(r["rmse_ci_high"]) >= float(r["crlb_posterior"]), r
    for r in rows:
        assert float(r["ratio_judged_ci_high"]) >= 1.0, r
