"""The range-only shield: its rule, its wiring into the agent, and its guarantee.

The guarantee is checked against an adversarial kinematic flock that obeys the shield's
assumptions and nothing more: readings within ``range_error`` of the truth (or missing), and
each drone flying, from every tick at which it was free, at most ``stop_length`` of path at no
more than ``speed_limit``, straight at its nearest neighbour (the worst direction for that
pair) whatever its set-point says.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from ephemeral.agent import (
    AgentObservation,
    AgentPolicy,
    ShieldParams,
    agent_step,
    init_agent_state,
    shield_free,
    shield_setpoint,
)
from ephemeral.decision import ChannelLayout
from ephemeral.errors import ShapeError


def _pairwise(p: np.ndarray) -> np.ndarray:
    return np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)


def _min_over_tick(p0: np.ndarray, p1: np.ndarray) -> float:
    """Smallest pair distance while every drone moves on a straight segment p0 -> p1."""
    d0 = p0[:, None, :] - p0[None, :, :]
    dv = (p1 - p0)[:, None, :] - (p1 - p0)[None, :, :]
    vv = np.einsum("ijk,ijk->ij", dv, dv)
    s = np.clip(-np.einsum("ijk,ijk->ij", d0, dv) / np.where(vv > 0, vv, 1.0), 0.0, 1.0)
    d = np.linalg.norm(d0 + s[..., None] * dv, axis=-1)
    n = len(p0)
    return float(d[~np.eye(n, dtype=bool)].min())


def _adversarial_flight(
    p: np.ndarray, params: ShieldParams, rng: np.random.Generator, ticks: int,
    read_error: float, dropout: float, signs: tuple[float, ...] = (-1.0, 1.0, 0.5),
) -> float:  # fmt: skip
    """Smallest separation over ``ticks`` of the worst-case flock.

    Each reading errs by ``read_error`` times a sign drawn from ``signs``.
    """
    n = len(p)
    others = np.array([[j for j in range(n) if j != i] for i in range(n)])
    budget = np.zeros(n)  # path each drone may still fly (A2); at rest at the start (A3)
    step_max = params.speed_limit * params.tick
    worst = float(_pairwise(p)[~np.eye(n, dtype=bool)].min())
    for _ in range(ticks):
        true_r = _pairwise(p)[np.arange(n)[:, None], others]
        sign = rng.choice(np.asarray(signs), size=true_r.shape)
        meas = true_r + read_error * sign
        meas[rng.random(true_r.shape) < dropout] = np.nan
        _, stopped = shield_setpoint(meas, rng.normal(size=(n, 3)), params)
        budget = np.where(stopped, budget, params.stop_length)
        dist = _pairwise(p) + np.diag(np.full(n, np.inf))
        nearest = p[np.argmin(dist, axis=1)]
        towards = nearest - p
        towards /= np.maximum(np.linalg.norm(towards, axis=1, keepdims=True), 1e-12)
        step = np.minimum(step_max, budget)
        p_new = p + step[:, None] * towards
        budget = budget - step
        worst = min(worst, _min_over_tick(p, p_new))
        p = p_new
    return worst


@st.composite
def _scene(draw: st.DrawFn) -> tuple[np.ndarray, ShieldParams, int]:
    n = draw(st.integers(2, 7))
    params = ShieldParams(
        dist_thr=draw(st.floats(0.1, 0.5)),
        range_error=draw(st.floats(0.0, 0.1)),
        speed_limit=draw(st.floats(0.1, 2.0)),
        braking_distance=draw(st.floats(0.0, 0.4)),
        tick=draw(st.floats(0.02, 0.2)),
        delay=draw(st.floats(0.0, 0.1)),
    )
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    # spawns from touching dist_thr to a few free ranges: close pairs and blind starts
    scale = draw(st.floats(0.3, 3.0)) * params.free_range
    p = rng.uniform(-scale, scale, size=(n, 3))
    d_min = float(_pairwise(p)[~np.eye(n, dtype=bool)].min())
    assume(d_min > 1e-3 * scale)
    if d_min < params.dist_thr:  # spread the spawn until its closest pair is at dist_thr
        p = p * (params.dist_thr / d_min)
    return p, params, seed


@given(_scene(), st.floats(0.0, 0.3))
def test_worst_case_flock_never_closer_than_dist_thr(
    scene: tuple[np.ndarray, ShieldParams, int], dropout: float
) -> None:
    """Readings within the bound, any dropouts, every drone at its worst: separation holds."""
    p, params, seed = scene
    worst = _adversarial_flight(
        p, params, np.random.default_rng(seed), 60, params.range_error, dropout
    )
    assert worst >= params.dist_thr - 1e-9 * params.free_range


def test_readings_beyond_the_bound_break_the_guarantee() -> None:
    """Two drones whose readings overstate the range by more than range_error collide."""
    params = ShieldParams(dist_thr=0.28, range_error=0.02, speed_limit=1.0,
                          braking_distance=0.3, tick=0.05, delay=0.0)  # fmt: skip
    r0 = params.free_range - 0.06  # not free under the bound, free if read 0.06 m long
    p = np.array([[0.0, 0.0, 0.0], [r0, 0.0, 0.0]])
    rng = np.random.default_rng(0)
    held = _adversarial_flight(p, params, rng, 40, params.range_error, 0.0, (1.0,))
    assert held >= params.dist_thr
    broken = _adversarial_flight(p, params, np.random.default_rng(0), 40, 0.07, 0.0, (1.0,))
    assert broken < params.dist_thr - 0.03


def test_a_longer_stop_than_assumed_breaks_the_guarantee() -> None:
    """Drones that fly 0.1 m more after a decision than stop_length can collide (A2 matters)."""
    assumed = ShieldParams(range_error=0.0, speed_limit=1.0, braking_distance=0.2, tick=0.05)
    actual = ShieldParams(range_error=0.0, speed_limit=1.0, braking_distance=0.3, tick=0.05)
    p = np.array([[0.0, 0.0, 0.0], [assumed.free_range, 0.0, 0.0]])
    # the flight uses the actual stop length for motion and the assumed one for the rule
    n_ticks, budget = 40, np.zeros(2)
    worst = np.inf
    for _ in range(n_ticks):
        meas = np.array([[p[1, 0] - p[0, 0]], [p[1, 0] - p[0, 0]]])
        _, stopped = shield_setpoint(meas, np.zeros((2, 3)), assumed)
        budget = np.where(stopped, budget, actual.stop_length)
        step = np.minimum(actual.speed_limit * actual.tick, budget)
        p = p + np.array([[1.0, 0, 0], [-1.0, 0, 0]]) * step[:, None]
        budget -= step
        worst = min(worst, p[1, 0] - p[0, 0])
    assert worst < assumed.dist_thr - 0.15


def test_free_only_with_every_range_present_and_far() -> None:
    p = ShieldParams(dist_thr=0.3, range_error=0.05, speed_limit=0.5, braking_distance=0.1,
                     tick=0.1, delay=0.1)  # fmt: skip
    # stop_length = 0.5 * 0.2 + 0.1 = 0.2; free_range = 0.3 + 0.05 + 0.4 = 0.75
    r = np.array([[0.76, 2.0], [0.74, 2.0], [np.nan, 2.0], [2.0, 2.0]])
    assert shield_free(r, p).tolist() == [True, False, False, True]
    assert shield_free(np.zeros((3, 0)), p).tolist() == [True, True, True]


def test_setpoint_is_capped_or_stopped_and_otherwise_untouched() -> None:
    p = ShieldParams(range_error=0.0, speed_limit=1.0, braking_distance=0.0, tick=0.1,
                     max_step=0.2)  # fmt: skip
    q = np.array([[0.3, 0.4, 0.0], [0.1, 0.0, 0.0], [0.3, 0.4, 0.0], [0.0, 0.0, 0.0]])
    r = np.array([[5.0], [5.0], [0.1], [5.0]])
    out, stopped = shield_setpoint(r, q, p)
    np.testing.assert_allclose(out[0], [0.12, 0.16, 0.0])
    np.testing.assert_array_equal(out[1], q[1])
    np.testing.assert_array_equal(out[2], 0.0)
    np.testing.assert_array_equal(out[3], 0.0)
    assert stopped.tolist() == [False, False, True, False]
    no_cap = ShieldParams(range_error=0.0, speed_limit=1.0, braking_distance=0.0, tick=0.1,
                          max_step=None)  # fmt: skip
    np.testing.assert_array_equal(shield_setpoint(r, q, no_cap)[0][0], q[0])


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("dist_thr", 0.0, "dist_thr"),
        ("range_error", -0.1, "range_error"),
        ("speed_limit", float("inf"), "speed_limit"),
        ("braking_distance", float("nan"), "braking_distance"),
        ("tick", 0.0, "tick"),
        ("delay", -1.0, "delay"),
        ("max_step", 0.0, "max_step"),
    ],
)
def test_params_are_validated(field: str, value: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ShieldParams(**{field: value})  # type: ignore[arg-type]


def test_shapes_are_checked() -> None:
    p = ShieldParams()
    with pytest.raises(ShapeError, match=r"\(B, H\)"):
        shield_free(np.zeros(3), p)
    with pytest.raises(ShapeError, match=r"\(2, 3\)"):
        shield_setpoint(np.ones((2, 1)), np.zeros((3, 3)), p)


def test_agent_step_stops_the_agent_a_neighbour_may_reach() -> None:
    """Blind agents (no basis yet): the close one is stopped, the far one explores."""
    shield = ShieldParams(range_error=0.05, speed_limit=1.0, braking_distance=0.3, tick=0.06,
                          max_step=None)  # fmt: skip
    policy = AgentPolicy(layout=ChannelLayout(1), shield=shield)
    ranges = [[0.5, 4.0], [3.0, 4.0]]  # (neighbour, target), m
    obs = AgentObservation.build(0.0, ranges, np.zeros((2, 3)))
    dec, _ = agent_step(init_agent_state(2, 2), obs, policy, np.random.default_rng(3))
    assert dec.explored.tolist() == [True, True]
    assert dec.stopped is not None and dec.stopped.tolist() == [True, False]
    np.testing.assert_array_equal(dec.setpoint[0], 0.0)
    assert np.linalg.norm(dec.setpoint[1]) > 0.0
    plain, _ = agent_step(
        init_agent_state(2, 2), obs, AgentPolicy(layout=ChannelLayout(1)),
        np.random.default_rng(3),
    )  # fmt: skip
    assert plain.stopped is None
    np.testing.assert_array_equal(plain.setpoint[1], dec.setpoint[1])


def test_policy_rejects_a_shield_of_the_wrong_type() -> None:
    with pytest.raises(TypeError, match="ShieldParams"):
        AgentPolicy(shield=0.5)  # type: ignore[arg-type]
