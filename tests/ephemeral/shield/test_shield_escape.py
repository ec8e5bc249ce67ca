"""The give-way and escape parts of the inferred shield: guarantee, deadlock, records, inputs.

The guarantee is checked against a worst-case kinematic flock that obeys the assumptions and
nothing more. After every tick a drone's remaining path allowance is

* the stop length of its class window (``L_0`` when its last ``memory`` set-points were
  zero) when it went;
* ``g s + R`` (``escape_gain``, ``escape_rest``) when it escaped with a move of length s,
  or its class window's stop length if that is smaller (the escape move is of class 1, and
  A2g holds for it too);
* otherwise the smaller of what it had left and its class window's stop length;

and a drone whose last W (``escape_wait``) set-points were zero keeps at most ``R``. Each
drone flies its allowance straight at its nearest neighbour (or at one drawn drone), stopped
or not, at most a fraction of ``L_n`` a tick, and may hold still on a tick (saving the
allowance for later). With ``g s + R`` alone after an escape the guarantee failed where
``g s_1 + R > L_1`` (two escapes at one tick); such parameters are now rejected (a kept
counterexample below).
The flock runs :func:`shield_inferred` and then :func:`shield_escape` each tick with the
records and counters carried, as ``ephemeral.agent.step`` chains them (the flock of
``worst_case.py``, which all shield rules share), with drones of flock
indices 0 .. N-1 and ``ahead`` built as there (channel c of drone i carries drone
``c + (c >= i)``, and a drone gives way to the lower indices).
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import assume, event, given, target
from hypothesis import strategies as st
from test_shield import _graded_scene
from test_shield_inferred import _UNIT, _dyadic_params, _exact, _inferred_class
from worst_case import Adversary, Escape, Flight, fly, order, pairwise, shield_tick

from ephemeral.agent import (
    AgentObservation,
    AgentPolicy,
    ShieldParams,
    agent_step,
    forget_agent_channels,
    init_agent_state,
)
from ephemeral.decision import ChannelLayout
from ephemeral.errors import ShapeError
from ephemeral.shield import init_shield_state, shield_escape, shield_inferred

# d = 0.28, e = 0.02, s = (0.05, 0.2), L_0..L_2 = (0.05, 0.1, 0.3) m, memory 3, W = 4,
# R = 0.01 m, g = 1: below d + e + L_0 + L_1 = 0.45 m no class can leave, the escape
# reaches down to readings of d + e + 2R = 0.32 m, give_way_range = 0.5 m
_ESC = ShieldParams(dist_thr=0.28, range_error=0.02, caps=(0.05, 0.2), stop_lengths=(0.1, 0.3),
                    memory=3, infer=True, rest_length=0.05, give_way=True, escape_wait=4,
                    escape_rest=0.01, escape_gain=1.0)  # fmt: skip


def _escape_flight(
    p: np.ndarray, params: ShieldParams, rng: np.random.Generator, ticks: int,
    adv: Adversary | None = None,
) -> Flight:  # fmt: skip
    """The worst-case flock (:func:`worst_case.fly`) under the escape rule, every reading
    off by the rule's own ``range_error`` times a sign of ``adv.signs``."""
    return fly(p, Escape(params), rng, ticks, params.range_error, adv)


@st.composite
def _escape_params(draw: st.DrawFn, params: ShieldParams) -> ShieldParams:
    """``params`` (graded) with ``infer``, ``give_way``, ``L_0`` in [0, L_1], W in 1 .. 12,
    R in [0, L_1) and g in (0, (L_1 - R) / s_1] (so ``g s_1 + R <= L_1``)."""
    assert params.stop_lengths is not None and params.caps is not None
    low = float(params.stop_lengths[0])
    rest = draw(st.floats(0.0, 0.999)) * low * draw(st.sampled_from([0.02, 0.2, 1.0]))
    # 1 - 1e-9: g s_1 + R must not round above L_1
    gain = draw(st.floats(0.01, 1.0 - 1e-9)) * (low - rest) / float(params.caps[0])
    return dataclasses.replace(
        params, infer=True, give_way=True,
        rest_length=draw(st.floats(0.0, 1.0)) * float(params.stop_lengths[0]),
        escape_wait=draw(st.integers(1, 12)), escape_rest=rest, escape_gain=gain,
    )  # fmt: skip


@st.composite
def _escape_scene(draw: st.DrawFn) -> tuple[np.ndarray, ShieldParams, int, Adversary]:
    """A graded scene of 2-7 drones with escape parameters, its closest pair rescaled to a
    drawn distance from ``dist_thr`` to ``give_way_range + L_n`` (where give-way and the
    escape act), and an adversary within the assumptions (half of them aiming each drone at
    a drawn other drone instead of the nearest)."""
    p, params, seed, _ = draw(_graded_scene())
    params = draw(_escape_params(params))
    n = len(p)
    d_min = float(pairwise(p)[~np.eye(n, dtype=bool)].min())
    span = params.give_way_range + float(params.class_lengths[-1]) - params.dist_thr
    p = p * ((params.dist_thr + draw(st.floats(0.0, 1.0)) * span) / d_min)
    aim = None
    if draw(st.booleans()):  # each drone flies at one drawn other drone, not the nearest
        aim = np.array([(i + draw(st.integers(1, n - 1))) % n for i in range(n)])
    adv = Adversary(
        step_frac=np.array(draw(st.lists(st.floats(0.05, 1.0), min_size=n, max_size=n))),
        hold=np.array(draw(st.lists(st.floats(0.0, 0.8), min_size=n, max_size=n))),
        dropout=draw(st.sampled_from([0.0, 0.0, 0.1, 0.3])),
        aim=aim,
    )
    return p, params, seed, adv


@st.composite
def _deadlock_scene(draw: st.DrawFn) -> tuple[np.ndarray, ShieldParams, int, Adversary]:
    """1-3 leaders (flock indices 0 ..) in a row, neighbours ``give_way_range`` to
    ``give_way_range + L_n`` apart, each with a follower (the next indices) in a drawn
    direction ``dist_thr`` to ``give_way_range`` from it: deadlocks side by side, where
    several escapes may start at one tick. Leaders aim at the next leader (the last at the
    one before), followers at their leader."""
    _, params, seed, adv = draw(_escape_scene())
    k = draw(st.integers(1, 3))
    d, thr, top = params.dist_thr, params.give_way_range, float(params.class_lengths[-1])
    gaps = draw(st.lists(st.floats(0.0, 1.0), min_size=k, max_size=k))
    lead = np.zeros((k, 3))
    lead[:, 0] = np.cumsum([0.0, *(thr + g * top for g in gaps[1:])])
    rng = np.random.default_rng(seed)
    way = rng.normal(size=(k, 3))
    way /= np.linalg.norm(way, axis=1, keepdims=True)
    near = draw(st.lists(st.floats(0.0, 1.0), min_size=k, max_size=k))
    follow = lead + way * (d + np.array(near) * (thr - d))[:, None]
    p = np.concatenate([lead, follow])
    assume(float(pairwise(p)[~np.eye(2 * k, dtype=bool)].min()) >= d)
    # leader i at leader i + 1 (the last at the one before; a lone one at its follower)
    leaders = [i + 1 if i + 1 < k else (i - 1 if k > 1 else k) for i in range(k)]
    aim = np.array([*leaders, *range(k)])
    n = 2 * k
    adv = dataclasses.replace(adv, aim=aim, step_frac=np.resize(np.asarray(adv.step_frac), n),
                              hold=np.resize(np.asarray(adv.hold), n))  # fmt: skip
    return p, params, seed, adv


@given(st.one_of(_escape_scene(), _deadlock_scene()))
def test_escape_worst_case_flock_never_closer_than_dist_thr(
    scene: tuple[np.ndarray, ShieldParams, int, Adversary],
) -> None:
    """Readings within the bound (each direction on its own), dropouts, give-way and
    escapes, every drone at its worst under A2g with class 0 and the escape bounds: no pair
    comes below ``dist_thr``."""
    p, params, seed, adv = scene
    flight = _escape_flight(p, params, np.random.default_rng(seed), 60, adv)
    event("escaped" if flight.escapes else "no escape")
    event("gave way" if flight.gave_way else "no give-way stop")
    assert params.caps is not None and params.escape_gain is not None
    above = params.escape_gain * params.caps[0] + float(params.escape_rest or 0.0)
    event("g s_1 + R > L_1" if above > params.class_lengths[1] else "g s_1 + R <= L_1")
    scale = float(params.free_ranges[-1])
    target(-(flight.worst - params.dist_thr) / scale, label="closest / scale")
    target(float(flight.escapes), label="escapes")
    assert flight.worst >= params.dist_thr - 1e-9 * scale


def _pair(x: float) -> np.ndarray:
    """Two drones at rest ``x`` m apart on the x axis."""
    return np.array([[0.0, 0.0, 0.0], [x, 0.0, 0.0]])


def test_a_deadlocked_pair_escapes_after_w_ticks_and_keeps_dist_thr() -> None:
    """Two drones 0.40 m apart (read up to 0.42 m): below ``d + e + L_0 + L_1`` = 0.45 m no
    class can leave (drone 0 infers K = 0) and drone 1 gives way, so both stop. Drone 0
    escapes at tick W (after W still ticks), and the worst-case pair (every escape flown at
    ``g s + R`` straight at the other) stays >= ``dist_thr``. Read 0.02 m long, it escapes
    again W + 1 ticks later (0.34 m read 0.36 m: s = 0.04 m) and then stays at 0.29 m
    (read 0.31 m, below the escape's reach of 0.32 m)."""
    x = 0.40
    assert x + _ESC.range_error < 0.45 and x + 3 * _ESC.range_error < _ESC.give_way_range
    long = _escape_flight(_pair(x), _ESC, np.random.default_rng(0), 40,
                          Adversary(signs=(1.0,), shortest=0.1))  # fmt: skip
    assert long.escape_ticks == [4, 9]  # W = 4
    assert long.worst == pytest.approx(0.40 - 0.06 - 0.05, rel=1e-12)
    adv = Adversary(signs=(-1.0, 1.0), shortest=0.1)
    for seed in range(10):
        flight = _escape_flight(_pair(x), _ESC, np.random.default_rng(seed), 40, adv)
        assert flight.first_escape == _ESC.escape_wait
        assert flight.escapes >= 1 and flight.gave_way >= 4
        assert flight.worst >= _ESC.dist_thr


def test_a_longer_escape_than_g_s_plus_r_breaks_the_guarantee() -> None:
    """The same pair, readings overstated by e: an escape flown 0.1 m longer than
    ``g s + R`` brings the pair below ``dist_thr`` (to 0.24 m)."""
    adv = Adversary(signs=(1.0,), shortest=0.1)
    held = _escape_flight(_pair(0.40), _ESC, np.random.default_rng(0), 40, adv)
    assert held.escapes >= 2 and held.worst >= _ESC.dist_thr
    over = dataclasses.replace(adv, escape_extra=0.1)
    broken = _escape_flight(_pair(0.40), _ESC, np.random.default_rng(0), 40, over)
    # read 0.42: s = min(s_1, (0.42 - e - d - 2R) / g) = 0.05, flown 0.06 + 0.1
    assert broken.first_escape == _ESC.escape_wait
    assert broken.worst == pytest.approx(0.40 - 0.16, rel=1e-12)
    assert broken.worst < _ESC.dist_thr


def test_both_drones_going_first_breaks_the_guarantee() -> None:
    """Two drones 0.46 m apart, read exactly (e = 0): each may go with class 1 against a
    neighbour that gives way to it (charged ``L_0``). With step.py's order only drone 0 goes;
    when both think they go first (``ahead`` False on both sides) both go and each flies
    ``L_1`` at the other: 0.46 - 2 (0.1) < 0.28."""
    exact = dataclasses.replace(_ESC, range_error=0.0)
    adv = Adversary(signs=(0.0,), shortest=0.1)
    held = _escape_flight(_pair(0.46), exact, np.random.default_rng(0), 20, adv)
    assert held.gave_way > 0 and held.worst >= exact.dist_thr
    both_first = dataclasses.replace(adv, ahead=np.zeros((2, 1), dtype=np.bool_))
    broken = _escape_flight(_pair(0.46), exact, np.random.default_rng(0), 20, both_first)
    assert broken.worst == pytest.approx(0.46 - 2 * 0.1, rel=1e-12)
    assert broken.worst < exact.dist_thr


def test_a_neighbour_that_coasts_more_than_r_breaks_the_guarantee() -> None:
    """Drone 1 goes at 0.6 m, enters the band and gives way while still coasting (3 % of
    ``L_n`` a tick at drone 0); drone 0 escapes and charges it ``R`` once it has given way
    for W ticks. A drone 1 that keeps up to 0.04 m more than ``R`` (``L_0`` here: A2g alone
    allows it) brings the pair below ``dist_thr``. A stored example (found by a seed search
    over start distance, step fractions and seeds): seed 10."""
    adv = Adversary(step_frac=np.array([1.0, 0.03]), signs=(-1.0, 1.0), shortest=0.1)
    held = _escape_flight(_pair(0.6), _ESC, np.random.default_rng(10), 40, adv)
    assert held.escapes >= 1 and held.worst >= _ESC.dist_thr
    coasting = dataclasses.replace(adv, rest_extra=0.04)
    broken = _escape_flight(_pair(0.6), _ESC, np.random.default_rng(10), 40, coasting)
    assert broken.escapes >= 1 and broken.gave_way >= 4  # W = 4
    assert broken.worst < _ESC.dist_thr - 0.01


# --- deadlock freedom, measured ---------------------------------------------------------


def _separation_ticks(x: float, params: ShieldParams, ticks: int) -> tuple[int | None, float]:
    """Ticks until two drones at rest ``x`` m apart, read exactly, with chosen set-points
    pointing apart (1.5 ``s_n``) and flown exactly, are more than ``give_way_range`` apart
    (None if not within ``ticks``), and their separation then (m)."""
    assert params.caps is not None
    p = _pair(x)
    want = np.array([[-1.5 * params.caps[-1], 0.0, 0.0], [1.5 * params.caps[-1], 0.0, 0.0]])
    rec = {"recent": np.zeros((2, params.memory - 1), np.intp),
           "seen": np.zeros((2, params.memory - 1, 1), np.intp),
           "quiet": np.zeros(2, np.intp), "band": np.zeros((2, 1), np.intp)}  # fmt: skip
    for k in range(ticks):
        meas = np.full((2, 1), p[1, 0] - p[0, 0])
        q, _, _ = shield_tick(meas, want, rec, params, order(2))
        p = p + q
        if p[1, 0] - p[0, 0] > params.give_way_range:
            return k + 1, float(p[1, 0] - p[0, 0])
    return None, float(p[1, 0] - p[0, 0])


def _ticks_bound(x: float, params: ShieldParams) -> int | None:
    """The documented rule's worst count for :func:`_separation_ticks` (e = 0), worked out
    by hand: below ``d + L_0 + L_1`` drone 0 escapes at ticks W, 2W + 1, ... by
    ``min(s_1, (x - d - 2R) / g)`` while drone 1 gives way; from there on drone 0 goes with
    class 1 or higher, at least ``s_1`` a tick, until the pair is beyond
    ``give_way_range``. None: no escape can start (``x <= d + 2R``)."""
    assert params.caps is not None and params.escape_wait is not None
    d, (l0, l1), s1 = params.dist_thr, params.class_lengths[:2], float(params.caps[0])
    rest, gain = float(params.escape_rest or 0.0), float(params.escape_gain or 0.0)
    wait = params.escape_wait
    ticks = 0
    while x < d + l0 + l1:
        s = min(s1, (x - d - 2.0 * rest) / gain)
        if s <= 0.0:
            return None
        x, ticks = x + s, ticks + wait + 1
    return ticks + math.floor((params.give_way_range - x) / s1) + 1


_DEADLOCK = [
    dataclasses.replace(_ESC, range_error=0.0),  # W = 4, R = 0.01 m, g = 1
    dataclasses.replace(
        _ESC, range_error=0.0, memory=1, escape_wait=1, escape_rest=0.0, escape_gain=2.0
    ),
    dataclasses.replace(
        _ESC, range_error=0.0, memory=5, escape_wait=12, escape_rest=0.04, escape_gain=1.1
    ),
]


@pytest.mark.parametrize("params", _DEADLOCK)
def test_a_pair_at_rest_separates_from_the_escape_reach_on(params: ShieldParams) -> None:
    """Two drones at rest, set-points pointing apart, e = 0: from ``d + 2R + 1 mm`` to
    ``give_way_range`` (a 0.5 mm grid) the pair gets beyond ``give_way_range`` within the
    count of :func:`_ticks_bound`; from ``d`` to ``d + 2R`` neither moves in 20 (W + 1)
    ticks (the deadlock that remains)."""
    d, rest, thr = params.dist_thr, float(params.escape_rest or 0.0), params.give_way_range
    for x in np.arange(d + 2.0 * rest + 1e-3, thr, 5e-4):
        bound = _ticks_bound(float(x), params)
        assert bound is not None
        got, apart = _separation_ticks(float(x), params, 10 * bound)
        assert got is not None and got <= bound, (float(x), got, bound)
        assert apart > thr
    assert params.escape_wait is not None
    # up to 1e-9 m short of d + 2R: at the float d + 2R itself the escape's margin may round
    # to a few 1e-17 m above zero (0.30000000000000004 m here) and the pair creeps apart
    for x in np.linspace(d, max(d, d + 2.0 * rest - 1e-9), 9):
        got, apart = _separation_ticks(float(x), params, 20 * (params.escape_wait + 1))
        assert got is None and apart == x


# --- inputs, parameters and records -----------------------------------------------------


def _escape_inputs(seed: int = 0) -> dict[str, object]:
    """Arguments of :func:`shield_escape` for 4 agents, 3 neighbours: readings (one pair
    in the band), choices, :func:`shield_inferred`'s result, records and counters."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.3, 1.0, size=(4, 3))
    q = rng.normal(size=(4, 3)) * 0.1
    seen = rng.integers(-1, 3, size=(4, 2, 3))
    ahead = order(4)[:, :3]
    shielded = shield_inferred(r, q, np.zeros((4, 2), np.intp), seen, _ESC, ahead)[:3]
    counts = (rng.integers(0, 5, size=4), rng.integers(0, 5, size=(4, 3)))
    return {"ranges": r, "chosen": q, "shielded": shielded, "seen": seen, "counts": counts,
            "params": _ESC, "ahead": ahead}  # fmt: skip


def _arrays(args: dict[str, object]) -> list[np.ndarray]:
    """Copies of every array among the arguments (tuples opened)."""
    out: list[np.ndarray] = []
    for v in args.values():
        for a in v if isinstance(v, tuple) else (v,):
            if isinstance(a, np.ndarray):
                out.append(a.copy())
    return out


def _call_escape(args: dict[str, object]) -> object:
    return shield_escape(**args)  # type: ignore[arg-type]


_NO_ESCAPE = dataclasses.replace(_ESC, escape_wait=None, escape_rest=None, escape_gain=None)


@pytest.mark.parametrize(
    ("change", "error", "match"),
    [
        ({"params": _NO_ESCAPE}, ValueError, "needs ShieldParams with escape_wait"),
        ({"chosen": np.zeros((3, 3))}, ShapeError, r"chosen, counts must be \(B, 3\)"),
        ({"chosen": np.zeros((4, 2))}, ShapeError, r"chosen, counts must be \(B, 3\)"),
        ({"counts": (np.zeros(3, np.intp), np.zeros((4, 3), np.intp))}, ShapeError,
         r"\(B,\), \(B, H\)"),
        ({"counts": (np.zeros(4, np.intp), np.zeros((4, 2), np.intp))}, ShapeError,
         r"\(B,\), \(B, H\)"),
        ({"ranges": np.ones(4)}, ShapeError, r"ranges must have shape \(B, H\), found \(4,\)"),
        ({"ahead": np.zeros((4, 2), np.bool_)}, ShapeError, r"ahead must be bool .*\(4, 3\)"),
        ({"ahead": np.zeros((4, 3), np.intp)}, ShapeError, r"ahead must be bool"),
        ({"ahead": None}, ValueError, "needs ahead"),
    ],
)  # fmt: skip
def test_bad_escape_inputs_raise_and_leave_the_inputs_as_they_were(
    change: dict[str, object], error: type[Exception], match: str
) -> None:
    args = {**_escape_inputs(), **change}
    kept = _arrays(args)
    with pytest.raises(error, match=match):
        _call_escape(args)
    for before, after in zip(kept, _arrays(args), strict=True):
        np.testing.assert_array_equal(after, before)


@pytest.mark.parametrize(
    "change",
    [
        pytest.param({"seen": np.zeros((4, 2, 2), np.intp)}, id="seen-too-few-channels"),
        pytest.param({"seen": np.zeros((4, 1, 3), np.intp)}, id="seen-wrong-memory"),
        pytest.param({"seen": np.zeros((4, 2, 3))}, id="seen-float"),
        pytest.param({"seen": np.full((4, 2, 3), 3, np.intp)}, id="seen-class-above-n"),
    ],
)
def test_a_bad_record_for_the_escape_raises_as_shield_inferred_does(
    change: dict[str, object],
) -> None:
    args = {**_escape_inputs(), **change}
    with pytest.raises((ShapeError, ValueError), match="seen"):
        _call_escape(args)


@pytest.mark.parametrize(
    "shielded",
    [
        pytest.param((np.zeros((3, 3)), np.ones(4, np.bool_), np.zeros((4, 2), np.intp)),
                     id="setpoint-of-3-agents"),
        pytest.param((np.zeros((4, 3)), np.ones(4, np.bool_), np.zeros((4, 5), np.intp)),
                     id="recent-of-memory-6"),
    ],
)  # fmt: skip
def test_a_bad_shielded_result_raises_shape_error(shielded: tuple[np.ndarray, ...]) -> None:
    args = {**_escape_inputs(), "shielded": shielded}
    with pytest.raises(ShapeError):
        _call_escape(args)


_GRADED = {"caps": (0.05, 0.2), "stop_lengths": (0.1, 0.3), "infer": True, "rest_length": 0.05}
_FULL = {**_GRADED, "give_way": True, "escape_wait": 4, "escape_rest": 0.01, "escape_gain": 1.0}


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"escape_wait": None}, "go together"),
        ({"escape_rest": None}, "go together"),
        ({"escape_gain": None}, "go together"),
        ({"escape_wait": None, "escape_rest": None}, "go together"),
        ({"give_way": False}, "go together, with give_way"),
        ({"escape_wait": 0}, r"escape_wait must be an integer >= 1"),
        ({"escape_wait": -2}, r"escape_wait must be an integer >= 1"),
        ({"escape_wait": 2.5}, r"escape_wait must be an integer >= 1"),
        ({"escape_wait": 4.0}, r"escape_wait must be an integer >= 1"),
        ({"escape_wait": True}, r"escape_wait must be an integer >= 1"),
        ({"escape_rest": -0.01}, r"escape_rest must be a finite number >= 0"),
        ({"escape_rest": float("nan")}, r"escape_rest must be a finite number >= 0"),
        ({"escape_gain": 0.0}, r"escape_gain must be a finite number > 0"),
        ({"escape_gain": -1.0}, r"escape_gain must be a finite number > 0"),
        ({"escape_gain": float("inf")}, r"escape_gain must be a finite number > 0"),
        # g s_1 + R = 2 (0.05) + 0.01 = 0.11 > L_1 = 0.1
        ({"escape_gain": 2.0}, r"must not exceed the class-1 stop length 0\.1"),
        ({"escape_rest": 0.101, "escape_gain": 1e-6}, r"must not exceed the class-1 stop length"),
    ],
)
def test_escape_params_are_validated(over: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ShieldParams(**{**_FULL, **over})  # type: ignore[arg-type]


def test_escape_params_at_the_limits_are_accepted() -> None:
    """``g s_1 + R = L_1`` exactly (in binary: 0.125 + 0.125 = 0.25), W = 1 and R = 0
    are within the ranges."""
    ShieldParams(**{**_FULL, "caps": (0.25, 0.5), "stop_lengths": (0.25, 0.5),  # type: ignore[arg-type]
                    "rest_length": 0.125, "escape_wait": 1, "escape_rest": 0.125,
                    "escape_gain": 0.5})  # fmt: skip
    ShieldParams(**{**_FULL, "escape_rest": 0.0, "escape_wait": np.int64(3)})  # type: ignore[arg-type]


def test_give_way_needs_infer() -> None:
    with pytest.raises(ValueError, match="give_way needs infer"):
        ShieldParams(caps=(0.05, 0.2), stop_lengths=(0.1, 0.3), give_way=True)
    with pytest.raises(ValueError, match="give_way needs infer"):
        ShieldParams(**{**_FULL, "infer": False})  # type: ignore[arg-type]


def test_agent_step_with_give_way_needs_a_channel_for_every_other_agent() -> None:
    """A flock of 3 whose layout has one neighbour channel: the order of the others cannot
    be told, so the step is rejected before anything is drawn or written."""
    policy = AgentPolicy(layout=ChannelLayout(1), shield=_ESC)
    with pytest.raises(ValueError, match=r"give_way needs a channel for each of the 2 other"):
        init_agent_state(3, 2, flock_size=3, policy=policy)  # the state's builder sees it too
    state = dataclasses.replace(
        init_agent_state(3, 2, flock_size=3), shield=init_shield_state(3, 2, _ESC)
    )
    obs = AgentObservation.build(0.0, [[0.8, 4.0], [0.8, 4.0], [3.0, 4.0]], np.zeros((3, 3)))
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    with pytest.raises(ValueError, match=r"give_way needs a channel for each of the 2 other"):
        agent_step(state, obs, policy, rng)
    assert rng.bit_generator.state == before
    np.testing.assert_array_equal(state.shield.seen, 0)
    ok = AgentPolicy(layout=ChannelLayout(2), shield=_ESC)
    obs3 = AgentObservation.build(0.0, np.full((3, 3), 3.0), np.zeros((3, 3)))
    dec, _ = agent_step(init_agent_state(3, 3, policy=ok), obs3, ok, rng)
    assert dec.stopped is not None


def test_forgetting_channels_marks_their_records_unknown_and_resets_their_band_count() -> None:
    rng = np.random.default_rng(7)
    records = dataclasses.replace(
        init_shield_state(3, 3, memory=4), seen=rng.integers(0, 3, size=(3, 3, 3)).astype(np.intp),
        band=rng.integers(1, 5, size=(3, 3)).astype(np.intp),
    )  # fmt: skip
    state = dataclasses.replace(init_agent_state(3, 3), shield=records)
    changed = np.array([[True, False, False], [False, False, False], [False, True, True]])
    new = forget_agent_channels(state, changed)
    np.testing.assert_array_equal(new.shield.seen[:, :, :][np.broadcast_to(changed[:, None, :],
                                  (3, 3, 3))], -1)  # fmt: skip
    np.testing.assert_array_equal(new.shield.band[changed], 0)
    keep = ~changed
    np.testing.assert_array_equal(new.shield.band[keep], state.shield.band[keep])
    np.testing.assert_array_equal(
        new.shield.seen.transpose(0, 2, 1)[keep], state.shield.seen.transpose(0, 2, 1)[keep]
    )
    np.testing.assert_array_equal(new.shield.quiet, state.shield.quiet)


def test_an_unknown_record_is_charged_as_the_top_class() -> None:
    """-1 in the neighbour record gives every agent the decision it gets with n there, on
    random readings and records; and it matters: at 0.62 m (class 1 with a record of 0)
    the agent stops, and it goes with class 1 from ``d + e + L_1 + L_n`` = 0.70 m on."""
    p = dataclasses.replace(_ESC, give_way=False, escape_wait=None, escape_rest=None,
                            escape_gain=None)  # fmt: skip
    rng = np.random.default_rng(11)
    r = rng.uniform(0.3, 1.2, size=(400, 3))
    q = rng.normal(size=(400, 3)) * 0.15
    recent = rng.integers(0, 3, size=(400, 2))
    seen = rng.integers(-1, 3, size=(400, 2, 3))
    top = np.where(seen < 0, 2, seen)
    unknown, as_top = shield_inferred(r, q, recent, seen, p), shield_inferred(r, q, recent, top, p)
    for a, b in zip(unknown[:3], as_top[:3], strict=True):
        np.testing.assert_array_equal(a, b)
    assert (seen < 0).any()
    zero_rec = np.zeros((1, 2), np.intp)
    move = np.array([[0.2, 0.0, 0.0]])
    for x, rec, length in [(0.62, 0, 0.05), (0.62, -1, 0.0), (0.70 + 1e-9, -1, 0.05),
                           (0.70 - 1e-9, -1, 0.0)]:  # fmt: skip
        out = shield_inferred(np.array([[x]]), move, zero_rec, np.full((1, 2, 1), rec), p)
        assert np.linalg.norm(out[0]) == pytest.approx(length), (x, rec)


# --- without give_way the own-class cap never binds ---------------------------------------


def _go_class(x: list[Fraction | None], window: list[int], params: ShieldParams) -> int:
    """Exact: the largest own class c' >= 1 with every reading present and
    ``x_h - e >= d + L_c' + L_(w_h)`` (0 if none): the go condition alone, no cap."""
    d, e, ell = _exact(params)
    if any(v is None for v in x):
        return 0
    room = min(v - e - d - ell[w] for v, w in zip(x, window, strict=True) if v is not None)
    return sum(1 for length in ell[1:] if length <= room)


@given(_dyadic_params(), st.integers(1, 4), st.integers(0, 2**32 - 1))
def test_without_give_way_the_own_class_cap_never_binds(
    params: ShieldParams, h: int, seed: int
) -> None:
    """Exact arithmetic (dyadic grid), records with unknowns: the class of the go condition
    alone never exceeds ``min_h K(x_h)``, and :func:`shield_inferred` goes exactly when that
    class is >= max(own record, 1), with that class's cap and class."""
    assert params.caps is not None
    rng, n, b = np.random.default_rng(seed), len(params.caps), 48
    units = rng.integers(0, int(1.5 * params.free_ranges[-1] * _UNIT) + 2, size=(b, h))
    r = units / _UNIT
    r[rng.random(r.shape) < 0.1] = np.nan
    recent = rng.integers(0, n + 1, size=(b, params.memory - 1))
    seen = rng.integers(-1, n + 1, size=(b, params.memory - 1, h))
    q = rng.normal(size=(b, 3))
    q *= 2.0 * params.caps[-1] / np.linalg.norm(q, axis=1)[:, None]  # longer than every cap
    q_out, stopped, rec, _ = shield_inferred(r, q, recent, seen, params)
    e = Fraction(params.range_error)
    for i in range(b):
        x = [None if math.isnan(v) else Fraction(int(u), _UNIT) for v, u in
             zip(r[i], units[i], strict=True)]  # fmt: skip
        now = [n if v is None else _inferred_class(v + 2 * e, params) for v in x]
        old = [[n if c < 0 else int(c) for c in seen[i, :, j]] for j in range(h)]
        window = [max([now[j], *old[j]]) for j in range(h)]
        c_go = _go_class(x, window, params)
        cap = min(n if v is None else _inferred_class(v, params) for v in x)
        assert c_go <= cap
        goes = c_go >= max([1, *recent[i].tolist()])
        assert stopped[i] == (not goes)
        length = float(np.linalg.norm(q_out[i]))
        assert length == (pytest.approx(params.caps[c_go - 1], rel=1e-12) if goes else 0.0)
        if goes and params.memory > 1:
            assert rec[i, -1] == c_go


# --- the chain of the flock above is agent_step's ----------------------------------------


def test_agent_step_chains_the_shields_as_the_worst_case_flock_does() -> None:
    """Three drones, two of them 0.40 m apart (a deadlock only the escape leaves), eight
    ticks: each decision is the plain policy's set-point passed through
    ``worst_case.shield_tick`` (:func:`shield_inferred` then :func:`shield_escape`, with
    ``ahead`` of ``worst_case.order``) with the state's records and counters, which the
    state carries on."""
    p = np.array([[0.0, 0.0, 0.0], [0.40, 0.0, 0.0], [0.0, 2.5, 0.0]])
    target = np.array([4.0, 4.0, 0.0])
    shielded = AgentPolicy(layout=ChannelLayout(2), shield=_ESC)
    plain = AgentPolicy(layout=ChannelLayout(2))
    state = init_agent_state(3, 3, policy=shielded)
    escapes = 0
    for tick in range(8):
        others = np.array([[1, 2], [0, 2], [0, 1]])
        nb = pairwise(p)[np.arange(3)[:, None], others]
        ranges = np.concatenate([nb, np.linalg.norm(p - target, axis=1)[:, None]], axis=1)
        obs = AgentObservation.build(0.05 * tick, ranges, np.zeros((3, 3)))
        dec, new = agent_step(state, obs, shielded, np.random.default_rng(tick))
        want, _ = agent_step(state, obs, plain, np.random.default_rng(tick))
        rec = {"recent": state.shield.recent, "seen": state.shield.seen[:, :, :2],
               "quiet": state.shield.quiet, "band": state.shield.band[:, :2]}  # fmt: skip
        q, escaped, stopped = shield_tick(nb, want.setpoint, rec, _ESC, order(3))
        np.testing.assert_array_equal(dec.setpoint, q)
        assert dec.stopped is not None and dec.stopped.tolist() == stopped.tolist()
        np.testing.assert_array_equal(new.shield.recent, rec["recent"])
        np.testing.assert_array_equal(new.shield.seen[:, :, :2], rec["seen"])
        np.testing.assert_array_equal(new.shield.quiet, rec["quiet"])
        np.testing.assert_array_equal(new.shield.band[:, :2], rec["band"])
        np.testing.assert_array_equal(new.shield.band[:, 2], 0)
        escapes += int(escaped.sum())
        p, state = p + dec.setpoint, new
    assert escapes >= 1


# --- two escapes at one tick: the escape bound must fit in L_1 ---------------------------

# L_0 = L_1 = 0.1 m, R = 0, e = 0; g = 2 puts g s_1 + R at L_1 (the largest gain accepted)
_SIMUL = dataclasses.replace(_ESC, range_error=0.0, rest_length=0.1, escape_rest=0.0,
                             escape_gain=2.0)  # fmt: skip


def _two_deadlocks() -> np.ndarray:
    """Drones 0 and 1 0.59 m apart (read above ``give_way_range`` = 0.48 m, K = 1), each in a
    deadlock 0.479 m from a drone that gives way to it (2 beside 0, 3 beside 1), m."""
    return np.array([[0.0, 0, 0], [0.59, 0, 0], [-0.479, 0, 0], [0.59 + 0.479, 0, 0]])


def test_an_escape_bound_beyond_l1_is_rejected() -> None:
    """A counterexample to an earlier validation (``g s_1 + 2R <= L_n`` only), kept: with
    g = 4 (g s_1 + R = 0.2 > L_1 = 0.1) drones 0 and 1 of :func:`_two_deadlocks` escape at
    the same tick, each charging the other L_1 (its inferred class 1), and flown at each
    other with ``g s + R`` = 0.199 m each they end 0.192 m apart, below dist_thr. Such
    parameters are now rejected."""
    with pytest.raises(ValueError, match="class-1 stop length"):
        dataclasses.replace(_SIMUL, escape_gain=4.0)


def test_two_escapes_at_one_tick_keep_dist_thr_under_the_escape_bound_alone() -> None:
    """The same scene at the largest accepted gain: both escape at tick W, each flies its
    whole escape bound ``g s + R`` at the other, and the pair keeps dist_thr."""
    adv = Adversary(signs=(0.0,), shortest=0.1, aim=np.array([1, 0, 0, 1]), escape_alone=True)
    flight = _escape_flight(_two_deadlocks(), _SIMUL, np.random.default_rng(0), 12, adv)
    assert flight.first_escape == 4 and flight.escapes >= 2
    assert flight.worst >= _SIMUL.dist_thr
