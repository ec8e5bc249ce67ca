"""range_advance builds its state without the constructor's validation: the state it returns
must be one the validating constructor accepts, unchanged, for every noise model and clock."""

from __future__ import annotations

import numpy as np
import pytest

from dynamics.sensors import RangeSensorParams, RangeSensorState, init_range_state, range_advance


@pytest.mark.parametrize("noise", ["white", "gauss-markov", "pink"])
@pytest.mark.parametrize("rate_hz", [None, 10.0])
@pytest.mark.parametrize("pink_step_hz", [None, 500.0])
def test_advanced_state_passes_the_validating_constructor(noise, rate_hz, pink_step_hz) -> None:
    p = RangeSensorParams(sigma=0.1, noise=noise, rate_hz=rate_hz, pink_step_hz=pink_step_hz)
    st = init_range_state((2, 3, 4), p, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for i in range(5):
        reading = np.where(np.arange(4) == i % 4, np.nan, 2.0 + 0.1 * i) * np.ones((2, 3, 4))
        st = range_advance(st, p, 0.05, rng, reading=reading)
        checked = RangeSensorState(st.corr, st.held, st.time_to_next)
        for name in ("corr", "held", "time_to_next"):
            got = getattr(st, name)
            assert got.dtype == np.float64
            np.testing.assert_array_equal(got, getattr(checked, name))
    assert st.corr.shape == st.held.shape == (2, 3, 4) and st.time_to_next.shape == (2, 3)
