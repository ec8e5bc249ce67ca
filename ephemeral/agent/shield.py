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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ephemeral.errors import ShapeError

__all__ = ["ShieldParams", "shield_free", "shield_setpoint"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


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

    def __post_init__(self) -> None:
        _finite_at_least("dist_thr", self.dist_thr, 0.0, True, "m")
        _finite_at_least("range_error", self.range_error, 0.0, False, "m")
        _finite_at_least("speed_limit", self.speed_limit, 0.0, True, "m/s")
        _finite_at_least("braking_distance", self.braking_distance, 0.0, False, "m")
        _finite_at_least("tick", self.tick, 0.0, True, "s")
        _finite_at_least("delay", self.delay, 0.0, False, "s")
        if self.max_step is not None:
            _finite_at_least("max_step", self.max_step, 0.0, True, "m")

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
