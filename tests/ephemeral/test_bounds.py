"""Tests of ephemeral.bounds against independent computations.

Numerical Jacobians (central differences) for the Fisher information and the gradient of the
range change, a geometry solved by hand, a second code path (the Kalman recursion of the
posterior bound against the batch Fisher information), and a fixed-seed Monte Carlo of the
maximum-likelihood estimator, which attains the bound at high signal-to-noise ratio.
"""

from __future__ import annotations

import numpy as np
import pytest

from ephemeral.bounds import (
    CVModel,
    change_gradient,
    cv_posterior_covariance,
    information_quadratic,
    posterior_change_crlb,
    range_fisher,
    static_change_crlb,
)
from ephemeral.errors import ShapeError


def _ranges(x: np.ndarray, positions: np.ndarray) -> np.ndarray:
    return np.linalg.norm(x - positions, axis=-1)


def _num_jacobian(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx[i] = h
        cols.append((f(x + dx) - f(x - dx)) / (2 * h))
    return np.stack(cols, axis=-1)


def test_fisher_equals_numerical_jacobian_outer_product() -> None:
    rng = np.random.default_rng(1)
    x = np.array([1.5, -0.7, 2.2])
    positions = rng.normal(scale=0.5, size=(9, 3))
    sigma = 0.07
    Jac = _num_jacobian(lambda v: _ranges(v, positions), x)  # (N, 3)
    expected = Jac.T @ Jac / sigma**2
    np.testing.assert_allclose(range_fisher(x, positions, sigma), expected, rtol=1e-7)


def test_weights_count_readings() -> None:
    rng = np.random.default_rng(2)
    x = np.array([2.0, 1.0, 0.0])
    pos = rng.normal(size=(4, 3))
    doubled = range_fisher(x, np.concatenate([pos, pos[:1]]), 0.1)
    weighted = range_fisher(x, pos, 0.1, weights=[2.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(weighted, doubled, rtol=1e-12)
    dropped = range_fisher(x, pos, 0.1, weights=[0.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(dropped, range_fisher(x, pos[1:], 0.1), rtol=1e-12)


def test_change_gradient_against_finite_differences() -> None:
    rng = np.random.default_rng(3)
    x, p = np.array([2.0, 0.5, -1.0]), np.array([0.1, -0.2, 0.3])
    q = rng.normal(scale=0.3, size=(5, 3))

    def h(v: np.ndarray) -> np.ndarray:
        return np.linalg.norm(v - p - q, axis=-1) - np.linalg.norm(v - p)

    np.testing.assert_allclose(change_gradient(x, p, q), _num_jacobian(h, x), atol=1e-8)


def test_hand_solved_axis_geometry() -> None:
    """m readings from each of -d e_1, -d e_2, -d e_3 of a neighbour at 0: J = 3-fold m I /
    sigma^2 (lines of sight along the axes). Predicting at p = -d e_1 for q = s e_2:
    |grad h|^2 = |e(d e_1 - s e_2) - e_1|^2 = 2 - 2 d / sqrt(d^2 + s^2)."""
    d, s, sigma, m = 2.0, 0.42, 0.1, 5
    pos = np.repeat(-d * np.eye(3), m, axis=0)
    var = static_change_crlb(np.zeros(3), pos, -d * np.eye(3)[0], [[0.0, s, 0.0]], sigma)
    assert var[0] == pytest.approx(sigma**2 / m * (2 - 2 * d / np.hypot(d, s)), rel=1e-12)


def test_information_quadratic_full_rank_and_unobserved_directions() -> None:
    rng = np.random.default_rng(4)
    A = rng.normal(size=(3, 3))
    J = A @ A.T + 0.1 * np.eye(3)
    g = rng.normal(size=(4, 3))
    expected = np.einsum("ci,ci->c", g, np.linalg.solve(J, g.T).T)
    np.testing.assert_allclose(information_quadratic(J, g), expected, rtol=1e-9)
    # readings from one line only: the bearing is not observed
    pos = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0]])
    x = np.array([3.0, 0.0, 0.0])
    along = static_change_crlb(x, pos, np.zeros(3), [[1.0, 0.0, 0.0]], 0.1)
    across = static_change_crlb(x, pos, np.zeros(3), [[0.0, 0.3, 0.0]], 0.1)
    assert along[0] == 0.0  # zero gradient: the change along the line of sight is known
    assert np.isinf(across[0])


def test_more_readings_never_raise_the_bound() -> None:
    rng = np.random.default_rng(5)
    x = np.array([2.0, 1.0, -0.5])
    pos = rng.normal(scale=0.4, size=(30, 3))
    q = rng.normal(scale=0.3, size=(6, 3))
    few = static_change_crlb(x, pos[:6], pos[5], q, 0.1)
    many = static_change_crlb(x, pos, pos[5], q, 0.1)
    assert np.all(many <= few * (1 + 1e-9))
    assert np.all(many < few)


def test_cv_recursion_without_motion_reduces_to_the_static_fisher() -> None:
    """Known zero velocity, no process noise and a vague position prior: the Kalman recursion
    (scalar updates) must give the inverse of the batch Fisher information."""
    rng = np.random.default_rng(6)
    x = np.array([2.0, -1.0, 0.5])
    pos = np.cumsum(rng.normal(scale=0.05, size=(200, 3)), axis=0)
    rel = x - pos  # (T, 3)
    model = CVModel(accel_density=0.0, prior_pos_std=1e3, prior_vel_std=0.0)
    P = cv_posterior_covariance(rel, 0.02, 0.1, model)
    q = rng.normal(scale=0.3, size=(8, 3))
    rec = posterior_change_crlb(P, rel[-1], q)
    static = static_change_crlb(x, pos, pos[-1], q, 0.1)
    np.testing.assert_allclose(rec, static, rtol=1e-4)


def test_cv_recursion_against_batch_fisher_of_initial_state() -> None:
    """Without process noise the trajectory is a function of (x_0, v): the stacked ranges'
    numerical Jacobian gives the batch information, plus the prior; mapped to (x_T, v) it
    must equal the recursion."""
    rng = np.random.default_rng(7)
    T, dt, sigma = 120, 0.05, 0.08
    x0, v = np.array([2.0, 0.5, -0.3]), np.array([0.2, -0.1, 0.05])
    own = np.cumsum(rng.normal(scale=0.03, size=(T, 3)), axis=0)
    t = np.arange(T) * dt

    def rel_of(theta: np.ndarray) -> np.ndarray:
        return theta[:3] + t[:, None] * theta[3:] - own

    model = CVModel(accel_density=0.0, prior_pos_std=2.0, prior_vel_std=0.3)
    theta = np.concatenate([x0, v])
    Jac = _num_jacobian(lambda th: np.linalg.norm(rel_of(th), axis=-1), theta)
    info = Jac.T @ Jac / sigma**2 + np.linalg.inv(model.prior_covariance())
    A = np.eye(6)
    A[:3, 3:] = t[-1] * np.eye(3)
    batch = A @ np.linalg.inv(info) @ A.T
    rec = cv_posterior_covariance(rel_of(theta), dt, sigma, model)
    np.testing.assert_allclose(rec, batch, rtol=1e-5, atol=1e-12)


def test_process_noise_raises_the_posterior_bound() -> None:
    rel = np.tile([[2.0, 0.3, 0.1]], (100, 1)) - np.linspace(0, 1, 100)[:, None] * [0, 1, 0]
    q = np.array([[0.0, 0.42, 0.0], [0.3, 0.0, 0.3]])
    quiet = posterior_change_crlb(cv_posterior_covariance(rel, 0.02, 0.1, CVModel()), rel[-1], q)
    noisy = posterior_change_crlb(
        cv_posterior_covariance(rel, 0.02, 0.1, CVModel(accel_density=0.5)), rel[-1], q
    )
    assert np.all(noisy > quiet)


def test_maximum_likelihood_attains_the_bound_by_monte_carlo() -> None:
    """Gauss-Newton ML of a static neighbour from 40 readings, 2000 fixed-seed runs: the MSE
    of the predicted change equals the bound within Monte Carlo error (4 standard errors of a
    variance estimate: sqrt(2 / n) relative), and does not fall below it."""
    rng = np.random.default_rng(8)
    x = np.array([2.0, 0.8, -0.6])
    pos = rng.normal(scale=0.3, size=(40, 3))
    p = pos[-1]
    q = np.array([[0.0, 0.42, 0.0], [0.2, -0.2, 0.3]])
    sigma = 0.01
    n_runs = 2000
    r = _ranges(x, pos) + sigma * rng.normal(size=(n_runs, 40))
    xh = np.tile(x + 0.05, (n_runs, 1))
    for _ in range(8):
        diff = xh[:, None, :] - pos
        pred = np.linalg.norm(diff, axis=-1)
        H = diff / pred[..., None]
        step = np.linalg.solve(
            np.einsum("rni,rnj->rij", H, H), np.einsum("rni,rn->ri", H, r - pred)[..., None]
        )[..., 0]
        xh = xh + step
    h = np.linalg.norm(xh[:, None, :] - p - q, axis=-1) - np.linalg.norm(xh - p, axis=-1)[:, None]
    h_true = np.linalg.norm(x - p - q, axis=-1) - np.linalg.norm(x - p)
    mse = np.mean((h - h_true) ** 2, axis=0)
    bound = static_change_crlb(x, pos, p, q, sigma)
    tol = 4 * np.sqrt(2 / n_runs)
    np.testing.assert_allclose(mse / bound, 1.0, atol=tol)


def test_rejected_input() -> None:
    with pytest.raises(ValueError, match="sigma"):
        range_fisher(np.zeros(3), np.ones((2, 3)), 0.0)
    with pytest.raises(ShapeError, match="weights"):
        range_fisher(np.zeros(3), np.ones((2, 3)), 0.1, weights=[1.0])
    with pytest.raises(ValueError, match="range 0"):
        range_fisher(np.zeros(3), np.zeros((2, 3)), 0.1)
    with pytest.raises(ShapeError, match="q"):
        change_gradient(np.zeros(3), np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match="accel_density"):
        CVModel(accel_density=-1.0)
    with pytest.raises(ValueError, match="prior_pos_std"):
        CVModel(prior_pos_std=0.0)
    with pytest.raises(ValueError, match="dt"):
        cv_posterior_covariance(np.ones((3, 3)), 0.0, 0.1, CVModel())
    with pytest.raises(ShapeError, match="observed"):
        cv_posterior_covariance(np.ones((3, 3)), 0.1, 0.1, CVModel(), observed=[True])
