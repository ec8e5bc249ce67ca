"""The range-only shield: its rule, its wiring into the agent, and its guarantee.

The guarantee is checked against an adversarial kinematic flock that obeys the shield's
assumptions and nothing more: readings within ``range_error`` of the truth (or missing), and
each drone flying, from every tick at which it was free, at most ``stop_length`` of path at no
more than ``speed_limit``, straight at its nearest neighbour (the worst direction for that
pair) whatever its set-point says. The graded rule gets the same flock with A2g: from every
tick at which it went, a drone flies at most the stop length of its own class then, the class
recomputed from the lengths of its commanded set-points. The flock is the one of
``worst_case.py``, shared with the inferred rule's and the escape's tests.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from worst_case import Adversary, Binary, Graded, fly, pairwise

from ephemeral.agent import (
    AgentObservation,
    AgentPolicy,
    ShieldParams,
    agent_step,
    init_agent_state,
)
from ephemeral.decision import ChannelLayout
from ephemeral.errors import ShapeError
from ephemeral.shield import shield_free, shield_graded, shield_setpoint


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
    d_min = float(pairwise(p)[~np.eye(n, dtype=bool)].min())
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
    adv = Adversary(dropout=dropout)
    worst = fly(p, Binary(params), np.random.default_rng(seed), 60, params.range_error, adv).worst
    assert worst >= params.dist_thr - 1e-9 * params.free_range


def test_readings_beyond_the_bound_break_the_guarantee() -> None:
    """Two drones whose readings overstate the range by more than range_error collide."""
    params = ShieldParams(dist_thr=0.28, range_error=0.02, speed_limit=1.0,
                          braking_distance=0.3, tick=0.05, delay=0.0)  # fmt: skip
    r0 = params.free_range - 0.06  # not free under the bound, free if read 0.06 m long
    p = np.array([[0.0, 0.0, 0.0], [r0, 0.0, 0.0]])
    rng = np.random.default_rng(0)
    long = Adversary(signs=(1.0,))  # every reading overstates the range
    held = fly(p, Binary(params), rng, 40, params.range_error, long).worst
    assert held >= params.dist_thr
    broken = fly(p, Binary(params), np.random.default_rng(0), 40, 0.07, long).worst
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


# --- the graded rule -------------------------------------------------------------------------


@st.composite
def _graded_scene(draw: st.DrawFn) -> tuple[np.ndarray, ShieldParams, int, float]:
    n = draw(st.integers(2, 7))
    n_cls = draw(st.integers(1, 4))
    caps = np.cumsum(draw(st.lists(st.floats(0.01, 0.2), min_size=n_cls, max_size=n_cls)))
    ell = np.cumsum(draw(st.lists(st.floats(0.005, 0.3), min_size=n_cls, max_size=n_cls)))
    params = ShieldParams(
        dist_thr=draw(st.floats(0.1, 0.5)), range_error=draw(st.floats(0.0, 0.1)),
        caps=tuple(float(c) for c in caps), stop_lengths=tuple(float(x) for x in ell),
        memory=draw(st.integers(1, 6)),
    )  # fmt: skip
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    scale = draw(st.floats(0.3, 3.0)) * float(params.free_ranges[-1])
    p = rng.uniform(-scale, scale, size=(n, 3))
    d_min = float(pairwise(p)[~np.eye(n, dtype=bool)].min())
    assume(d_min > 1e-3 * scale)
    if d_min < params.dist_thr:
        p = p * (params.dist_thr / d_min)
    return p, params, seed, draw(st.floats(0.1, 1.0))


@given(_graded_scene(), st.floats(0.0, 0.3))
def test_graded_worst_case_flock_never_closer_than_dist_thr(
    scene: tuple[np.ndarray, ShieldParams, int, float], dropout: float
) -> None:
    """Readings within the bound, any dropouts, every drone at its worst (A2g): separation
    holds, for any classes and memory."""
    p, params, seed, frac = scene
    adv = Adversary(dropout=dropout, step_frac=frac)
    worst = fly(p, Graded(params), np.random.default_rng(seed), 60, params.range_error, adv).worst
    assert worst >= params.dist_thr - 1e-9 * float(params.free_ranges[-1])


_TWO = ShieldParams(dist_thr=0.28, range_error=0.02, caps=(0.05, 0.2), stop_lengths=(0.1, 0.3),
                    memory=3)  # fmt: skip


def test_graded_readings_beyond_the_bound_break_the_guarantee() -> None:
    """Two drones whose readings overstate the range by more than range_error collide."""
    r0 = float(_TWO.free_ranges[-1]) - 0.06  # the top class only if read 0.06 m long
    p = np.array([[0.0, 0.0, 0.0], [r0, 0.0, 0.0]])
    long = Adversary(signs=(1.0,), shortest=0.2)
    held = fly(p, Graded(_TWO), np.random.default_rng(0), 40, 0.02, long).worst
    assert held >= _TWO.dist_thr
    broken = fly(p, Graded(_TWO), np.random.default_rng(0), 40, 0.07, long).worst
    assert broken < _TWO.dist_thr - 0.03


def test_graded_stop_longer_than_assumed_breaks_the_guarantee() -> None:
    """Drones that fly 0.1 m more after a go than their class's stop length collide (A2g)."""
    p = np.array([[0.0, 0.0, 0.0], [float(_TWO.free_ranges[-1]) + 1e-6, 0.0, 0.0]])
    adv = Adversary(signs=(1.0,), shortest=0.2)
    held = fly(p, Graded(_TWO), np.random.default_rng(1), 40, 0.0, adv).worst
    assert held >= _TWO.dist_thr
    over = Adversary(signs=(1.0,), shortest=0.2, extra=0.1)  # 0.1 m beyond the stop length
    broken = fly(p, Graded(_TWO), np.random.default_rng(1), 40, 0.0, over).worst
    assert broken < _TWO.dist_thr - 0.05


def test_graded_with_one_class_is_the_binary_rule() -> None:
    binary = ShieldParams(dist_thr=0.3, range_error=0.05, speed_limit=0.5, braking_distance=0.1,
                          tick=0.1, delay=0.1, max_step=0.2)  # fmt: skip
    one = ShieldParams(dist_thr=0.3, range_error=0.05, caps=(0.2,),
                       stop_lengths=(binary.stop_length,))  # fmt: skip
    rng = np.random.default_rng(5)
    r = rng.uniform(0.2, 1.5, size=(200, 4))
    r[rng.random(r.shape) < 0.05] = np.nan
    q = rng.normal(scale=0.2, size=(200, 3))
    q_bin, stop_bin = shield_setpoint(r, q, binary)
    q_one, stop_one, rec = shield_graded(r, q, np.zeros((200, 0), np.intp), one)
    np.testing.assert_array_equal(q_one, q_bin)
    np.testing.assert_array_equal(stop_one, stop_bin)
    assert rec.shape == (200, 0)
    assert 0 < stop_bin.sum() < 200


def test_graded_picks_the_largest_affordable_cap() -> None:
    # free ranges: 0.28 + 0.02 + (0.1, 0.3) + 0.3 = (0.7, 0.9) m
    assert _TWO.free_ranges.tolist() == pytest.approx([0.7, 0.9])
    r = np.array([[0.95, 2.0], [0.8, 2.0], [0.8, np.nan], [0.69, 2.0], [0.95, 2.0]])
    q = np.array([[0.3, 0.4, 0.0]] * 4 + [[0.03, 0.0, 0.0]])
    out, stopped, rec = shield_graded(r, q, np.zeros((5, 2), np.intp), _TWO)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), [0.2, 0.05, 0.0, 0.0, 0.03])
    np.testing.assert_allclose(out[0], [0.12, 0.16, 0.0])  # direction kept
    assert stopped.tolist() == [False, False, True, True, False]
    assert rec.tolist() == [[0, 2], [0, 1], [0, 0], [0, 0], [0, 1]]


def test_graded_record_holds_the_high_class_for_memory_ticks() -> None:
    """After one move of class 2 an agent that can afford only class 1 stays stopped until
    the move leaves its last ``memory`` ticks (3), then crawls."""
    far, near, q = np.array([[2.0]]), np.array([[0.8]]), np.full((1, 3), 0.2)
    rec = np.zeros((1, 2), np.intp)
    out, stopped, rec = shield_graded(far, q, rec, _TWO)
    assert not stopped[0] and np.linalg.norm(out) == pytest.approx(0.2)
    went = []
    for _ in range(3):
        out, stopped, rec = shield_graded(near, q, rec, _TWO)
        went.append(float(np.linalg.norm(out)))
    assert went == pytest.approx([0.0, 0.0, 0.05])


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"caps": (0.1,)}, "together"),
        ({"caps": (0.1, 0.2), "stop_lengths": (0.1,)}, "one length"),
        ({"caps": (0.2, 0.1), "stop_lengths": (0.1, 0.2)}, "strictly increasing"),
        ({"caps": (0.1, 0.2), "stop_lengths": (0.2, 0.2)}, "strictly increasing"),
        ({"caps": (0.0,), "stop_lengths": (0.2,)}, "cap"),
        ({"caps": (0.1,), "stop_lengths": (float("nan"),)}, "stop length"),
        ({"memory": 0}, "memory"),
        ({"caps": (), "stop_lengths": ()}, "non-empty"),
    ],
)
def test_graded_params_are_validated(over: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ShieldParams(**over)  # type: ignore[arg-type]


def test_graded_inputs_are_checked() -> None:
    with pytest.raises(ValueError, match="caps and stop_lengths"):
        shield_graded(np.ones((2, 1)), np.zeros((2, 3)), np.zeros((2, 0), np.intp),
                      ShieldParams())  # fmt: skip
    with pytest.raises(ShapeError, match=r"\(2, 2\)"):
        shield_graded(np.ones((2, 1)), np.zeros((2, 3)), np.zeros((2, 1), np.intp), _TWO)
    with pytest.raises(ValueError, match=r"0 \.\. 2"):
        shield_graded(np.ones((2, 1)), np.zeros((2, 3)), np.full((2, 2), 3, np.intp), _TWO)
    with pytest.raises(ValueError, match="graded"):
        _ = ShieldParams().free_ranges


def test_agent_step_keeps_the_graded_record_in_the_state() -> None:
    policy = AgentPolicy(layout=ChannelLayout(1), shield=_TWO)
    obs = AgentObservation.build(0.0, [[0.8, 4.0], [3.0, 4.0]], np.zeros((2, 3)))
    state = init_agent_state(2, 2, policy=policy)
    assert state.shield.recent.shape == (2, 2)
    dec, new = agent_step(state, obs, policy, np.random.default_rng(3))
    lengths = np.linalg.norm(dec.setpoint, axis=1)
    assert 0.0 < lengths[0] <= 0.05 and 0.0 < lengths[1] <= 0.2  # explorers, capped
    assert new.shield.recent[:, -1].tolist() == [1, 1 if lengths[1] <= 0.05 else 2]
    with pytest.raises(ShapeError, match="shield record"):
        agent_step(init_agent_state(2, 2), obs, policy, np.random.default_rng(3))
    np.testing.assert_array_equal(state.shield.recent, 0)  # the input state is untouched


def test_reset_on_stop_must_be_a_bool_and_changes_no_rule() -> None:
    with pytest.raises(TypeError, match="reset_on_stop must be a bool"):
        ShieldParams(reset_on_stop=1)  # type: ignore[arg-type]
    # the flag is for the loop that feeds the controller: the shield's decisions are the same
    rng = np.random.default_rng(3)
    ranges, q = rng.uniform(0.3, 1.2, (50, 4)), rng.uniform(-0.2, 0.2, (50, 3))
    rec = rng.integers(0, 3, (50, 9))
    kw = {"range_error": 0.0, "caps": (0.05, 0.12), "stop_lengths": (0.06, 0.11), "memory": 10}
    plain = shield_graded(ranges, q, rec, ShieldParams(**kw))  # type: ignore[arg-type]
    reset = shield_graded(ranges, q, rec, ShieldParams(**kw, reset_on_stop=True))  # type: ignore[arg-type]
    assert all(np.array_equal(a, b) for a, b in zip(plain, reset, strict=True))
    assert plain[1].any() and not plain[1].all()  # some agents stop, some go


def test_brake_on_stop_must_be_a_bool_and_changes_no_rule() -> None:
    with pytest.raises(TypeError, match="brake_on_stop must be a bool"):
        ShieldParams(brake_on_stop=1)  # type: ignore[arg-type]
    # the flag is for the loop that feeds the controller: the shield's decisions are the same
    rng = np.random.default_rng(4)
    ranges, q = rng.uniform(0.3, 1.2, (50, 4)), rng.uniform(-0.3, 0.3, (50, 3))
    kw = {"range_error": 0.0, "speed_limit": 0.6, "braking_distance": 0.2, "max_step": 0.2}
    plain = shield_setpoint(ranges, q, ShieldParams(**kw))  # type: ignore[arg-type]
    brake = shield_setpoint(ranges, q, ShieldParams(**kw, brake_on_stop=True))  # type: ignore[arg-type]
    assert all(np.array_equal(a, b) for a, b in zip(plain, brake, strict=True))
    assert plain[1].any() and not plain[1].all()  # some agents stop, some go
