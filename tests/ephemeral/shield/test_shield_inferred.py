"""The graded shield with inferred neighbour classes: its guarantee, its lemma and its records.

The guarantee is checked against the adversarial kinematic flock of ``test_shield`` under
assumption A2g with class 0: after every tick a drone may still fly the stop length of the
class window it has (the highest class of its last ``memory`` set-points, ``L_0`` when all
were zero), never more than what was left of the allowance of the tick at which it last went,
and it flies it straight at its nearest neighbour, stopped or not. Readings err by up to
``range_error`` with either sign, drawn for each direction of a pair on its own.

The inference lemma (:func:`ephemeral.agent.neighbour_classes`) is checked by brute force in
exact arithmetic on a dyadic grid (readings and bounds in units of 2^-10 m, on which the
floating-point rule is exact too, so ties are met exactly).
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, target
from hypothesis import strategies as st
from test_shield import _graded_scene
from worst_case import Adversary, Inferred, fly, pairwise

from ephemeral.agent import (
    AgentObservation,
    AgentPolicy,
    ShieldParams,
    agent_step,
    init_agent_state,
)
from ephemeral.decision import ChannelLayout
from ephemeral.errors import ShapeError
from ephemeral.shield import neighbour_classes, shield_graded, shield_inferred

# d = 0.28, e = 0.02, s = (0.05, 0.2), L_0..L_2 = (0.05, 0.1, 0.3) m, memory 3
_TWO = ShieldParams(dist_thr=0.28, range_error=0.02, caps=(0.05, 0.2), stop_lengths=(0.1, 0.3),
                    memory=3, infer=True, rest_length=0.05)  # fmt: skip


@st.composite
def _inferred_scene(draw: st.DrawFn) -> tuple[np.ndarray, ShieldParams, int, np.ndarray]:
    """A graded scene with ``infer``, ``L_0`` in [0, L_1] and, per drone, a step fraction
    (row 0) and a probability of holding still for a tick (row 1)."""
    p, params, seed, _ = draw(_graded_scene())
    assert params.stop_lengths is not None
    rest = draw(st.floats(0.0, 1.0)) * params.stop_lengths[0]
    params = dataclasses.replace(params, infer=True, rest_length=rest)
    n = len(p)
    frac = draw(st.lists(st.floats(0.05, 1.0), min_size=n, max_size=n))
    hold = draw(st.lists(st.floats(0.0, 0.8), min_size=n, max_size=n))
    return p, params, seed, np.array([frac, hold])


@given(_inferred_scene(), st.floats(0.0, 0.3))
def test_inferred_worst_case_flock_never_closer_than_dist_thr(
    scene: tuple[np.ndarray, ShieldParams, int, np.ndarray], dropout: float
) -> None:
    """Readings within the bound (each direction of a pair on its own), any dropouts, every
    drone at its worst under A2g with class 0, coasting included: separation holds."""
    p, params, seed, how = scene
    adv = Adversary(dropout=dropout, step_frac=how[0], hold=how[1])
    worst = fly(p, Inferred(params), np.random.default_rng(seed), 60, params.range_error, adv).worst
    target(-(worst - params.dist_thr) / float(params.free_ranges[-1]), label="closest / scale")
    assert worst >= params.dist_thr - 1e-9 * float(params.free_ranges[-1])


def test_inferred_readings_beyond_the_bound_break_the_guarantee() -> None:
    """Two drones whose readings overstate the range by 0.07 m (bound 0.02 m) collide."""
    r0 = float(_TWO.free_ranges[-1]) - 0.06  # the top class only if read 0.06 m long
    p = np.array([[0.0, 0.0, 0.0], [r0, 0.0, 0.0]])
    long = Adversary(signs=(1.0,), shortest=0.2)
    held = fly(p, Inferred(_TWO), np.random.default_rng(0), 40, 0.02, long).worst
    assert held >= _TWO.dist_thr
    broken = fly(p, Inferred(_TWO), np.random.default_rng(0), 40, 0.07, long).worst
    assert broken < _TWO.dist_thr - 0.03


def test_inferred_stop_longer_than_assumed_breaks_the_guarantee() -> None:
    """Drones that fly 0.1 m more after a tick than their class window's stop length collide
    (A2g with class 0 matters)."""
    p = np.array([[0.0, 0.0, 0.0], [float(_TWO.free_ranges[-1]) + 1e-6, 0.0, 0.0]])
    adv = Adversary(signs=(1.0,), shortest=0.2)
    held = fly(p, Inferred(_TWO), np.random.default_rng(1), 40, 0.0, adv).worst
    assert held >= _TWO.dist_thr
    over = Adversary(signs=(1.0,), shortest=0.2, extra=0.1)  # 0.1 m beyond the window's length
    broken = fly(p, Inferred(_TWO), np.random.default_rng(1), 40, 0.0, over).worst
    assert broken < _TWO.dist_thr - 0.05


def test_a_neighbour_record_that_forgets_breaks_the_guarantee() -> None:
    """With the neighbour record reset to zeros after every tick, a drone charges a coasting
    neighbour only the class its present reading allows: it closes in on a neighbour that
    went with the top class and still has most of that stop length to fly.

    A stored example (found by a seed search over this scene): drone 0 flies at full speed,
    drone 1 holds still on 80 % of its ticks, memory 6.
    """
    params = dataclasses.replace(_TWO, memory=6)
    p = np.array([[0.0, 0.0, 0.0], [float(params.free_ranges[-1]) + 1e-3, 0.0, 0.0]])
    adv = Adversary(signs=(-1.0, 1.0), hold=np.array([0.0, 0.8]))
    held = fly(p, Inferred(params), np.random.default_rng(153), 30, 0.02, adv).worst
    assert held >= params.dist_thr
    rule = Inferred(params, forget=True)
    broken = fly(p, rule, np.random.default_rng(153), 30, 0.02, adv).worst
    assert broken < params.dist_thr - 0.1


# --- the inferred rule against the graded one ---------------------------------------------

_UNIT = 1024  # the dyadic grid: 2^-10 m; sums and differences of a few such values are exact


@st.composite
def _dyadic_params(draw: st.DrawFn) -> ShieldParams:
    """Inferred-rule parameters on the dyadic grid: 1-4 classes, L_0 in [0, L_1], e >= 0."""
    n = draw(st.integers(1, 4))
    caps = np.cumsum(draw(st.lists(st.integers(1, 200), min_size=n, max_size=n)))
    ell = np.cumsum(draw(st.lists(st.integers(1, 300), min_size=n, max_size=n)))
    return ShieldParams(
        dist_thr=draw(st.integers(1, 500)) / _UNIT, range_error=draw(st.integers(0, 100)) / _UNIT,
        caps=tuple(int(c) / _UNIT for c in caps), stop_lengths=tuple(int(x) / _UNIT for x in ell),
        memory=draw(st.integers(1, 6)), infer=True,
        rest_length=draw(st.integers(0, int(ell[0]))) / _UNIT,
    )  # fmt: skip


def _tie_readings(params: ShieldParams) -> np.ndarray:
    """Readings at every threshold of both rules (``dist_thr + e + L_c + L_k``, c >= 1,
    k >= 0) and one grid step (2^-10 m) either side of each, m."""
    ell = params.class_lengths
    at = (params.dist_thr + params.range_error + ell[1:, None] + ell[None, :]).ravel()
    return np.concatenate([at, at + 1.0 / _UNIT, at - 1.0 / _UNIT])


def _check_superset(params: ShieldParams, r: np.ndarray, rng: np.random.Generator) -> None:
    """Same readings ``r`` (B, H), set-points and own record: every agent that
    :func:`shield_graded` lets go goes under :func:`shield_inferred` too (any neighbour
    record), with a set-point at least as long in the same direction and a class at least
    as high."""
    assert params.caps is not None
    graded = dataclasses.replace(params, infer=False, rest_length=None)
    (b, h), n = r.shape, len(params.caps)
    q = rng.normal(size=(b, 3))
    q *= rng.uniform(0.0, 1.5 * params.caps[-1], size=(b, 1)) / np.linalg.norm(q, axis=1)[:, None]
    recent = rng.integers(0, n + 1, size=(b, params.memory - 1))
    seen = rng.integers(0, n + 1, size=(b, params.memory - 1, h))
    q_g, stop_g, rec_g = shield_graded(r, q, recent, graded)
    q_i, stop_i, rec_i, _ = shield_inferred(r, q, recent, seen, params)
    go = ~stop_g
    assert not np.any(stop_i[go])
    len_g, len_i = np.linalg.norm(q_g, axis=1), np.linalg.norm(q_i, axis=1)
    assert np.all(len_i[go] >= len_g[go])
    # same direction: q_i is a non-negative multiple of q_g on the agents both let go
    np.testing.assert_allclose(q_i[go] * len_g[go, None], q_g[go] * len_i[go, None],
                               atol=1e-12)  # fmt: skip
    if params.memory > 1:
        assert np.all(rec_i[go, -1] >= rec_g[go, -1])


@given(_dyadic_params(), st.integers(1, 4), st.integers(0, 2**32 - 1))
def test_inferred_lets_go_every_agent_the_graded_rule_lets_go_at_the_thresholds(
    params: ShieldParams, h: int, seed: int
) -> None:
    """Exact arithmetic (dyadic grid), half the readings at a threshold of either rule or
    one grid step off it, 10 % missing."""
    rng = np.random.default_rng(seed)
    r = rng.integers(0, int(1.5 * params.free_ranges[-1] * _UNIT) + 2, size=(64, h)) / _UNIT
    pick = rng.random(r.shape) < 0.5
    r[pick] = rng.choice(_tie_readings(params), size=int(pick.sum()))
    r[rng.random(r.shape) < 0.1] = np.nan
    _check_superset(params, r, rng)


@given(_inferred_scene(), st.integers(1, 4), st.integers(0, 2**32 - 1))
def test_inferred_lets_go_every_agent_the_graded_rule_lets_go(
    scene: tuple[np.ndarray, ShieldParams, int, np.ndarray], h: int, seed: int
) -> None:
    """Any float bounds, readings uniform up to 1.5 times the top free range, 10 % missing."""
    _, params, _, _ = scene
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.0, 1.5 * float(params.free_ranges[-1]), size=(64, h))
    r[rng.random(r.shape) < 0.1] = np.nan
    _check_superset(params, r, rng)


def test_inferred_lets_go_the_graded_rule_goer_at_a_rounded_threshold() -> None:
    """A counterexample to the superset claim of an earlier :func:`shield_inferred` (one
    class, L_0 = 0, memory 1, e = 0), kept: the reading is the float ``dist_thr + 2 L_1``,
    3e-17 m below the exact threshold. The graded rule goes by rounding; the inferred rule
    compared ``r - e - dist_thr - hat >= L_c`` and stopped. It now sums its thresholds in the
    graded rule's order, and goes too."""
    params = ShieldParams(dist_thr=0.109375, range_error=0.0, caps=(0.125,),
                          stop_lengths=(0.01,), memory=1, infer=True, rest_length=0.0)  # fmt: skip
    graded = dataclasses.replace(params, infer=False, rest_length=None)
    r = np.array([[float(graded.free_ranges[0])]])  # 0.129375
    q = np.array([[0.05, 0.0, 0.0]])
    _, stop_g, _ = shield_graded(r, q, np.zeros((1, 0), np.intp), graded)
    _, stop_i, _, _ = shield_inferred(r, q, np.zeros((1, 0), np.intp),
                                      np.zeros((1, 0, 1), np.intp), params)  # fmt: skip
    assert not stop_g[0]  # the graded rule lets it go (the rounded sum equals r) ...
    assert not stop_i[0]  # ... and the inferred one should too


# --- the inference lemma ------------------------------------------------------------------


def _exact(params: ShieldParams) -> tuple[Fraction, Fraction, list[Fraction]]:
    """``dist_thr``, ``range_error`` and ``L_0 .. L_n`` as exact fractions, m."""
    assert params.stop_lengths is not None and params.rest_length is not None
    ell = [Fraction(params.rest_length), *(Fraction(x) for x in params.stop_lengths)]
    return Fraction(params.dist_thr), Fraction(params.range_error), ell


def _affordable(room: Fraction, ell: list[Fraction]) -> int:
    """Number of classes c >= 1 with ``L_c <= room``."""
    return sum(1 for x in ell[1:] if x <= room)


def _inferred_class(z: Fraction, params: ShieldParams) -> int:
    """The documented definition: the smallest k with ``N(z - e - dist_thr - L_k) <= k``."""
    d, e, ell = _exact(params)
    return next(k for k in range(len(ell)) if _affordable(z - e - d - ell[k], ell) <= k)


def _largest_class_to_go(y: Fraction, params: ShieldParams) -> int:
    """Brute force over the rule: the highest class an agent that reads its neighbour at
    ``y`` can go with, for every class window of its own record (its held class 0 .. n) and
    every hat it may hold (``L_k`` for every k from its inferred class at y up to n)."""
    d, e, ell = _exact(params)
    n = len(ell) - 1
    least = _inferred_class(y + 2 * e, params)
    best = 0
    for held in range(n + 1):
        for k in range(least, n + 1):
            n_free = _affordable(y - e - d - ell[k], ell)
            if n_free >= max(held, 1):
                best = max(best, n_free)
    return best


@given(_dyadic_params(), st.integers(0, 4000))
def test_a_neighbour_goes_with_no_higher_class_than_inferred(params: ShieldParams, y: int) -> None:
    """The lemma of :func:`neighbour_classes` by brute force in exact arithmetic: for j's
    reading y of i and every reading x of j by i within 2e of it (each grid point), the
    highest class j can go with is at most i's inference at x; and the function matches its
    documented definition ``K(reading + 2e)`` exactly."""
    e_units = round(params.range_error * _UNIT)
    y_exact = Fraction(y, _UNIT)
    x = (y + np.arange(-2 * e_units, 2 * e_units + 1)) / _UNIT
    inferred = neighbour_classes(x[None, :], params)[0]
    assert _largest_class_to_go(y_exact, params) <= inferred.min()
    expect = _inferred_class(y_exact + 2 * Fraction(params.range_error), params)
    assert neighbour_classes(np.array([[y / _UNIT]]), params)[0, 0] == expect


@given(_inferred_scene(), st.integers(0, 2**32 - 1))
def test_a_neighbour_shield_inferred_lets_go_stays_within_the_inferred_class(
    scene: tuple[np.ndarray, ShieldParams, int, np.ndarray], seed: int
) -> None:
    """The same lemma through the implementation, with float bounds: whatever its records,
    the class of the set-point :func:`shield_inferred` gives agent j at reading y is at most
    ``neighbour_classes(x)`` for any x with ``|x - y| <= 2e``."""
    _, params, _, _ = scene
    assert params.caps is not None
    params = dataclasses.replace(params, memory=max(params.memory, 2))  # keep the class
    rng, b, n = np.random.default_rng(seed), 256, len(params.caps)
    y = rng.uniform(0.0, 1.5 * float(params.free_ranges[-1]), size=(b, 1))
    q = rng.normal(size=(b, 3))  # longer than any cap: the set-point's class is the cap's
    q *= 2.0 * params.caps[-1] / np.linalg.norm(q, axis=1)[:, None]
    recent = rng.integers(0, n + 1, size=(b, params.memory - 1))
    seen = rng.integers(0, n + 1, size=(b, params.memory - 1, 1))
    _, _, rec, _ = shield_inferred(y, q, recent, seen, params)
    e = params.range_error
    for x in (y - 2.0 * e, y + 2.0 * e * rng.uniform(-1.0, 1.0, size=y.shape), y + 2.0 * e):
        inside = np.abs(x - y)[:, 0] <= 2.0 * e  # float rounding may step just outside
        assert np.all(rec[inside, -1] <= neighbour_classes(x, params)[inside, 0])


@given(_inferred_scene(), st.integers(0, 2**32 - 1))
def test_neighbour_classes_rise_with_the_reading_and_missing_is_the_top_class(
    scene: tuple[np.ndarray, ShieldParams, int, np.ndarray], seed: int
) -> None:
    _, params, _, _ = scene
    assert params.caps is not None
    rng = np.random.default_rng(seed)
    top = 2.0 * float(params.free_ranges[-1])
    r = np.sort(np.concatenate([rng.uniform(-0.1, top, 200), _tie_readings(params),
                                [-np.inf, 0.0, np.inf]]))  # fmt: skip
    k = neighbour_classes(r[None, :], params)[0]
    assert np.all(np.diff(k) >= 0)
    assert k.min() >= 0 and k.max() <= len(params.caps)
    with_nan = neighbour_classes(np.array([[np.nan, r[0]], [0.3, np.nan]]), params)
    assert with_nan[0, 0] == len(params.caps) and with_nan[1, 1] == len(params.caps)


# --- records and inputs -------------------------------------------------------------------


def _inputs(
    params: ShieldParams, b: int = 5, h: int = 3, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Random readings (B, H) with one missing, set-points, own and neighbour records."""
    assert params.caps is not None
    rng, n = np.random.default_rng(seed), len(params.caps)
    r = rng.uniform(0.3, 1.5, size=(b, h))
    r[0, 0] = np.nan
    q = rng.uniform(-0.2, 0.2, size=(b, 3))
    recent = rng.integers(0, n + 1, size=(b, params.memory - 1))
    seen = rng.integers(0, n + 1, size=(b, params.memory - 1, h))
    return r, q, recent, seen


def test_the_neighbour_record_drops_the_oldest_and_appends_this_tick() -> None:
    r, q, recent, seen = _inputs(_TWO)
    before = seen.copy()
    out = shield_inferred(r, q, recent, seen, _TWO)
    assert out[3].shape == seen.shape and out[3].dtype == np.intp
    np.testing.assert_array_equal(out[3][:, :-1], before[:, 1:])
    np.testing.assert_array_equal(out[3][:, -1], neighbour_classes(r, _TWO))
    np.testing.assert_array_equal(seen, before)  # the input record is not written to
    # the own record shifts as the graded rule's does
    graded = dataclasses.replace(_TWO, infer=False, rest_length=None)
    np.testing.assert_array_equal(out[2][:, :-1], shield_graded(r, q, recent, graded)[2][:, :-1])


def test_the_record_holds_a_neighbour_class_for_memory_ticks() -> None:
    """A neighbour read far (class 2) and then near: it is charged L_2 until the far reading
    leaves the last ``memory`` (3) ticks, then the class of the near reading."""
    far, near = np.array([[2.0]]), np.array([[0.62]])
    # near: K(0.66) = 1 (N(0.66 - 0.3 - 0.1) = N(0.26) = 1); go with L_1 needs 0.62 - 0.3
    # - hat >= 0.1: no with hat = L_2 = 0.3, yes with hat = L_1 = 0.1
    assert neighbour_classes(near, _TWO)[0, 0] == 1
    q, rec, seen = np.array([[0.03, 0.0, 0.0]]), np.zeros((1, 2), np.intp), np.zeros((1, 2, 1), int)
    _, stopped, rec, seen = shield_inferred(far, q, rec, seen, _TWO)
    assert not stopped[0] and seen[0, -1, 0] == 2
    went = []
    for _ in range(3):
        out, stopped, rec, seen = shield_inferred(near, q, rec, seen, _TWO)
        went.append(float(np.linalg.norm(out)))
    assert went == pytest.approx([0.0, 0.0, 0.03])


def test_memory_one_keeps_an_empty_record_and_uses_this_tick_only() -> None:
    """With memory 1 the records are (B, 0) and (B, 0, H), and the decisions are those of a
    longer memory whose records are all zero (only this tick's readings count)."""
    one = dataclasses.replace(_TWO, memory=1)
    r, q, _, _ = _inputs(_TWO, b=40, seed=2)
    q_1, stop_1, rec_1, seen_1 = shield_inferred(r, q, np.zeros((40, 0), np.intp),
                                                 np.zeros((40, 0, 3), np.intp), one)  # fmt: skip
    assert rec_1.shape == (40, 0) and seen_1.shape == (40, 0, 3)
    q_3, stop_3, _, _ = shield_inferred(r, q, np.zeros((40, 2), np.intp),
                                        np.zeros((40, 2, 3), np.intp), _TWO)  # fmt: skip
    np.testing.assert_array_equal(q_1, q_3)
    np.testing.assert_array_equal(stop_1, stop_3)
    assert stop_1.any() and not stop_1.all()


@pytest.mark.parametrize(
    ("change", "error", "match"),
    [
        ({"ranges": np.ones(5)}, ShapeError, r"\(B, H\)"),
        ({"setpoint": np.zeros((4, 3))}, ShapeError, r"setpoint must have shape \(5, 3\)"),
        ({"recent": np.zeros((5, 1), np.intp)}, ShapeError, r"recent must be integer"),
        ({"recent": np.zeros((5, 2))}, ShapeError, r"recent must be integer"),
        ({"seen": np.zeros((5, 2, 2), np.intp)}, ShapeError, r"seen must be integer .*\(5, 2, 3\)"),
        ({"seen": np.zeros((5, 2, 3))}, ShapeError, r"seen must be integer"),
        ({"seen": np.zeros((5, 3), np.intp)}, ShapeError, r"seen must be integer"),
        ({"recent": np.full((5, 2), 3, np.intp)}, ValueError, r"recent classes .* 0 \.\. 2"),
        ({"seen": np.full((5, 2, 3), 3, np.intp)}, ValueError, r"seen classes .* -1 \.\. 2"),
        ({"seen": np.full((5, 2, 3), -2, np.intp)}, ValueError, r"seen classes .* -1 \.\. 2"),
    ],
)
def test_bad_inputs_raise_and_leave_the_records_as_they_were(
    change: dict[str, np.ndarray], error: type[Exception], match: str
) -> None:
    r, q, recent, seen = _inputs(_TWO)
    args = {"ranges": r, "setpoint": q, "recent": recent, "seen": seen, **change}
    kept = {k: v.copy() for k, v in args.items()}
    with pytest.raises(error, match=match):
        shield_inferred(args["ranges"], args["setpoint"], args["recent"], args["seen"], _TWO)
    for k, v in args.items():
        np.testing.assert_array_equal(v, kept[k])


def test_shield_inferred_needs_params_with_infer() -> None:
    graded = dataclasses.replace(_TWO, infer=False)
    r, q, recent, seen = _inputs(_TWO)
    with pytest.raises(ValueError, match="infer=True"):
        shield_inferred(r, q, recent, seen, graded)
    with pytest.raises(ValueError, match="infer=True"):
        shield_inferred(r, q, np.zeros((5, 0), np.intp), np.zeros((5, 0, 3), np.intp),
                        ShieldParams())  # fmt: skip


@pytest.mark.parametrize(
    ("over", "error", "match"),
    [
        ({"infer": True}, ValueError, "infer needs the graded rule"),
        ({"infer": True, "rest_length": 0.05}, ValueError, "infer needs the graded rule"),
        ({"caps": (0.05, 0.2), "stop_lengths": (0.1, 0.3), "infer": True}, ValueError,
         "rest_length"),
        ({"caps": (0.05, 0.2), "stop_lengths": (0.1, 0.3), "infer": True, "rest_length": 0.11},
         ValueError, r"rest_length must be <= the lowest stop length 0\.1"),
        ({"caps": (0.05,), "stop_lengths": (0.1,), "infer": True, "rest_length": -0.01},
         ValueError, "rest_length"),
        ({"caps": (0.05,), "stop_lengths": (0.1,), "infer": True, "rest_length": float("nan")},
         ValueError, "rest_length"),
        ({"caps": (0.05,), "stop_lengths": (0.1,), "infer": 1, "rest_length": 0.05}, TypeError,
         "infer must be a bool"),
        ({"infer": "yes"}, TypeError, "infer must be a bool"),
    ],
)  # fmt: skip
def test_inferred_params_are_validated(
    over: dict[str, object], error: type[Exception], match: str
) -> None:
    with pytest.raises(error, match=match):
        ShieldParams(**over)  # type: ignore[arg-type]


def test_class_lengths_lists_the_rest_length_first_and_needs_it() -> None:
    assert _TWO.class_lengths.tolist() == pytest.approx([0.05, 0.1, 0.3])
    assert dataclasses.replace(_TWO, rest_length=0.1).class_lengths[0] == 0.1  # L_0 = L_1 ok
    with pytest.raises(ValueError, match="class_lengths needs"):
        _ = dataclasses.replace(_TWO, infer=False, rest_length=None).class_lengths


# --- wiring into the agent ----------------------------------------------------------------


def _flock_ranges(p: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(N, N) channels of a flock: the N - 1 neighbours in index order, then the target, m."""
    n = len(p)
    others = np.array([[j for j in range(n) if j != i] for i in range(n)])
    nb = pairwise(p)[np.arange(n)[:, None], others]
    return np.concatenate([nb, np.linalg.norm(p - target, axis=1)[:, None]], axis=1)


def test_agent_step_runs_the_inferred_shield_on_a_small_flock() -> None:
    """Three drones, four ticks: each decision is the plain policy's set-point passed through
    :func:`shield_inferred` with the state's records, the neighbour record of the neighbour
    channels shifts, and the target channel's record stays zero."""
    p = np.array([[0.0, 0.0, 0.0], [0.45, 0.0, 0.0], [0.0, 2.5, 0.0]])  # 0 and 1 stop
    target = np.array([4.0, 4.0, 0.0])
    shielded = AgentPolicy(layout=ChannelLayout(2), shield=_TWO)
    plain = AgentPolicy(layout=ChannelLayout(2))
    state = init_agent_state(3, 3, policy=shielded)
    assert state.shield.seen.shape == (3, 2, 3)
    stopped_any, went_any = False, False
    for tick in range(4):
        obs = AgentObservation.build(0.05 * tick, _flock_ranges(p, target), np.zeros((3, 3)))
        dec, new = agent_step(state, obs, shielded, np.random.default_rng(tick))
        want, _ = agent_step(state, obs, plain, np.random.default_rng(tick))
        nb = obs.ranges[:, :2]
        expect = shield_inferred(nb, want.setpoint, state.shield.recent,
                                 state.shield.seen[:, :, :2], _TWO)  # fmt: skip
        np.testing.assert_array_equal(dec.setpoint, expect[0])
        assert dec.stopped is not None and dec.stopped.tolist() == expect[1].tolist()
        np.testing.assert_array_equal(new.shield.recent, expect[2])
        np.testing.assert_array_equal(new.shield.seen[:, -1, :2], neighbour_classes(nb, _TWO))
        np.testing.assert_array_equal(new.shield.seen[:, :-1], state.shield.seen[:, 1:])
        np.testing.assert_array_equal(new.shield.seen[:, :, 2], 0)
        stopped_any |= bool(dec.stopped.any())
        went_any |= bool((~dec.stopped).any())
        p = p + dec.setpoint
        state = new
    assert stopped_any and went_any


def test_agent_step_checks_the_shape_of_the_neighbour_record() -> None:
    policy = AgentPolicy(layout=ChannelLayout(1), shield=_TWO)
    obs = AgentObservation.build(0.0, [[0.8, 4.0], [3.0, 4.0]], np.zeros((2, 3)))
    state = init_agent_state(2, 2, policy=policy)
    wrong = dataclasses.replace(
        state, shield=dataclasses.replace(state.shield, seen=np.zeros((2, 2, 1), np.intp))
    )
    with pytest.raises(ShapeError, match=r"neighbour record must have shape \(2, 2, 2\)"):
        agent_step(wrong, obs, policy, np.random.default_rng(3))
    np.testing.assert_array_equal(wrong.shield.seen, 0)
    assert wrong.shield.seen.shape == (2, 2, 1)  # the rejected state is as it was
    with pytest.raises(ShapeError, match="shield record"):  # memory 1 state, memory 3 shield
        agent_step(init_agent_state(2, 2), obs, policy, np.random.default_rng(3))
    dec, new = agent_step(state, obs, policy, np.random.default_rng(3))
    assert new.shield.seen.shape == (2, 2, 2) and dec.stopped is not None
