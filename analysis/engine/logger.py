"""The run's log, collected tick by tick, and the :class:`~analysis.engine.results.FlockRun`
made from it."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from analysis.engine.config import SimConfig, config_to_dict
from analysis.engine.results import FlockRun, provenance
from analysis.engine.stages import Command
from dynamics.quadrotor import QuadState
from ephemeral.metrics import (
    centroid,
    dist_threshold,
    flock_radius,
    min_distance,
    radius_threshold,
)

__all__ = ["FlockLogger"]


class FlockLogger:
    """Preallocated log of R runs x T samples x N drones (world frame, m, s).

    Parameters
    ----------
    times : (T,) float
        Sample times, s after the switch (negative during the hover).
    n_runs, n_drones : int
    """

    def __init__(self, times: NDArray[np.float64], n_runs: int, n_drones: int) -> None:
        n_log = times.shape[0]
        self.times = times
        self.pos = np.empty((n_runs, n_log, n_drones, 3))
        self.vel = np.empty((n_runs, n_log, n_drones, 3))
        self.sp = np.zeros((n_runs, n_log, n_drones, 3))
        self.explored = np.zeros((n_runs, n_log, n_drones), dtype=bool)
        self.ready = np.zeros((n_runs, n_log, n_drones), dtype=bool)
        self.targets = np.empty((n_log, 3))
        self._explored_since = np.zeros((n_runs, n_drones), dtype=bool)
        self.shield_stops = np.zeros(n_runs, dtype=np.int64)
        self.shield_ticks = 0

    def accumulate(self, command: Command) -> None:
        """Note a tick that may not be logged: its exploration flags join the next sample's."""
        if command.decision is not None:
            shape = self._explored_since.shape
            self._explored_since |= command.decision.explored.reshape(shape)
            self.shield_ticks += 1
            stopped = command.decision.stopped
            if stopped is not None:
                self.shield_stops += np.asarray(stopped).reshape(shape).sum(axis=1)

    def record(
        self, i: int, quad: QuadState, target: NDArray[np.float64], command: Command | None
    ) -> None:
        """Store sample ``i``: the state after the tick and the command that led to it (the
        exploration flag is set if the agent explored at any tick since the last sample)."""
        self.pos[:, i], self.vel[:, i] = quad.pos, quad.vel
        self.targets[i] = target
        if command is not None and command.decision is not None:
            shape = self.explored.shape[0], self.explored.shape[2]
            self.sp[:, i] = command.setpoint_O
            self.explored[:, i] = self._explored_since | command.decision.explored.reshape(shape)
            self.ready[:, i] = command.decision.ready.reshape(shape)
        self._explored_since[:] = False

    def finish(self, cfg: SimConfig, seeds: list[int]) -> FlockRun:
        """The :class:`FlockRun` with its per-sample metrics (Eqs. 22-25)."""
        dmin = min_distance(self.pos)
        rad = flock_radius(self.pos)
        offset = centroid(self.pos) - self.targets[None]
        if cfg.flock.case != "AERIAL-A":  # ground / surface target: the flock holds station
            offset = offset[..., :2]
        r_drone = cfg.cost.r_drone
        n = self.pos.shape[2]
        return FlockRun(
            times=self.times,
            positions=self.pos,
            velocities=self.vel,
            setpoints=self.sp,
            explored=self.explored,
            ready=self.ready,
            min_distance=dmin,
            radius=rad,
            centroid_error=np.linalg.norm(offset, axis=-1),
            targets=self.targets,
            seeds=seeds,
            config=config_to_dict(cfg),
            provenance=provenance(seeds),
            dist_thr=float(dist_threshold(r_drone, cfg.metrics.r_safety)),
            radius_thr=float(
                radius_threshold(
                    r_drone, n, cfg.metrics.radius_factor, form=cfg.metrics.radius_form
                )
            ),
            shield_stops=self.shield_stops,
            shield_ticks=self.shield_ticks,
            shield=cfg.shield_risk().to_dict() if cfg.shield.enabled else None,
        )
