"""Tests of the range-field regression (ephemeral.estimator.field)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from ephemeral.errors import ShapeError
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors.field import FieldParams, FieldPredictor

PARAMS = EstimatorParams()
DT = 0.02


def _wander(rng: np.random.Generator, n_agents: int, steps: int, speed: float = 0.5) -> np.ndarray:
    """Smooth random paths (B, steps + 1, 3) inside about a 0.6 m ball, m."""
    p = np.zeros((n_agents, steps + 1, 3))
    heading = rng.normal(size=(n_agents, 3))
    for n in range(steps):
        heading += 0.3 * rng.normal(size=heading.shape) - 0.5 * p[:, n]
        heading /= np.linalg.norm(heading, axis=1, keepdims=True)
        p[:, n + 1] = p[:, n] + speed * DT * heading
    return p


def _run(
    x_nb: np.ndarray,
    path: np.ndarray,
    sigma: float,
    rng: np.random.Generator,
    params: FieldParams,
    v_nb: np.ndarray | None = None,
) -> FieldPredictor:
    B, T = path.shape[:2]
    pred = FieldPredictor(B, 1, PARAMS, params, sigma)
    for n in range(T):
        nb = x_nb + (0.0 if v_nb is None else v_nb * n * DT)
        r = np.linalg.norm(nb - path[:, n], axis=-1)[:, None] + sigma * rng.normal(size=(B, 1))
        du = path[:, n] - path[:, n - 1] if n else np.zeros((B, 3))
        pred.observe(n * DT, r, du)
    return pred


def test_noise_free_prediction_of_a_point_is_nearly_exact() -> None:
    """The second-order model of a static point's range over a path of about 1 m at 2-3 m:
    the error left for the full 0.42 m candidates is third order, a few millimetres."""
    rng = np.random.default_rng(40)
    path = _wander(rng, 8, 600)
    x_nb = rng.normal(size=(8, 3))
    x_nb *= rng.uniform(2.0, 3.0, size=(8, 1)) / np.linalg.norm(x_nb, axis=1, keepdims=True)
    pred = _run(x_nb, path, 0.0, rng, FieldParams(drift=False))
    q = 0.42 * np.vstack([np.eye(3), -np.eye(3)])
    assert pred.ready.all()
    rel = x_nb - path[:, -1]
    truth = np.linalg.norm(rel[:, None] - q, axis=-1) - np.linalg.norm(rel, axis=-1)[:, None]
    err = pred.predict(q)[..., 0] - truth
    assert np.sqrt(np.mean(err**2)) < 5e-3


def test_stated_variance_is_consistent_for_a_static_point() -> None:
    """60 independent agents, 0.1 m white noise, one random 0.42 m candidate each: the mean
    NEES lies in the two-sided 95 % chi-square band for 60 degrees of freedom."""
    rng = np.random.default_rng(41)
    B = 60
    path = _wander(rng, B, 600)
    x_nb = rng.normal(size=(B, 3))
    x_nb *= rng.uniform(2.0, 3.0, size=(B, 1)) / np.linalg.norm(x_nb, axis=1, keepdims=True)
    pred = _run(x_nb, path, 0.1, rng, FieldParams(drift=False))
    q_all = rng.normal(size=(B, 3))
    q_all *= 0.42 / np.linalg.norm(q_all, axis=1, keepdims=True)
    rel = x_nb - path[:, -1]
    nees = []
    for b in range(B):
        q = q_all[b : b + 1]
        truth = np.linalg.norm(rel[b] - q[0]) - np.linalg.norm(rel[b])
        e = pred.predict(q)[b, 0, 0] - truth
        nees.append(e**2 / pred.predict_variance(q)[b, 0, 0])
    lo, hi = chi2.ppf(0.025, B) / B, chi2.ppf(0.975, B) / B
    assert lo <= np.mean(nees) <= hi


def test_drift_is_the_neighbours_range_rate() -> None:
    """A neighbour receding along the line of sight at 0.1 m/s: the drift column finds it,
    and the prediction of the own move stays that of the neighbour held in place."""
    rng = np.random.default_rng(42)
    path = _wander(rng, 4, 600)
    x0 = np.tile([2.5, 0.0, 0.0], (4, 1))
    v = np.tile([0.1, 0.0, 0.0], (4, 1))
    pred = _run(x0, path, 0.0, rng, FieldParams(drift=True, tau=3.0), v_nb=v)
    assert pred.ready.all()
    np.testing.assert_allclose(pred.fit.drift[:, 0], 0.1, atol=0.01)


def test_rejected_input_and_parameters() -> None:
    pred = FieldPredictor(1, 2, PARAMS, FieldParams())
    pred.observe(0.0, [[1.0, 2.0]], np.zeros((1, 3)))
    before = pred.r.copy()
    with pytest.raises(ShapeError, match="ranges"):
        pred.observe(0.1, [[1.0]], np.zeros((1, 3)))
    with pytest.raises(ValueError, match="t must"):
        pred.observe(-1.0, [[1.0, 2.0]], np.zeros((1, 3)))
    with pytest.raises(ValueError, match=">= 0"):
        pred.observe(0.1, [[-1.0, 2.0]], np.zeros((1, 3)))
    np.testing.assert_array_equal(pred.r, before)
    with pytest.raises(ValueError, match="n_readings"):
        FieldParams(n_readings=3)
    with pytest.raises(ValueError, match="tau"):
        FieldParams(tau=0.0)
    with pytest.raises(ValueError, match="horizon"):
        FieldParams(horizon=0.0)


def test_the_horizon_fit_is_the_fit_of_the_buffer_cut_by_hand() -> None:
    """``horizon`` leaves out the readings older than ``horizon * tau``: the predictor's fit
    equals :func:`field_fit` of the recent slots alone (an independent slicing of the stored
    buffer), and differs from the fit of every stored reading."""
    from ephemeral.predictors.field import field_fit

    rng = np.random.default_rng(43)
    path = _wander(rng, 3, 400)
    x_nb = np.tile([2.0, 1.0, -0.5], (3, 1))
    params = FieldParams(tau=1.0, horizon=3.0)
    pred = _run(x_nb, path, 0.05, rng, params)
    t_now = 400 * DT
    recent = np.flatnonzero(t_now - pred.times <= 3.0)
    by_hand = field_fit(
        pred.pos[:, recent] - pred.odo[:, None], np.broadcast_to(t_now - pred.times[recent],
        (3, recent.size)), pred.r[:, recent], pred.valid[:, recent], params, PARAMS.s_thr,
    )  # fmt: skip
    assert 100 < recent.size < 400
    np.testing.assert_allclose(pred.fit.gradient, by_hand.gradient, rtol=0, atol=1e-12)
    age = np.where(np.isfinite(pred.times), t_now - pred.times, 0.0)  # empty slots: age 0
    everything = field_fit(
        pred.pos - pred.odo[:, None], np.broadcast_to(age, (3, 600)), pred.r,
        pred.valid, params, PARAMS.s_thr,
    )  # fmt: skip
    assert not np.allclose(everything.gradient, by_hand.gradient, rtol=0, atol=1e-9)


def test_the_registered_field_reads_its_knobs_from_the_predictor_params() -> None:
    from ephemeral.predictors import PredictorParams, make_predictor

    p = make_predictor("field", 2, 1, PARAMS, 0.1, params=PredictorParams(
        field_tau=1.5, field_n_readings=200, field_min_spread=0.1))  # fmt: skip
    assert isinstance(p, FieldPredictor)
    assert (p.params.tau, p.params.n_readings, p.params.min_spread) == (1.5, 200, 0.1)
    for bad in ({"field_tau": 0.0}, {"field_n_readings": 7}, {"field_min_spread": -1.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            PredictorParams(**bad)


def test_misfit_terms_stay_silent_on_noise_and_speak_for_a_moving_neighbour() -> None:
    """The misfit terms only add variance. On a static point under white noise their
    significance tests keep them at zero for nearly every agent; for a neighbour crossing the
    line of sight at 0.3 m/s (a motion the drift column cannot absorb) they add variance for
    some agents and bring the mean NEES of the 0.42 m candidates closer to 1 (not to 1: most
    of that motion's error leaves no trace in the fit's residuals)."""
    rng = np.random.default_rng(44)
    B = 40
    path = _wander(rng, B, 400)
    x_nb = rng.normal(size=(B, 3))
    x_nb *= 2.5 / np.linalg.norm(x_nb, axis=1, keepdims=True)
    tangential = np.cross(x_nb, rng.normal(size=(B, 3)))
    tangential *= 0.3 / np.linalg.norm(tangential, axis=1, keepdims=True)
    q = 0.42 * np.vstack([np.eye(3), -np.eye(3)])
    added, nees = {}, {}
    for label, v in (("static", None), ("moving", tangential)):
        seed = int(rng.integers(1 << 30))
        pa = _run(x_nb, path, 0.05, np.random.default_rng(seed), FieldParams(tau=1.0), v)
        pb = _run(x_nb, path, 0.05, np.random.default_rng(seed),
                  FieldParams(tau=1.0, misfit=False), v)  # fmt: skip
        va, vb = pa.predict_variance(q)[..., 0], pb.predict_variance(q)[..., 0]
        np.testing.assert_array_equal(pa.predict(q), pb.predict(q))
        assert np.all(va >= vb)
        added[label] = np.mean(np.any(va > vb * (1 + 1e-9), axis=1))
        rel = x_nb + (0.0 if v is None else v * 400 * DT) - path[:, -1]
        truth = np.linalg.norm(rel[:, None] - q, axis=-1) - np.linalg.norm(rel, axis=-1)[:, None]
        err2 = (pa.predict(q)[..., 0] - truth) ** 2
        nees[label] = (np.mean(err2 / va), np.mean(err2 / vb))
    # measured: 0 of 40 static agents, 7 of 40 moving ones; NEES 4.17 -> 3.95
    assert added["static"] <= 0.05 and added["moving"] >= added["static"] + 0.1
    with_terms, without = nees["moving"]
    assert abs(np.log(with_terms)) < abs(np.log(without))
