"""Dead-reckoning drift of each drone: its odometry's position against the true one.

With IMU or flow-deck odometry every agent integrates its own velocity (seed Eq. 3) in its
odometry frame O, which starts aligned with the world at the switch-on, at the drone's true
pose (:func:`analysis.engine.stages.switch_on`). The drift of drone ``i`` at time ``t`` is
``e_i(t) = p_O,i(t) - (p_i(t) - p_i(0))``: the dead-reckoned position (``DeadReckoningState.p_O``)
minus the true displacement since the switch, world = O axes, m. The decision never uses
``p_O`` itself (only increments over a window), so the drift is not an error of the flock's
rule; it is what the odometry would report as the drone's position, and its growth is the
window error of :func:`dynamics.flow_fusion.window_error_std` summed over the run.

:class:`DriftRecorder` is a :data:`analysis.engine.loop.TickObserver` that samples the drift
once every ``every`` ticks; :func:`drift_summary` turns one run's samples into the additive
keys of a run's summary.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from analysis.engine.stages import LoopContext, LoopState, Reading
from dynamics.flow_fusion import FusionNoise, window_error_std
from ephemeral.agent import AgentDecision

__all__ = ["DriftRecorder", "drift_law", "drift_summary", "observe_all"]

FloatArray = NDArray[np.float64]


class DriftRecorder:
    """Sample every drone's dead-reckoning drift once every ``every`` ticks after the switch.

    Parameters
    ----------
    every : int
        Ticks between samples (>= 1; default 17, one second at the 17 Hz tick).

    Raises
    ------
    ValueError
        If ``every`` is not an integer >= 1.
    """

    def __init__(self, every: int = 17) -> None:
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ValueError(f"every must be an integer >= 1, got {every!r}")
        self.every = every
        self._tick = 0
        self._origin: FloatArray | None = None
        self.times: list[float] = []
        self.errors: list[FloatArray] = []  # each (R, N, 3), m
        self.heights: list[FloatArray] = []  # each (R, N), true height, m

    def __call__(self, ctx: LoopContext, ls: LoopState, reading: Reading,
                 decision: AgentDecision) -> None:  # fmt: skip
        del ctx, decision
        if ls.imu is None:  # ground-truth odometry: no drift
            return
        if self._origin is None:  # the first tick after the switch: frame O's origin
            self._origin = ls.quad.pos.copy()
        if self._tick % self.every == 0:
            self.times.append(float(reading.t))
            self.errors.append(ls.imu.dr.p_O - (ls.quad.pos - self._origin))
            self.heights.append(ls.quad.pos[..., 2].copy())
        self._tick += 1

    def trace(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Times (T,) s, drifts (R, T, N, 3) m and true heights (R, T, N) m; empty arrays with
        ground-truth odometry."""
        if not self.errors:
            return np.zeros(0), np.zeros((0, 0, 0, 3)), np.zeros((0, 0, 0))
        return (np.asarray(self.times), np.stack(self.errors, axis=1),
                np.stack(self.heights, axis=1))  # fmt: skip


def observe_all(*observers: Any) -> Any:
    """One tick observer that calls each of ``observers`` in turn (None entries skipped);
    None when none is left, the observer itself when only one is."""
    live = [o for o in observers if o is not None]
    if len(live) <= 1:
        return live[0] if live else None

    def both(ctx: LoopContext, ls: LoopState, reading: Reading, decision: AgentDecision) -> None:
        for o in live:
            o(ctx, ls, reading, decision)

    return both


def drift_law(height: float, duration: float, deck: Any, noise: FusionNoise) -> float:
    """Horizontal drift std expected after ``duration`` s at a fixed ``height`` (m), m.

    ``sqrt(2)`` times the per-axis window error of the flow-deck fusion at its steady state
    (:func:`dynamics.flow_fusion.window_error_std` over one window of ``duration``): the hover
    law, for a drone that stays at ``height``. Flight does worse (``papers/gps_free_notes.md``,
    Section 2), and above the ranger's reach the drone is on the IMU alone.
    """
    return float(np.sqrt(2.0) * window_error_std(height, deck, noise, duration))


def drift_summary(recorder: DriftRecorder, r: int, *, law: float | None = None) -> dict[str, Any]:
    """Run ``r``'s drift keys (empty with ground-truth odometry).

    Parameters
    ----------
    recorder : DriftRecorder
        After the run.
    r : int
        Run index (0 .. R-1).
    law : float or None
        Expected horizontal drift at the end, m (:func:`drift_law`), reported beside the
        measured one; None: not reported.

    Returns
    -------
    dict
        ``drift_xy_final`` (per drone, m: horizontal drift at the last sample),
        ``drift_xy_max`` (per drone, m: largest horizontal drift of the run),
        ``drift_xy_rms_final`` (root mean square over drones of the final horizontal drift, m),
        ``drift_z_max`` (largest vertical drift of any drone, m), ``drift_time`` (s after the
        switch of the last sample), ``drift_xy_rms_at`` (``[t, rms]`` pairs at an eighth, a
        quarter, half and all of the run: how the drift grows, like ``sqrt(t)`` for a white
        velocity error, like ``t`` for a velocity bias) and, with ``law``, ``drift_xy_law`` (m) and
        ``drift_xy_over_law`` (``drift_xy_rms_final / drift_xy_law``).
    """
    times, err, _ = recorder.trace()
    if times.size == 0:
        return {}
    xy = np.linalg.norm(err[r, ..., :2], axis=-1)  # (T, N)
    out: dict[str, Any] = {
        "drift_xy_final": [float(v) for v in xy[-1]],
        "drift_xy_max": [float(v) for v in xy.max(axis=0)],
        "drift_xy_rms_final": float(np.sqrt(np.mean(xy[-1] ** 2))),
        "drift_z_max": float(np.max(np.abs(err[r, ..., 2]))),
        "drift_time": float(times[-1]),
        "drift_xy_rms_at": [
            [float(times[i]), float(np.sqrt(np.mean(xy[i] ** 2)))]
            for i in sorted({max(0, round(times.size * f) - 1) for f in (0.125, 0.25, 0.5, 1.0)})
        ],
    }
    if law is not None:
        out["drift_xy_law"] = float(law)
        out["drift_xy_over_law"] = out["drift_xy_rms_final"] / float(law) if law > 0 else None
    return out
