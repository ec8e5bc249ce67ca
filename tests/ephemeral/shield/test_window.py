"""The shield's window of readings (ephemeral.shield.tick.window_readings) and its records."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ephemeral.errors import ShapeError
from ephemeral.shield import ShieldParams
from ephemeral.shield.state import forget_shield_channels, init_shield_state
from ephemeral.shield.tick import check_shield_state, window_readings


def test_the_window_is_the_mean_of_the_last_readings_by_a_plain_loop() -> None:
    rng = np.random.default_rng(0)
    b, h, k, w = 3, 4, 5, 4
    past = np.full((b, w - 1, k), np.nan)
    history: list[np.ndarray] = []
    for tick in range(9):
        r = rng.uniform(0.5, 3.0, size=(b, h))
        if tick == 6:
            r[1, 2] = np.nan  # a missing reading
        got, past = window_readings(r, past, w)
        history.append(r)
        assert past is not None
        for i in range(b):
            for c in range(h):
                last = [x[i, c] for x in history[-w:]]
                want = float(np.mean(last)) if len(last) == w else np.nan
                if np.isnan(want) or any(np.isnan(last)):
                    assert np.isnan(got[i, c])
                else:
                    assert got[i, c] == pytest.approx(want)
        assert np.isnan(past[:, :, h:]).all()  # the other channels' records untouched
    one, kept = window_readings(history[-1], None, 1)
    assert one is history[-1] and kept is None


def test_the_records_are_sized_and_checked_for_the_window() -> None:
    p = ShieldParams(range_error=0.3, window=4, relative_speed=1.0, tick=0.05)
    s = init_shield_state(2, 3, p)
    assert s.window is not None and s.window.shape == (2, 3, 3) and np.isnan(s.window).all()
    check_shield_state(p, s, 2, 3, 3, 4)
    with pytest.raises(ShapeError, match="window record"):
        check_shield_state(p, init_shield_state(2, 3, ShieldParams()), 2, 3, 3, 4)
    filled = replace(s, window=np.ones((2, 3, 3)))
    s2 = forget_shield_channels(filled, np.array([[True, False, False], [False] * 3]))
    assert s2.window is not None
    assert np.isnan(s2.window[0, :, 0]).all() and (s2.window[1] == 1.0).all()


def test_the_bound_must_cover_the_window_motion() -> None:
    # 1.0 m/s x 0.05 s x (4 - 1) / 2 = 0.075 m
    p = ShieldParams(range_error=0.07, window=4, relative_speed=1.0, tick=0.05)
    assert p.window_motion == pytest.approx(0.075)
    with pytest.raises(ValueError, match="cover the motion"):
        p.check_window()
    ShieldParams(range_error=0.08, window=4, relative_speed=1.0, tick=0.05).check_window()
    for bad in ({"window": 0}, {"window": 2.5}, {"relative_speed": -1.0}):
        with pytest.raises(ValueError):
            ShieldParams(**bad)  # type: ignore[arg-type]
