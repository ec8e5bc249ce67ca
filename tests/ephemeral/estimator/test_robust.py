"""Tests of the outlier-robust and span-aware M/P variants (ephemeral.estimator.robust).

The gain claims run on simulated readings over 10 seeds (analysis.studies.realdata.
robust_gains), paired: the robust variant and its base see the same readings.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from analysis.engine.config import load_scenario
from analysis.studies.realdata import robust_gains
from dynamics.uwb_data import load_flight
from ephemeral.errors import ShapeError
from ephemeral.estimator import EstimatorParams
from ephemeral.estimator.robust import (
    MedianFilteredPredictor,
    RobustParams,
    make_robust_predictor,
    push_reading,
    robust_window_fit,
    tukey_weights,
)
from ephemeral.estimator.variants import (
    WindowBuffer,
    WindowRegressionParams,
    WindowRegressionPredictor,
    init_buffer,
    make_predictor,
    push_windows,
    window_fit,
)


def test_tukey_weights_by_hand() -> None:
    z = np.array([0.0, 1.0, -2.0, 3.0, 3.5, np.nan])
    expected = [1.0, (1 - 1 / 9) ** 2, (1 - 4 / 9) ** 2, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(tukey_weights(z, 3.0), expected, atol=1e-15)


def test_robust_params_are_validated() -> None:
    for bad in ({"c": 0.0}, {"iterations": 0}, {"span_tol": 1.0}, {"iterations": 1.5}):
        with pytest.raises(ValueError):
            RobustParams(**bad)
    with pytest.raises(ValueError, match="robust predictor name must be one of"):
        make_robust_predictor("wls-huber", 1, 1, EstimatorParams())
    with pytest.raises(ValueError, match="window must be an integer >= 1"):
        MedianFilteredPredictor(make_predictor("wls", 1, 1, EstimatorParams()), window=0)


def _moves(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 3-D walk of one agent among two static points: times, displacements, true ranges."""
    rng = np.random.default_rng(seed)
    anchors = np.array([[4.0, 0.0, 1.0], [-3.0, 3.0, 0.0]])
    du = 0.12 * rng.standard_normal((n, 3))
    pos = np.cumsum(du, axis=0)
    ranges = np.linalg.norm(pos[:, None, :] - anchors[None], axis=-1)
    return 0.1 * np.arange(n), du, ranges


def test_tukey_rejects_a_gross_outlier_window() -> None:
    """Twelve windows of a known gradient with small noise, one of them 1.5 m off: the
    least-squares fit is pulled, the reweighted one lands near the gradient (and near the
    fit without that window)."""
    rng = np.random.default_rng(0)
    g = np.array([0.6, -0.8, 0.0])
    n = 12
    u = 0.4 * rng.standard_normal((n, 3))
    dd = u @ g + 0.01 * rng.standard_normal(n)
    dd_bad = dd.copy()
    dd_bad[7] += 1.5
    params = WindowRegressionParams(n_windows=n, forgetting=1.0)

    def buffer(values: np.ndarray, rows: np.ndarray) -> WindowBuffer:
        buf = init_buffer(1, 1, n)
        for k in rows:
            buf = push_windows(buf, np.array([True]), u[k][None], np.array([[values[k]]]),
                               np.array([1.0]), np.array([[2.0]]))  # fmt: skip
        return buf

    every = np.arange(n)
    plain = window_fit(buffer(dd_bad, every), params, 0.35).gradient[0, 0]
    tukey = robust_window_fit(buffer(dd_bad, every), params, RobustParams(), 0.35, 0.01).gradient[
        0, 0
    ]
    without = window_fit(buffer(dd, np.delete(every, 7)), params, 0.35).gradient[0, 0]
    assert np.linalg.norm(plain - g) > 0.1
    assert np.linalg.norm(tukey - without) < 1e-3
    assert np.linalg.norm(tukey - g) < 0.05


def test_span_fit_predicts_inside_the_span_only() -> None:
    est = EstimatorParams(t_thr=2.0)
    p = make_robust_predictor("wls-span", 1, 1, est)
    p.observe(0.0, [[5.0]], np.zeros((1, 3)))
    for i in range(4):  # moves along x only; the range shrinks by the move: gradient -x
        p.observe(0.1 * (i + 1), [[5.0 - 0.4 * (i + 1)]], [[0.4, 0.0, 0.0]])
    out = p.predict([[0.5, 0.0, 0.0], [0.5, 0.1, 0.0], [0.0, 0.0, 1.0]])[0, :, 0]
    assert out[0] == pytest.approx(-0.5, abs=1e-9)
    assert out[1] == pytest.approx(-0.5, abs=1e-9)  # 20 % outside the span: still predicted
    assert np.isnan(out[2])
    assert bool(p.ready[0])
    full = make_predictor("wls", 1, 1, est)  # the full-rank fit never becomes ready here
    full.observe(0.0, [[5.0]], np.zeros((1, 3)))
    for i in range(4):
        full.observe(0.1 * (i + 1), [[5.0 - 0.4 * (i + 1)]], [[0.4, 0.0, 0.0]])
    assert not bool(full.ready[0])


def test_push_reading_shifts_only_new_channels() -> None:
    h = np.arange(12, dtype=float).reshape(2, 2, 3)
    out = push_reading(
        h, np.array([[50.0, 60.0], [70.0, 80.0]]), np.array([[True, False], [False, True]])
    )
    np.testing.assert_array_equal(out[0, 0], [1.0, 2.0, 50.0])
    np.testing.assert_array_equal(out[0, 1], h[0, 1])
    np.testing.assert_array_equal(out[1, 1], [10.0, 11.0, 80.0])
    assert h[0, 0, 2] == 2.0  # the input is not changed


def test_median_window_one_is_the_inner_predictor() -> None:
    t, du, ranges = _moves(80, 1)
    est = EstimatorParams(t_thr=2.0)
    inner = make_predictor("wls-unit-curved", 1, 2, est, 0.05)
    wrapped = MedianFilteredPredictor(make_predictor("wls-unit-curved", 1, 2, est, 0.05), 1)
    for i in range(80):
        inner.observe(t[i], ranges[i][None], du[i][None])
        wrapped.observe(t[i], ranges[i][None], du[i][None])
    q = np.array([[0.3, -0.1, 0.2]])
    np.testing.assert_array_equal(wrapped.predict(q), inner.predict(q))
    np.testing.assert_array_equal(wrapped.predict_variance(q), inner.predict_variance(q))


def test_median_filter_counts_a_held_reading_once_and_rejects_bad_input() -> None:
    inner = WindowRegressionPredictor(1, 2, EstimatorParams(), WindowRegressionParams())
    p = MedianFilteredPredictor(inner, window=3)
    for r in ([5.0, 2.0], [5.0, 2.0], [9.0, np.nan], [5.2, 2.4]):
        p.observe(0.0, [r], np.zeros((1, 3)))
    # channel 0 saw 5.0 (held twice: once), 9.0, 5.2 -> median 5.2; channel 1 saw 2.0, 2.4
    np.testing.assert_allclose(p.filtered, [[5.2, 2.2]])
    before = (p.history.copy(), p.last_raw.copy(), inner.state.n_obs.copy())
    with pytest.raises(ShapeError):
        p.observe(1.0, [[1.0, 2.0, 3.0]], np.zeros((1, 3)))
    with pytest.raises(ValueError, match="ranges must be >= 0"):
        p.observe(1.0, [[-1.0, 2.0]], np.zeros((1, 3)))
    np.testing.assert_array_equal(p.history, before[0])
    np.testing.assert_array_equal(p.last_raw, before[1])
    np.testing.assert_array_equal(inner.state.n_obs, before[2])


@pytest.fixture(scope="module")
def gains() -> dict[str, Any]:
    pairs = (("wls-unit-curved", "wls-unit-curved-median"), ("wls", "wls-tukey"))
    return robust_gains(load_scenario("aerial-a-uwb"), load_flight().anchor_positions, 10,
                        seed=0, pairs=pairs)  # fmt: skip


@pytest.mark.slow
def test_median_variant_gains_on_heavy_tailed_readings(gains: dict[str, Any]) -> None:
    """10 seeds, paired: the median-filtered wls-unit-curved beats its base under the
    fitted uwb noise (interval above zero, every seed), by more than under white noise of
    the same std (the gain is the tail's, not plain smoothing)."""
    key = "wls-unit-curved-median-vs-wls-unit-curved"
    uwb, white = gains["uwb"]["gain"][key], gains["white"]["gain"][key]
    assert len(uwb["per_seed"]) == 10
    assert uwb["ci95"][0] > 0.0
    assert uwb["worst"] > 0.0
    paired = np.array(uwb["per_seed"]) - np.array(white["per_seed"])
    assert paired.mean() > 0.0 and uwb["mean"] > white["ci95"][1]


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="Tukey reweighting of whole windows does not gain under the fitted uwb noise: a "
    "window's range change is a slope over many readings, so a tail reading is averaged in "
    "before any window can be rejected (10 seeds, gain -0.043 [-0.060, -0.026]; "
    "papers/realdata_notes.md)",
)
def test_tukey_variant_gains_on_heavy_tailed_readings(gains: dict[str, Any]) -> None:
    assert gains["uwb"]["gain"]["wls-tukey-vs-wls"]["ci95"][0] > 0.0
