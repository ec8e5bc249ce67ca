"""Runtime monitors of the shield's assumptions over a simulated flight.

The shield's separation proof (:mod:`ephemeral.shield`, ``papers/shield_design.md``
Section 1) rests on assumptions about the flight, not only about the rule:

* **A1** every present range reading is within ``range_error`` of the true distance at the
  tick (:func:`reading_monitor`);
* **A2 / A2g** the path a drone flies from its last go, while every later set-point is zero, is
  at most the stop length its class affords (:func:`stop_path_monitor`); the binary rule's
  stop length rests on the speed bound ``speed_limit`` (:func:`speed_monitor`), and every rule
  on the set-point cap (:func:`setpoint_monitor`);
* **A3** at the switch-on every drone is at rest and every pair at least ``dist_thr`` apart
  (:func:`switch_on_monitor`);
* the tick: the time between two decisions is the ``tick`` the bounds were computed for
  (:func:`tick_monitor`).

A monitor is a pure function of a :class:`ShieldTrace`, the per-tick record a flight leaves
when :func:`analysis.engine.loop.simulate` is given a :class:`TraceRecorder` as its observer
(the loop knows the true and the measured ranges; :class:`analysis.engine.results.FlockRun`
keeps neither). Each reports the share of ticks (of readings, for A1) where the assumption held,
so that a reader sees at once when a flight left the proof's ground; :func:`monitor_summary`
collects them. :func:`shield_stop_fraction` is the share of agent-ticks the shield stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from analysis.engine.stages import LoopContext, LoopState, Reading
from analysis.engine.world import channel_ranges, true_ranges
from ephemeral.agent import AgentDecision
from ephemeral.shield import ShieldParams

__all__ = [
    "ShieldTrace",
    "TraceRecorder",
    "assumptions_held",
    "gaussian_beyond",
    "longest_bursts",
    "monitor_summary",
    "range_rate_monitor",
    "reading_monitor",
    "setpoint_monitor",
    "shield_stop_fraction",
    "speed_monitor",
    "stop_path_monitor",
    "switch_on_monitor",
    "tick_monitor",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class ShieldTrace:
    """What a flight's monitors read: one entry per tick after the switch-on.

    R runs, T ticks, N drones, K neighbour channels (the target channel is not kept).

    Attributes
    ----------
    times : ndarray, shape (T,)
        Tick times, s after the switch-on.
    error : ndarray, shape (R, T, N, K)
        Measured minus true neighbour range, m (positive: the reading is too long, the unsafe
        side); NaN where no reading is present.
    positions : ndarray, shape (R, T, N, 3)
        True positions at the tick, world frame, m.
    velocities : ndarray, shape (R, T, N, 3)
        True velocities at the tick, world frame, m/s.
    setpoints : ndarray, shape (R, T, N, 3)
        The set-points the agents commanded (after the shield), odometry frame, m.
    stopped : ndarray of bool, shape (R, T, N)
        Agents the shield stopped (all False without a shield).
    dist_thr : float
        The separation the shield keeps, m.
    shield : ShieldParams or None
        The shield's parameters (None: no shield).
    window_error : ndarray, shape (R, T, N, K), or None
        With a shield whose ``window = k > 1``: the error of what the shield decides on, the
        mean of each channel's last k readings minus the true distance now, m (NaN until k
        readings are present); None otherwise. Worked out by the recorder from the raw
        readings, not by the shield's own code.
    """

    times: FloatArray
    error: FloatArray
    positions: FloatArray
    velocities: FloatArray
    setpoints: FloatArray
    stopped: BoolArray
    dist_thr: float
    shield: ShieldParams | None = None
    window_error: FloatArray | None = None

    def __post_init__(self) -> None:
        r, t, n = self.stopped.shape
        shapes = {"times": (self.times.shape, (t,)), "error": (self.error.shape[:3], (r, t, n)),
                  "positions": (self.positions.shape, (r, t, n, 3)),
                  "velocities": (self.velocities.shape, (r, t, n, 3)),
                  "setpoints": (self.setpoints.shape, (r, t, n, 3))}  # fmt: skip
        for name, (got, want) in shapes.items():
            if tuple(got) != want:
                raise ValueError(f"ShieldTrace.{name} must have shape {want}, got {got}")


@dataclass
class TraceRecorder:
    """An observer of :func:`analysis.engine.loop.simulate` that keeps a :class:`ShieldTrace`.

    Examples
    --------
    >>> from analysis.engine.config import SimConfig, apply_overrides
    >>> from analysis.engine.loop import simulate
    >>> cfg = apply_overrides(SimConfig(), {"flock.n_drones": 3, "timing.duration": 0.5,
    ...                                     "timing.hover_time": 0.1})
    >>> rec = TraceRecorder()
    >>> _ = simulate(cfg, seeds=[0], observer=rec)
    >>> rec.trace().error.shape
    (1, 9, 3, 2)
    """

    _rows: list[tuple[Any, ...]] = field(default_factory=list)
    _dist_thr: float = 0.0
    _shield: ShieldParams | None = None
    _past: list[FloatArray] = field(default_factory=list)
    _window: list[FloatArray] = field(default_factory=list)

    def __call__(self, ctx: LoopContext, ls: LoopState, reading: Reading,
                 decision: AgentDecision) -> None:  # fmt: skip
        """Record one tick (the loop's observer signature)."""
        r, n = ctx.n_runs, ctx.n_drones
        pos = ls.quad.pos
        if ls.slots is None:
            truth = true_ranges(pos, reading.target, ctx.others)
        else:
            truth = channel_ranges(pos, reading.target, ls.slots)
        meas = reading.ranges.reshape(r, n, -1)
        err = (meas - truth)[..., :-1]  # the target channel is not a neighbour
        shield = ctx.policy.shield
        if shield is not None and shield.window > 1:
            k = shield.window
            self._past = [*self._past[-(k - 1):], meas[..., :-1].copy()]
            if len(self._past) < k:
                self._window.append(np.full(err.shape, np.nan))
            else:  # NaN stays NaN: a missing reading leaves the mean undefined
                self._window.append(np.mean(np.stack(self._past), axis=0) - truth[..., :-1])
        stopped = (np.zeros((r, n), dtype=np.bool_) if decision.stopped is None
                   else np.asarray(decision.stopped, dtype=np.bool_).reshape(r, n))  # fmt: skip
        self._rows.append((reading.t, err, pos.copy(), ls.quad.vel.copy(),
                           decision.setpoint.reshape(r, n, 3).copy(), stopped))  # fmt: skip
        self._shield = ctx.policy.shield
        self._dist_thr = 2.0 * ctx.cfg.vehicle.r_drone + ctx.cfg.metrics.r_safety

    def trace(self) -> ShieldTrace:
        """The ticks recorded so far.

        Raises
        ------
        ValueError
            Nothing was recorded (the observer was not given to a flight that ran past the
            switch-on).
        """
        if not self._rows:
            raise ValueError("no tick was recorded: pass the recorder as simulate(observer=...)")
        cols = list(zip(*self._rows, strict=True))
        return ShieldTrace(
            times=np.asarray(cols[0], dtype=np.float64),
            error=np.stack(cols[1], axis=1),
            positions=np.stack(cols[2], axis=1),
            velocities=np.stack(cols[3], axis=1),
            setpoints=np.stack(cols[4], axis=1),
            stopped=np.stack(cols[5], axis=1),
            dist_thr=self._dist_thr,
            shield=self._shield,
            window_error=np.stack(self._window, axis=1) if self._window else None,
        )


def longest_bursts(violating: BoolArray) -> NDArray[np.intp]:
    """Longest run of consecutive True entries along axis 1 (ticks), per other index.

    Parameters
    ----------
    violating : ndarray of bool, shape (R, T, ...)

    Returns
    -------
    ndarray of int, shape (R, ...)
        Ticks; 0 where never True.

    Examples
    --------
    >>> longest_bursts(np.array([[[1], [1], [0], [1], [1], [1]]], dtype=bool))[:, 0]
    array([3])
    """
    v = np.asarray(violating, dtype=np.bool_)
    run = np.zeros((v.shape[0], *v.shape[2:]), dtype=np.intp)
    best = np.zeros_like(run)
    for k in range(v.shape[1]):  # over ticks; links and runs side by side
        run = np.where(v[:, k], run + 1, 0)
        best = np.maximum(best, run)
    return best


def _share(held: BoolArray) -> float | None:
    return float(np.mean(held)) if held.size else None


def reading_monitor(trace: ShieldTrace, range_error: float | None = None,
                    r: int = 0) -> dict[str, Any]:  # fmt: skip
    """Assumption A1 in run ``r``: every present reading within ``range_error`` of the truth.

    Parameters
    ----------
    trace : ShieldTrace
    range_error : float, optional
        The bound, m (>= 0); default the trace's shield's.
    r : int
        The run.

    Returns
    -------
    dict
        ``bound`` (m), ``n_readings`` (present neighbour readings), ``n_beyond`` (readings
        off by more than the bound), ``n_too_long`` (error > bound: a neighbour looks farther
        than it is, the unsafe side), ``n_too_short`` (error < -bound), ``readings_held``
        (share of readings within the bound), ``ticks_held`` (share of ticks at which every
        reading of the flock was), ``longest_burst`` (most consecutive ticks, over the links,
        at which one link's reading was beyond the bound) and ``links_violated`` (links with
        a reading beyond it).

    Raises
    ------
    ValueError
        No bound given and the trace has no shield, or a bound < 0.
    """
    bound = _bound(trace, range_error)
    # with a window the shield decides on the window's mean: its error is what A1 bounds
    err = trace.error[r] if trace.window_error is None else trace.window_error[r]
    present = np.isfinite(err)
    e = np.where(present, err, 0.0)
    long_, short = e > bound, e < -bound
    beyond = long_ | short
    bursts = longest_bursts(beyond[None])[0]
    return {
        "bound": bound,
        "n_readings": int(present.sum()),
        "n_beyond": int(beyond.sum()),
        "n_too_long": int(long_.sum()),
        "n_too_short": int(short.sum()),
        "readings_held": _share(~beyond[present]),
        "ticks_held": _share(~np.asarray(beyond.any(axis=(1, 2)), dtype=np.bool_)),
        "longest_burst": int(bursts.max(initial=0)),
        "links_violated": int(np.count_nonzero(bursts)),
    }


def _bound(trace: ShieldTrace, range_error: float | None) -> float:
    if range_error is None:
        if trace.shield is None:
            raise ValueError("reading_monitor needs range_error when the trace has no shield")
        range_error = trace.shield.range_error
    if not (math.isfinite(range_error) and range_error >= 0):
        raise ValueError(f"range_error must be a finite number >= 0 m, got {range_error!r}")
    return float(range_error)


def gaussian_beyond(n_readings: int, sigma: float, bound: float) -> float:
    """Expected readings beyond ``bound`` (either side) among ``n_readings`` white Gaussian
    errors of std ``sigma`` (m): ``n 2 (1 - Phi(bound / sigma))``; 0 for ``sigma = 0``.

    Examples
    --------
    >>> round(gaussian_beyond(49_680, 0.2, 0.6), 1)
    134.1
    """
    if sigma == 0:
        return 0.0
    return float(n_readings * math.erfc(bound / (sigma * math.sqrt(2.0))))


def speed_monitor(trace: ShieldTrace, r: int = 0) -> dict[str, Any] | None:
    """The binary rule's speed bound in run ``r``: share of agent-ticks with a speed at most
    ``speed_limit`` and the fastest speed (m/s); None for a graded shield (its bounds are
    stop lengths) or without a shield."""
    sh = trace.shield
    if sh is None or sh.caps is not None:
        return None
    speed = np.linalg.norm(trace.velocities[r], axis=-1)
    return {"bound": sh.speed_limit, "held": _share(speed <= sh.speed_limit),
            "max": float(speed.max(initial=0.0))}  # fmt: skip


def _cap(sh: ShieldParams) -> float | None:
    return float(sh.caps[-1]) if sh.caps is not None else sh.max_step


def setpoint_monitor(trace: ShieldTrace, r: int = 0) -> dict[str, Any] | None:
    """The set-point cap in run ``r`` (the largest class cap, or the binary ``max_step``):
    share of agent-ticks whose commanded set-point is at most it and the longest (m); None
    without a shield or a cap."""
    sh = trace.shield
    cap = None if sh is None else _cap(sh)
    if cap is None:
        return None
    q = np.linalg.norm(trace.setpoints[r], axis=-1)
    return {"bound": cap, "held": _share(q <= cap * (1 + 1e-9)),
            "max": float(q.max(initial=0.0))}  # fmt: skip


def _go_bounds(trace: ShieldTrace, r: int) -> FloatArray:
    """(T, N) the stop length each agent's go at each tick affords (m); 0 where it stopped or
    commanded zero."""
    sh = trace.shield
    assert sh is not None
    q = np.linalg.norm(trace.setpoints[r], axis=-1)
    if sh.caps is None:
        length = sh.speed_limit * (sh.tick + sh.delay) + sh.braking_distance
        return np.where(q > 0, length, 0.0)
    caps = np.asarray(sh.caps)
    ell = np.concatenate([[0.0], np.asarray(sh.stop_lengths, dtype=np.float64)])
    cls = np.where(q > 0, np.searchsorted(caps * (1 + 1e-9), q, side="left") + 1, 0)
    cls = np.minimum(cls, caps.size)
    own = cls.copy()
    for back in range(1, sh.memory):  # the own class: the highest of the last m set-points
        own[back:] = np.maximum(own[back:], cls[:-back])
    return np.where(q > 0, ell[own], 0.0)


def stop_path_monitor(trace: ShieldTrace, r: int = 0) -> dict[str, Any] | None:
    """Assumption A2 (A2g) in run ``r``: the path flown since an agent's last go, while its
    set-points are zero, is at most the stop length that go afforded.

    The path is the sum of the straight segments between the positions at the ticks (the
    path within a tick is not seen). Before an agent's first go, A3 allows no motion: its
    bound is the longest stop length (A2g: "whatever its history").

    Returns
    -------
    dict or None
        ``held`` (share of stopped agent-ticks within the bound), ``worst_excess`` (largest
        path minus bound, m; <= 0 when it held throughout) and ``n_violations``; None without
        a shield.
    """
    sh = trace.shield
    if sh is None:
        return None
    bound_go = _go_bounds(trace, r)
    pos = trace.positions[r]
    step = np.zeros(pos.shape[:2])
    step[1:] = np.linalg.norm(np.diff(pos, axis=0), axis=-1)  # path into tick k
    longest = (float(max(sh.stop_lengths or (0.0,))) if sh.caps is not None
               else float(bound_go.max(initial=0.0)))  # fmt: skip
    path = np.zeros(pos.shape[1])
    bound = np.full(pos.shape[1], longest)
    excess, held = [], []
    for k in range(pos.shape[0]):
        path = path + step[k]
        going = bound_go[k] > 0
        still = ~going
        excess.append((path - bound)[still])
        held.append((path <= bound + 1e-12)[still])
        path = np.where(going, 0.0, path)  # the path counts from a go's tick on
        bound = np.where(going, bound_go[k], bound)
    ex, ok = np.concatenate(excess), np.concatenate(held)
    return {"held": _share(ok), "worst_excess": float(ex.max(initial=-np.inf)) if ex.size
            else None, "n_violations": int((~ok).sum())}  # fmt: skip


def switch_on_monitor(trace: ShieldTrace, r: int = 0, *, rest_speed: float = 1e-3,
                      ) -> dict[str, Any]:  # fmt: skip
    """Assumption A3 in run ``r`` at the first tick: every drone at rest (speed below
    ``rest_speed``, m/s) and every pair at least ``dist_thr`` apart.

    Returns
    -------
    dict
        ``held`` (bool), ``max_speed`` (m/s) and ``min_distance`` (m) at the first tick.
    """
    p = trace.positions[r, 0]
    n = p.shape[0]
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)[np.triu_indices(n, 1)]
    v = float(np.linalg.norm(trace.velocities[r, 0], axis=-1).max(initial=0.0))
    dmin = float(d.min(initial=np.inf))
    return {"held": bool(v < rest_speed and dmin >= trace.dist_thr), "max_speed": v,
            "min_distance": dmin}  # fmt: skip


def tick_monitor(trace: ShieldTrace, reference: float | None = None) -> dict[str, Any] | None:
    """The tick: share of intervals between two recorded ticks equal (to 1e-9 s) to the tick
    the shield's bounds were computed for (``reference``, s; default the shield's ``tick``);
    None without a shield or with fewer than two ticks."""
    if trace.shield is None or trace.times.size < 2:
        return None
    tick = trace.shield.tick if reference is None else reference
    dt = np.diff(trace.times)
    return {"bound": tick, "held": _share(np.abs(dt - tick) <= 1e-9)}


def range_rate_monitor(trace: ShieldTrace, r: int = 0) -> dict[str, Any] | None:
    """A5, the window's motion bound: the share of tick intervals of run ``r`` at which every
    pair's true distance changed at most ``relative_speed`` per second (the bound that
    ``ShieldParams.window_motion`` charges), and the largest rate seen, m/s. None without a
    shield or with fewer than two ticks.

    Examples
    --------
    >>> from ephemeral.shield import ShieldParams
    >>> pos = np.zeros((1, 3, 2, 3)); pos[0, :, 1, 0] = [2.0, 1.9, 1.7]  # 1 then 2 m/s
    >>> z = np.zeros((1, 3, 2))
    >>> t = ShieldTrace(np.array([0.0, 0.1, 0.2]), np.zeros((1, 3, 2, 1)), pos, pos * 0,
    ...                 pos * 0, z.astype(bool), 0.28, ShieldParams(relative_speed=1.5))
    >>> m = range_rate_monitor(t); m["held"], round(m["max_rate"], 6)
    (0.5, 2.0)
    """
    if trace.shield is None or trace.times.shape[0] < 2:
        return None
    p = trace.positions[r]  # (T, N, 3)
    n = p.shape[1]
    iu = np.triu_indices(n, 1)
    d = np.linalg.norm(p[:, iu[0]] - p[:, iu[1]], axis=-1)  # (T, pairs)
    rate = np.abs(np.diff(d, axis=0)) / np.diff(trace.times)[:, None]
    worst = rate.max(axis=1, initial=0.0)
    bound = trace.shield.relative_speed
    return {"bound": bound, "held": _share(worst <= bound * (1 + 1e-9)),
            "max_rate": float(worst.max(initial=0.0))}  # fmt: skip


def assumptions_held(summary: dict[str, Any]) -> dict[str, float | bool | None]:
    """The share of ticks (agent-ticks for the stop path and the cap) at which each of the
    theorem's assumptions held, from :func:`monitor_summary`'s ``summary``: ``A1`` (every
    reading within the bound), ``A2g`` (stop paths), ``A3`` (at rest at the switch-on, a
    bool), ``A4`` (the tick), ``A5`` (range rates within ``relative_speed``), ``cap`` (the
    set-point caps). None where the monitor does not apply."""
    def held(key: str, field: str = "held") -> float | bool | None:
        m = summary.get(key)
        return None if m is None else m[field]

    return {"A1": held("a1_readings", "ticks_held"), "A2g": held("a2_stop_path"),
            "A3": held("a3_switch_on"), "A4": held("tick"), "A5": held("a5_range_rate"),
            "cap": held("setpoint_cap")}  # fmt: skip


def shield_stop_fraction(trace: ShieldTrace, r: int = 0) -> float:
    """Share of run ``r``'s agent-ticks after the switch-on at which the shield stopped the
    agent (replaced its set-point by the zero displacement; ``AgentDecision.stopped``)."""
    return float(np.mean(trace.stopped[r]))


def monitor_summary(trace: ShieldTrace, r: int = 0, *, range_error: float | None = None,
                    ) -> dict[str, Any]:  # fmt: skip
    """Every monitor of run ``r`` and the stop fraction, one dict (JSON-able)."""
    has = trace.shield is not None or range_error is not None
    return {
        "a1_readings": reading_monitor(trace, range_error, r) if has else None,
        "a2_stop_path": stop_path_monitor(trace, r),
        "speed": speed_monitor(trace, r),
        "setpoint_cap": setpoint_monitor(trace, r),
        "a3_switch_on": switch_on_monitor(trace, r),
        "tick": tick_monitor(trace),
        "a5_range_rate": range_rate_monitor(trace, r),
        "shield_stop_fraction": shield_stop_fraction(trace, r),
    }
