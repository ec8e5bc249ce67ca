"""Tests of analysis.studies.openloop: scenes, the analytic error model, the curves' outputs."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from analysis.studies.openloop import (
    SceneParams,
    candidate_grid,
    dr_error_std,
    imu_row_errors,
    make_scene,
    optimal_s_thr,
    run_openloop,
    run_openloop_curves,
)
from ephemeral.estimator import EstimatorParams

SCENE = SceneParams(duration=10.0, warmup=4.0)
PARAMS = EstimatorParams(s_thr=0.2, t_thr=0.8)


def test_candidate_grid_matches_issue_3_definition() -> None:
    U = candidate_grid(0.07, 6)
    assert U.shape == (157, 3)
    np.testing.assert_array_equal(U[-1], 0.0)
    norms = np.linalg.norm(U[:-1], axis=1).reshape(6, 26)
    np.testing.assert_allclose(norms, 0.07 * np.arange(1, 7)[:, None] * np.ones(26))
    np.testing.assert_allclose(U[0], -0.07 / np.sqrt(3) * np.ones(3))  # (-1,-1,-1) first
    np.testing.assert_allclose(U[1], 0.07 / np.sqrt(2) * np.array([-1, -1, 0]))


def test_scene_is_reproducible_and_bounded() -> None:
    a = make_scene(np.random.default_rng(5), 4, SCENE, speed_ratio=0.5)
    b = make_scene(np.random.default_rng(5), 4, SCENE, speed_ratio=0.5)
    np.testing.assert_array_equal(a.p_nb, b.p_nb)
    step = np.linalg.norm(np.diff(a.p_self, axis=0), axis=-1)
    assert step.max() <= SCENE.speed * SCENE.dt * (1 + 1e-9)
    assert np.linalg.norm(a.p_self, axis=-1).max() < SCENE.wander + 0.2
    static = make_scene(np.random.default_rng(5), 2, SCENE)
    np.testing.assert_array_equal(static.p_nb[0], static.p_nb[-1])
    d = np.linalg.norm(static.p_nb[0], axis=-1)
    assert d.min() >= SCENE.d_min and d.max() <= SCENE.d_max


def test_scene_params_reject_bad_values() -> None:
    with pytest.raises(ValueError, match="wander"):
        SceneParams(d_min=1.0, wander=0.6)
    with pytest.raises(ValueError, match="warmup"):
        SceneParams(duration=2.0, warmup=3.0)


def _run(sigma: float, seed: int, s_thr: float = 0.2, n: int = 24) -> object:
    rng = np.random.default_rng(seed)
    traj = make_scene(rng, n, SCENE)
    params = EstimatorParams(s_thr=s_thr, t_thr=2 * s_thr / SCENE.speed)
    return run_openloop(rng, traj, SCENE, params, sigma)


def test_noise_free_error_is_the_analytic_bias() -> None:
    """Without noise the M/P error is the geometric bias of the analytic model (curvature,
    row staleness, candidate curvature), to second order: within 10 %."""
    res = _run(0.0, 6)
    assert res.n_samples("mp") > 10_000
    assert res.rmse("mp") > 0.01  # the bias is real, not zero
    assert res.rmse("mp") == pytest.approx(res.rmse("mp_analytic"), rel=0.10)
    assert res.rmse("mp_noise") == 0.0


def test_mp_rmse_tracks_analytic_prediction_small_noise() -> None:
    res = _run(0.02, 7)
    assert res.rmse("mp") == pytest.approx(res.rmse("mp_analytic"), rel=0.20)
    assert res.rmse("mp_noise") < res.rmse("mp")


def test_rls_beats_mp_at_high_noise() -> None:
    res = _run(0.2, 8, s_thr=0.35)
    assert res.n_samples("rls") > 1000
    assert res.rmse("rls") <= res.rmse("mp")


def test_run_openloop_same_seed_same_result() -> None:
    a, b = _run(0.05, 9, n=6), _run(0.05, 9, n=6)
    for k in a.sse:
        np.testing.assert_array_equal(a.sse[k], b.sse[k])


def test_optimal_s_thr_minimises_the_stated_error_model() -> None:
    """Closed form against a numerical minimiser, and E sin^4 = 8/15 by Monte Carlo."""
    sigma, d = 0.03, 2.5
    res = minimize_scalar(
        lambda s: 2 * sigma**2 / s**2 + 2 * s**2 / (15 * d**2), bounds=(0.01, 5), method="bounded"
    )
    assert optimal_s_thr(sigma, d) == pytest.approx(res.x, rel=1e-4)
    v = np.random.default_rng(10).normal(size=(200_000, 3))
    cos2 = v[:, 0] ** 2 / np.sum(v**2, axis=1)
    assert np.mean((1 - cos2) ** 2) == pytest.approx(8 / 15, rel=0.01)


def test_dr_white_noise_law_against_monte_carlo() -> None:
    """N T^1.5 / sqrt(3) for pure double integration of white accelerometer noise (5 %)."""
    rng = np.random.default_rng(11)
    dt, T, N = 0.002, 0.8, 0.01
    steps = int(T / dt)
    a = N / np.sqrt(dt) * rng.normal(size=(4000, steps))
    x = np.cumsum(np.cumsum(a, axis=1) * dt, axis=1) * dt
    assert np.std(x[:, -1]) == pytest.approx(float(dr_error_std(np.array(T), N, 0.0)), rel=0.05)


def test_imu_row_error_matches_analytic_white_noise() -> None:
    """Simulated row direction error vs the analytic model, unaided white noise (25 %)."""
    rng = np.random.default_rng(12)
    scene = SceneParams(duration=6.0, warmup=1.0)
    B = 16
    traj = make_scene(rng, B, scene)
    params = EstimatorParams(t_thr=1.4)
    sq, sq_an, cnt = imu_row_errors(
        rng, traj, scene, params, np.full(B, 5e-3), np.zeros(B), np.full(B, np.nan)
    )
    assert cnt.sum() > 50
    sim, analytic = np.sqrt(sq.sum() / cnt.sum()), np.sqrt(sq_an.sum() / cnt.sum())
    assert sim == pytest.approx(analytic, rel=0.25)


@pytest.mark.slow
def test_run_openloop_curves_quick_writes_all_outputs(tmp_path: Path) -> None:
    paths = run_openloop_curves(tmp_path, quick=True, rng_seed=0)
    names = {p.name for p in paths}
    assert "estimator_error_vs_range_noise.csv" in names
    assert sum(n.endswith(".png") for n in names) == 4
    assert all(p.stat().st_size > 0 for p in paths)
    with (tmp_path / "estimator_error_vs_range_noise.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    columns = (
        "sigma_range s_thr scene estimator rmse rmse_ci_low rmse_ci_high rmse_zero skill "
        "coverage crlb_same_readings crlb_window_readings crlb_history nees n_samples "
        "n_independent"
    ).split()
    assert list(rows[0])[: len(columns)] == columns
    sig = np.array([float(r["sigma_range"]) for r in rows])
    assert sig.min() == 0.0 and sig.max() == pytest.approx(0.3)
    assert {r["estimator"] for r in rows} >= {"mp-difference", "mp-lsq", "rls", "ekf"}
    # the seed's estimator gets worse with noise in every scene (ends of the sweep)
    for scene in {r["scene"] for r in rows}:
        e = [
            float(r["rmse"])
            for r in rows
            if r["scene"] == scene and r["estimator"] == "mp-difference"
        ]
        assert e[-1] > e[0]
    for r in rows:
        assert float(r["rmse_ci_low"]) <= float(r["rmse"]) <= float(r["rmse_ci_high"])
        assert 0.0 <= float(r["coverage"]) <= 1.0


def test_pink_range_noise_and_rejected_sensor_options() -> None:
    """Correlated (pink) noise of the same sigma is mostly common to a window's two readings:
    the M/P difference cancels much of it, so the error is below the white-noise error."""
    from dynamics.sensors import RangeSensorParams

    rng = np.random.default_rng(13)
    traj = make_scene(rng, 12, SCENE)
    white = run_openloop(rng, traj, SCENE, PARAMS, 0.1, predictors=("mp",))
    pink = run_openloop(
        rng, traj, SCENE, PARAMS, 0.1, predictors=("mp",), sensor=RangeSensorParams(noise="pink")
    )
    assert pink.rmse("mp") < white.rmse("mp")
    with pytest.raises(ValueError, match="bias"):
        run_openloop(rng, traj, SCENE, PARAMS, 0.1, sensor=RangeSensorParams(bias=0.1))


def test_default_timeout_blocks_windows_below_0_7_m_per_s() -> None:
    """Why the curves scale t_thr with s_thr: with the seed's defaults (s_thr 0.35 m,
    t_thr 0.5 s) a window only completes above 0.7 m/s, faster than the authors' velocity
    cap (about 0.63 m/s), so an agent at 0.6 m/s never writes a row; at 0.8 m/s it does."""
    from ephemeral.estimator import init_state, observe

    params = EstimatorParams()
    for speed, expect in ((0.6, False), (0.8, True)):
        s = init_state(1, 1)
        wrote = False
        for n in range(300):
            du = np.array([[speed * 0.02, 0.0, 0.0]]) if n else np.zeros((1, 3))
            s, w = observe(s, params, n * 0.02, [[5.0]], du)
            wrote |= bool(w[0])
        assert wrote is expect


def test_cell_command_refuses_bad_cells_and_existing_files(tmp_path: Path) -> None:
    from analysis.studies.openloop import main

    with pytest.raises(SystemExit):
        main(["--cells", "6", "--out", str(tmp_path / "x.csv")])
    keep = tmp_path / "keep.csv"
    keep.write_text("not ours\n")
    with pytest.raises(SystemExit):
        main(["--cells", "1", "--out", str(keep)])
    assert keep.read_text() == "not ours\n"
