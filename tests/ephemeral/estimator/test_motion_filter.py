"""Tests of the motion filter (ephemeral.predictors.motion).

Against independent computations: the exact change of a static point (noise free), the
posterior bound of the law the neighbour moves by (the filter's error on a linear-Gaussian
neighbour it is started at, and the Monte Carlo error among moving neighbours against the
bound of :mod:`ephemeral.motion_bound`), the lattice's geometry; rejected input leaves
the filter as it was.
"""

from __future__ import annotations

import numpy as np
import pytest

from ephemeral.errors import ShapeError
from ephemeral.estimator import EstimatorParams
from ephemeral.motion_bound import NeighbourMotion, motion_posterior_covariance
from ephemeral.predictors import REGISTRY, make_predictor
from ephemeral.predictors.motion import (
    MotionFilterParams,
    MotionFilterPredictor,
    sphere_directions,
)

DT = 0.02
EST = EstimatorParams()


def _path(rng: np.random.Generator, n_agents: int, steps: int) -> np.ndarray:
    """Smooth random own paths (steps + 1, B, 3) in about a 0.6 m ball, m."""
    p = np.zeros((steps + 1, n_agents, 3))
    heading = rng.normal(size=(n_agents, 3))
    for n in range(steps):
        heading += 0.3 * rng.normal(size=heading.shape) - 0.5 * p[n]
        heading /= np.linalg.norm(heading, axis=1, keepdims=True)
        p[n + 1] = p[n] + 0.5 * DT * heading
    return p


def _feed(pred: MotionFilterPredictor, rel: np.ndarray, path: np.ndarray, sigma: float,
          rng: np.random.Generator) -> None:  # fmt: skip
    for n in range(rel.shape[0]):
        r = np.linalg.norm(rel[n], axis=-1) + sigma * rng.normal(size=rel.shape[1:3])
        du = path[n] - path[n - 1] if n else np.zeros_like(path[0])
        pred.observe(n * DT, r, du)


def test_sphere_directions_are_unit_and_spread() -> None:
    d = sphere_directions(64)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    np.testing.assert_allclose(d.mean(axis=0), 0.0, atol=0.02)
    cos = d @ d.T - 2 * np.eye(64)
    assert np.max(cos) < np.cos(0.2)  # no two directions closer than 0.2 rad


def _static_run(steps: int) -> tuple[np.ndarray, np.ndarray, MotionFilterPredictor]:
    """Noise-free readings of two static points per agent; (predicted, exact) for 3 steps."""
    rng = np.random.default_rng(1)
    B = 6
    path = _path(rng, B, steps)
    dirs = rng.normal(size=(B, 2, 3))
    x = 2.0 * dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
    rel = x[None] - path[:, :, None, :]
    pred = MotionFilterPredictor(B, 2, EST, MotionFilterParams(sigma_v=0.0), 0.0)
    _feed(pred, rel, path, 0.0, rng)
    q = np.array([[0.3, 0.0, 0.0], [0.0, -0.2, 0.1], [0.07, 0.07, 0.0]])
    exact = np.linalg.norm(rel[-1][:, None] - q[None, :, None], axis=-1) - np.linalg.norm(
        rel[-1], axis=-1
    )[:, None]
    return pred.predict(q), exact, pred


def test_static_point_noise_free_prediction_beats_zero_by_far() -> None:
    got, exact, pred = _static_run(400)
    assert np.all(pred.ready)
    assert np.sqrt(np.mean((got - exact) ** 2)) < 0.15 * np.sqrt(np.mean(exact**2))


@pytest.mark.xfail(strict=True, reason=(
    "counterexample: this scene (seed 1, 6 agents x 2 points at 2 m, own path in a 0.6 m "
    "ball) after 20 s of noise-free readings leaves the chosen filter's neighbour 0.1-0.3 m "
    "off and the predicted changes 0.011 m RMS off: the covariance collapses before the "
    "linearised updates have converged (papers/openloop_notes.md, motion filter)"
))  # fmt: skip
def test_static_point_noise_free_prediction_is_nearly_exact() -> None:
    got, exact, _ = _static_run(1000)
    np.testing.assert_allclose(got, exact, atol=5e-3)


def test_error_among_moving_neighbours_stays_near_the_posterior_bound() -> None:
    """Neighbours moving by exactly the filter's law, 0.1 m noise, 24 agents x 2 channels,
    10 s: the RMS error of a 0.3 m step is above the bound of that law (no estimator
    beats it by more than Monte Carlo error) and within 2x of it."""
    rng = np.random.default_rng(2)
    params = MotionFilterParams()
    law = NeighbourMotion(tau=params.tau, sigma_v=params.sigma_v, omega=params.omega)
    B, steps = 24, 500
    path = _path(rng, B, steps)
    dirs = rng.normal(size=(B, 2, 3))
    home = 2.2 * dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
    F2, Q2 = law.axis_discrete(DT)
    st = rng.normal(size=(B, 2, 3, 2)) * np.sqrt(np.diag(law.axis_stationary()))
    offs = []
    for _ in range(steps + 1):
        offs.append(st[..., 0].copy())
        st = st @ F2.T + rng.normal(size=st.shape) @ np.linalg.cholesky(Q2).T
    rel = home[None] + np.array(offs) - path[:, :, None, :]
    pred = MotionFilterPredictor(B, 2, EST, params, 0.1)
    _feed(pred, rel, path, 0.1, rng)
    q = np.array([[0.0, 0.3, 0.0]])
    truth = np.linalg.norm(rel[-1] - q, axis=-1) - np.linalg.norm(rel[-1], axis=-1)
    err = pred.predict(q)[:, 0] - truth
    P = motion_posterior_covariance(rel, DT, 0.1, law)
    g = (rel[-1] - q) / np.linalg.norm(rel[-1] - q, axis=-1, keepdims=True) - rel[-1] / (
        np.linalg.norm(rel[-1], axis=-1, keepdims=True)
    )
    Px = P[..., :3, :3] + P[..., :3, 6:] + P[..., 6:, :3] + P[..., 6:, 6:]
    bound = np.sqrt(np.mean(np.einsum("bki,bkij,bkj->bk", g, Px, g)))
    rmse = np.sqrt(np.mean(err**2))
    n = err.size
    assert rmse >= bound * (1 - 3 / np.sqrt(2 * n))
    assert rmse <= 2.0 * bound, (rmse, bound)


def test_registered_and_rejected_input_changes_nothing() -> None:
    assert REGISTRY["motion-filter"].family == "mp"
    built = make_predictor("motion-filter", 2, 1, estimator=EST, sigma_range=0.1)
    assert isinstance(built, MotionFilterPredictor)
    pred = built
    rng = np.random.default_rng(3)
    for n in range(5):
        pred.observe(n * DT, rng.uniform(1, 2, size=(2, 1)), 0.01 * rng.normal(size=(2, 3)))
    before = (pred.s.copy(), pred.P.copy(), pred.loglik.copy(), pred.t_last)
    for t, r, du, err in (
        (1.0, np.ones((2, 2)), np.zeros((2, 3)), ShapeError),
        (1.0, np.ones((2, 1)), np.zeros((2, 2)), ShapeError),
        (float("nan"), np.ones((2, 1)), np.zeros((2, 3)), ValueError),
        (0.0, np.ones((2, 1)), np.zeros((2, 3)), ValueError),
        (1.0, -np.ones((2, 1)), np.zeros((2, 3)), ValueError),
        (1.0, np.ones((2, 1)), np.full((2, 3), np.nan), ValueError),
    ):
        with pytest.raises(err):
            pred.observe(t, r, du)
    np.testing.assert_array_equal(pred.s, before[0])
    np.testing.assert_array_equal(pred.P, before[1])
    np.testing.assert_array_equal(pred.loglik, before[2])
    assert pred.t_last == before[3]
    pred.observe(1.0, np.array([[np.nan], [1.5]]), np.zeros((2, 3)))  # missing: no raise
    for kw, msg in (({"n_directions": 0}, "n_directions"), ({"seed_std": 0.0}, "seed_std"),
                    ({"ready_after": -1.0}, "ready_after"), ({"tau": 0.0}, "tau")):  # fmt: skip
        with pytest.raises(ValueError, match=msg):
            MotionFilterParams(**kw)
