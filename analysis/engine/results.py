"""Result objects of the closed-loop simulation and their summaries.

:class:`FlockRun` holds every Monte Carlo run of one :func:`analysis.engine.loop.simulate` call
(runs on the leading axis). It saves to a NumPy ``.npz`` file (arrays only, loaded with
``allow_pickle=False``) plus a JSON side file with the config and provenance.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from analysis.engine.io import atomic_write_text, dumps_json, file_mode

__all__ = ["FlockRun", "atomic_write_text", "provenance", "run_summary"]

_ARRAY_FIELDS = (
    "times",
    "positions",
    "velocities",
    "setpoints",
    "explored",
    "ready",
    "min_distance",
    "radius",
    "centroid_error",
    "targets",
)


def provenance(seeds: list[int] | None = None) -> dict[str, Any]:
    """Package version, git commit (when available), library versions, time and seeds.

    The fields of :func:`analysis.engine.sweep.provenance`, plus ``package`` and ``seeds``.
    """
    from analysis.engine.sweep import provenance as base

    info: dict[str, Any] = {"package": "ephemeral-flocking", **base()}
    if seeds is not None:
        info["seeds"] = [int(s) for s in seeds]
    return info


@dataclass
class FlockRun:
    """All Monte Carlo runs of one closed-loop simulation.

    Times count from the switch-on (negative during the hover). R runs, T log samples,
    N drones; world frame, metres, seconds.

    Attributes
    ----------
    times : ndarray, shape (T,)
        Sample times, s after the switch.
    positions, velocities : ndarray, shape (R, T, N, 3)
        True positions (m) and velocities (m/s), world frame.
    setpoints : ndarray, shape (R, T, N, 3)
        Selected displacement set-point of each agent, its own odometry frame, m.
    explored, ready : ndarray of bool, shape (R, T, N)
        Whether the agent explored at that step; whether its estimator had a basis.
    min_distance, radius, centroid_error : ndarray, shape (R, T)
        Eq. 22, Eq. 24 and the distance of the flock centroid from the target, m (horizontal
        distance for AERIAL-G and MARITIME, whose target is on the ground or the surface).
    targets : ndarray, shape (T, 3)
        Target position at each sample, m.
    seeds : list of int
        The seeds of the runs.
    config : dict
        The full configuration (JSON-able), see :func:`analysis.engine.config.config_to_dict`.
    provenance : dict
        Package version, git commit, seeds.
    dist_thr, radius_thr : float
        The thresholds of Eqs. 23 and 25 used for the summary, m.
    """

    times: NDArray[np.float64]
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    setpoints: NDArray[np.float64]
    explored: NDArray[np.bool_]
    ready: NDArray[np.bool_]
    min_distance: NDArray[np.float64]
    radius: NDArray[np.float64]
    centroid_error: NDArray[np.float64]
    targets: NDArray[np.float64]
    seeds: list[int]
    config: dict[str, Any]
    provenance: dict[str, Any] = field(default_factory=dict)
    dist_thr: float = 0.0
    radius_thr: float = 0.0
    wall_seconds: float = 0.0

    @property
    def n_runs(self) -> int:
        """Number of Monte Carlo runs R."""
        return int(self.positions.shape[0])

    @property
    def n_drones(self) -> int:
        """Number of drones N."""
        return int(self.positions.shape[2])

    def save(self, path: str | Path) -> Path:
        """Save to ``path`` (``.npz``) and ``path`` with suffix ``.json``; returns the npz path.

        Both files are written to temporary names first and renamed, so a crash leaves either
        the old files or the new ones. The JSON is strict: a non-finite config value (e.g.
        ``altimeter.max_range = inf``) is written as ``null``.
        """
        npz = Path(path).with_suffix(".npz")
        npz.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=npz.parent, prefix=f".{npz.name}.", suffix=".npz")
        os.close(fd)
        try:
            np.savez_compressed(tmp, **{name: getattr(self, name) for name in _ARRAY_FIELDS})
            os.chmod(tmp, file_mode())
            os.replace(tmp, npz)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        meta = {
            "seeds": self.seeds,
            "config": self.config,
            "provenance": self.provenance,
            "dist_thr": self.dist_thr,
            "radius_thr": self.radius_thr,
            "wall_seconds": self.wall_seconds,
        }
        atomic_write_text(npz.with_suffix(".json"), dumps_json(meta))
        return npz

    @classmethod
    def load(cls, path: str | Path) -> FlockRun:
        """Load a run saved by :meth:`save` (no pickle involved)."""
        npz = Path(path).with_suffix(".npz")
        from analysis.engine.config import config_from_json

        meta = json.loads(npz.with_suffix(".json").read_text(encoding="utf-8"))
        meta["config"] = config_from_json(meta["config"])
        with np.load(npz, allow_pickle=False) as data:
            arrays = {name: data[name] for name in _ARRAY_FIELDS}
        return cls(**arrays, **meta)


def _first_true(mask: NDArray[np.bool_], times: NDArray[np.float64]) -> float | None:
    idx = np.flatnonzero(mask)
    return None if idx.size == 0 else float(times[idx[0]])


def run_summary(
    run: FlockRun,
    r: int,
    *,
    settle_window: float,
    r_tar: float = 1.0,
    t_hold: float = 10.0,
    tau: float = 1.0,
) -> dict[str, Any]:
    """The summary of run ``r``: the keys of ``summary.json`` (issue text and seed Sec. 3.5).

    ``dist_ok_fraction`` is the share of samples after the switch with min distance >= dist_thr;
    ``radius_ok_fraction`` the share of samples after ``settle_window`` seconds with radius <=
    radius_thr; ``settle_time`` the first time after the switch with radius <= radius_thr;
    ``longest_violation`` the longest stretch (s) with min distance below dist_thr;
    ``min_altitude`` the lowest world z of any drone after the switch (the model has no ground);
    ``robustness`` the STL robustness of each flock specification
    (:mod:`analysis.formal.stl`: safety,
    compactness by ``settle_window``, target holding within ``r_tar`` for the last ``t_hold``
    seconds, no violation longer than ``tau``), over the samples after the switch.
    """
    after = run.times >= 0.0
    settled = run.times >= settle_window
    dmin = run.min_distance[r]
    rad = run.radius[r]
    return {
        "n_drones": run.n_drones,
        "seed": int(run.seeds[r]),
        "dist_thr": run.dist_thr,
        "radius_thr": run.radius_thr,
        "dist_ok_fraction": float(np.mean(dmin[after] >= run.dist_thr)),
        "radius_ok_fraction": float(np.mean(rad[settled] <= run.radius_thr))
        if settled.any()
        else None,
        "min_distance": float(np.min(dmin[after])),
        "max_radius_settled": float(np.max(rad[settled])) if settled.any() else None,
        "settle_time": _first_true(after & (rad <= run.radius_thr), run.times),
        "centroid_target_error": float(run.centroid_error[r, -1]),
        "explore_fraction": float(np.mean(run.explored[r][after])),
        "longest_violation": _longest_run(run.times[after], dmin[after] < run.dist_thr),
        "min_altitude": float(np.min(run.positions[r][after][..., 2])),
        "robustness": _robustness(run, r, settle_window, r_tar, t_hold, tau),
    }


def _robustness(
    run: FlockRun, r: int, settle_window: float, r_tar: float, t_hold: float, tau: float
) -> dict[str, float]:
    """STL robustness values (m or s; > 0 satisfied) of run ``r`` after the switch-on."""
    from analysis.formal.stl import SpecThresholds, evaluate_specs

    after = run.times >= 0.0
    thr = SpecThresholds(
        dist_thr=run.dist_thr,
        radius_thr=run.radius_thr,
        r_tar=r_tar,
        t_switch=0.0,
        t_settle=min(settle_window, float(run.times[after][-1])),
        t_hold=min(t_hold, float(run.times[after][-1])),
        tau=tau,
    )
    out = evaluate_specs(
        run.times[after],
        run.min_distance[r, after],
        run.radius[r, after],
        run.centroid_error[r, after],
        thr,
    )
    return {k: float(np.asarray(v)) for k, v in out.items()}


def _longest_run(times: NDArray[np.float64], mask: NDArray[np.bool_]) -> float:
    """Longest stretch of consecutive True samples, s (sample spacing times count)."""
    if times.size < 2 or not mask.any():
        return 0.0
    dt = float(np.median(np.diff(times)))
    padded = np.concatenate(([False], mask, [False])).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    lengths = edges[1::2] - edges[::2]
    return float(lengths.max() * dt)
