"""Tests of the M/P basis estimator (ephemeral.estimator, ephemeral.estimator.explore)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ephemeral.errors import NotReadyError, ShapeError
from ephemeral.estimator import (
    BasisEstimator,
    EstimatorParams,
    EstimatorState,
    exploration_moves,
    forget_rows,
    init_state,
    is_ready,
    observe,
    predict,
    predict_covariance,
)
from ephemeral.estimator.explore import basis_geometry
from ephemeral.predictors import MPPredictor
from ephemeral.testing import (
    PredictorFactory,
    assert_conforms,
    check_accepts_missing_ranges,
    check_channel_permutation,
    check_covariance_consistency,
    check_linear_exactness,
    check_rejects_bad_input,
    check_rotation_invariance,
)
from ephemeral.testing.strategies import move_sets

DT = 0.1  # s between readings in these tests
RULES = ["paper", "weighted", "pair", "fresh"]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _feed(est: BasisEstimator, moves: np.ndarray, field, t0: float = 0.0) -> np.ndarray:
    """Snapshot at the origin, then one observation per move; returns the final position."""
    p = np.zeros(3)
    est.observe(t0, field(p), np.zeros(3))
    for i, m in enumerate(moves):
        p = p + m
        est.observe(t0 + DT * (i + 1), field(p), m)
    return p


def _linear_field(c: np.ndarray, G: np.ndarray):
    return lambda p: c + G @ p


# ----------------------------------------------------------------------------- data accumulation


def test_first_observation_only_takes_a_snapshot() -> None:
    est = BasisEstimator(2)
    assert est.observe(0.0, [1.0, 2.0], [5.0, 5.0, 5.0]) is False
    assert not est.filled.any()
    assert np.array_equal(est.state.d0[0], [1.0, 2.0])
    assert np.array_equal(est.state.u[0], np.zeros(3))  # du ignored


def test_row_written_with_difference_over_move_length() -> None:
    est = BasisEstimator(2)
    est.observe(0.0, [2.0, 3.0], np.zeros(3))
    assert est.observe(0.1, [2.0, 3.0], [0.2, 0.0, 0.0]) is False  # |u| = 0.2 <= s_thr
    assert est.observe(0.2, [1.6, 3.2], [0.2, 0.0, 0.0]) is True  # |u| = 0.4
    assert np.allclose(est.M[0], [1.0, 0.0, 0.0])
    assert np.allclose(est.P[0], [-0.4 / 0.4, 0.2 / 0.4])
    assert est.state.row_len[0, 0] == pytest.approx(0.4)
    assert est.state.t0[0] == 0.2 and np.array_equal(est.state.d0[0], [1.6, 3.2])


def test_timeout_discards_window() -> None:
    est = BasisEstimator(1, EstimatorParams(t_thr=0.5))
    est.observe(0.0, [5.0], np.zeros(3))
    est.observe(0.3, [4.9], [0.2, 0.0, 0.0])
    est.observe(0.6, [4.8], [0.1, 0.0, 0.0])  # |u| = 0.3, t - t0 = 0.6 > t_thr: new snapshot
    assert est.state.t0[0] == 0.6 and np.allclose(est.state.u[0], 0.0)
    assert est.observe(0.7, [4.4], [0.0, 0.4, 0.0]) is True
    assert est.P[0, 0] == pytest.approx((4.4 - 4.8) / 0.4)
    assert np.allclose(est.M[0], [0.0, 1.0, 0.0])


def test_rows_expire_after_max_age() -> None:
    est = BasisEstimator(1, EstimatorParams(max_age=1.0))
    _feed(est, 0.4 * np.eye(3), lambda p: np.array([5.0 - p.sum()]))
    assert est.filled.all() and est.ready
    est.observe(1.15, [5.0], np.zeros(3))  # row 0 written at t = 0.1 is now older than 1 s
    assert est.filled.tolist() == [False, True, True]
    assert not est.ready
    assert np.array_equal(est.M[0], np.zeros(3)) and np.isnan(est.P[0]).all()


def test_missing_reading_gives_nan_entry_only() -> None:
    est = BasisEstimator(3)
    est.observe(0.0, [1.0, np.nan, 2.0], np.zeros(3))
    est.observe(0.1, [1.4, 2.0, np.nan], [0.4, 0.0, 0.0])
    assert est.P[0, 0] == pytest.approx(1.0)
    assert np.isnan(est.P[0, 1]) and np.isnan(est.P[0, 2])


def test_first_empty_row_is_filled_first_after_expiry() -> None:
    est = BasisEstimator(1, EstimatorParams(max_age=0.25))
    _feed(est, 0.4 * np.eye(3), lambda p: np.array([5.0]))
    # at t = 0.5 rows 0 and 1 (written at 0.1, 0.2) are older than 0.25 s; row 0 is refilled
    est.observe(0.5, [5.0], [0.0, 0.0, -0.5])
    assert est.filled.tolist() == [True, False, True]
    assert np.allclose(est.M[0], [0.0, 0.0, -1.0])


# ----------------------------------------------------------------------------- prediction laws


def _mp(params: EstimatorParams) -> PredictorFactory:
    return lambda n_agents, n_channels: MPPredictor(n_agents, n_channels, params)


def test_exact_on_linear_fields() -> None:
    # the literal row rule with no determinant floor: the rows are exactly the moves made
    assert_conforms(check_linear_exactness(_mp(EstimatorParams(replacement="paper", det_min=0.0))))


@given(
    moves=move_sets(),
    G=arrays(np.float64, (3, 3), elements=st.floats(-1, 1, width=64)),
    a=st.floats(-3, 3),
    b=st.floats(-3, 3),
    uv=arrays(np.float64, (2, 3), elements=st.floats(-2, 2, width=64)),
)
def test_interpolation_and_linearity(moves, G, a, b, uv) -> None:
    # a nonlinear field: predictions must still interpolate the rows and be linear in U
    est = BasisEstimator(3)
    q = np.array([[4.0, 1.0, 0.5], [-3.0, 2.0, 1.0], [0.5, -5.0, 2.0]])
    _feed(est, moves, lambda p: np.linalg.norm(q - p, axis=1) + G @ p)
    assert est.ready
    scale = np.linalg.cond(est.M) * 1e-12 * 10
    assert np.allclose(est.predict(est.M), est.P, atol=scale)
    u, v = uv
    lhs = est.predict(a * u + b * v)
    rhs = a * est.predict(u) + b * est.predict(v)
    assert np.allclose(lhs, rhs, atol=scale * (1 + abs(a) + abs(b)) * 4)


@pytest.mark.parametrize("rule", RULES)
def test_rotation_equivariance(rule: str) -> None:
    assert_conforms(check_rotation_invariance(_mp(EstimatorParams(replacement=rule))))


@pytest.mark.parametrize("slope", ["difference", "lsq"])
def test_channels_are_independent(slope: str) -> None:
    assert_conforms(check_channel_permutation(_mp(EstimatorParams(slope=slope))))


def test_bad_input_is_rejected_and_changes_nothing() -> None:
    # the searched counterpart of the table of bad observations further down
    params = EstimatorParams(slope="lsq", max_age=2.0)
    assert_conforms(check_rejects_bad_input(_mp(params)))
    assert_conforms(check_accepts_missing_ranges(_mp(params)))


@given(
    direction=arrays(np.float64, (3,), elements=st.floats(-1, 1, width=64)),
    d=st.floats(5.0, 30.0),
    s=st.floats(0.36, 0.6),
    seed=st.integers(0, 2**32 - 1),
    cand=arrays(np.float64, (3,), elements=st.floats(-1, 1, width=64)),
)
def test_point_neighbour_error_within_curvature_bound(direction, d, s, seed, cand) -> None:
    """Error bound for a static neighbour at distance d (derivation in the docstring).

    Along a line, ``rho(p + x e)`` has second derivative ``sin^2(theta)/rho <= 1/rho``, so with
    ``rho >= d_min`` on the path: a row written from ``p_k`` over length ``s_k`` equals
    ``g(p_k) . e_k + eps_k`` with ``|eps_k| <= s_k / (2 d_min)``, and ``|g(p_k) - g(p)| <=
    |p_k - p| / d_min`` (the gradient's Jacobian has norm ``1/rho``). With ``u = lambda M``, the
    prediction ``lambda P`` differs from ``g(p) . u`` by at most ``sum |lambda_k| beta_k``,
    ``beta_k = (s_k / 2 + |p_k - p|) / d_min``, and the true change differs from ``g(p) . u`` by
    at most ``|u|^2 / (2 d_min)``.
    """
    if np.linalg.norm(direction) < 1e-3 or np.linalg.norm(cand) < 1e-3:
        direction, cand = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 1.0])
    q = d * _unit(direction)
    u = s * _unit(cand)
    params = EstimatorParams(w_expl=s, s_thr=0.35)
    est = BasisEstimator(1, params)
    rng = np.random.default_rng(seed)
    p = np.zeros(3)
    starts = []
    est.observe(0.0, [d], np.zeros(3))
    for i in range(3):
        move = est.exploration_action(rng)
        assert move is not None
        starts.append(p.copy())
        p = p + move
        est.observe(DT * (i + 1), [np.linalg.norm(q - p)], move)
    assert est.ready
    reach = max(np.linalg.norm(x) for x in [*starts, p, p + u])
    d_min = d - reach
    lam = np.linalg.solve(est.M.T, u)
    beta = (s / 2 + np.array([np.linalg.norm(x - p) for x in starts])) / d_min
    bound = np.abs(lam) @ beta + s**2 / (2 * d_min)
    true_change = np.linalg.norm(q - p - u) - np.linalg.norm(q - p)
    err = abs(est.predict(u)[0] - true_change)
    assert err <= bound * (1 + 1e-9) + 1e-12


def test_point_neighbour_curvature_law_single_row() -> None:
    """A row's error matches s sin^2(theta) / (2 d) (reference.md section 5) to second order."""
    d, s = 10.0, 0.4
    for theta in np.linspace(0.1, np.pi - 0.1, 7):
        e = np.array([np.cos(theta), np.sin(theta), 0.0])
        q = np.array([d, 0.0, 0.0])
        est = BasisEstimator(1)
        est.observe(0.0, [d], np.zeros(3))
        est.observe(0.1, [np.linalg.norm(q - s * e)], s * e)
        err = est.P[0, 0] - (-np.cos(theta))
        law = s * np.sin(theta) ** 2 / (2 * d)
        assert err == pytest.approx(law, rel=3 * s / d)


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_exploration_from_empty_gives_orthonormal_basis(rule: str, seed: int) -> None:
    # w_expl > s_thr: an exact step of exactly s_thr would not pass the strict |u| > s_thr
    params = EstimatorParams(replacement=rule, w_expl=0.4)
    est = BasisEstimator(1, params)
    rng = np.random.default_rng(seed)
    est.observe(0.0, [3.0], np.zeros(3))
    for i in range(3):
        assert not est.ready
        move = est.exploration_action(rng)
        assert move is not None and np.linalg.norm(move) == pytest.approx(params.w_expl)
        est.observe(DT * (i + 1), [3.0], move)
    assert est.ready and est.exploration_action(rng) is None
    assert abs(np.linalg.det(est.M)) == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(est.M @ est.M.T, np.eye(3), atol=1e-12)


def test_exploration_does_not_change_state_and_is_seeded() -> None:
    state = init_state(5, 2)
    a = exploration_moves(state, EstimatorParams(), np.random.default_rng(7))
    b = exploration_moves(state, EstimatorParams(), np.random.default_rng(7))
    assert np.array_equal(a, b)
    assert np.allclose(np.linalg.norm(a, axis=1), 0.35)
    fresh = init_state(5, 2)
    for f in dataclasses.fields(EstimatorState):
        assert np.array_equal(getattr(state, f.name), getattr(fresh, f.name), equal_nan=True)


def test_predict_accepts_shared_and_per_agent_candidates() -> None:
    rng = np.random.default_rng(3)
    params = EstimatorParams(w_expl=0.4)
    state = init_state(4, 2)
    G = rng.normal(size=(4, 2, 3))
    pos = np.zeros((4, 3))
    state, _ = observe(state, params, 0.0, 5.0 + np.einsum("bkj,bj->bk", G, pos), pos)
    for i in range(3):
        move = exploration_moves(state, params, rng)
        pos = pos + move
        state, _ = observe(state, params, DT * (i + 1), 5 + np.einsum("bkj,bj->bk", G, pos), move)
    U = rng.normal(size=(7, 3))
    shared = predict(state, U)
    per_agent = predict(state, np.broadcast_to(U, (4, 7, 3)))
    assert shared.shape == (4, 7, 2)
    assert np.allclose(shared, per_agent, atol=1e-12)
    assert np.allclose(shared, np.einsum("cj,bkj->bck", U, G), atol=1e-12)


def test_predict_is_nan_for_agents_not_ready() -> None:
    state = init_state(2, 3)
    out = predict(state, np.ones((4, 3)))
    assert out.shape == (2, 4, 3) and np.isnan(out).all()
    with pytest.raises(NotReadyError):
        BasisEstimator(3).predict(np.ones(3))


def test_predict_ranges_adds_current_ranges() -> None:
    est = BasisEstimator(2)
    G = np.array([[0.5, -0.2, 0.1], [0.0, 1.0, 0.3]])
    _feed(est, 0.4 * np.eye(3), _linear_field(np.array([4.0, 6.0]), G))
    U = np.array([[[0.1, 0.2, 0.3]], [[-0.3, 0.0, 0.2]]])
    r = np.array([4.5, 6.5])
    assert est.predict_ranges(U, r).shape == (2, 1, 2)
    assert np.allclose(est.predict_ranges(U, r), r + U @ G.T)


# ----------------------------------------------------------------------------- lsq slope


def test_lsq_and_difference_exact_on_linear_field() -> None:
    G = np.array([[0.3, -0.7, 0.2], [1.0, 0.0, 0.0]])
    field = _linear_field(np.array([5.0, 7.0]), G)
    for slope in ("difference", "lsq"):
        est = BasisEstimator(2, EstimatorParams(slope=slope))
        p = np.zeros(3)
        est.observe(0.0, field(p), np.zeros(3))
        t = 0.0
        for e in np.eye(3):
            for _ in range(6):  # 6 readings of 0.065 m: written at the 6th (0.39 m)
                p = p + 0.065 * e
                t += 0.01
                est.observe(t, field(p), 0.065 * e)
        assert est.ready
        assert np.allclose(est.P, G.T, atol=1e-12)


def test_lsq_rows_have_smaller_error_than_difference_rows() -> None:
    rng = np.random.default_rng(11)
    n, sigma, n_sub, step = 4000, 0.05, 8, 0.045
    e = np.array([0.0, 1.0, 0.0])
    field = lambda p: 5.0 + p @ np.array([0.6, -0.8, 0.0])  # noqa: E731
    errs = {}
    for slope in ("difference", "lsq"):
        params = EstimatorParams(slope=slope)
        state = init_state(n, 1)
        pos = np.zeros((n, 3))
        r0 = field(pos)[:, None] + sigma * rng.standard_normal((n, 1))
        state, _ = observe(state, params, 0.0, r0, np.zeros((n, 3)))
        for j in range(n_sub):
            pos = pos + step * e
            r = field(pos)[:, None] + sigma * rng.standard_normal((n, 1))
            state, written = observe(state, params, 0.01 * (j + 1), r, np.tile(step * e, (n, 1)))
        assert written.all()
        errs[slope] = state.P[:, 0, 0] - (-0.8)
    # difference: 2 sigma^2 / L^2 with L = 8 step; lsq over the 9 readings at s = i step:
    # sigma^2 / S_xx with S_xx = step^2 sum_i (i - 4)^2 = 60 step^2 (about half the variance)
    assert np.var(errs["difference"]) == pytest.approx(2 * sigma**2 / (8 * step) ** 2, rel=0.1)
    assert np.var(errs["lsq"]) == pytest.approx(sigma**2 / (60 * step**2), rel=0.1)
    assert np.var(errs["lsq"]) < 0.7 * np.var(errs["difference"])


def test_lsq_falls_back_to_difference_with_few_samples() -> None:
    a = BasisEstimator(1, EstimatorParams(slope="lsq"))
    b = BasisEstimator(1, EstimatorParams(slope="difference"))
    for est in (a, b):
        est.observe(0.0, [2.0], np.zeros(3))
        est.observe(0.1, [1.7], [0.4, 0.0, 0.0])
    assert a.P[0, 0] == b.P[0, 0] == pytest.approx(-0.75)


# ----------------------------------------------------------------------------- covariance


def _mc_predictions(params, moves, n_sub, sigma_range, sigma_disp, U, seed, n=4000):
    """Batch of n agents on one linear field, noisy readings and displacements."""
    rng = np.random.default_rng(seed)
    G = np.array([[0.6, -0.8, 0.0], [0.0, 0.6, 0.8]])
    c = np.array([5.0, 8.0])
    state = init_state(n, 2)
    pos = np.zeros((n, 3))
    noisy = lambda p: c + p @ G.T + sigma_range * rng.standard_normal((n, 2))  # noqa: E731
    state, _ = observe(state, params, 0.0, noisy(pos), np.zeros((n, 3)))
    t = 0.0
    for move in moves:
        err = sigma_disp * rng.standard_normal((n, 3)) / n_sub  # error of this window's steps
        for _ in range(n_sub):
            pos = pos + move / n_sub
            t += 0.01
            # the whole window's error is concentrated on its first step (same sum)
            state, _ = observe(state, params, t, noisy(pos), move / n_sub + err * n_sub)
            err = np.zeros((n, 3))
    assert is_ready(state, params).all()
    pred = predict(state, U)
    var = predict_covariance(state, U, sigma_range, sigma_disp)
    return pred - U @ G.T, var


@pytest.mark.parametrize(
    ("slope", "n_sub", "sigma_range", "sigma_disp"),
    [
        ("difference", 1, 0.01, 0.0),
        ("lsq", 6, 0.01, 0.0),
        ("difference", 1, 0.0, 0.004),
        ("difference", 2, 0.01, 0.004),
    ],
)
def test_predict_covariance_matches_monte_carlo(slope, n_sub, sigma_range, sigma_disp) -> None:
    params = EstimatorParams(slope=slope, det_min=0.1)
    # length 0.4 m: the window closes on its last sub-step for n_sub <= 6 (5/6 0.4 < s_thr)
    moves = 0.4 * _unit(np.array([[1.0, 0.0, 0.0], [0.6, 0.8, 0.0], [0.2, 0.4, 0.9]]))
    U = np.array([[0.3, 0.0, 0.0], [0.0, 0.4, 0.0], [0.2, -0.2, 0.4], [0.0, 0.0, 0.0]])
    err, var = _mc_predictions(params, moves, n_sub, sigma_range, sigma_disp, U[:3], seed=5)
    predicted = var.mean(axis=0)
    if sigma_disp == 0.0:  # exact displacements: the same rows for every agent
        assert np.allclose(var, var[0], rtol=1e-9)
    empirical = np.var(err, axis=0)
    assert np.allclose(empirical, predicted, rtol=0.1)


def test_predict_variance_within_the_nees_band() -> None:
    # fixed seed, nominal false-alarm rate 5 %: exact moves, difference rows, static channels
    factory = lambda b, k: MPPredictor(b, k, EstimatorParams(), sigma_range=0.01)  # noqa: E731
    assert_conforms(check_covariance_consistency(factory, np.random.default_rng(5),
                                                 sigma_range=0.01))


def test_predict_covariance_of_single_difference_row() -> None:
    est = BasisEstimator(1)
    _feed(est, np.array([[0.5, 0, 0], [0, 0.4, 0], [0, 0, 0.8]]), lambda p: np.array([5.0]))
    var = est.predict_covariance(np.array([[0.5, 0, 0], [0, 0, 0.8]]), sigma_range=0.1)
    # rows chain: row 0 alone has variance 2 sigma^2 / s^2 times s^2 for u = s M_0
    assert var[0, 0] == pytest.approx(2 * 0.01)
    assert var[1, 0] == pytest.approx(2 * 0.01)


# ----------------------------------------------------------------------------- bad input

BAD_PARAMS = [
    {"s_thr": 0.0},
    {"s_thr": np.nan},
    {"t_thr": -1.0},
    {"w_expl": 0.0},
    {"kappa_thr": 0.0},
    {"kappa_thr": 1.0},
    {"det_min": -0.1},
    {"det_min": 1.0},
    {"replacement": "newest"},
    {"slope": "median"},
    {"max_age": 0.0},
    {"max_age": np.inf},
]


@pytest.mark.parametrize("kwargs", BAD_PARAMS)
def test_invalid_params_raise(kwargs) -> None:
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        EstimatorParams(**kwargs)


def test_invalid_init_state() -> None:
    with pytest.raises(ValueError, match="n_agents"):
        init_state(0, 2)
    with pytest.raises(ValueError, match="n_channels"):
        init_state(2, 0)


def _snapshot(est: BasisEstimator) -> dict[str, np.ndarray]:
    return {f.name: getattr(est.state, f.name).copy() for f in dataclasses.fields(EstimatorState)}


BAD_OBSERVATIONS = [
    (ShapeError, r"ranges must have shape \(3\), found \(2,\)", (1.0, [1.0, 2.0], [0, 0, 0])),
    (ShapeError, r"du must have shape \(3\), found \(2,\)", (1.0, [1.0, 2.0, 3.0], [0, 0])),
    (ShapeError, r"t must have shape \(\), found \(1,\)", ([1.0], [1.0, 2.0, 3.0], [0, 0, 0])),
    (ValueError, "t must be finite", (np.nan, [1.0, 2.0, 3.0], [0, 0, 0])),
    (ValueError, "t must not decrease", (0.1, [1.0, 2.0, 3.0], [0, 0, 0])),
    (ValueError, "du must be finite", (1.0, [1.0, 2.0, 3.0], [0, np.nan, 0])),
    (ValueError, "du must be finite", (1.0, [1.0, 2.0, 3.0], [0, np.inf, 0])),
    (ValueError, "ranges must be >= 0", (1.0, [1.0, -2.0, 3.0], [0, 0, 0])),
    (ValueError, "found inf", (1.0, [1.0, np.inf, 3.0], [0, 0, 0])),
]


@pytest.mark.parametrize(("exc", "match", "args"), BAD_OBSERVATIONS)
def test_bad_observation_raises_and_leaves_state(exc, match, args) -> None:
    est = BasisEstimator(3)
    est.observe(0.0, [1.0, 2.0, 3.0], np.zeros(3))
    est.observe(0.5, [1.0, 2.0, 3.0], [0.4, 0.0, 0.0])
    before = _snapshot(est)
    with pytest.raises(exc, match=match):
        est.observe(*args)
    after = _snapshot(est)
    for name, value in before.items():
        assert np.array_equal(value, after[name], equal_nan=True), name


def test_batched_observe_validates_shapes() -> None:
    state = init_state(3, 2)
    p = EstimatorParams()
    with pytest.raises(ShapeError, match=r"t must have shape \(3\), found \(2,\)"):
        observe(state, p, [0.0, 0.0], np.ones((3, 2)), np.zeros((3, 3)))
    with pytest.raises(ShapeError, match=r"ranges must have shape \(3, 2\), found \(2, 3\)"):
        observe(state, p, 0.0, np.ones((2, 3)), np.zeros((3, 3)))
    with pytest.raises(ShapeError, match=r"du must have shape \(3, 3\), found \(3,\)"):
        observe(state, p, 0.0, np.ones((3, 2)), np.zeros(3))
    state, _ = observe(state, p, [0.0, 1.0, 2.0], np.ones((3, 2)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="t must not decrease"):
        observe(state, p, [5.0, 5.0, 1.0], np.ones((3, 2)), np.zeros((3, 3)))


def test_bad_candidates_and_sigmas() -> None:
    est = BasisEstimator(1)
    _feed(est, 0.4 * np.eye(3), lambda p: np.array([5.0]))
    with pytest.raises(ShapeError):
        est.predict(np.ones((4, 2)))
    with pytest.raises(ValueError, match="U must be finite"):
        est.predict([np.nan, 0.0, 0.0])
    with pytest.raises(ShapeError, match=r"U must have shape \(1, any, 3\)"):
        predict(est.state, np.ones((2, 4, 3)))
    with pytest.raises(ValueError, match="sigma_range"):
        est.predict_covariance(np.ones(3), sigma_range=-1.0)
    with pytest.raises(ValueError, match="sigma_disp"):
        est.predict_covariance(np.ones(3), sigma_range=0.1, sigma_disp=np.nan)


def test_wrapper_arrays_are_read_only() -> None:
    est = BasisEstimator(2)
    for arr in (est.M, est.P, est.filled):
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[0] = 1


# ----------------------------------------------------------------------------- batch vs wrapper


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("slope", ["difference", "lsq"])
def test_batched_core_agrees_with_wrappers(rule: str, slope: str) -> None:
    rng = np.random.default_rng(RULES.index(rule) + 10 * len(slope))
    n_agents, k, n_steps = 6, 3, 120
    params = EstimatorParams(replacement=rule, slope=slope, max_age=2.0)
    wrappers = [BasisEstimator(k, params) for _ in range(n_agents)]
    state = init_state(n_agents, k)
    t = np.zeros(n_agents)
    U = rng.normal(size=(5, 3))
    for _ in range(n_steps):
        t = t + rng.choice([0.0, 0.05, 0.2, 0.7], size=n_agents)
        ranges = rng.uniform(0.0, 10.0, size=(n_agents, k))
        ranges[rng.random((n_agents, k)) < 0.2] = np.nan
        du = rng.normal(scale=0.15, size=(n_agents, 3))
        state, written = observe(state, params, t, ranges, du)
        for i, w in enumerate(wrappers):
            assert w.observe(t[i], ranges[i], du[i]) == written[i]
        batch_pred = predict(state, U)
        for i, w in enumerate(wrappers):
            for f in dataclasses.fields(EstimatorState):
                assert np.array_equal(
                    getattr(state, f.name)[i], getattr(w.state, f.name)[0], equal_nan=True
                ), f.name
            assert w.ready == state.ready[i] == is_ready(state, params)[i]
            if w.ready:
                assert np.allclose(w.predict(U), batch_pred[i], rtol=1e-12, equal_nan=True)
    assert state.filled.any()


# ----------------------------------------------------------------------------- forgetting


def _busy_state(n_agents: int, k: int, seed: int) -> tuple[EstimatorState, EstimatorParams]:
    """Agents with rows, open windows, lsq sums and NaN readings, after random motion."""
    rng = np.random.default_rng(seed)
    params = EstimatorParams(w_expl=0.4, slope="lsq")
    state = init_state(n_agents, k)
    for i in range(25):
        du = np.where(rng.random((n_agents, 1)) < 0.5, exploration_moves(state, params, rng), 0.0)
        du = np.nan_to_num(du) + 0.05 * rng.normal(size=(n_agents, 3))
        r = np.where(rng.random((n_agents, k)) < 0.2, np.nan, 5.0 + rng.random((n_agents, k)))
        state, _ = observe(state, params, DT * i, r, du)
    assert state.filled.any(axis=1).all() and np.isfinite(state.t0).all()
    return state, params


def test_forget_rows_empties_selected_agents_and_keeps_the_others_bit_for_bit() -> None:
    state, _ = _busy_state(5, 3, seed=4)
    before = {f.name: getattr(state, f.name).copy() for f in dataclasses.fields(EstimatorState)}
    mask = np.array([True, False, True, False, False])
    out = forget_rows(state, mask)
    fresh = init_state(5, 3)
    for f in dataclasses.fields(EstimatorState):
        new, old = getattr(out, f.name), getattr(state, f.name)
        assert old.tobytes() == before[f.name].tobytes(), f"input changed: {f.name}"
        assert new[~mask].tobytes() == old[~mask].tobytes(), f.name
        assert new.dtype == old.dtype and not new.flags.writeable
        # time and observation count go on; everything else is as new
        want = old[mask] if f.name in ("t_last", "n_obs") else getattr(fresh, f.name)[mask]
        assert np.array_equal(new[mask], want, equal_nan=True), f.name
    assert not out.ready[mask].any()


def test_forgotten_agent_restarts_with_a_snapshot_and_reexplores() -> None:
    rng = np.random.default_rng(8)
    params = EstimatorParams(w_expl=0.4)
    G = rng.normal(size=(2, 3))
    est = BasisEstimator(2, params)
    p = _feed(est, 0.4 * np.eye(3), _linear_field(np.array([7.0, 9.0]), G))
    assert est.ready
    est.forget()
    assert not est.ready and not est.filled.any()
    with pytest.raises(NotReadyError):
        est.predict(np.ones(3))
    with pytest.raises(ValueError, match="t must not decrease"):
        est.observe(0.25, 7.0 + G @ p, np.zeros(3))
    # the first observation after forgetting only takes a snapshot, even with a long move
    assert est.observe(0.4, 7.0 + G @ p, [1.0, 0.0, 0.0]) is False
    for i in range(3):
        q = est.exploration_action(rng)
        assert q is not None
        p = p + q
        assert est.observe(0.5 + DT * i, 7.0 + G @ p, q)
    assert est.ready
    np.testing.assert_allclose(est.M @ est.M.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(est.predict([0.3, -0.2, 0.1]), G @ [0.3, -0.2, 0.1], atol=1e-12)


def test_forget_rows_rejects_bad_masks_and_an_empty_mask_changes_nothing() -> None:
    state, _ = _busy_state(3, 2, seed=5)
    with pytest.raises(ShapeError, match=r"mask must have shape \(3,\), found \(2,\)"):
        forget_rows(state, [True, False])
    with pytest.raises(ShapeError, match=r"found \(3, 1\)"):
        forget_rows(state, np.zeros((3, 1), dtype=bool))
    with pytest.raises(ValueError, match="mask must be boolean"):
        forget_rows(state, [1, 0, 0])
    out = forget_rows(state, np.zeros(3, dtype=bool))
    for f in dataclasses.fields(EstimatorState):
        assert getattr(out, f.name).tobytes() == getattr(state, f.name).tobytes(), f.name


# ----------------------------------------------------------------------------- closed-form inverse


@given(
    M=arrays(np.float64, (6, 3, 3), elements=st.floats(-1, 1, width=64)),
    P=arrays(np.float64, (6, 3, 4), elements=st.floats(-2, 2, width=64)),
    U=arrays(np.float64, (5, 3), elements=st.floats(-1, 1, width=64)),
)
def test_predict_agrees_with_lu_solve(M, P, U) -> None:
    """The cofactor inverse in predict against LAPACK's LU solve, to eps * cond(M)."""
    norms = np.linalg.norm(M, axis=2, keepdims=True)
    assume(np.all(norms > 1e-3))
    M = M / norms  # rows of M are unit vectors
    ok = np.abs(np.linalg.det(M)) > 1e-6
    state = dataclasses.replace(init_state(6, 4), M=M, P=P, ready=ok)
    out = predict(state, U)
    assert np.all(np.isnan(out[~ok]))
    for b in np.flatnonzero(ok):
        ref = U @ np.linalg.solve(M[b], P[b])
        cond = np.linalg.cond(M[b])
        scale = np.abs(U).sum(axis=1, keepdims=True) * np.abs(np.linalg.solve(M[b], P[b])).max()
        assert np.all(np.abs(out[b] - ref) <= 32 * np.finfo(float).eps * cond * (scale + 1e-300))


def test_predict_of_well_conditioned_bases_within_1e12_of_lu_solve() -> None:
    rng = np.random.default_rng(11)
    q, _ = np.linalg.qr(rng.normal(size=(500, 3, 3)))
    M = _unit(q + 0.3 * rng.normal(size=q.shape))  # unit rows, cond mostly below 10
    P = rng.normal(size=(500, 3, 15))
    U = rng.normal(size=(157, 3))
    state = dataclasses.replace(init_state(500, 15), M=M, P=P, ready=np.ones(500, dtype=bool))
    ref = np.matmul(U, np.linalg.solve(M, P))
    rel = np.abs(predict(state, U) - ref) / np.abs(ref).max(axis=(1, 2), keepdims=True)
    well = np.linalg.cond(M) < 10.0
    assert well.sum() > 250
    assert rel[well].max() < 1e-12


@given(M=arrays(np.float64, (8, 3, 3), elements=st.floats(-1, 1, width=64)))
def test_basis_determinant_agrees_with_lu(M) -> None:
    """|det M| of basis_geometry (cofactors) against LAPACK's LU, to a few eps for unit rows.

    Each product of three entries of size <= 1 is rounded with error <= 2 eps, and the six
    terms are added with error <= 3 eps of their sum of magnitudes (<= 6): 32 eps covers
    both ways of rounding.
    """
    norms = np.linalg.norm(M, axis=2, keepdims=True)
    assume(np.all(norms > 1e-3))
    M = M / norms
    geo = basis_geometry(M, np.tile(np.arange(3), (8, 1)))
    assert np.all(np.abs(geo.abs_det - np.abs(np.linalg.det(M))) <= 32 * np.finfo(float).eps)


# --- exploration_action: a new move per call, and how to hold one ---------------------------

_SOURCES = np.array([[1.5, 0.0, 0.0], [0.0, 1.5, 0.0], [3.0, 3.0, 4.0]])  # README's scene, m


def _ticks_to_ready(seed: int, step: float, hold: bool, params: EstimatorParams | None = None,
                    limit: int = 400) -> int | None:  # fmt: skip
    """17 Hz ticks until ready when each tick flies ``step`` times the current move: held
    until ``observe`` writes a row (``hold``), or asked for anew on every tick."""
    est = BasisEstimator(3, params)
    rng = np.random.default_rng(seed)
    p, t = np.zeros(3), 0.0
    est.observe(t, np.linalg.norm(_SOURCES - p, axis=1), np.zeros(3))
    move = None
    for tick in range(1, limit + 1):
        if move is None or not hold:
            move = est.exploration_action(rng)
            assert move is not None
        du = step * move
        p, t = p + du, t + 1 / 17
        if est.observe(t, np.linalg.norm(_SOURCES - p, axis=1), du):
            move = None
        if est.ready:
            return tick
    return None


def test_each_call_draws_a_new_move_and_changes_nothing() -> None:
    est = BasisEstimator(3)
    est.observe(0.0, np.linalg.norm(_SOURCES, axis=1), np.zeros(3))
    for rows in (0, 1):  # Eq. 6 (no row) and Eq. 7 (one row): random directions
        before = (est.M.copy(), est.filled.copy())
        rng = np.random.default_rng(5)
        first, second = est.exploration_action(rng), est.exploration_action(rng)
        assert first is not None and second is not None
        assert not np.allclose(first, second)
        assert np.array_equal(first, est.exploration_action(np.random.default_rng(5)))
        assert np.array_equal(est.M, before[0]) and np.array_equal(est.filled, before[1])
        if rows == 0:  # write one row along the first move, then ask again
            est.observe(0.1, np.linalg.norm(_SOURCES - 1.2 * first, axis=1), 1.2 * first)
            assert est.filled.sum() == 1


@pytest.mark.parametrize("seed", range(10))
def test_a_held_move_gets_ready_and_a_move_asked_for_every_tick_is_slower(seed: int) -> None:
    """The docstring's recipe: a quarter of a held 0.35 m move per tick passes s_thr on the
    fifth tick (4 x 0.0875 m is not > 0.35 m, up to rounding), so three orthogonal rows take
    12-15 ticks; a new move every tick wanders and takes longer on every seed."""
    held = _ticks_to_ready(seed, 0.25, hold=True)
    redrawn = _ticks_to_ready(seed, 0.25, hold=False)
    assert held is not None and 12 <= held <= 15
    assert redrawn is None or redrawn > held


def test_a_move_held_too_slowly_times_out_as_the_docstring_says() -> None:
    """1/15 of the move per 17 Hz tick is 0.40 m/s, below s_thr / t_thr = 0.7 m/s: the window
    times out before |u| > s_thr, on every seed. With t_thr = 2 s (the 0.35 m take 16 ticks,
    0.94 s) the same held moves make the estimator ready."""
    slow = 1 / 15
    assert 17 * slow * 0.35 < 0.35 / 0.5
    for seed in range(10):
        assert _ticks_to_ready(seed, slow, hold=True) is None
        ticks = _ticks_to_ready(seed, slow, hold=True, params=EstimatorParams(t_thr=2.0))
        assert ticks is not None and ticks <= 3 * 17
