"""The fitted ``"uwb"`` range noise of dynamics.sensors against its model in
dynamics.range_noise (the same mixture with a per-channel bias), by sampling."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.engine.config import load_scenario
from analysis.studies.realdata_flock import arms
from dynamics.range_noise import noise_cdf, tail_probability
from dynamics.sensors import (
    UWB_FIT,
    RangeSensorParams,
    init_range_state,
    range_advance,
    range_measure,
)


def _errors(n: int, channels: int, seed: int) -> np.ndarray:
    p = RangeSensorParams(noise="uwb")
    rng = np.random.default_rng(seed)
    st = init_range_state((1, channels), p, rng)
    r = np.full((1, channels), 5.0)
    out = np.empty((n, channels))
    for k in range(n):
        out[k] = range_measure(r, st, p, rng)[0] - 5.0
        st = range_advance(st, p, 0.05, rng, reading=out[k][None] + 5.0)
    return out


def test_uwb_readings_follow_the_fitted_model() -> None:
    e = _errors(400, 200, 0)  # 200 channels: 200 link biases
    xs = np.array([-0.1, 0.0, 0.1, 0.3, 0.6])
    model = np.asarray(noise_cdf("mixture-link-bias", UWB_FIT, xs))
    seen = np.array([np.mean(e <= x) for x in xs])
    # readings of a channel share its bias: about 200 independent biases, so a wide band
    assert np.all(np.abs(seen - model) < 0.02), (seen, model)
    assert float(tail_probability("mixture-link-bias", UWB_FIT, 0.3)) == pytest.approx(
        np.mean(e > 0.3), abs=0.01
    )
    # the bias is constant per channel: the channel means spread by about link_bias_std
    assert np.std(e.mean(axis=0)) == pytest.approx(
        np.sqrt(UWB_FIT["link_bias_std"] ** 2 + np.var(e - e.mean(axis=0)) / 400), rel=0.25
    )


def test_uwb_std_and_scale() -> None:
    p = RangeSensorParams(noise="uwb")
    assert p.noise_scale == UWB_FIT["core_std"]
    e = _errors(200, 200, 1)
    assert p.noise_std == pytest.approx(float(np.std(e)), rel=0.05)
    with pytest.raises(ValueError, match="uwb_tail_prob"):
        RangeSensorParams(noise="uwb", uwb_tail_prob=1.5)


def test_white_twin_has_the_same_std_and_shield_bound() -> None:
    cfg = load_scenario("aerial-a-uwb")
    two = arms(cfg)
    assert two["uwb"].range.noise == "uwb" and two["white"].range.noise == "white"
    assert two["white"].range.sigma == pytest.approx(cfg.range.noise_std)
    bound = 3.0 * UWB_FIT["core_std"]
    assert two["uwb"].shield.range_error == pytest.approx(bound)
    assert two["white"].shield.range_error == pytest.approx(bound)
