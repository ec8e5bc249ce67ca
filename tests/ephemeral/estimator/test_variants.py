"""Tests of the M/P variants (ephemeral.predictors.windows and .mp).

Exactness on linear range fields (with and without a drift), the unit-norm solve against a
general constrained optimiser, the sandwich covariance against a fixed-seed Monte Carlo,
drift identifiability, the protocol and rejected input.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from ephemeral.errors import ShapeError
from ephemeral.estimator import EstimatorParams
from ephemeral.estimator.unitnorm import gradient_change, unit_norm_gradient
from ephemeral.predictors import REGISTRY, CovariancePredictor, make_predictor
from ephemeral.predictors.windows import (
    WindowRegressionParams,
    WindowRegressionPredictor,
    init_buffer,
    push_windows,
    window_fit,
)

PREDICTOR_NAMES = REGISTRY.names(family="mp")

PARAMS = EstimatorParams(s_thr=0.3, t_thr=2.0, replacement="fresh", max_age=30.0, slope="lsq")


def _feed_linear_field(
    names: tuple[str, ...],
    g: np.ndarray,
    drift: np.ndarray,
    hover_every: int = 0,
    seed: int = 0,
    params: EstimatorParams = PARAMS,
) -> dict[str, object]:
    """Straight legs in random directions at 0.4 m/s through r = 5 + g . p + drift t (K
    channels), 50 Hz, optionally pausing 2.4 s (hover windows) every ``hover_every`` legs.
    A leg is 38 steps of 8 mm: the window closes (0.304 m > s_thr) exactly at its end, so
    every move window is straight and travelled at constant speed."""
    rng = np.random.default_rng(seed)
    K = g.shape[0]
    preds = {n: make_predictor(n, 1, K, params) for n in names}
    p, t, dt = np.zeros(3), 0.0, 0.02
    for pr in preds.values():  # the first snapshot, at rest
        pr.observe(t, (5.0 + 0.0 * drift)[None] + np.zeros((1, K)), np.zeros((1, 3)))  # type: ignore[attr-defined]
    for leg in range(30):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        steps = 38 if not (hover_every and leg % hover_every == 0) else 120
        v = 0.0 if steps == 120 else 0.4
        for _ in range(steps):
            du = v * dt * d
            p = p + du
            t += dt
            r = 5.0 + g @ p + drift * t
            for pr in preds.values():
                pr.observe(t, r[None], du[None])  # type: ignore[attr-defined]
    return preds


def test_window_regressions_exact_on_a_linear_field() -> None:
    g = np.array([[0.6, -0.3, 0.2], [0.0, 0.8, -0.6]])
    preds = _feed_linear_field(("mp-lsq", "mp-difference", "wls", "wls-drift"), g, np.zeros(2))
    q = np.random.default_rng(1).normal(scale=0.3, size=(7, 3))
    expected = q @ g.T
    for name, pr in preds.items():
        assert pr.ready[0], name  # type: ignore[attr-defined]
        np.testing.assert_allclose(pr.predict(q)[0], expected, atol=1e-9, err_msg=name)  # type: ignore[attr-defined]


def test_drift_column_recovers_gradient_and_range_rate() -> None:
    """r = 5 + g . p + c t: rows without a drift column are biased by c T / |u|; the drift
    regression with hover windows recovers g and c exactly (difference rows: exact for any
    path, also for the move window that starts inside a pause)."""
    g = np.array([[0.6, -0.3, 0.2]])
    c = np.array([0.05])
    diff = EstimatorParams(s_thr=0.3, t_thr=2.0, replacement="fresh", slope="difference")
    preds = _feed_linear_field(("wls", "wls-drift"), g, c, hover_every=3, params=diff)
    q = np.array([[0.3, 0.0, 0.0], [0.0, 0.0, -0.2]])
    drifted = preds["wls-drift"]
    assert isinstance(drifted, WindowRegressionPredictor)
    np.testing.assert_allclose(drifted.predict(q)[0], q @ g.T, atol=1e-9)
    np.testing.assert_allclose(drifted.fit.drift[0], c, atol=1e-9)
    assert drifted.drift_identifiability[0, 0] > 0.1
    plain = preds["wls"].predict(q)[0]  # type: ignore[attr-defined]
    assert np.max(np.abs(plain - q @ g.T)) > 1e-3


def test_drift_not_identifiable_when_durations_follow_the_moves() -> None:
    """Every window of exactly the same length and speed, in two directions only: T is a
    linear function of u, so the drift column is not identifiable and the fit is not ready."""
    buf = init_buffer(1, 1, 8)
    for i in range(8):
        u = np.array([[0.4, 0.0, 0.0]]) if i % 2 else np.array([[0.0, 0.4, 0.0]])
        buf = push_windows(
            buf, np.array([True]), u, np.array([[0.1]]), np.array([1.0]), np.array([[2.0]])
        )
    fit = window_fit(buf, WindowRegressionParams(drift=True), 0.3)
    assert fit.drift_identifiability[0, 0] < 1e-9
    assert not fit.ready[0, 0]


def test_sandwich_covariance_by_monte_carlo() -> None:
    """Fixed design, forgetting 0.7, heteroscedastic windows: the sample covariance of the
    fitted gradient over 4000 noise draws equals the stated covariance (5 % on the trace)."""
    rng = np.random.default_rng(2)
    n = 10
    U = rng.normal(scale=0.3, size=(n, 3))
    var = rng.uniform(1.0, 3.0, size=n)
    g_true = np.array([0.3, -0.5, 0.8])
    R = 4000
    sigma = 0.05
    dd = U @ g_true + sigma * np.sqrt(var) * rng.normal(size=(R, n))
    buf = init_buffer(R, 1, n)
    for w in range(n):
        buf = push_windows(
            buf,
            np.ones(R, bool),
            np.tile(U[w], (R, 1)),
            dd[:, w : w + 1],
            np.full(R, 1.0),
            np.full((R, 1), var[w]),
        )
    fit = window_fit(buf, WindowRegressionParams(n_windows=n, forgetting=0.7, min_info=1e-3), 0.3)
    assert fit.ready.all()
    est = fit.gradient[:, 0]
    np.testing.assert_allclose(est.mean(axis=0), g_true, atol=4 * sigma)
    sample = np.cov(est.T)
    stated = sigma**2 * fit.cov[0, 0]
    assert np.trace(sample) == pytest.approx(np.trace(stated), rel=0.05)
    np.testing.assert_allclose(sample, stated, atol=0.1 * np.trace(stated))


def test_unit_norm_gradient_against_a_constrained_optimiser() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        A = rng.normal(size=(3, 3))
        H = A @ A.T + 0.05 * np.eye(3)
        g0 = rng.normal(scale=0.8, size=3)
        ours = unit_norm_gradient(g0, H)
        assert np.linalg.norm(ours) == pytest.approx(1.0, abs=1e-12)

        def cost(g: np.ndarray, H: np.ndarray = H, g0: np.ndarray = g0) -> float:
            return float((g - g0) @ H @ (g - g0))

        best = min(
            (
                minimize(
                    cost,
                    x0,
                    constraints=[{"type": "eq", "fun": lambda g: g @ g - 1.0}],
                    method="SLSQP",
                    options={"ftol": 1e-12, "maxiter": 500},
                )
                for x0 in np.vstack([np.eye(3), -np.eye(3)])
            ),
            key=lambda r: r.fun,
        )
        assert cost(ours) <= best.fun + 1e-7


def test_unit_norm_gradient_isotropic_and_hard_case() -> None:
    np.testing.assert_allclose(unit_norm_gradient([0.0, 3.0, 4.0], np.eye(3)), [0, 0.6, 0.8])
    # hard case: g0 = 0 along the weakest direction, small norm: the answer points along it
    out = unit_norm_gradient([0.0, 0.1, 0.0], np.diag([1.0, 4.0, 9.0]))
    assert np.linalg.norm(out) == pytest.approx(1.0)
    assert abs(out[0]) > 0.99


def test_curved_prediction_is_exact_for_a_static_point() -> None:
    rng = np.random.default_rng(4)
    x = rng.normal(size=(3, 2, 3)) * 2.0  # neighbour minus self, (B, K, 3)
    r = np.linalg.norm(x, axis=-1)
    g = -x / r[..., None]
    q = rng.normal(scale=0.4, size=(5, 3))
    ch, var = gradient_change(q, g, np.zeros((3, 2, 3, 3)), 0.1, r)
    exact = np.linalg.norm(x[:, None] - q[None, :, None], axis=-1) - r[:, None]
    np.testing.assert_allclose(ch, exact, atol=1e-12)
    assert np.all(var >= 0)


@pytest.mark.parametrize("name", PREDICTOR_NAMES)
def test_every_variant_is_a_covariance_predictor(name: str) -> None:
    p = make_predictor(name, 3, 2, PARAMS, 0.1)
    assert isinstance(p, CovariancePredictor)
    assert (p.n_agents, p.n_channels) == (3, 2)
    p.observe(0.0, np.full((3, 2), 2.0), np.zeros((3, 3)))
    assert p.ready.shape == (3,) and not p.ready.any()
    assert p.predict(np.zeros((4, 3))).shape == (3, 4, 2)
    assert p.predict_variance(np.zeros((4, 3))).shape == (3, 4, 2)


@pytest.mark.parametrize("name", ["wls-drift-unit-curved", "mp-unit-curved"])
def test_rejected_observation_leaves_state_unchanged(name: str) -> None:
    g = np.array([[0.6, -0.3, 0.2]])
    p = _feed_linear_field((name,), g, np.zeros(1))[name]
    q = np.array([[0.2, 0.1, 0.0]])
    before = p.predict(q).copy()  # type: ignore[attr-defined]
    with pytest.raises(ShapeError, match="ranges"):
        p.observe(100.0, np.ones((1, 2)), np.zeros((1, 3)))  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="du"):
        p.observe(100.0, np.ones((1, 1)), np.full((1, 3), np.nan))  # type: ignore[attr-defined]
    np.testing.assert_array_equal(p.predict(q), before)  # type: ignore[attr-defined]


def test_same_seed_same_result() -> None:
    g = np.array([[0.6, -0.3, 0.2]])
    a = _feed_linear_field(("wls-drift-unit",), g, np.array([0.02]), 3, seed=5)
    b = _feed_linear_field(("wls-drift-unit",), g, np.array([0.02]), 3, seed=5)
    q = np.eye(3)
    np.testing.assert_array_equal(
        a["wls-drift-unit"].predict(q),
        b["wls-drift-unit"].predict(q),  # type: ignore[attr-defined]
    )


def test_parameter_validation() -> None:
    with pytest.raises(ValueError, match="n_windows"):
        WindowRegressionParams(n_windows=3, drift=True)
    with pytest.raises(ValueError, match="forgetting"):
        WindowRegressionParams(forgetting=0.0)
    with pytest.raises(ValueError, match="min_info"):
        WindowRegressionParams(min_info=-1.0)
    with pytest.raises(ValueError, match="predictor name"):
        make_predictor("nope", 1, 1, PARAMS)
    with pytest.raises(ValueError, match="unit-norm"):
        WindowRegressionPredictor(1, 1, PARAMS, WindowRegressionParams(), curved=True)
    with pytest.raises(ValueError, match="sigma_range"):
        make_predictor("wls", 1, 1, PARAMS, -0.1)


def test_transport_removes_most_of_the_gradient_staleness_of_a_point_field() -> None:
    """Exact ranges to a static point 1.5 m away, straight legs over 1.4 m of wander: old
    windows saw the line of sight from elsewhere. Referring their gradients to the current
    position (wls-transported) cuts the noise-free error of the same fit without it."""
    rng = np.random.default_rng(6)
    x = np.array([1.5, 0.0, 0.0])
    names = ("wls-drift-unit-curved", "wls-transported")
    preds = {n: make_predictor(n, 1, 1, PARAMS) for n in names}
    p, t, dt = np.zeros(3), 0.0, 0.02
    for pr in preds.values():
        pr.observe(t, [[np.linalg.norm(x - p)]], np.zeros((1, 3)))
    q = 0.42 * np.vstack([np.eye(3), -np.eye(3)])
    err = {n: [] for n in names}
    for leg in range(40):
        d = rng.normal(size=3)
        d -= 0.6 * p / max(np.linalg.norm(p), 0.7)  # stay near the start
        d /= np.linalg.norm(d)
        for _ in range(38):
            p = p + 0.008 * d
            t += dt
            for pr in preds.values():
                pr.observe(t, [[np.linalg.norm(x - p)]], (0.008 * d)[None])
        if leg >= 20:
            truth = np.linalg.norm(x - p - q, axis=1) - np.linalg.norm(x - p)
            for n, pr in preds.items():
                err[n].append(pr.predict(q)[0, :, 0] - truth)
    rms = {n: float(np.sqrt(np.mean(np.square(e)))) for n, e in err.items()}
    assert rms["wls-transported"] < 0.5 * rms["wls-drift-unit-curved"]
