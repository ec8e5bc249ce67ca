"""A range-only safety shield: stop when a neighbour may be within reach (an extension).

The shield runs after the choice of :func:`ephemeral.agent.agent_step` and needs nothing but
the agent's own neighbour ranges (no bearings, no basis): it works during blind exploration
and under dropouts. Per agent and tick:

* the set-point is shortened to at most ``max_step`` (m) when a cap is set;
* the agent is *free* when every neighbour range is present and
  ``r_measured - range_error >= dist_thr + 2 stop_length``; a free agent keeps its
  set-point, any other one commands the zero displacement (stop, hold where it is).

``stop_length = speed_limit (tick + delay) + braking_distance`` bounds the path a drone can
still fly from the tick at which it decides to the moment it is at rest, if every later
set-point is zero: at most one tick plus the reaction delay at the speed limit, then the
braking distance.

Why it is safe (both agents of every pair run this rule; assumptions A1-A4)::

    A1  every reading r~_ij of a present range satisfies |r~_ij - r_ij| <= range_error;
    A2  a drone's path length from a tick on, while every later set-point is zero,
        is at most stop_length (the LLC's speed limit, reaction delay and braking);
    A3  at the switch-on every drone is at rest (hover) and every pair is >= dist_thr apart;
    A4  the readings of tick k are the distances at the tick's time t_k.

Take a pair (i, j) and a time t. If neither went (was free) at any tick up to t, both have
been stopped since the switch-on and are at rest (A2, A3 with a zero stop length at rest):
the separation is the initial one. Otherwise let k be the last tick up to t at which either
went, say i. Then ``r_ij(t_k) >= r~_ij - range_error >= dist_thr + 2 stop_length`` (A1, A4);
since t_k neither goes again before t, so each has flown at most ``stop_length`` since t_k
(A2; j's last go was at or before t_k, so its remaining path from t_k is shorter still), and
by the triangle inequality ``r_ij(t) >= r_ij(t_k) - 2 stop_length >= dist_thr``. The argument
is pairwise, so it holds for any number K of neighbours and whatever the neighbours do within
the rule. :func:`analysis.formal.shield_proofs.shield_separation` checks it with z3;
``papers/formal_notes.md`` lists where A1 and A2 hold in the simulation.

The price: an agent with a neighbour closer than ``free_range`` stops until that neighbour
leaves; two stopped agents stay where they are. The shield trades motion for a guarantee.

**Graded rule** (``ShieldParams.caps``; :func:`shield_graded`). Classes c = 1..n with caps
``s_1 < ... < s_n`` (m) and stop lengths ``L_1 < ... < L_n`` (m). A set-point of length
``|q|`` has the lowest class c with ``|q| <= s_c`` (class 0: the zero set-point). An agent's
own class at tick k is the highest class of its set-points of ticks ``k - m + 1 .. k``
(``m = memory``, the new one included). It goes with the largest new cap it can afford: own
class c' such that every neighbour reading satisfies ``r~ - range_error >= dist_thr + L_c' +
L_n`` (``ShieldParams.free_ranges``), the chosen move shortened to that class's cap; if no
class is affordable (the recent record alone may be too high) it commands zero. Assumption
A2g replaces A2::

    A2g a drone's path from a tick on, while every later set-point is zero, is at most L_c
        when all its set-points of the last m ticks (that tick's included) had length
        <= s_c, and at most L_n whatever its history.

Why it is safe: let k be the last tick up to t at which i or j went, say i with own class c.
Then ``r_ij(t_k) >= dist_thr + L_c + L_n``; from t_k, i flies at most ``L_c`` (A2g) and j at
most ``L_n`` (j last went at or before t_k), so ``r_ij(t) >= dist_thr``. With one class and
memory 1 the rule is the binary one with ``stop_length = L_1``.
:func:`analysis.formal.shield_proofs.graded_separation` checks it with z3.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ephemeral.agent import _shield_kernel
from ephemeral.errors import ShapeError

__all__ = [
    "ShieldParams",
    "neighbour_classes",
    "shield_escape",
    "shield_free",
    "shield_graded",
    "shield_inferred",
    "shield_setpoint",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

#: Smallest batch B that the compiled pass serves (when numba is installed); smaller ones
#: take the array form.
_KERNEL_FROM = 1


def _finite_at_least(name: str, value: float, low: float, strict: bool, unit: str) -> None:
    ok = math.isfinite(value) and (value > low if strict else value >= low)
    if not ok:
        op = ">" if strict else ">="
        raise ValueError(f"{name} must be a finite number {op} {low:g} {unit}, got {value!r}")


@dataclass(frozen=True)
class ShieldParams:
    """The bounds the shield relies on, validated on construction.

    The defaults are the simulation's Crazyflie model capped at 0.15 m per set-point
    (``papers/formal_notes.md`` Section 5: its LLC then flies at most 0.4 m/s and stops within
    0.18 m), the 17 Hz tick and 3 sigma of 0.1 m range noise (not a bound for Gaussian noise).

    Attributes
    ----------
    dist_thr : float
        Separation to keep, m, > 0 (seed Eq. 23: ``2 r_drone + r_safety``, 0.28 m).
    range_error : float
        Bound on the error of a present range reading, m, >= 0 (assumption A1).
    speed_limit : float
        Bound on a drone's speed, m/s, > 0.
    braking_distance : float
        Path a drone flies from the moment a stop takes effect until it is at rest, from any
        speed up to ``speed_limit``, m, >= 0.
    tick : float
        Time between two decisions, s, > 0.
    delay : float
        Reaction delay from a decision to the moment its set-point acts, s, >= 0.
    max_step : float or None
        Cap on the length of the set-point, m, > 0 (slows the flock and so lowers the speed
        bound a caller may assume). None: no cap.
    caps : tuple of float or None
        Graded rule: the classes' set-point caps ``s_1 < ... < s_n``, m, > 0. None (default):
        the binary rule, and ``stop_lengths`` and ``memory`` are unused. With caps,
        ``speed_limit``, ``braking_distance``, ``delay`` and ``max_step`` are unused.
    stop_lengths : tuple of float or None
        Graded rule: ``L_1 < ... < L_n``, m, >= 0, one per cap (assumption A2g).
    memory : int
        Graded rule: m, ticks (>= 1) of set-points that make up an agent's own class.
    reset_on_stop : bool
        Whether a stopped agent's low-level controller zeroes its horizontal velocity
        integrator at every stopped tick (as a Crazyflie controller reset does; the vertical
        one, which holds the hover trim, is kept). The shield only reports the stops
        (``AgentDecision.stopped``); the loop that feeds the controller applies the reset.
        It shortens the stop, so it changes the bounds the stop lengths must come from
        (:func:`dynamics.control_design.graded_stop_lengths` with ``reset_on_stop``).
        Default False: no reset.
    brake_on_stop : bool
        Whether a stopped agent's low-level controller gets a velocity set-point of zero
        instead of the zero displacement (its velocity loop brakes; the other agents keep
        their set-points). As with ``reset_on_stop``, the shield only reports the stops and
        the loop applies the brake; the braking distance or stop lengths must then come from
        the braking stop (:func:`dynamics.brake.brake_paths`), which on the simulated
        Crazyflie is not shorter than the position hold (``papers/formal_notes.md`` 5.1).
        Default False: no brake.
    infer : bool
        Graded rule only: bound each neighbour's stop path by the class its range allows
        (:func:`shield_inferred`) instead of the top class's ``L_n``. Default False.
    rest_length : float or None
        Graded rule with ``infer``: ``L_0``, m, ``0 <= L_0 <= L_1``, the bound of assumption
        A2g for a drone whose set-points of the last ``memory`` ticks were all zero (only the
        older ones, at most ``s_n``, still move it). None: not given (needed with ``infer``).
    give_way : bool
        Inferred rule only: a way out of the mutual stop. Below ``give_way_range`` no agent
        of a pair can move against the other (each must charge the other at least ``L_1``);
        with ``give_way`` the agent that gives way (the higher flock index) must stop there,
        so the other may charge it ``L_0`` and move with a low class. Default False.
    escape_wait : int or None
        With ``give_way``: W, ticks (>= 1), the escape from a stop below
        ``dist_thr + e + L_0 + L_1`` (:func:`shield_escape`). None (default): no escape.
    escape_rest : float or None
        With ``escape_wait``: R, m, >= 0, the path bound of a drone whose set-points of the
        last W ticks were zero (:func:`dynamics.control_design.escape_bounds`).
    escape_gain : float or None
        With ``escape_wait``: g, m per m of set-point, > 0: a drone that commands a set-point
        of length s after W zero ones flies at most ``g s + R`` (``escape_bounds``);
        ``g s_1 + R <= L_1`` (an escape is charged as class 1 by its neighbours).

    Raises
    ------
    ValueError
        A bound outside its range, caps and stop lengths not strictly increasing or of
        different lengths, or a memory that is not an integer >= 1.
    TypeError
        ``reset_on_stop`` or ``brake_on_stop`` not a bool.

    Examples
    --------
    >>> p = ShieldParams(dist_thr=0.28, range_error=0.02, speed_limit=1.0,
    ...                  braking_distance=0.3, tick=0.05, delay=0.0)
    >>> round(p.stop_length, 3), round(p.free_range, 3)
    (0.35, 1.0)
    """

    dist_thr: float = 0.28
    range_error: float = 0.3
    speed_limit: float = 0.4
    braking_distance: float = 0.18
    tick: float = 0.058
    delay: float = 0.0
    max_step: float | None = 0.15
    caps: tuple[float, ...] | None = None
    stop_lengths: tuple[float, ...] | None = None
    memory: int = 1
    reset_on_stop: bool = False
    brake_on_stop: bool = False
    infer: bool = False
    rest_length: float | None = None
    give_way: bool = False
    escape_wait: int | None = None
    escape_rest: float | None = None
    escape_gain: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.reset_on_stop, bool | np.bool_):
            raise TypeError(f"reset_on_stop must be a bool, got {self.reset_on_stop!r}")
        if not isinstance(self.brake_on_stop, bool | np.bool_):
            raise TypeError(f"brake_on_stop must be a bool, got {self.brake_on_stop!r}")
        for name in ("infer", "give_way"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise TypeError(f"{name} must be a bool, got {getattr(self, name)!r}")
        _finite_at_least("dist_thr", self.dist_thr, 0.0, True, "m")
        _finite_at_least("range_error", self.range_error, 0.0, False, "m")
        _finite_at_least("speed_limit", self.speed_limit, 0.0, True, "m/s")
        _finite_at_least("braking_distance", self.braking_distance, 0.0, False, "m")
        _finite_at_least("tick", self.tick, 0.0, True, "s")
        _finite_at_least("delay", self.delay, 0.0, False, "s")
        if self.max_step is not None:
            _finite_at_least("max_step", self.max_step, 0.0, True, "m")
        self._check_graded()

    def _check_graded(self) -> None:
        if isinstance(self.memory, bool) or not isinstance(self.memory, int) or self.memory < 1:
            raise ValueError(f"memory must be an integer >= 1 ticks, got {self.memory!r}")
        if self.caps is None and self.stop_lengths is None:
            self._check_inferred(None)
            return
        if self.caps is None or self.stop_lengths is None:
            raise ValueError("caps and stop_lengths must be given together (graded rule)")
        caps, lengths = tuple(self.caps), tuple(self.stop_lengths)
        if len(caps) < 1 or len(caps) != len(lengths):
            raise ValueError(
                f"caps and stop_lengths must be non-empty and of one length, got "
                f"{len(caps)} and {len(lengths)}"
            )
        for c, ell in zip(caps, lengths, strict=True):
            _finite_at_least("each cap", float(c), 0.0, True, "m")
            _finite_at_least("each stop length", float(ell), 0.0, False, "m")
        if any(b <= a for seq in (caps, lengths) for a, b in itertools.pairwise(seq)):
            raise ValueError(
                f"caps and stop_lengths must be strictly increasing, got {caps} and {lengths}"
            )
        self._check_inferred(lengths)

    def _check_inferred(self, lengths: tuple[float, ...] | None) -> None:
        if self.rest_length is not None:
            _finite_at_least("rest_length", float(self.rest_length), 0.0, False, "m")
        if self.give_way and not self.infer:
            raise ValueError("give_way needs infer")
        self._check_escape(lengths)
        if not self.infer:
            return
        if lengths is None or self.rest_length is None:
            raise ValueError("infer needs the graded rule (caps, stop_lengths) and rest_length")
        if not self.rest_length <= lengths[0]:
            raise ValueError(
                f"rest_length must be <= the lowest stop length {lengths[0]} m, got "
                f"{self.rest_length!r}"
            )

    @property
    def graded(self) -> bool:
        """True when the graded rule is in use (``caps`` given)."""
        return self.caps is not None

    @property
    def free_ranges(self) -> FloatArray:
        """Graded rule: (n,) smallest measured range at which an agent of own class c may
        move, ``dist_thr + range_error + L_c + L_n``, m."""
        if self.stop_lengths is None:
            raise ValueError("free_ranges needs the graded rule (caps and stop_lengths)")
        ell = np.asarray(self.stop_lengths, dtype=np.float64)
        return np.asarray(self.dist_thr + self.range_error + ell + ell[-1], dtype=np.float64)

    def _check_escape(self, lengths: tuple[float, ...] | None) -> None:
        fields = (self.escape_wait, self.escape_rest, self.escape_gain)
        if all(f is None for f in fields):
            return
        if any(f is None for f in fields) or not self.give_way or lengths is None:
            raise ValueError("escape_wait, escape_rest and escape_gain go together, with give_way")
        w = self.escape_wait
        if isinstance(w, bool) or not isinstance(w, int | np.integer) or w < 1:
            raise ValueError(f"escape_wait must be an integer >= 1 ticks, got {w!r}")
        _finite_at_least("escape_rest", float(self.escape_rest or 0.0), 0.0, False, "m")
        _finite_at_least("escape_gain", float(self.escape_gain or 0.0), 0.0, True, "m/m")
        assert self.caps is not None and self.escape_gain is not None
        # an escape is a class-1 move: others charge it L_1, so its own bound must fit in L_1
        worst = self.escape_gain * self.caps[0] + float(self.escape_rest or 0.0)
        if worst > lengths[0]:
            raise ValueError(
                f"escape_gain s_1 + escape_rest must not exceed the class-1 stop length "
                f"{lengths[0]} m (neighbours charge an escape as class 1), got {worst}"
            )

    @property
    def give_way_range(self) -> float:
        """Inferred rule: ``dist_thr + e + 2 L_1``, m, below which no agent can afford a class
        against a neighbour whatever it infers (and, with ``give_way``, must stop for one it
        gives way to)."""
        if self.stop_lengths is None:
            raise ValueError("give_way_range needs the graded rule")
        return self.dist_thr + self.range_error + 2.0 * float(self.stop_lengths[0])

    @cached_property
    def class_lengths(self) -> FloatArray:
        """Graded rule with ``rest_length``: (n + 1,) ``L_0, L_1, ..., L_n``, m (read-only)."""
        if self.stop_lengths is None or self.rest_length is None:
            raise ValueError("class_lengths needs the graded rule and rest_length")
        out = np.asarray([self.rest_length, *self.stop_lengths], dtype=np.float64)
        out.flags.writeable = False
        return out

    @cached_property
    def class_thresholds(self) -> FloatArray:
        """Inferred rule: (n + 1, n) ``dist_thr + e + L_c + L_k`` (row k = 0 .. n, column
        c = 1 .. n, summed in the order of :attr:`free_ranges`), m (read-only): a reading at
        least entry (k, c) affords own class c against a neighbour charged ``L_k``."""
        ell = self.class_lengths
        out = self.dist_thr + self.range_error + ell[None, 1:] + ell[:, None]
        out.flags.writeable = False
        return np.asarray(out, dtype=np.float64)

    @cached_property
    def class_breaks(self) -> FloatArray:
        """Inferred rule: (n,) readings at which ``K`` of :func:`neighbour_classes` steps up,
        m (read-only): ``K(x) >= k + 1`` exactly when ``x`` is at least entry k, the largest
        of ``class_thresholds[j, j + 1]`` over j <= k."""
        need = self.class_thresholds
        k = np.arange(need.shape[1])
        out = np.maximum.accumulate(need[k, k])
        out.flags.writeable = False
        return np.asarray(out, dtype=np.float64)

    @property
    def stop_length(self) -> float:
        """Path a drone may still fly after a decision once it stops, m (assumption A2)."""
        return self.speed_limit * (self.tick + self.delay) + self.braking_distance

    @property
    def free_range(self) -> float:
        """Smallest measured range at which an agent may move, m."""
        return self.dist_thr + self.range_error + 2.0 * self.stop_length


def shield_free(ranges: FloatArray, params: ShieldParams) -> BoolArray:
    """Which agents may move: every neighbour range present and at least ``free_range``.

    Parameters
    ----------
    ranges : (B, H) float
        Measured neighbour ranges, m; NaN where a reading is missing (the worst case: the
        neighbour may be anywhere, so the agent is not free).
    params : ShieldParams

    Returns
    -------
    (B,) bool

    Raises
    ------
    ShapeError
        ``ranges`` is not two-dimensional.

    Examples
    --------
    >>> p = ShieldParams(range_error=0.0, braking_distance=0.0, speed_limit=1.0, tick=0.1)
    >>> shield_free(np.array([[0.49, 3.0], [0.49, np.nan], [0.47, 3.0]]), p).tolist()
    [True, False, False]
    """
    r = np.asarray(ranges, dtype=np.float64)
    if r.ndim != 2:
        raise ShapeError(f"ranges must have shape (B, H), found {r.shape}")
    # NaN compares False: a missing reading never frees an agent
    return np.asarray(np.all(r >= params.free_range, axis=1), dtype=np.bool_)


def shield_setpoint(
    ranges: FloatArray, setpoint: FloatArray, params: ShieldParams
) -> tuple[FloatArray, BoolArray]:
    """The shielded set-point: capped at ``max_step``, zero unless the agent is free.

    Parameters
    ----------
    ranges : (B, H) float
        Measured neighbour ranges, m (NaN: missing); not the target or obstacle channels.
    setpoint : (B, 3) float
        The chosen displacement set-points, m, odometry frame.
    params : ShieldParams

    Returns
    -------
    setpoint : (B, 3) float
        m, odometry frame; a new array.
    stopped : (B,) bool
        Agents the shield stopped.

    Raises
    ------
    ShapeError
        ``setpoint`` is not (B, 3) for the B rows of ``ranges``.

    Examples
    --------
    >>> p = ShieldParams(range_error=0.0, braking_distance=0.0, speed_limit=1.0, tick=0.1,
    ...                  max_step=0.1)
    >>> q, stopped = shield_setpoint(np.array([[3.0], [0.3]]), np.full((2, 3), 0.2), p)
    >>> np.round(np.linalg.norm(q, axis=1), 3).tolist(), stopped.tolist()
    ([0.1, 0.0], [False, True])
    """
    free = shield_free(ranges, params)
    q = np.asarray(setpoint, dtype=np.float64)
    if q.shape != (free.shape[0], 3):
        raise ShapeError(f"setpoint must have shape ({free.shape[0]}, 3), found {q.shape}")
    if params.max_step is not None:
        norm = np.linalg.norm(q, axis=1, keepdims=True)
        scale = np.minimum(1.0, params.max_step / np.maximum(norm, np.finfo(float).tiny))
        q = q * scale
    return np.where(free[:, None], q, 0.0), ~free


def shield_graded(
    ranges: FloatArray, setpoint: FloatArray, recent: IntArray, params: ShieldParams
) -> tuple[FloatArray, BoolArray, IntArray]:
    """The graded shield: the largest cap each agent can afford, zero if none (A2g).

    Parameters
    ----------
    ranges : (B, H) float
        Measured neighbour ranges, m (NaN: missing, which stops the agent).
    setpoint : (B, 3) float
        The chosen displacement set-points, m, odometry frame.
    recent : (B, memory - 1) int
        Classes (0 .. n; 0 the zero set-point) of each agent's last ``memory - 1`` set-points,
        oldest first (zeros at the switch-on: at rest, assumption A3).
    params : ShieldParams
        With ``caps`` and ``stop_lengths``.

    Returns
    -------
    setpoint : (B, 3) float
        m, odometry frame; a new array.
    stopped : (B,) bool
        Agents that could afford no class and command zero.
    recent : (B, memory - 1) int
        The record for the next tick (this tick's class appended, the oldest dropped).

    Raises
    ------
    ShapeError
        ``ranges`` not (B, H), ``setpoint`` not (B, 3) or ``recent`` not (B, memory - 1).
    ValueError
        ``params`` without the graded rule, or classes in ``recent`` outside 0 .. n.

    Examples
    --------
    >>> p = ShieldParams(dist_thr=0.3, range_error=0.0, caps=(0.05, 0.2),
    ...                  stop_lengths=(0.1, 0.3), memory=2)
    >>> q, stopped, rec = shield_graded(np.array([[0.95], [0.75], [0.5]]),
    ...                                 np.full((3, 3), 0.2), np.zeros((3, 1), int), p)
    >>> np.round(np.linalg.norm(q, axis=1), 3).tolist(), stopped.tolist(), rec.ravel().tolist()
    ([0.2, 0.05, 0.0], [False, False, True], [2, 1, 0])
    """
    if params.caps is None:
        raise ValueError("shield_graded needs ShieldParams with caps and stop_lengths")
    r, q, rec, caps = _check_graded_inputs(ranges, setpoint, recent, params)
    # NaN compares False: a missing reading affords no class
    n_free = np.sum(r[:, :, None] >= params.free_ranges, axis=2).min(axis=1, initial=caps.size)
    return _graded_go(n_free, q, rec, caps)


def _check_graded_inputs(
    ranges: FloatArray, setpoint: FloatArray, recent: IntArray, params: ShieldParams
) -> tuple[FloatArray, FloatArray, IntArray, FloatArray]:
    """Validated ``ranges`` (B, H), ``setpoint`` (B, 3), ``recent`` (B, m - 1) and caps."""
    if params.caps is None:
        raise ValueError("the graded shield needs ShieldParams with caps and stop_lengths")
    r = np.asarray(ranges, dtype=np.float64)
    if r.ndim != 2:
        raise ShapeError(f"ranges must have shape (B, H), found {r.shape}")
    b, caps = r.shape[0], np.asarray(params.caps, dtype=np.float64)
    q = np.asarray(setpoint, dtype=np.float64)
    if q.shape != (b, 3):
        raise ShapeError(f"setpoint must have shape ({b}, 3), found {q.shape}")
    rec = np.asarray(recent)
    if rec.shape != (b, params.memory - 1) or not np.issubdtype(rec.dtype, np.integer):
        raise ShapeError(
            f"recent must be integer with shape ({b}, {params.memory - 1}), found "
            f"{rec.dtype} {rec.shape}"
        )
    if rec.size and (rec.min() < 0 or rec.max() > caps.size):
        raise ValueError(f"recent classes must lie in 0 .. {caps.size}")
    return r, q, rec, caps


def _graded_go(
    n_free: IntArray, q: FloatArray, rec: IntArray, caps: FloatArray
) -> tuple[FloatArray, BoolArray, IntArray]:
    """Go with the largest affordable class ``n_free`` (B,) if the own record allows it."""
    held = rec.max(axis=1, initial=0)  # own class before this tick's set-point
    go = n_free >= np.maximum(held, 1)
    norm = np.linalg.norm(q, axis=1)
    cap = caps[np.maximum(n_free, 1) - 1]
    q = q * np.minimum(1.0, cap / np.maximum(norm, np.finfo(float).tiny))[:, None]
    q = np.where(go[:, None], q, 0.0)
    length = np.minimum(norm, cap)
    cls = np.where(go & (norm > 0.0), np.searchsorted(caps, length, side="left") + 1, 0)
    new_rec = np.concatenate([rec[:, 1:], cls[:, None]], axis=1) if rec.shape[1] else rec
    return q, ~go, np.asarray(new_rec, dtype=np.intp)


def neighbour_classes(ranges: FloatArray, params: ShieldParams) -> IntArray:
    """The highest class each neighbour can be using, from this agent's reading of it.

    With ``x`` a reading and ``N(y)`` the number of classes c >= 1 with ``L_c <= y``, let
    ``K(x)`` be the smallest k in 0 .. n with ``N(x - e - dist_thr - L_k) <= k``. ``K`` does
    not decrease with x. The rule of :func:`shield_inferred` charges a neighbour read at x
    at least ``L_(K(x + 2e))`` and so goes with a class of at most
    ``N(x - e - dist_thr - L_(K(x))) <= K(x)`` (the definition of K). The two readings of a
    pair differ by at most ``2 e`` (assumption A1), so a neighbour that this agent reads at
    ``r~`` reads it at most at ``r~ + 2e`` and uses a class of at most ``K(r~ + 2e)``, the
    value returned. Both agents of every pair run the same rule with the same parameters.

    Parameters
    ----------
    ranges : (B, H) float
        Measured neighbour ranges, m (NaN: missing, no bound: class n).
    params : ShieldParams
        Graded, with ``rest_length``.

    Returns
    -------
    (B, H) int
        0 .. n.

    Examples
    --------
    >>> p = ShieldParams(dist_thr=0.3, range_error=0.0, caps=(0.05, 0.2),
    ...                  stop_lengths=(0.1, 0.3), memory=2, infer=True, rest_length=0.05)
    >>> neighbour_classes(np.array([[0.44, 0.45, 0.69, 0.71, np.nan]]), p).tolist()
    [[0, 1, 1, 2, 2]]
    """
    r = np.asarray(ranges, dtype=np.float64)
    return _class_bound(r + 2.0 * params.range_error, params)


def _class_bound(x: FloatArray, params: ShieldParams) -> IntArray:
    """``K(x)`` of :func:`neighbour_classes` (no shift), n where x is NaN."""
    # K(x) >= k + 1 iff N(x - e - dist_thr - L_j) > j for every j <= k, and N(. - L_j) > j
    # iff x >= dist_thr + e + L_(j+1) + L_j (the thresholds grow with c): the breaks; NaN
    # sorts last, so a missing reading gets n
    return np.searchsorted(params.class_breaks, x, side="right").astype(np.intp)


def shield_inferred(
    ranges: FloatArray, setpoint: FloatArray, recent: IntArray, seen: IntArray,
    params: ShieldParams, ahead: BoolArray | None = None,
) -> tuple[FloatArray, BoolArray, IntArray, IntArray]:  # fmt: skip
    """The graded shield with each neighbour's class inferred from the shared range.

    As :func:`shield_graded`, but a neighbour's stop path is not charged at the top class.
    Per neighbour h, with reading ``x_h`` (NaN: missing):

    * ``c_h`` = :func:`neighbour_classes` of ``x_h`` (``K(x_h + 2e)``), the highest class
      the neighbour can be using this tick; with ``give_way``, 0 for a neighbour that gives
      way to this agent (``ahead`` False) while ``x_h + 2e < give_way_range``;
    * ``hat_h = L_(w_h)``, ``w_h`` the highest ``c_h`` of the last ``memory`` ticks (this one
      included; -1 in the record, an unknown neighbour, counts as n).

    The agent goes with the largest own class c' such that every reading is present,
    ``x_h - e >= dist_thr + L_c' + hat_h`` and ``c' <= K(x_h)``; with ``give_way`` it stops
    while a neighbour it gives way to (``ahead`` True) is read below ``give_way_range``.

    Why it is safe (assumptions A1, A2g with class 0 (``rest_length``), A3, A4 of
    :func:`shield_graded`). *Inference*: a neighbour j's own class at a tick is at most
    ``K`` of its reading of this agent i, ``y <= x + 2e`` (A1), and K does not decrease, so
    it is at most ``K(x + 2e)``; with ``give_way``, if j gives way to i and
    ``x + 2e < give_way_range``, then ``y < give_way_range`` and j has stopped. So each of
    j's set-points of ticks ``k - m + 1 .. k`` has a class <= w_h, and by A2g its path from
    ``t_k`` on, if it stops, is at most ``hat_h``. *Separation*: let k be the last tick up to
    t at which i or j went, say i with own class c'. Then
    ``r_ij(t_k) >= dist_thr + L_c' + hat_j``; from ``t_k`` on i flies at most ``L_c'`` and j
    at most ``hat_j``, so ``r_ij(t) >= dist_thr``.
    :func:`analysis.formal.shield_proofs.inferred_separation` checks the induction with z3.

    What it frees: every ``hat_h <= L_n`` and ``K(x_h)`` is never below the class
    :func:`shield_graded` affords, so no agent that rule lets go is stopped (without
    ``give_way``'s stops, which that rule makes too). ``K`` is the least k with
    ``N(x - e - dist_thr - L_k) <= k``, so without ``give_way`` the cap ``c' <= K(x_h)`` never
    binds, and an agent whose readings stay at x goes with class ``K(x) - 1`` or ``K(x)``:
    class c needs about ``dist_thr + e + 2 L_c`` (``shield_graded``: ``dist_thr + e + L_c +
    L_n``). Below ``give_way_range`` both agents of a pair stop for each other; with
    ``give_way`` the one that does not give way moves again once it has read the other in
    that band for ``memory`` ticks, from ``dist_thr + e + L_0 + L_1`` on (with ``e = 0``).

    With numba installed the validated call runs as one compiled pass
    (:mod:`ephemeral.agent._shield_kernel`) with the same bits as the array form.

    Parameters
    ----------
    ranges, setpoint, recent, params
        As :func:`shield_graded` (``params`` with ``infer`` and ``rest_length``).
    seen : (B, memory - 1, H) int
        The ``c_h`` of the last ``memory - 1`` ticks, oldest first (zeros at the switch-on:
        every drone at rest, assumption A3; -1 where the neighbour is unknown, e.g. a channel
        that changed neighbour).
    ahead : (B, H) bool or None
        With ``give_way``: True for the neighbours this agent gives way to (a lower flock
        index). Unused without ``give_way``.

    Returns
    -------
    setpoint, stopped, recent
        As :func:`shield_graded`, but every agent whose set-point is zero counts as stopped
        (its controller then treats the tick as a stop, e.g. ``reset_on_stop``; the stop
        lengths of a class-0 window, ``rest_length``, assume that).
    seen : (B, memory - 1, H) int
        The record for the next tick.

    Raises
    ------
    ShapeError
        As :func:`shield_graded`, ``seen`` not (B, memory - 1, H) or ``ahead`` not (B, H)
        bool.
    ValueError
        ``params`` without ``infer``, classes outside 0 .. n (-1 .. n in ``seen``), or
        ``give_way`` without ``ahead``.

    Examples
    --------
    >>> p = ShieldParams(dist_thr=0.3, range_error=0.0, caps=(0.05, 0.2),
    ...                  stop_lengths=(0.1, 0.3), memory=2, infer=True, rest_length=0.05)
    >>> q, stopped, rec, seen = shield_inferred(np.array([[0.46], [0.5], [0.9]]),
    ...     np.full((3, 3), 0.2), np.zeros((3, 1), int), np.zeros((3, 1, 1), int), p)
    >>> np.round(np.linalg.norm(q, axis=1), 3).tolist(), seen.ravel().tolist()
    ([0.0, 0.05, 0.2], [1, 1, 2])
    """
    if not params.infer:
        raise ValueError("shield_inferred needs ShieldParams with infer=True")
    r, q, rec, _ = _check_graded_inputs(ranges, setpoint, recent, params)
    old = np.asarray(seen)
    _check_seen(old, r.shape, params)
    if params.give_way:
        _check_ahead(ahead, r.shape)
    if _use_kernel(r.shape[0]):
        return _inferred_compiled(r, q, rec, old, params, ahead)
    return _inferred_numpy(r, q, rec, old, params, ahead)


def _use_kernel(b: int) -> bool:
    """Whether the compiled pass (:mod:`ephemeral.agent._shield_kernel`) serves B agents."""
    return _shield_kernel.NUMBA_AVAILABLE and b >= _KERNEL_FROM


def _inferred_compiled(
    r: FloatArray, q: FloatArray, rec: IntArray, old: IntArray, params: ShieldParams,
    ahead: BoolArray | None,
) -> tuple[FloatArray, BoolArray, IntArray, IntArray]:  # fmt: skip
    """:func:`_inferred_numpy` by the compiled pass, on validated inputs (the same bits)."""
    b, h = r.shape
    m1 = params.memory - 1
    a = np.asarray(ahead) if params.give_way else np.zeros((b, h), dtype=np.bool_)
    out = (
        np.empty((b, 3)), np.empty(b, dtype=np.bool_), np.empty((b, m1), dtype=np.intp),
        np.empty((b, m1, h), dtype=np.intp),
    )  # fmt: skip
    tables = (params.class_breaks, params.class_thresholds, np.asarray(params.caps, dtype=float))
    flags = np.array([params.give_way, params.escape_wait is not None], dtype=np.intp)
    scalars = np.array([params.range_error, params.give_way_range])
    kernel, _ = _shield_kernel.get_kernels()
    kernel(
        np.ascontiguousarray(r), np.ascontiguousarray(q), np.linalg.norm(q, axis=1),
        np.ascontiguousarray(rec, dtype=np.intp), np.ascontiguousarray(old, dtype=np.intp),
        np.ascontiguousarray(a), tables, flags, scalars, out,
    )  # fmt: skip
    return out


@lru_cache(maxsize=64)
def _tick_tables(
    params: ShieldParams,
) -> tuple[tuple[FloatArray, FloatArray, FloatArray, FloatArray], IntArray, FloatArray]:
    """:func:`ephemeral.agent._shield_kernel.tick_py`'s tables, flags and scalars (m, m/m,
    ticks), read-only, cached per (frozen) parameter record: the shield runs every tick."""
    assert params.caps is not None
    caps = np.asarray(params.caps, dtype=np.float64)
    caps.flags.writeable = False
    tables = (params.class_breaks, params.class_thresholds, caps, params.class_lengths)
    flags = np.array([params.give_way, params.escape_wait is not None], dtype=np.intp)
    scalars = np.array([
        params.range_error, params.give_way_range, params.dist_thr,
        float(params.escape_rest or 0.0), float(params.escape_gain or 1.0),
        float(params.escape_wait or 0),
    ], dtype=np.float64)  # fmt: skip
    for a in (flags, scalars):
        a.flags.writeable = False
    return tables, flags, scalars


#: The last parameter record :func:`_inferred_tick` served and its :func:`_tick_tables`.
_LAST_TABLES: list[tuple[Any, Any]] = [(None, None)]

#: (1, 3, 0) stand-in for the slopes when there are none (the kernel does not read it).
_NO_SLOPES = np.empty((1, 3, 0))
_NO_SLOPES.flags.writeable = False


def _inferred_tick(
    params: ShieldParams, ranges: FloatArray, chosen: FloatArray,
    records: tuple[IntArray, IntArray, IntArray, IntArray, FloatArray], index: IntArray,
    slopes: FloatArray | None,
) -> tuple[FloatArray, BoolArray, IntArray, IntArray, IntArray, IntArray, FloatArray]:  # fmt: skip
    """:func:`shield_inferred`, and with ``escape_wait`` the escape of the closed loop, in one
    compiled pass on inputs an agent built itself (no validation; the same bits).

    Parameters
    ----------
    params : ShieldParams
        With ``infer``.
    ranges : (B, H) float
        Neighbour readings, m (NaN: missing).
    chosen : (B, 3) float
        The set-points before the shield, m, odometry frame.
    records : (recent (B, m - 1), seen (B, m - 1, K), quiet (B,), band (B, K), probe (B, 4))
        The agent state's shield records, K >= H (channels H.. are kept as they are).
    index : (B,) int
        Flock indices (agent b gives way to its channels h < index[b]).
    slopes : (B, 3, >= H) float or None
        M/P range change per metre along the odometry axes, m/m (NaN: no basis).

    Returns
    -------
    setpoint (B, 3), stopped (B,), recent, seen, quiet, band, probe
        As ``records``, for the next tick; without ``escape_wait`` quiet, band and probe
        are the given arrays.
    """
    recent, seen, quiet, band, probe = records
    hit = _LAST_TABLES[0]  # one (params, tables) pair, replaced whole: safe across threads
    if hit[0] is not params:  # one record per flight: skip the dataclass hash
        hit = (params, _tick_tables(params))
        _LAST_TABLES[0] = hit
    tables, flags, scalars = hit[1]
    b = ranges.shape[0]
    out = (
        np.empty((b, 3)), np.empty(b, dtype=np.bool_), np.empty(recent.shape, dtype=np.intp),
        np.empty(seen.shape, dtype=np.intp), np.empty(b, dtype=np.intp),
        np.empty(band.shape, dtype=np.intp), np.empty((b, 4)),
    )  # fmt: skip
    _shield_kernel.get_tick_kernel()(
        np.ascontiguousarray(ranges, dtype=np.float64),  # a view's copy is the faster pass
        np.ascontiguousarray(chosen, dtype=np.float64),
        (recent, seen, quiet, band),  # built by this pass or init_agent_state (intp)
        np.ascontiguousarray(probe, dtype=np.float64), np.ascontiguousarray(index, dtype=np.intp),
        _NO_SLOPES if slopes is None else np.ascontiguousarray(slopes, dtype=np.float64),
        slopes is not None, tables, flags, scalars, out,
    )  # fmt: skip
    if params.escape_wait is None:
        return out[0], out[1], out[2], out[3], quiet, band, probe
    return out


def _inferred_numpy(
    r: FloatArray, q: FloatArray, rec: IntArray, old: IntArray, params: ShieldParams,
    ahead: BoolArray | None,
) -> tuple[FloatArray, BoolArray, IntArray, IntArray]:  # fmt: skip
    """The array form of :func:`shield_inferred` on validated inputs (the reference)."""
    caps = np.asarray(params.caps, dtype=np.float64)
    now, window, n_free = _inferred_window(r, old, params, ahead)
    # r >= dist_thr + e + L_c' + hat, summed in the order of ShieldParams.free_ranges (so
    # that with hat = L_n the thresholds are shield_graded's to the bit); NaN affords nothing
    need = params.class_thresholds[window]  # (B, H, n)
    afford = np.sum(r[..., None] >= need, axis=2).min(axis=1, initial=caps.size)
    n_free = np.minimum(n_free, afford).astype(np.intp)
    q_out, stopped, new_rec = _graded_go(n_free, q, rec, caps)
    stopped = stopped | ~np.any(q_out != 0.0, axis=1)  # a zero set-point is a stop (A2g, reset)
    new_seen = np.concatenate([old[:, 1:], now[:, None, :]], axis=1) if old.shape[1] else old
    return q_out, stopped, new_rec, np.asarray(new_seen, dtype=np.intp)


def _inferred_window(
    r: FloatArray, old: IntArray, params: ShieldParams, ahead: BoolArray | None
) -> tuple[IntArray, IntArray, IntArray]:
    """This tick's recorded class bound per neighbour (B, H), the window's (B, H), and the
    highest own class each agent may use (B,): K of its readings, 0 when it must give way."""
    n = len(params.class_lengths) - 1
    now = neighbour_classes(r, params)
    # an agent's own class never exceeds K of its readings: its neighbours' inference holds
    n_free = _class_bound(r, params).min(axis=1, initial=n)
    if params.give_way:
        band = r + 2.0 * params.range_error < params.give_way_range  # NaN compares False
        yields = ~_check_ahead(ahead, r.shape)
        now = np.where(yields & band, 0, now)  # such a neighbour stops (the rule below)
        held = ~yields & ~(r >= params.give_way_range)
        n_free = np.where(np.any(held, axis=1), 0, n_free)
        if params.escape_wait is not None:  # a neighbour this agent stops for may escape
            now = np.where(held, np.maximum(now, 1), now)
    top = np.where(old < 0, n, old).max(axis=1, initial=0)  # -1: unknown, class n
    return now, np.maximum(now, top), n_free


def _check_seen(old: IntArray, shape: tuple[int, ...], params: ShieldParams) -> None:
    """``seen`` must be integer (B, memory - 1, H) with classes in -1 .. n."""
    b, h = shape
    if old.shape != (b, params.memory - 1, h) or not np.issubdtype(old.dtype, np.integer):
        raise ShapeError(
            f"seen must be integer with shape ({b}, {params.memory - 1}, {h}), found "
            f"{old.dtype} {old.shape}"
        )
    n = len(params.caps or ())
    if old.size and (old.min() < -1 or old.max() > n):
        raise ValueError(f"seen classes must lie in -1 .. {n} (-1: unknown)")


def _check_ahead(ahead: BoolArray | None, shape: tuple[int, ...]) -> BoolArray:
    if ahead is None:
        raise ValueError("give_way needs ahead, the neighbours each agent gives way to")
    a = np.asarray(ahead)
    if a.shape != shape or a.dtype != np.bool_:
        raise ShapeError(f"ahead must be bool with shape {shape}, found {a.dtype} {a.shape}")
    return a


def shield_escape(
    ranges: FloatArray, chosen: FloatArray,
    shielded: tuple[FloatArray, BoolArray, IntArray], seen: IntArray,
    counts: tuple[IntArray, IntArray], params: ShieldParams, ahead: BoolArray,
) -> tuple[FloatArray, BoolArray, IntArray, tuple[IntArray, IntArray]]:  # fmt: skip
    """The escape from a stop no class can leave: one short move after W still ticks.

    Below ``dist_thr + e + L_0 + L_1`` no agent of a pair can move under
    :func:`shield_inferred`, even with ``give_way``. But an agent that has stood still for W
    ticks flies at most ``R`` from then on (``escape_rest``), and one that commands a
    set-point of length s after W still ticks at most ``g s + R`` (``escape_gain``;
    assumption A2g in its superposition form, :func:`dynamics.control_design.escape_bounds`).
    So an agent i that :func:`shield_inferred` stopped *escapes*, with its chosen move
    shortened to ``s = min(s_1, min_h (x_h - e - dist_thr - hat'_h - R) / g) > 0``, when:

    * its own set-points of the last W ticks were zero (``counts[0] >= W``);
    * no neighbour it gives way to is read below ``give_way_range`` (it is not held);
    * every reading is present, and each neighbour either gives way to i and has been read
      with ``x + 2e < give_way_range`` at this tick and the W - 1 before (so it has stood
      still for W ticks: ``hat' = R``), or is charged its ``hat`` of :func:`shield_inferred`
      and allows class 1 (``K(x_h) >= 1``, so its inference of i holds; a neighbour that
      gives way to i and reads i in the band records class 1 for it instead).

    Why it is safe: for each pair, at the escape tick ``r >= dist_thr + (g s + R) + hat'``
    and each side's bound holds from then on, as in :func:`shield_inferred`; a neighbour
    that escapes at the same tick is charged at least ``L_1`` (its record of class 1), which
    covers its escape since ``g s_1 + R <= L_1`` (checked by :class:`ShieldParams`). Escapes
    of one agent are at least W + 1 ticks apart.

    With numba installed the validated call runs as one compiled pass
    (:mod:`ephemeral.agent._shield_kernel`) with the same bits as the array form.

    Parameters
    ----------
    ranges : (B, H) float
        Neighbour readings, m (NaN: missing).
    chosen : (B, 3) float
        The set-points before the shield, m, odometry frame.
    shielded : (setpoint (B, 3), stopped (B,), recent (B, memory - 1))
        :func:`shield_inferred`'s result for this tick.
    seen : (B, memory - 1, H) int
        The record :func:`shield_inferred` was given this tick (before its update).
    counts : (quiet (B,), band (B, H)) int
        Ticks before this one with a zero own set-point, and with that neighbour giving way
        in the band, in a row (both capped at W; zeros at the switch-on).
    params : ShieldParams
        With ``escape_wait``.
    ahead : (B, H) bool
        The neighbours each agent gives way to.

    Returns
    -------
    setpoint : (B, 3) float
    stopped : (B,) bool
        Stopped and not escaping.
    recent : (B, memory - 1) int
        With class 1 for this tick of the agents that escape.
    counts : (quiet (B,), band (B, H)) int
        For the next tick.

    Raises
    ------
    ValueError
        ``params`` without ``escape_wait``, or classes out of range in ``seen`` or the
        record of ``shielded``.
    ShapeError
        ``chosen``, ``shielded``, ``seen``, ``counts`` or ``ahead`` of the wrong shape.
    """
    w, rest, gain = params.escape_wait, params.escape_rest, params.escape_gain
    if w is None or rest is None or gain is None or params.caps is None:
        raise ValueError("shield_escape needs ShieldParams with escape_wait, rest and gain")
    q_s, stopped, rec = shielded
    r, _, rec, _ = _check_graded_inputs(ranges, q_s, rec, params)
    _check_seen(np.asarray(seen), r.shape, params)
    stopped = np.asarray(stopped)
    quiet, band = (np.asarray(c) for c in counts)
    q = np.asarray(chosen, dtype=np.float64)
    if q.shape != (r.shape[0], 3) or quiet.shape != r.shape[:1] or band.shape != r.shape:
        raise ShapeError(f"chosen, counts must be (B, 3), (B,), (B, H) for ranges {r.shape}")
    if stopped.shape != r.shape[:1] or stopped.dtype != np.bool_:
        raise ShapeError(f"stopped must be bool with shape {r.shape[:1]}, found {stopped.shape}")
    _check_ahead(ahead, r.shape)
    old = np.asarray(seen)
    checked = (q_s, stopped, rec)
    if _use_kernel(r.shape[0]) and _escape_fits(q_s, (quiet, band)):
        return _escape_compiled(r, q, checked, old, (quiet, band), params, ahead)
    return _escape_numpy(r, q, checked, old, (quiet, band), params, ahead)


def _escape_fits(q_s: FloatArray, counts: tuple[IntArray, IntArray]) -> bool:
    """Whether the compiled pass takes these validated arguments: a float64 set-point (as
    :func:`shield_inferred` returns) and integer counts; any other goes to the array form."""
    return np.asarray(q_s).dtype == np.float64 and all(c.dtype.kind in "iu" for c in counts)


def _escape_compiled(
    r: FloatArray, q: FloatArray, shielded: tuple[FloatArray, BoolArray, IntArray],
    old: IntArray, counts: tuple[IntArray, IntArray], params: ShieldParams, ahead: BoolArray,
) -> tuple[FloatArray, BoolArray, IntArray, tuple[IntArray, IntArray]]:  # fmt: skip
    """:func:`_escape_numpy` by the compiled pass, on validated inputs (the same bits)."""
    assert params.caps is not None and params.escape_wait is not None
    b, h = r.shape
    q_s, stopped, rec = (np.ascontiguousarray(x) for x in shielded)
    quiet, band = (np.ascontiguousarray(c, dtype=np.intp) for c in counts)
    out = (
        np.empty((b, 3)), np.empty(b, dtype=np.bool_), np.empty(rec.shape, dtype=np.intp),
        np.empty(b, dtype=np.intp), np.empty((b, h), dtype=np.intp),
    )  # fmt: skip
    tables = (params.class_breaks, params.class_lengths, np.asarray(params.caps, dtype=float))
    scalars = np.array([
        params.range_error, params.give_way_range, params.dist_thr, params.escape_rest,
        params.escape_gain, params.escape_wait,
    ], dtype=np.float64)  # fmt: skip
    _, kernel = _shield_kernel.get_kernels()
    kernel(
        np.ascontiguousarray(r), np.ascontiguousarray(q), np.linalg.norm(q, axis=1),
        (q_s, stopped, np.ascontiguousarray(rec, dtype=np.intp)),
        np.ascontiguousarray(old, dtype=np.intp), (quiet, band),
        np.ascontiguousarray(ahead), tables, scalars, out,
    )  # fmt: skip
    return out[0], out[1], out[2], (out[3], out[4])


def _escape_numpy(
    r: FloatArray, q: FloatArray, shielded: tuple[FloatArray, BoolArray, IntArray],
    old: IntArray, counts: tuple[IntArray, IntArray], params: ShieldParams, ahead: BoolArray,
) -> tuple[FloatArray, BoolArray, IntArray, tuple[IntArray, IntArray]]:  # fmt: skip
    """The array form of :func:`shield_escape` on validated inputs (the reference)."""
    w, rest, gain = params.escape_wait, params.escape_rest, params.escape_gain
    assert w is not None and rest is not None and gain is not None and params.caps is not None
    q_s, stopped, rec = shielded
    quiet, band = counts
    yields = ~_check_ahead(ahead, r.shape)
    _, window, _ = _inferred_window(r, old, params, ahead)
    e, thr = params.range_error, params.give_way_range
    in_band = yields & (r + 2.0 * e < thr)
    run = np.where(in_band, band + 1, 0)
    hat = np.where(run >= w, rest, params.class_lengths[window])
    margin = r - e - params.dist_thr - hat - rest
    room = np.where(np.isnan(margin), -np.inf, margin).min(axis=1, initial=np.inf) / gain
    length = np.minimum(params.caps[0], room)
    norm = np.linalg.norm(q, axis=1)
    ok = np.all(in_band | (_class_bound(r, params) >= 1), axis=1)
    held = np.any(~yields & ~(r >= thr), axis=1)
    esc = stopped & (quiet >= w) & ~held & ok & (length > 0.0) & (norm > 0.0)
    scale = np.minimum(1.0, length / np.maximum(norm, np.finfo(float).tiny))
    q_out = np.where(esc[:, None], q * scale[:, None], q_s)
    new_rec = np.array(rec, dtype=np.intp)
    if new_rec.shape[1]:
        new_rec[:, -1] = np.where(esc, 1, new_rec[:, -1])
    new_quiet = np.where(stopped & ~esc, np.minimum(quiet + 1, w), 0).astype(np.intp)
    return q_out, stopped & ~esc, new_rec, (new_quiet, np.minimum(run, w).astype(np.intp))
