"""The shield's parameters: the bounds it relies on and the tables derived from them.

:class:`ShieldParams` holds assumptions A1-A4 (and A2g of the graded rule) of
:mod:`ephemeral.shield` as numbers, validated on construction, and derives the thresholds
the rules compare readings with (``free_range``, ``free_ranges``, ``class_thresholds``,
``class_breaks``, ``give_way_range``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

__all__ = ["ShieldParams"]

FloatArray = NDArray[np.float64]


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
    window : int
        Readings per channel the shield decides on, k >= 1 ticks: with k > 1 each channel's
        reading is the mean of its last k readings (NaN until it has k present ones), and
        ``range_error`` must bound that mean's error against the distance now, which
        includes the motion since the readings: at least ``relative_speed tick (k - 1) / 2``
        (:attr:`window_motion`, :meth:`check_window`;
        :func:`ephemeral.shield.risk.window_margin`). Default 1: the present reading alone.
    relative_speed : float
        Bound on the rate of change of a true distance, m/s, >= 0, used with ``window > 1``
        (assumption A5). Default 1.7: twice the largest drone speed measured in the default
        flock (``papers/robust_shield.md``).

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
    window: int = 1
    relative_speed: float = 1.7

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
        self._check_window()
        self._check_graded()

    def _check_window(self) -> None:
        w = self.window
        if isinstance(w, bool) or not isinstance(w, int | np.integer) or w < 1:
            raise ValueError(f"window must be an integer >= 1 readings, got {w!r}")
        _finite_at_least("relative_speed", self.relative_speed, 0.0, False, "m/s")

    @property
    def window_motion(self) -> float:
        """``relative_speed tick (window - 1) / 2``, m: the most a true distance can have
        changed between the window's mean reading time and now, the part of ``range_error``
        that the window's motion takes (0 for ``window = 1``)."""
        return self.relative_speed * self.tick * (int(self.window) - 1) / 2.0

    def check_window(self) -> None:
        """Whether ``range_error`` covers :attr:`window_motion` (the shield checks it before
        its first tick, :func:`ephemeral.shield.check_shield_state`; a config that embeds
        the record with another ``range_error`` checks the record it deploys).

        Raises
        ------
        ValueError
            ``range_error`` below :attr:`window_motion`.
        """
        if self.range_error < self.window_motion:
            raise ValueError(
                f"range_error must cover the motion over the window of {self.window} readings, "
                f"at least relative_speed tick (window - 1) / 2 = {self.window_motion:.4g} m, "
                f"got {self.range_error!r}"
            )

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
