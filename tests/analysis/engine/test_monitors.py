"""Runtime monitors of the shield's assumptions: hand-solved traces, a property, a flight."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from analysis.engine.config import SimConfig, apply_overrides
from analysis.engine.loop import simulate
from analysis.engine.monitors import (
    ShieldTrace,
    TraceRecorder,
    gaussian_beyond,
    longest_bursts,
    reading_monitor,
    shield_stop_fraction,
    stop_path_monitor,
    switch_on_monitor,
    tick_monitor,
)
from ephemeral.shield import ShieldParams

_BINARY = ShieldParams(dist_thr=0.3, range_error=0.1, speed_limit=1.0, braking_distance=0.1,
                       tick=0.1, delay=0.0, max_step=0.1)  # fmt: skip


def _trace(error: np.ndarray, positions: np.ndarray | None = None,
           setpoints: np.ndarray | None = None, shield: ShieldParams | None = _BINARY,
           times: np.ndarray | None = None) -> ShieldTrace:  # fmt: skip
    """A trace of one run with the given (T, N, K) errors; drones at rest 1 m apart."""
    t, n = error.shape[:2]
    pos = np.zeros((t, n, 3)) if positions is None else positions
    if positions is None:
        pos[..., 0] = np.arange(n)
    sp = np.zeros((t, n, 3)) if setpoints is None else setpoints
    return ShieldTrace(
        times=np.asarray(np.arange(t) * 0.1 if times is None else times, dtype=np.float64),
        error=error[None],
        positions=pos[None],
        velocities=np.zeros((1, t, n, 3)),
        setpoints=sp[None],
        stopped=np.zeros((1, t, n), dtype=bool),
        dist_thr=0.3,
        shield=shield,
    )


def test_reading_monitor_hand_solved() -> None:
    # 4 ticks, 2 drones, 1 channel each; bound 0.1 m
    err = np.array([[[0.0], [0.05]],
                    [[0.2], [np.nan]],  # too long; absent
                    [[0.3], [-0.15]],  # too long; too short
                    [[0.1], [0.0]]])  # exactly at the bound: held  # fmt: skip
    m = reading_monitor(_trace(err))
    assert m["n_readings"] == 7
    assert (m["n_beyond"], m["n_too_long"], m["n_too_short"]) == (3, 2, 1)
    assert m["readings_held"] == pytest.approx(4 / 7)
    assert m["ticks_held"] == pytest.approx(2 / 4)  # ticks 1 and 2 had a violation
    assert m["longest_burst"] == 2  # drone 0's link on ticks 1-2
    assert m["links_violated"] == 2


def test_reading_monitor_refuses_a_missing_or_negative_bound() -> None:
    err = np.zeros((2, 2, 1))
    with pytest.raises(ValueError, match="needs range_error"):
        reading_monitor(_trace(err, shield=None))
    with pytest.raises(ValueError, match=">= 0"):
        reading_monitor(_trace(err), range_error=-0.1)


@settings(max_examples=60, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 3), st.integers(1, 40), st.integers(1, 3))))
def test_longest_bursts_matches_a_string_count(v: np.ndarray) -> None:
    # independent count: the longest block of '1' in the link's history written as a string
    got = longest_bursts(v)
    for r in range(v.shape[0]):
        for j in range(v.shape[2]):
            text = "".join("1" if x else "0" for x in v[r, :, j])
            want = max((len(b) for b in text.split("0")), default=0)
            assert got[r, j] == want


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 20), st.integers(2, 4), st.integers(1, 3)),
              elements=st.floats(-1.0, 1.0)),
       st.floats(0.0, 0.9))  # fmt: skip
def test_reading_counts_partition_the_readings(err: np.ndarray, bound: float) -> None:
    m = reading_monitor(_trace(err), range_error=bound)
    assert m["n_too_long"] + m["n_too_short"] == m["n_beyond"]
    assert m["n_too_long"] == int(np.sum(err > bound))
    assert m["n_too_short"] == int(np.sum(err < -bound))
    assert m["readings_held"] == pytest.approx(1 - m["n_beyond"] / err.size)
    assert (m["longest_burst"] == 0) == (m["n_beyond"] == 0)
    assert m["longest_burst"] <= err.shape[0]


def test_gaussian_beyond_is_the_two_sided_tail() -> None:
    # 2 (1 - Phi(3)) = 0.0026998 (tables); the 134 of 49,680 at 3 sigma
    assert gaussian_beyond(1_000_000, 0.1, 0.3) == pytest.approx(2699.8, rel=1e-4)
    assert gaussian_beyond(49_680, 0.2, 0.6) == pytest.approx(134.1, abs=0.05)
    assert gaussian_beyond(10, 0.0, 0.0) == 0.0


def test_stop_path_monitor_hand_solved() -> None:
    # binary stop length 1.0 (0.1 + 0) + 0.1 = 0.2 m; one drone goes at tick 0, then flies
    # 0.1 m per tick while stopped: path 0.1, 0.2, 0.3 at ticks 1-3 -> one violation (0.1 m)
    t = 4
    pos = np.zeros((t, 2, 3))
    pos[:, 1, 0] = 1.0
    pos[:, 0, 0] = [0.0, 0.1, 0.2, 0.3]
    sp = np.zeros((t, 2, 3))
    sp[0, 0, 0] = 0.1
    m = stop_path_monitor(_trace(np.zeros((t, 2, 1)), positions=pos, setpoints=sp))
    assert m is not None
    assert m["n_violations"] == 1
    assert m["worst_excess"] == pytest.approx(0.1)
    assert m["held"] == pytest.approx(6 / 7)  # 7 still agent-ticks, one beyond


def test_stop_path_monitor_graded_classes() -> None:
    # caps 0.1 < 0.2, stop lengths 0.15 < 0.3, memory 1: a class-1 go then 0.2 m of drift
    # violates, a class-2 go then the same drift does not
    sh = ShieldParams(dist_thr=0.3, range_error=0.0, caps=(0.1, 0.2), stop_lengths=(0.15, 0.3),
                      memory=1, tick=0.1)  # fmt: skip
    for cap, want in ((0.05, 1), (0.15, 0)):
        pos = np.zeros((3, 1, 3))
        pos[:, 0, 0] = [0.0, 0.1, 0.2]
        sp = np.zeros((3, 1, 3))
        sp[0, 0, 0] = cap
        m = stop_path_monitor(_trace(np.zeros((3, 1, 0)), positions=pos, setpoints=sp,
                                     shield=sh))  # fmt: skip
        assert m is not None and m["n_violations"] == want


def test_switch_on_and_tick_monitors() -> None:
    err = np.zeros((3, 2, 1))
    assert switch_on_monitor(_trace(err))["held"]
    close = np.zeros((3, 2, 3))
    close[:, 1, 0] = 0.2  # closer than dist_thr 0.3 m
    assert not switch_on_monitor(_trace(err, positions=close))["held"]
    m = tick_monitor(_trace(err, times=np.array([0.0, 0.1, 0.25])))
    assert m is not None and m["held"] == pytest.approx(0.5)


def test_flight_monitors_against_independent_counts() -> None:
    n = 9  # 1.5 m apart: with 0.6 m of range error the shield stops most agent-ticks
    cfg = apply_overrides(SimConfig(), {"flock.n_drones": n, "timing.duration": 3.0,
                                        "timing.hover_time": 0.5, "range.sigma": 0.2})
    counted: list[np.ndarray] = []
    sizes: list[int] = []

    def count(ctx, ls, reading, decision) -> None:  # type: ignore[no-untyped-def]
        counted.append(np.asarray(decision.stopped).copy())
        pos = ls.quad.pos[0]
        for i in range(n):  # the readings' errors, drone by drone (the loop's channel order)
            others = [j for j in range(n) if j != i]
            truth = np.linalg.norm(pos[others] - pos[i], axis=-1)
            err = reading.ranges[i, : n - 1] - truth
            sizes.append(int(np.sum(np.abs(err[np.isfinite(err)]) > 0.6)))

    rec = TraceRecorder()

    def both(*args) -> None:  # type: ignore[no-untyped-def]
        rec(*args)
        count(*args)

    run = simulate(cfg, seeds=[3], observer=both)
    trace = rec.trace()
    stopped = np.stack(counted)
    assert shield_stop_fraction(trace) == pytest.approx(stopped.sum() / stopped.size)
    assert reading_monitor(trace)["n_beyond"] == sum(sizes)
    assert trace.shield is not None and math.isclose(trace.shield.range_error, 0.6)
    # a stopped agent commands the zero displacement: its logged set-point is zero
    after = run.times >= 0.0
    logged = run.setpoints[0][after][1:]
    assert np.all(logged[trace.stopped[0]] == 0.0)
    zero = np.all(logged == 0.0, axis=-1)  # the logger's count: stopped or a zero choice
    assert shield_stop_fraction(trace) <= zero.mean()
    assert trace.stopped[0].mean() > 0.3
    assert sum(sizes) > 0  # the counts are not vacuous
    # the observer does not change the flight
    again = simulate(cfg, seeds=[3])
    assert np.array_equal(run.positions, again.positions)
