"""Tests of analysis.baselines: RLS against batch least squares, EKF against filterpy."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.baselines import (
    FilterpyRangeBank,
    RangeEKF,
    RangeFilterParams,
    RLSParams,
    RLSPredictor,
    ekf_update,
    range_only_predict,
    rls_init,
    rls_observe,
    rls_update,
    trilaterate,
)
from ephemeral.errors import ShapeError


def _unit_rows(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_rls_equals_weighted_batch_least_squares() -> None:
    """After N windows RLS minimises sum lam^(N-n) (y_n - u_n w)^2 + lam^N |w|^2 / p0."""
    rng = np.random.default_rng(1)
    lam, p0, N = 0.8, 50.0, 12
    U = rng.normal(size=(N, 3)) * 0.4
    Y = U @ np.array([0.3, -0.7, 0.2]) + 0.05 * rng.normal(size=N)
    s = rls_init(1, 1, RLSParams(forgetting=lam, prior_var=p0))
    W, cov, info = s.W, s.cov, s.info
    for n in range(N):
        W, cov, info = rls_update(W, cov, info, U[n][None], Y[n][None, None], lam)
    wts = lam ** (N - 1 - np.arange(N))
    A = (U * wts[:, None]).T @ U + lam**N / p0 * np.eye(3)
    w_ref = np.linalg.solve(A, (U * wts[:, None]).T @ Y)
    np.testing.assert_allclose(W[0, :, 0], w_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(info[0, 0], (U * wts[:, None]).T @ U, rtol=1e-12)


def test_rls_exact_on_linear_range_field() -> None:
    """Ranges exactly linear in own position: predictions equal U @ g once ready."""
    rng = np.random.default_rng(2)
    g = np.array([[0.5, -0.2], [0.1, 0.9], [-0.8, 0.3]])  # (3, K)
    pred = RLSPredictor(1, 2, RLSParams(s_thr=0.3, t_thr=5.0, prior_var=1e9))
    p = np.zeros(3)
    t = 0.0
    pred.observe(t, (p @ g + 5.0)[None], np.zeros((1, 3)))
    for d in _unit_rows(rng, 8):
        for _ in range(4):
            t += 0.1
            du = 0.1 * d
            p = p + du
            pred.observe(t, (p @ g + 5.0)[None], du[None])
    assert pred.ready.all()
    U = rng.normal(size=(20, 3))
    np.testing.assert_allclose(pred.predict(U)[0], U @ g, atol=1e-5 * np.abs(g).max())


def test_rls_not_ready_without_three_directions() -> None:
    s = rls_init(1, 1, RLSParams(s_thr=0.2))
    p = RLSParams(s_thr=0.2)
    s, _ = rls_observe(s, p, 0.0, [[3.0]], np.zeros((1, 3)))
    for i in range(6):  # moves along two axes only
        du = np.array([[0.25, 0.0, 0.0]]) if i % 2 else np.array([[0.0, 0.25, 0.0]])
        s, written = rls_observe(s, p, 0.1 * (i + 1), [[3.0 + i]], du)
        assert written.all()
    assert not RLSPredictor(1, 1, p).ready.any()
    from analysis.baselines import rls_is_ready, rls_predict

    assert not rls_is_ready(s, p).any()
    assert np.isnan(rls_predict(s, p, np.eye(3))).all()


def test_rls_nan_channel_is_not_updated() -> None:
    s = rls_init(1, 2, RLSParams())
    W, cov, info = rls_update(
        s.W, s.cov, s.info, np.array([[0.4, 0.0, 0.0]]), np.array([[0.2, np.nan]]), 0.8
    )
    assert W[0, 0, 0] != 0.0
    np.testing.assert_array_equal(W[0, :, 1], 0.0)
    np.testing.assert_array_equal(cov[0, 1], s.cov[0, 1])
    np.testing.assert_array_equal(info[0, 1], 0.0)


def test_rls_bad_input() -> None:
    with pytest.raises(ValueError, match="forgetting"):
        RLSParams(forgetting=1.5)
    with pytest.raises(ValueError, match="s_thr"):
        RLSParams(s_thr=0.0)
    pred = RLSPredictor(2, 3)
    before = pred.state
    with pytest.raises(ShapeError, match=r"\(2, 3\)"):
        pred.observe(0.0, np.zeros((2, 2)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="du"):
        pred.observe(0.0, np.zeros((2, 3)), np.full((2, 3), np.nan))
    assert pred.state is before


def test_range_only_predict_sign_convention() -> None:
    """x = neighbour minus self; moving towards the neighbour shortens the range."""
    x = np.array([[[2.0, 0.0, 0.0], [0.0, 3.0, 0.0]]])
    q = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 4.0]])
    out = range_only_predict(x, q)
    np.testing.assert_allclose(out[0, 0], [-1.0, np.sqrt(10.0) - 3.0])
    np.testing.assert_allclose(out[0, 1], [np.sqrt(20.0) - 2.0, 5.0 - 3.0])


def test_trilaterate_recovers_static_points() -> None:
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(4, 2, 3)) * 3
    pos = rng.normal(size=(4, 9, 3))
    r = np.linalg.norm(pts[:, None] - pos[:, :, None], axis=-1)
    np.testing.assert_allclose(trilaterate(pos, r), pts, atol=1e-8)
    flat = pos.copy()
    flat[..., 2] = 0.0  # coplanar positions: degenerate
    assert np.isnan(trilaterate(flat, r)).all()


def _run_filters(kind: str, n_steps: int = 150) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(4)
    B, K = 3, 2
    truth = rng.normal(size=(B, K, 3)) * 2
    x0 = truth + 0.2 * rng.normal(size=truth.shape)
    fp = RangeFilterParams(sigma_range=0.05, q_rate=1e-3)
    ours = RangeEKF(x0, 0.04 * np.eye(3), fp)
    bank = FilterpyRangeBank(x0, 0.04 * np.eye(3), fp, kind=kind)  # type: ignore[arg-type]
    for n in range(n_steps):
        du = 0.03 * rng.normal(size=(B, 3))
        truth = truth - du[:, None]
        z = np.linalg.norm(truth, axis=-1) + 0.05 * rng.normal(size=(B, K))
        if n % 7 == 3:
            z[0, 1] = np.nan
        ours.step(du, z, 0.02)
        bank.step(du, z, 0.02)
    return ours.x, ours.P, bank.x, bank.P, truth


def test_vectorised_ekf_agrees_with_filterpy() -> None:
    x, P, fx, fP, _ = _run_filters("ekf")
    np.testing.assert_allclose(x, fx, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(P, fP, rtol=1e-8, atol=1e-12)


def test_ukf_and_ekf_localise_the_neighbour() -> None:
    """Both filters end far closer to the truth than their 0.35 m initial RMS error."""
    x, _, _, _, truth = _run_filters("ekf", n_steps=600)
    ux, _, _, _, _ = _run_filters("ukf", n_steps=600)
    assert np.sqrt(np.mean(np.sum((x - truth) ** 2, -1))) < 0.12
    assert np.sqrt(np.mean(np.sum((ux - truth) ** 2, -1))) < 0.12


def test_ekf_update_skips_nan_and_matches_scalar_kalman_formula() -> None:
    x = np.array([[3.0, 4.0, 0.0], [1.0, 0.0, 0.0]])
    P = np.broadcast_to(0.5 * np.eye(3), (2, 3, 3)).copy()
    xn, Pn, y, S = ekf_update(x, P, np.array([5.5, np.nan]), 0.25)
    np.testing.assert_array_equal(xn[1], x[1])
    np.testing.assert_array_equal(Pn[1], P[1])
    assert np.isnan(y[1])
    # isotropic P: gain along the line of sight, k = 0.5 / (0.5 + 0.25)
    np.testing.assert_allclose(xn[0], x[0] + (0.5 / 0.75) * 0.5 * np.array([0.6, 0.8, 0.0]))
    np.testing.assert_allclose(S[0], 0.75)


def test_filter_bad_input() -> None:
    with pytest.raises(ValueError, match="sigma_range"):
        RangeFilterParams(sigma_range=0.0)
    with pytest.raises(ValueError, match="kind"):
        FilterpyRangeBank(np.ones((1, 1, 3)), np.eye(3), kind="pf")  # type: ignore[arg-type]
    f = RangeEKF(np.ones((2, 1, 3)), np.eye(3))
    with pytest.raises(ShapeError):
        f.step(np.zeros((2, 3)), np.zeros((2, 2)), 0.02)
    np.testing.assert_array_equal(f.x, 1.0)
