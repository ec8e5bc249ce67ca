"""Tests of the closed loop's batched RLS (``rls``) and static-point EKF (``ekf-static``, of
analysis.engine.predictors), built from the registry."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from analysis.engine.openloop_sim import candidate_grid
from analysis.engine.predictors import EKFBankParams, EKFPredictor, buffer_push
from ephemeral.errors import ShapeError
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors import Predictor, PredictorParams
from ephemeral.predictors import make_predictor as build
from ephemeral.predictors.common import range_change

_NAMES = {"rls": "rls", "ekf": "ekf-static"}  # this module's short names


def make_predictor(
    name: str, n_agents: int, n_channels: int, *, s_thr: float, sigma_range: float,
    q_rate: float = 0.02,
) -> Predictor:  # fmt: skip
    """The registry's ``rls`` or ``ekf-static`` with the closed loop's window timeout."""
    return build(
        _NAMES.get(name, name), n_agents, n_channels, EstimatorParams(s_thr=s_thr, t_thr=1.5),
        sigma_range, params=PredictorParams(static_q_rate=q_rate),
    )  # fmt: skip

DT = 1.0 / 17.0  # s, the simulation's SPC tick (range rate)
U = candidate_grid()  # the seed's candidate set, (157, 3), |q| <= 0.42 m


def _static_scene(rng: np.random.Generator, n_agents: int, n_channels: int) -> np.ndarray:
    """Static points 1.5-4 m from the origin in random directions, (B, K, 3) m."""
    direction = rng.normal(size=(n_agents, n_channels, 3))
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    return direction * rng.uniform(1.5, 4.0, (n_agents, n_channels, 1))


def _fly(
    pred: Predictor,
    rng: np.random.Generator,
    points: np.ndarray,
    seconds: float,
    sigma: float,
    nan_channel: int | None = None,
) -> np.ndarray:
    """Exploration-like flight: 0.4 m/s along a random direction re-drawn every 0.7 s."""
    n_agents = points.shape[0]
    pos = np.zeros((n_agents, 3))
    heading = np.zeros((n_agents, 3))
    for n in range(round(seconds / DT)):
        if n % 12 == 0:
            heading = rng.normal(size=(n_agents, 3))
            heading /= np.linalg.norm(heading, axis=1, keepdims=True)
        du = 0.4 * DT * heading if n else np.zeros((n_agents, 3))
        pos = pos + du
        ranges = np.linalg.norm(points - pos[:, None, :], axis=-1)
        ranges = ranges + sigma * rng.normal(size=ranges.shape)
        if nan_channel is not None:
            ranges[:, nan_channel] = np.nan
        pred.observe(n * DT, ranges, du)
    return pos


def _truth(points: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Exact range changes |x - q| - |x| by a direct per-candidate loop (independent code)."""
    rel = points - pos[:, None, :]
    out = np.empty((rel.shape[0], U.shape[0], rel.shape[1]))
    for c, q in enumerate(U):
        out[:, c, :] = np.linalg.norm(rel - q, axis=-1) - np.linalg.norm(rel, axis=-1)
    return out


def test_range_change_matches_direct_formula() -> None:
    rng = np.random.default_rng(0)
    x = _static_scene(rng, 5, 4)
    np.testing.assert_allclose(range_change(x, U), _truth(x, np.zeros((5, 3))), atol=1e-12)


def test_ekf_is_exact_on_a_noiseless_static_scene() -> None:
    rng = np.random.default_rng(1)
    points = _static_scene(rng, 40, 5)
    pred = make_predictor("ekf", 40, 5, s_thr=0.35, sigma_range=0.0)
    pos = _fly(pred, rng, points, 15.0, sigma=0.0)
    assert pred.ready.all()
    # the static-point model is the true model: only round-off (and the 0.01 m variance floor
    # pulling towards consistent readings) remains
    err = pred.predict(U) - _truth(points, pos)
    assert np.max(np.abs(err)) < 1e-6


@pytest.mark.parametrize("name", ["rls", "ekf"])
def test_noisy_static_scene_ready_and_better_than_standing_still(name: str) -> None:
    """sigma 0.05 m, 30 s of exploration: ready, and well below the 'no change' guess.

    The EKF (process noise 1e-3 m^2/s, near the true static model) uses every reading and must
    be four times better than predicting no change. RLS is linear in q, so the curvature of the
    candidates (|q|^2 / (2 d), up to 0.06 m) and the gradient's change along the recent path
    stay in its error: it must still halve the 'no change' error.
    """
    rng = np.random.default_rng(2)
    sigma = 0.05
    points = _static_scene(rng, 40, 5)
    if name == "ekf":
        pred = make_predictor(name, 40, 5, s_thr=0.35, sigma_range=sigma, q_rate=1e-3)
    else:
        pred = make_predictor(name, 40, 5, s_thr=0.35, sigma_range=sigma)
    pos = _fly(pred, rng, points, 30.0, sigma=sigma)
    assert pred.ready.mean() >= 0.9
    truth = _truth(points, pos)
    err = (pred.predict(U) - truth)[pred.ready]
    rmse = float(np.sqrt(np.mean(err**2)))
    rmse_zero = float(np.sqrt(np.mean(truth[pred.ready] ** 2)))
    assert rmse < (0.25 if name == "ekf" else 0.5) * rmse_zero


@pytest.mark.parametrize("name", ["rls", "ekf"])
def test_shapes_and_not_ready_at_start(name: str) -> None:
    pred = make_predictor(name, 3, 4, s_thr=0.35, sigma_range=0.1)
    pred.observe(0.0, np.full((3, 4), 2.0), np.zeros((3, 3)))
    assert pred.ready.shape == (3,)
    assert not pred.ready.any()
    out = pred.predict(U)
    assert out.shape == (3, U.shape[0], 4)
    assert np.isnan(out).all()


@pytest.mark.parametrize("name", ["rls", "ekf"])
def test_bad_input_raises_and_leaves_state_unchanged(name: str) -> None:
    rng = np.random.default_rng(3)
    points = _static_scene(rng, 4, 3)
    pred = make_predictor(name, 4, 3, s_thr=0.35, sigma_range=0.05)
    pos = _fly(pred, rng, points, 12.0, sigma=0.05)
    before = pred.predict(U)
    ready = pred.ready.copy()
    good_r = np.linalg.norm(points - pos[:, None, :], axis=-1)
    with pytest.raises(ShapeError, match=r"\(4, 3\)"):
        pred.observe(12.0, good_r[:, :2], np.zeros((4, 3)))
    with pytest.raises(ShapeError):
        pred.observe(12.0, good_r, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="du"):
        pred.observe(12.0, good_r, np.full((4, 3), np.nan))
    np.testing.assert_array_equal(pred.predict(U), before)
    np.testing.assert_array_equal(pred.ready, ready)


def test_ekf_rejects_time_going_back() -> None:
    pred = make_predictor("ekf", 2, 2, s_thr=0.35, sigma_range=0.1)
    pred.observe(1.0, np.full((2, 2), 2.0), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="decrease"):
        pred.observe(0.5, np.full((2, 2), 2.0), np.zeros((2, 3)))


def test_ekf_channel_that_is_never_measured_stays_unknown() -> None:
    rng = np.random.default_rng(4)
    points = _static_scene(rng, 10, 4)
    pred = make_predictor("ekf", 10, 4, s_thr=0.35, sigma_range=0.0)
    assert isinstance(pred, EKFPredictor)
    pos = _fly(pred, rng, points, 15.0, sigma=0.0, nan_channel=2)
    assert not pred.ready.any()  # readiness needs every channel
    out = pred.predict(U)
    assert np.isnan(out[:, :, 2]).all()
    err = out[:, :, [0, 1, 3]] - _truth(points, pos)[:, :, [0, 1, 3]]
    assert np.max(np.abs(err)) < 1e-6


def test_ekf_missing_readings_skip_the_update_but_follow_own_motion() -> None:
    rng = np.random.default_rng(5)
    points = _static_scene(rng, 10, 3)
    pred = make_predictor("ekf", 10, 3, s_thr=0.35, sigma_range=0.0)
    assert isinstance(pred, EKFPredictor)
    pos = _fly(pred, rng, points, 15.0, sigma=0.0)
    assert pred.ready.all()
    step = np.array([0.1, -0.05, 0.02])
    for n in range(10):  # ten ticks without any reading, moving by `step` each
        pred.observe(15.0 + n * DT, np.full((10, 3), np.nan), np.broadcast_to(step, (10, 3)))
    assert pred.ready.all()
    err = pred.predict(U) - _truth(points, pos + 10 * step)
    assert np.max(np.abs(err)) < 1e-6


def test_buffer_push_drops_the_oldest_sample() -> None:
    bp, br = np.zeros((2, 4, 3)), np.zeros((2, 4, 1))
    nb = np.zeros(2, dtype=np.int64)
    take = np.array([True, False])
    for k in range(6):
        bp, br, nb = buffer_push(bp, br, nb, np.full((2, 3), k), np.full((2, 1), k), take)
    assert nb.tolist() == [4, 0]
    assert bp[0, :, 0].tolist() == [2.0, 3.0, 4.0, 5.0]
    assert not bp[1].any()


def test_parameters_are_validated() -> None:
    with pytest.raises(ValueError, match="n_buffer"):
        EKFBankParams(n_buffer=3)
    with pytest.raises(ValueError, match="gate"):
        EKFBankParams(gate=0.0)
    with pytest.raises(ValueError, match="predictor name"):
        make_predictor("nope", 2, 2, s_thr=0.35, sigma_range=0.1)
    with pytest.raises(ValueError, match="sigma_range"):
        make_predictor("ekf", 2, 2, s_thr=0.35, sigma_range=-1.0)


def _python_calls(pred: object, ranges: np.ndarray, n_agents: int) -> int:
    """Python-level function calls of one SPC tick (observe + predict), counted exactly."""
    calls = 0

    def count(frame: object, event: str, arg: object) -> None:
        nonlocal calls
        calls += event in ("call", "c_call")

    sys.setprofile(count)
    try:
        pred.observe(3.0, ranges, np.zeros((n_agents, 3)))  # type: ignore[attr-defined]
        pred.predict(U)  # type: ignore[attr-defined]
    finally:
        sys.setprofile(None)
    return calls


@pytest.mark.parametrize("name", ["rls", "ekf"])
def test_one_tick_is_vectorised_over_agents_and_channels(name: str) -> None:
    """One SPC tick for B = 960, K = 15 makes as many Python calls as for B = 4, K = 2.

    A Python loop over agents or channels (14,400 filters) would make at least one call per
    filter; counting calls instead of timing the tick gives the same answer on a busy
    machine. (About 0.05 s per tick on the development machine, for scale.)
    """
    counts = []
    for B, K in ((4, 2), (960, 15)):
        rng = np.random.default_rng(6)
        pred = make_predictor(name, B, K, s_thr=0.35, sigma_range=0.1)
        points = _static_scene(rng, B, K)
        _fly(pred, rng, points, 3.0, sigma=0.1)
        counts.append(_python_calls(pred, np.linalg.norm(points, axis=-1), B))
    small, large = counts
    assert small > 0
    assert large <= small + 50 < 960 * 15
