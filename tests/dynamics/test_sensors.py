"""Tests of the range sensor and altimeter models (dynamics.sensors).

Statistical checks use fixed seeds and bands of about 5 standard errors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynamics.sensors import (
    AltimeterParams,
    RangeSensorParams,
    RangeSensorState,
    altimeter_measure,
    altimeter_sigma,
    init_range_state,
    range_advance,
    range_due,
    range_measure,
)
from ephemeral.errors import ShapeError


def _series(params: RangeSensorParams, n: int, shape: tuple[int, int], dt: float, seed: int):
    """Readings of a constant true range 5 m over n instants, shape (n,) + shape."""
    rng = np.random.default_rng(seed)
    st = init_range_state(shape, params, rng)
    r = np.full(shape, 5.0)
    out = np.empty((n, *shape))
    for k in range(n):
        out[k] = range_measure(r, st, params, rng)
        st = range_advance(st, params, dt, rng, reading=out[k])
    return out


def test_white_noise_bias_and_scale_bias() -> None:
    p = RangeSensorParams(sigma=0.1, bias=0.2, scale_bias=0.05)
    st = init_range_state((2000, 8), p, np.random.default_rng(0))
    r = np.full((2000, 8), 4.0)
    e = range_measure(r, st, p, np.random.default_rng(1)) - r
    n = e.size
    assert abs(e.mean() - (0.2 + 0.05 * 4.0)) < 5 * 0.1 / math.sqrt(n)
    assert abs(e.std() / 0.1 - 1.0) < 5 / math.sqrt(2 * n)


def test_gauss_markov_is_stationary_with_exponential_correlation() -> None:
    tau, dt = 0.5, 0.05
    p = RangeSensorParams(sigma=0.1, noise="gauss-markov", tau=tau)
    e = _series(p, 400, (200, 4), dt, seed=3) - 5.0
    assert abs(e.std() / 0.1 - 1.0) < 0.03
    a, b = e[:-1].ravel(), e[1:].ravel()
    rho = np.corrcoef(a, b)[0, 1]
    assert rho == pytest.approx(math.exp(-dt / tau), abs=0.01)


def test_pink_recipe_total_std_is_about_0_11_m() -> None:
    """The authors' recipe at sigma 0.1 m, stepped once per update at 17 Hz: std 0.106 m."""
    p = RangeSensorParams(sigma=0.1, noise="pink", rate_hz=17.0)
    e = _series(p, 600, (100, 5), 1.0 / 17.0, seed=4) - 5.0
    predicted = 19.7 * 0.1 * math.sqrt(0.005 / 1.995 + 1.0 / 2500.0)
    # Strongly correlated samples (200 updates): compare with a 5 % band.
    assert e.std() == pytest.approx(predicted, rel=0.05)
    assert e.std() == pytest.approx(0.11, abs=0.01)
    # Mostly low-frequency: lag-1 correlation near (0.995 * var_iir) / var_total = 0.85.
    rho = np.corrcoef(e[:-1].ravel(), e[1:].ravel())[0, 1]
    assert rho == pytest.approx(0.995 * 0.005 / 1.995 / (0.005 / 1.995 + 1 / 2500), abs=0.03)


def test_readings_are_held_between_updates() -> None:
    p = RangeSensorParams(sigma=0.1, rate_hz=17.0)
    rng = np.random.default_rng(5)
    st = init_range_state((3, 2), p, rng)
    dt = 1.0 / 500.0
    readings, due = [], []
    for k in range(500):
        true = np.full((3, 2), 2.0 + 0.001 * k)
        due.append(range_due(st)[0])
        readings.append(range_measure(true, st, p, rng))
        st = range_advance(st, p, dt, rng, reading=readings[-1])
    arr = np.array(readings)
    changes = np.any(np.diff(arr[:, 0, :], axis=0) != 0.0, axis=-1)
    assert changes.sum() == sum(due[1:]) == 16  # 17 updates in one second, first at t = 0
    gaps = np.diff(np.flatnonzero(due))
    assert np.all(np.abs(gaps * dt - 1.0 / 17.0) <= dt)


def test_range_limits_dropouts_and_outliers() -> None:
    p = RangeSensorParams(sigma=0.0, min_range=0.25, max_range=10.0, dropout_prob=0.2,
                          outlier_prob=0.1, outlier_magnitude=0.5)  # fmt: skip
    shape = (4000, 3)
    st = init_range_state(shape, p, np.random.default_rng(0))
    r = np.tile([0.1, 5.0, 12.0], (4000, 1))
    y = range_measure(r, st, p, np.random.default_rng(1))
    assert np.all(np.isnan(y[:, 0])) and np.all(np.isnan(y[:, 2]))
    mid = y[:, 1]
    n = mid.size
    assert abs(np.isnan(mid).mean() - 0.2) < 5 * math.sqrt(0.16 / n)
    excess = mid[~np.isnan(mid)] - 5.0
    assert np.all(excess >= 0.0)  # outliers are positive, no noise otherwise
    out = excess[excess > 0]
    assert abs(out.size / excess.size - 0.1) < 5 * math.sqrt(0.09 / excess.size)
    assert abs(out.mean() - 0.5) < 5 * 0.5 / math.sqrt(out.size)


def test_nan_true_range_stays_nan() -> None:
    p = RangeSensorParams()
    st = init_range_state((1, 2), p, np.random.default_rng(0))
    y = range_measure(np.array([[np.nan, 1.0]]), st, p, np.random.default_rng(1))
    assert np.isnan(y[0, 0]) and np.isfinite(y[0, 1])


def test_measure_does_not_change_state() -> None:
    p = RangeSensorParams(noise="gauss-markov", rate_hz=10.0)
    st = init_range_state((5, 3), p, np.random.default_rng(0))
    snapshot = (st.corr.copy(), st.held.copy(), st.time_to_next.copy())
    r = np.full((5, 3), 3.0)
    a = range_measure(r, st, p, np.random.default_rng(7))
    b = range_measure(r, st, p, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(st.corr, snapshot[0])
    np.testing.assert_array_equal(st.held, snapshot[1])
    np.testing.assert_array_equal(st.time_to_next, snapshot[2])


def test_bad_range_input() -> None:
    p = RangeSensorParams()
    st = init_range_state((2, 3), p, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    with pytest.raises(ShapeError, match="true_ranges"):
        range_measure(np.ones((2, 2)), st, p, rng)
    with pytest.raises(ValueError, match="true_ranges"):
        range_measure(-np.ones((2, 3)), st, p, rng)
    with pytest.raises(ValueError, match="dt"):
        range_advance(st, p, 0.0, rng)
    with pytest.raises(ShapeError, match="reading"):
        range_advance(st, p, 0.1, rng, reading=np.ones((3, 3)))
    with pytest.raises(ShapeError):
        RangeSensorState(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(3))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sigma": -0.1}, "sigma"),
        ({"noise": "brown"}, "noise"),
        ({"tau": 0.0}, "tau"),
        ({"outlier_prob": 1.5}, "outlier_prob"),
        ({"dropout_prob": -0.1}, "dropout_prob"),
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"min_range": 2.0, "max_range": 1.0}, "max_range"),
        ({"scale_bias": -1.0}, "scale_bias"),
    ],
)
def test_range_params_are_validated(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RangeSensorParams(**kwargs)  # type: ignore[arg-type]


def test_tof_altimeter_sigma_and_noise() -> None:
    p = AltimeterParams(model="tof", max_range=4.0)
    assert float(altimeter_sigma(2.5, p)) == pytest.approx(0.005)
    assert float(altimeter_sigma(0.0, p)) == pytest.approx(0.0025 * (1 + math.exp(-7.3)))
    z = np.full(20000, 3.0)
    y = altimeter_measure(z, p, np.random.default_rng(0))
    s = 0.0025 * (1 + math.exp(2.92 * 0.5))
    assert abs((y - 3.0).std() / s - 1.0) < 5 / math.sqrt(2 * z.size)
    assert np.isnan(altimeter_measure([5.0], p, np.random.default_rng(0))[0])


def test_gaussian_altimeter() -> None:
    p = AltimeterParams(sigma=0.02, bias=0.1)
    y = altimeter_measure(np.full(20000, 1.0), p, np.random.default_rng(1)) - 1.0
    assert abs(y.mean() - 0.1) < 5 * 0.02 / math.sqrt(y.size)
    assert abs(y.std() / 0.02 - 1.0) < 5 / math.sqrt(2 * y.size)
    with pytest.raises(ValueError, match="model"):
        AltimeterParams(model="baro")
    with pytest.raises(ValueError, match="finite"):
        altimeter_measure([np.inf], p, np.random.default_rng(0))
