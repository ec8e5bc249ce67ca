"""Tests of the posterior bound among moving neighbours (ephemeral.motion_bound).

Independent computations: the discretisation against a Runge-Kutta integration of the
moment equations, the sampler's moments against the stated law, the recursion against the
batch conditioning of the whole trajectory's joint Gaussian, the no-motion limit against
the static Fisher bound of :mod:`ephemeral.bounds`, and a Kalman filter (written here)
attaining the bound on a linear-Gaussian toy by Monte Carlo.
"""

from __future__ import annotations

import numpy as np
import pytest

from ephemeral.bounds import static_change_crlb
from ephemeral.motion_bound import (
    NeighbourMotion,
    motion_change_crlb,
    motion_posterior_covariance,
    posterior_step,
    range_rows,
    sample_offsets,
)

MODEL = NeighbourMotion(tau=0.45, sigma_v=0.25, omega=1.25, anchor_std=3.0)


@pytest.mark.parametrize("omega", [0.0, 1.25, 4.0])
def test_discretisation_against_runge_kutta_moments(omega: float) -> None:
    """F and Q against RK4 integration of dPhi = A Phi, dP = A P + P A^T + G G^T."""
    m = NeighbourMotion(tau=0.45, sigma_v=0.25, omega=omega)
    dt, n_fine = 0.1, 200
    F, Q = m.axis_discrete(dt)
    A = np.array([[0.0, 1.0], [-(omega**2), -1.0 / m.tau]])
    GG = np.diag([0.0, 2.0 * m.sigma_v**2 / m.tau])

    def rhs(z: np.ndarray) -> np.ndarray:
        Phi, P = z[:2], z[2:]
        return np.concatenate([A @ Phi, A @ P + P @ A.T + GG])

    h = dt / n_fine
    z = np.concatenate([np.eye(2), np.zeros((2, 2))])
    for _ in range(n_fine):
        k1 = rhs(z)
        k2 = rhs(z + 0.5 * h * k1)
        k3 = rhs(z + 0.5 * h * k2)
        k4 = rhs(z + h * k3)
        z = z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(F, z[:2], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(Q, z[2:], rtol=1e-8, atol=1e-14)


def test_stationary_law_is_invariant_under_the_discrete_step() -> None:
    F, Q = MODEL.axis_discrete(0.02)
    S = MODEL.axis_stationary()
    np.testing.assert_allclose(F @ S @ F.T + Q, S, rtol=1e-9, atol=1e-14)


def test_sampler_moments_match_the_law() -> None:
    dt = 0.05
    y, v = sample_offsets(np.random.default_rng(5), MODEL, dt, 400, (400,))
    S = MODEL.axis_stationary()
    n = y[:, :, 0].size * 3
    tol = 4.0 * np.sqrt(2.0 / 400)  # 400 independent paths dominate the error
    assert np.var(v) == pytest.approx(S[1, 1], rel=tol)
    assert np.var(y) == pytest.approx(S[0, 0], rel=tol)
    F, _ = MODEL.axis_discrete(dt)
    lag = np.mean(v[1:] * v[:-1])
    want = (F @ S)[1, 1]
    assert lag == pytest.approx(want, rel=tol), n


def _joint_covariance(F: np.ndarray, Q: np.ndarray, P0: np.ndarray, T: int) -> np.ndarray:
    """Covariance of the stacked states s_0..s_{T-1} of s_{n+1} = F s_n + w_n."""
    n = F.shape[0]
    marg = [P0]
    for _ in range(1, T):
        marg.append(F @ marg[-1] @ F.T + Q)
    C = np.zeros((T * n, T * n))
    for i in range(T):
        Fk = np.eye(n)
        for j in range(i, T):  # cov(s_j, s_i) = F^(j-i) P_i
            C[j * n : (j + 1) * n, i * n : (i + 1) * n] = Fk @ marg[i]
            C[i * n : (i + 1) * n, j * n : (j + 1) * n] = (Fk @ marg[i]).T
            Fk = F @ Fk
    return C


def test_recursion_equals_batch_conditioning_of_the_trajectory() -> None:
    """The whole trajectory's joint Gaussian conditioned on every used reading at once
    (linear rows on the true path): the last state's covariance is the recursion's."""
    rng = np.random.default_rng(7)
    T, dt, sigma = 25, 0.1, 0.1
    rel = np.cumsum(rng.normal(scale=0.3, size=(T, 3)), axis=0) + np.array([2.0, 0.5, -0.4])
    observed = rng.uniform(size=T) < 0.7
    got = motion_posterior_covariance(rel, dt, sigma, MODEL, observed=observed)
    F, Q = MODEL.discrete(dt)
    C = _joint_covariance(F, Q, MODEL.prior_covariance(), T)
    H = range_rows(rel)
    rows = np.zeros((T, T * 9))
    for k in range(T):
        rows[k, k * 9 : (k + 1) * 9] = H[k]
    Hm = rows[observed]
    S = Hm @ C @ Hm.T + sigma**2 * np.eye(len(Hm))
    post = C - C @ Hm.T @ np.linalg.solve(S, Hm @ C)
    np.testing.assert_allclose(got, post[-9:, -9:], rtol=1e-7, atol=1e-12)


def test_no_motion_limit_is_the_static_fisher_bound() -> None:
    """sigma_v = 0 and a flat prior on the home point: the bound on the change equals the
    static CRLB of the same readings."""
    rng = np.random.default_rng(8)
    x = np.array([2.0, -0.5, 0.7])
    p_self = rng.normal(scale=0.6, size=(40, 3))
    rel = x - p_self
    m = NeighbourMotion(tau=0.5, sigma_v=0.0, omega=1.0, anchor_std=1e4)
    P = motion_posterior_covariance(rel, 0.05, 0.1, m)
    q = np.array([[0.0, 0.3, 0.0], [0.2, 0.0, -0.1]])
    got = motion_change_crlb(P, rel[-1], q)
    want = static_change_crlb(x, p_self, p_self[-1], q, 0.1)
    np.testing.assert_allclose(got, want, rtol=1e-5)


def test_kalman_filter_attains_the_bound_on_a_linear_gaussian_toy() -> None:
    """Linear measurement ``h_k . s_k + noise`` with fixed rows: a Kalman filter (written
    here in the joint form) has the bound as its covariance, and its Monte Carlo error
    covariance matches the bound (2000 runs)."""
    rng = np.random.default_rng(9)
    T, dt, sigma, runs = 30, 0.1, 0.1, 2000
    rows = range_rows(rng.normal(size=(T, 3)) + np.array([3.0, 0.0, 0.0]))
    F, Q = MODEL.discrete(dt)
    P0 = MODEL.prior_covariance()
    bound = P0.copy()
    for k in range(T):
        bound = posterior_step(bound, F if k else None, Q if k else None, rows[k], sigma**2)
    L0, LQ = np.linalg.cholesky(P0), np.linalg.cholesky(Q + 1e-18 * np.eye(9))
    s = rng.normal(size=(runs, 9)) @ L0.T
    xh = np.zeros((runs, 9))
    Pk = P0.copy()
    for k in range(T):
        if k:
            s = s @ F.T + rng.normal(size=(runs, 9)) @ LQ.T
            xh = xh @ F.T
            Pk = F @ Pk @ F.T + Q
        z = s @ rows[k] + sigma * rng.normal(size=runs)
        h = rows[k][None, :]
        K = Pk @ h.T / ((h @ Pk @ h.T)[0, 0] + sigma**2)
        xh = xh + (z - xh @ rows[k])[:, None] * K.T
        Pk = (np.eye(9) - K @ h) @ Pk
    np.testing.assert_allclose(Pk, bound, rtol=1e-7, atol=1e-13)
    err = s - xh
    emp = err.T @ err / runs
    d = np.sqrt(np.diag(bound))
    corr_err = (emp - bound) / np.outer(d, d)
    assert np.max(np.abs(corr_err)) < 4.0 * np.sqrt(2.0 / runs)
    # the change of a candidate: the linear functional of x = y + c
    g = np.zeros(9)
    g[[0, 6]] = 0.3
    v_bound = g @ bound @ g
    assert np.mean((err @ g) ** 2) == pytest.approx(v_bound, rel=4.0 * np.sqrt(2.0 / runs))


def test_motion_raises_the_bound_and_readings_lower_it() -> None:
    rng = np.random.default_rng(10)
    rel = np.cumsum(rng.normal(scale=0.05, size=(60, 3)), axis=0) + np.array([2.0, 0.0, 0.0])
    q = np.array([[0.0, 0.3, 0.0]])
    slow = motion_posterior_covariance(rel, 0.05, 0.1, NeighbourMotion(sigma_v=0.05))
    fast = motion_posterior_covariance(rel, 0.05, 0.1, NeighbourMotion(sigma_v=0.3))
    assert motion_change_crlb(fast, rel[-1], q)[0] > motion_change_crlb(slow, rel[-1], q)[0]
    fewer = motion_posterior_covariance(
        rel, 0.05, 0.1, NeighbourMotion(sigma_v=0.3), observed=np.arange(60) % 2 == 0
    )
    assert motion_change_crlb(fewer, rel[-1], q)[0] > motion_change_crlb(fast, rel[-1], q)[0]


def test_rejected_input() -> None:
    for kw, msg in (
        ({"tau": 0.0}, "tau"),
        ({"sigma_v": -1.0}, "sigma_v"),
        ({"omega": -0.1}, "omega"),
        ({"anchor_std": 0.0}, "anchor_std"),
    ):
        with pytest.raises(ValueError, match=msg):
            NeighbourMotion(**kw)
    with pytest.raises(ValueError, match="dt"):
        MODEL.axis_discrete(0.0)
    with pytest.raises(ValueError, match="range 0"):
        range_rows(np.zeros(3))
    with pytest.raises(ValueError, match="sigma"):
        motion_posterior_covariance(np.ones((3, 3)), 0.1, 0.0, MODEL)
    with pytest.raises(Exception, match="observed"):
        motion_posterior_covariance(np.ones((3, 3)), 0.1, 0.1, MODEL, observed=np.ones(2, bool))
    with pytest.raises(Exception, match="9, 9"):
        motion_change_crlb(np.eye(6), [1.0, 0, 0], [[0.1, 0, 0]])
    with pytest.raises(ValueError, match="n_steps"):
        sample_offsets(np.random.default_rng(0), MODEL, 0.1, 0, (1,))
