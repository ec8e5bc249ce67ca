"""Tests of the point fit (ephemeral.predictors.pointfit): exactness on a hand-solved case,
the Jacobians against numerical ones, the robust loss, readiness by the track's span, the
mirror ambiguity of a planar track, input checks and the conformance suite."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import settings
from scipy.stats import chi2

from ephemeral.errors import ShapeError
from ephemeral.predictors import REGISTRY, make_predictor
from ephemeral.predictors.common import range_change
from ephemeral.predictors.pointfit import (
    PointFit,
    PointFitParams,
    PointFitPredictor,
    _residuals,
    initial_points,
    mixture_change,
    robust_weight,
)
from ephemeral.testing import (
    assert_conforms,
    check_accepts_missing_ranges,
    check_channel_permutation,
    check_covariance_consistency,
    check_linear_exactness,
    check_rejects_bad_input,
    check_rotation_invariance,
)

SEARCH = settings(max_examples=25, deadline=None)


def _feed(
    pred: PointFitPredictor, points: np.ndarray, path: np.ndarray, noise: np.ndarray | None = None
) -> None:
    """Feed readings of static ``points`` (B, K, 3) along ``path`` (B, T, 3), dt 0.1 s."""
    for n in range(path.shape[1]):
        du = path[:, n] - (path[:, n - 1] if n else path[:, 0])
        r = np.linalg.norm(points - path[:, n, None], axis=-1)
        if noise is not None:
            r = r + noise[:, n]
        pred.observe(0.1 * n, r, du)


def test_exact_ranges_recover_the_neighbour_and_the_changes_of_a_hand_solved_case() -> None:
    # neighbour at (3, 4, 12): 13 m from the start; the agent flies to (1, 0, 0), (1, 1, 0),
    # (1, 1, 1), where the neighbour is at (2, 3, 11), sqrt(134) m away. The move (2, 3, -1)
    # ends 12 m below it: a change of 12 - sqrt(134) m; the move (-1, -1, -1) goes back to
    # the start: 13 - sqrt(134) m.
    path = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 1.0]]])
    pred = PointFitPredictor(1, 1, PointFitParams())
    _feed(pred, np.array([[[3.0, 4.0, 12.0]]]), path)
    assert pred.ready.tolist() == [True]
    np.testing.assert_allclose(pred.fit.position[0, 0], [[2.0, 3.0, 11.0]] * 2, atol=1e-9)
    got = pred.predict([[2.0, 3.0, -1.0], [-1.0, -1.0, -1.0]])[0, :, 0]
    np.testing.assert_allclose(got, [12.0 - np.sqrt(134.0), 13.0 - np.sqrt(134.0)], atol=1e-9)
    var = pred.predict_variance([[2.0, 3.0, -1.0]])
    assert np.all((var > 0) & (var < 1e-4))  # the floor of the assumed noise, 1 mm


def test_the_algebraic_start_is_exact_on_a_three_dimensional_track() -> None:
    d = np.array([[[[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0], [1, 1, 1.0]]]])
    x = np.array([-2.0, 5.0, 1.5])
    r = np.linalg.norm(x - d, axis=-1)
    start, flown, _ = initial_points(d, r, np.ones((1, 1, 5)), 0.05)
    np.testing.assert_allclose(start[0, 0, 0], x, atol=1e-12)
    np.testing.assert_allclose(flown[0, 0], np.eye(3), atol=1e-12)


def test_the_fit_jacobian_against_a_numerical_one() -> None:
    rng = np.random.default_rng(2)
    d = rng.normal(size=(1, 1, 7, 3))
    r = rng.uniform(2.0, 5.0, size=(1, 1, 7))
    x = np.array([[[[1.0, -2.0, 3.0]]]])
    _, u = _residuals(x, d, r)
    h = 1e-6
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        num = -(_residuals(x + e, d, r)[0] - _residuals(x - e, d, r)[0]) / (2 * h)
        np.testing.assert_allclose(u[..., i], num, atol=1e-8)


def test_the_change_variance_is_the_numerical_gradient_through_the_covariance() -> None:
    rng = np.random.default_rng(3)
    x = np.array([[[[2.0, -1.0, 0.5], [2.0, -1.0, 0.5]]]])
    A = rng.normal(size=(3, 3))
    cov = np.broadcast_to(A @ A.T * 1e-3, (1, 1, 2, 3, 3)).copy()
    fit = PointFit(x, cov, np.array([[[1.0, 0.0]]]), np.ones((1, 1)), np.eye(3)[None, None],
                   np.full((1, 1), 9.0), np.zeros((1, 1)), np.ones((1, 1), bool))  # fmt: skip
    q = np.array([[0.3, 0.2, -0.4]])
    _, var = mixture_change(fit, q)
    h = 1e-6
    grad = np.zeros(3)
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        up = range_change(x[:, :, 0] + e, q)[0, 0, 0]
        down = range_change(x[:, :, 0] - e, q)[0, 0, 0]
        grad[i] = (up - down) / (2 * h)
    np.testing.assert_allclose(var[0, 0, 0], grad @ cov[0, 0, 0] @ grad, rtol=1e-6)


def _wander(rng: np.random.Generator, n_agents: int, steps: int) -> np.ndarray:
    """Smooth 3-D paths (B, steps, 3) of 0.025 m steps inside about a 0.6 m ball."""
    p = np.zeros((n_agents, steps, 3))
    heading = rng.normal(size=(n_agents, 3))
    for n in range(1, steps):
        heading += 0.3 * rng.normal(size=heading.shape) - 0.5 * p[:, n - 1]
        heading /= np.linalg.norm(heading, axis=1, keepdims=True)
        p[:, n] = p[:, n - 1] + 0.025 * heading
    return p


@pytest.mark.parametrize("loss", ["huber", "cauchy"])
def test_the_robust_loss_ignores_a_planted_outlier(loss: str) -> None:
    rng = np.random.default_rng(4)
    path = _wander(rng, 1, 80)
    point = np.array([[[3.0, -2.0, 1.0]]])
    noise = np.zeros((1, 80, 1))
    noise[0, 40, 0] = 2.0  # one reading 2 m long
    errors = {}
    for name in (loss, "l2"):
        pred = PointFitPredictor(1, 1, PointFitParams(loss=name), sigma_range=0.01)  # type: ignore[arg-type]
        _feed(pred, point, path, noise)
        errors[name] = np.abs(pred.fit.position[0, 0, 0] - (point[0, 0] - path[0, -1])).max()
    assert errors["l2"] > 0.01
    assert errors[loss] < 0.1 * errors["l2"]


def test_the_robust_weights_and_losses_by_hand() -> None:
    z = np.array([0.0, 1.0, -3.0])
    w, rho = robust_weight(z, "huber", 2.0)
    np.testing.assert_allclose(w, [1.0, 1.0, 2.0 / 3.0])
    np.testing.assert_allclose(rho, [0.0, 0.5, 2.0 * 3.0 - 2.0])
    w, rho = robust_weight(z, "cauchy", 1.0)
    np.testing.assert_allclose(w, [1.0, 0.5, 0.1])
    np.testing.assert_allclose(rho, [0.0, 0.5 * np.log(2.0), 0.5 * np.log(10.0)])


def _line_then_leg(leg: bool) -> np.ndarray:
    """0.05 m steps along x for 2 m, then (``leg``) 1 m along y: a line, or a plane z = 0."""
    xs = np.arange(41)[:, None] * np.array([0.05, 0.0, 0.0])
    if not leg:
        return np.asarray(xs[None])
    ys = xs[-1] + np.arange(1, 21)[:, None] * np.array([0.0, 0.05, 0.0])
    return np.asarray(np.concatenate([xs, ys])[None])


def test_a_collinear_track_is_never_ready_and_a_plane_is_within_its_span() -> None:
    point = np.array([[[1.0, 2.0, 1.5]]])  # 1.5 m off the plane z = 0
    for span in ("flown", "all"):
        pred = PointFitPredictor(1, 1, PointFitParams(span=span), sigma_range=0.01)
        _feed(pred, point, _line_then_leg(False))
        assert not pred.ready[0], span  # its azimuth about the line is unknown
    flown = PointFitPredictor(1, 1, PointFitParams(span="flown"), sigma_range=0.01)
    strict = PointFitPredictor(1, 1, PointFitParams(span="all"), sigma_range=0.01)
    path = _line_then_leg(True)
    _feed(flown, point, path)
    _feed(strict, point, path)
    assert flown.ready[0] and not strict.ready[0]
    x = point[0, 0] - path[0, -1]
    in_plane = np.array([[0.3, -0.2, 0.0]])
    np.testing.assert_allclose(
        flown.predict(in_plane)[0, 0, 0],
        np.linalg.norm(x - in_plane[0]) - np.linalg.norm(x),
        atol=1e-6,
    )
    # off the plane: the average of the neighbour and its mirror image z -> -z, with the
    # spread of the two in the variance
    up = np.array([[0.0, 0.0, 0.3]])
    mirror = x * np.array([1.0, 1.0, -1.0])
    both = [np.linalg.norm(p - up[0]) - np.linalg.norm(p) for p in (x, mirror)]
    np.testing.assert_allclose(flown.fit.weight[0, 0], [0.5, 0.5], atol=1e-6)
    np.testing.assert_allclose(flown.predict(up)[0, 0, 0], np.mean(both), atol=1e-6)
    assert flown.predict_variance(up)[0, 0, 0] >= (0.5 * (both[0] - both[1])) ** 2 - 1e-9


def test_a_neighbour_in_the_plane_of_a_planar_track_leaves_its_height_unknown() -> None:
    # every line of sight lies in the plane: the ranges do not change to first order with
    # the neighbour's height, the information matrix is singular, and no span mode is ready
    for span in ("flown", "all"):
        pred = PointFitPredictor(1, 1, PointFitParams(span=span), sigma_range=0.01)
        _feed(pred, np.array([[[1.0, 2.0, 0.0]]]), _line_then_leg(True))
        assert not pred.ready[0], span


def test_a_held_reading_counts_once() -> None:
    point = np.array([[[2.0, 1.0, -1.0]]])
    path = _wander(np.random.default_rng(6), 1, 30)
    held = PointFitPredictor(1, 1, PointFitParams())
    once = PointFitPredictor(1, 1, PointFitParams())
    for n in range(30):
        du = path[:, n] - (path[:, n - 1] if n else path[:, 0])
        fresh = np.linalg.norm(point - path[:, n // 3 * 3, None], axis=-1)
        held.observe(0.1 * n, fresh, du)
        once.observe(0.1 * n, fresh if n % 3 == 0 else np.full((1, 1), np.nan), du)
    assert np.array_equal(held.fit.position, once.fit.position)
    q = np.array([[0.2, 0.1, 0.0]])
    assert np.array_equal(held.predict(q), once.predict(q), equal_nan=True)


@pytest.mark.slow
def test_the_variance_is_consistent_on_noisy_point_channels() -> None:
    """400 agents, two static points, 3-D wander of 60 readings with 0.02 m white noise:
    the mean NEES of predicted changes lies in its 95 % chi-square band."""
    rng = np.random.default_rng(7)
    B, T, sigma = 400, 60, 0.02
    path = _wander(rng, B, T)
    points = np.broadcast_to(np.array([[3.0, 1.0, 0.5], [-1.0, 4.0, -2.0]]), (B, 2, 3))
    pred = PointFitPredictor(B, 2, PointFitParams(loss="l2"), sigma_range=sigma)
    _feed(pred, points, path, sigma * rng.standard_normal((B, T, 2)))
    q = np.array([[0.2, -0.2, 0.3]])
    x = points - path[:, -1, None]
    truth = np.linalg.norm(x - q[0], axis=-1) - np.linalg.norm(x, axis=-1)
    ready = pred.fit.ready
    assert ready.mean() > 0.9
    nees = ((pred.predict(q)[:, 0] - truth) ** 2 / pred.predict_variance(q)[:, 0])[ready]
    dof = nees.size
    assert chi2.ppf(0.025, dof) / dof < nees.mean() < chi2.ppf(0.975, dof) / dof


def _factory(b: int, k: int) -> PointFitPredictor:
    return PointFitPredictor(b, k, PointFitParams(), sigma_range=0.01)


@pytest.mark.slow
def test_the_conformance_suite_on_point_channels() -> None:
    for check in (check_rotation_invariance, check_channel_permutation, check_rejects_bad_input,
                  check_accepts_missing_ranges):  # fmt: skip
        assert_conforms(check(_factory, settings=SEARCH, seed=3))


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "a linear range field r = c + G p with |G row| != 1 is the range to no point; the "
    "search's counterexample is the constant field c = 5 m, G = 0 (three moves of 1 m along "
    "the axes; a range that does not change is no point's), where the fit is not ready; "
    "papers/realdata_notes.md, section 3b"))  # fmt: skip
def test_the_conformance_linear_exactness() -> None:
    assert_conforms(check_linear_exactness(_factory, settings=SEARCH, seed=3))


@pytest.mark.xfail(
    strict=True,
    reason=(
        "the suite's NEES check feeds linear channels (points at infinity); the point fit's "
        "curvature then is a bias of the order of |q|^2 / (2 r) on its 0.49 m candidate "
        "(mean NEES 1.6)"
    ),
)
def test_the_conformance_covariance_consistency_on_linear_channels() -> None:
    assert_conforms(check_covariance_consistency(_factory, np.random.default_rng(0)))


@pytest.mark.parametrize(("field", "value", "word"), [
    ("n_readings", 3, "n_readings"), ("tau", 0.0, "tau"), ("loss", "tukey", "loss"),
    ("loss_k", -1.0, "loss_k"), ("min_scale", 0.0, "min_scale"), ("n_iter", 0, "n_iter"),
    ("spread_tol", np.nan, "spread_tol"), ("ready_std", np.inf, "ready_std"),
    ("min_readings", 3, "min_readings"), ("max_cond", 1.0, "max_cond"), ("span", "some", "span"),
])  # fmt: skip
def test_bad_parameters_are_rejected(field: str, value: object, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        PointFitParams(**{field: value})  # type: ignore[arg-type]


def test_bad_input_is_rejected_and_leaves_the_predictor_unchanged() -> None:
    with pytest.raises(ValueError, match="sigma_range"):
        PointFitPredictor(1, 1, sigma_range=-0.1)
    pred = PointFitPredictor(1, 1)
    _feed(pred, np.array([[[3.0, 4.0, 12.0]]]), np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0],
                                                          [1, 1, 1.0]]]))  # fmt: skip
    before = pred.predict([[0.1, 0.2, 0.3]])
    with pytest.raises(ShapeError, match="ranges"):
        pred.observe(9.0, np.ones((1, 2)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="t must"):
        pred.observe(0.0, np.ones((1, 1)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="ranges must"):
        pred.observe(9.0, -np.ones((1, 1)), np.zeros((1, 3)))
    with pytest.raises(ShapeError, match="candidates"):
        pred.predict([[0.1, 0.2]])
    np.testing.assert_array_equal(pred.predict([[0.1, 0.2, 0.3]]), before)


def test_the_registry_builds_it_with_the_assumed_noise() -> None:
    spec = REGISTRY["point-fit"]
    assert spec.family == "mp" and not spec.own_basis
    pred = make_predictor("point-fit", 2, 3, sigma_range=0.07)
    assert isinstance(pred, PointFitPredictor) and pred.sigma_range == 0.07
    assert pred.ready.shape == (2,) and not pred.ready.any()


def test_a_noise_std_per_agent_is_each_agents_own() -> None:
    rng = np.random.default_rng(8)
    path = _wander(rng, 2, 40)
    points = np.broadcast_to(np.array([[3.0, 1.0, 0.5]]), (2, 1, 3))
    noise = 0.05 * rng.standard_normal((2, 40, 1))
    both = PointFitPredictor(2, 1, sigma_range=[0.01, 0.2])
    _feed(both, points, path, noise)
    for b, sigma in enumerate((0.01, 0.2)):
        alone = PointFitPredictor(1, 1, sigma_range=sigma)
        _feed(alone, points[b : b + 1], path[b : b + 1], noise[b : b + 1])
        np.testing.assert_allclose(both.fit.position[b], alone.fit.position[0], atol=1e-12)
        np.testing.assert_allclose(both.fit.cov[b], alone.fit.cov[0], rtol=1e-9, atol=1e-15)
    with pytest.raises(ValueError, match="one per agent"):
        PointFitPredictor(2, 1, sigma_range=[0.1, 0.1, 0.1])
