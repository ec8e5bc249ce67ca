"""Result objects of the closed-loop simulation and their summaries.

:class:`FlockRun` holds every Monte Carlo run of one :func:`analysis.engine.loop.simulate` call
(runs on the leading axis). It saves to a NumPy ``.npz`` file (arrays only, loaded with
``allow_pickle=False``) plus a JSON side file with the config and provenance.
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from analysis.engine.config import SimConfig
from analysis.engine.io import atomic_write_text, dumps_json, file_mode
from ephemeral.metrics import (
    algebraic_connectivity,
    fragment_radii,
    fragments,
    neighbourhood_graph,
    order,
)

__all__ = [
    "FlockRun",
    "LogTooLargeError",
    "ShortRunWarning",
    "atomic_write_text",
    "check_log_memory",
    "contact_summary",
    "crash_summary",
    "field_summary",
    "fragment_summary",
    "graph_options",
    "log_bytes",
    "log_samples",
    "memory_limit",
    "provenance",
    "run_summary",
]


class ShortRunWarning(UserWarning):
    """A run too short for a summary field (the field is None)."""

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
    shield_stops : ndarray of int, shape (R,)
        Agent-ticks after the switch-on at which the shield stopped the agent (its set-point
        replaced by the zero displacement); zeros without a shield.
    shield_ticks : int
        Ticks after the switch-on at which the agents decided.
    shield : dict or None
        The shield's error bound and risk (:meth:`analysis.engine.shield_risk.ShieldRisk.
        to_dict`); None without a shield.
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
    shield_stops: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    shield_ticks: int = 0
    shield: dict[str, Any] | None = None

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
            arrays = {name: getattr(self, name) for name in _ARRAY_FIELDS}
            np.savez_compressed(tmp, **arrays, shield_stops=self.shield_stops)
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
            "shield_ticks": self.shield_ticks,
            "shield": self.shield,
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
            # runs saved before the shield's counts were logged have none
            if "shield_stops" in data:
                arrays["shield_stops"] = data["shield_stops"]
        return cls(**arrays, **meta)


class LogTooLargeError(MemoryError):
    """The log of a run would not fit in memory; the message names the option to change."""


def log_samples(cfg: SimConfig) -> int:
    """Number of logged samples of a run of ``cfg`` (the T of :class:`FlockRun`).

    The loop takes one control tick per range update (``timing.substeps`` physics steps) over
    the hover and the run, and logs the start plus every ``timing.log_every``-th tick.

    Examples
    --------
    >>> from analysis.engine.config import SimConfig, apply_overrides
    >>> log_samples(apply_overrides(SimConfig(), {"timing.duration": 10.0,
    ...                                           "timing.hover_time": 1.0}))
    190
    """
    t = cfg.timing
    dt_tick = t.substeps / t.physics_hz
    ticks = round(t.hover_time / dt_tick) + round(t.duration / dt_tick)
    return ticks // t.log_every + 1


def log_bytes(cfg: SimConfig, n_runs: int) -> int:
    """Estimated peak memory of the log of ``n_runs`` runs of ``cfg``, bytes.

    Per logged sample: positions, velocities and set-points (3 x R x N x 3 float64), the
    explored and ready flags (2 x R x N bool), three (R,) metric series and the target
    (float64), plus the temporaries of the pairwise metrics computed from the positions
    (about 4 x R x N float64). Arrays of the estimator and the sensors, which do not grow
    with the duration, are not counted.
    """
    if isinstance(n_runs, bool) or not isinstance(n_runs, int) or n_runs < 1:
        raise ValueError(f"n_runs must be an integer >= 1, got {n_runs!r}")
    n = cfg.flock.n_drones
    per_sample = n_runs * n * (3 * 3 * 8 + 2 + 4 * 8) + n_runs * 3 * 8 + 4 * 8
    return log_samples(cfg) * per_sample


def memory_limit() -> int:
    """Default log budget: half the machine's physical memory, bytes (8 GiB if unknown)."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 8 << 30
    return int(total // 2) if total > 0 else 8 << 30


def _gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.0f} MiB"


def check_log_memory(cfg: SimConfig, n_runs: int, limit_bytes: int | None = None) -> int:
    """Refuse, before anything is allocated, a run whose log would not fit in memory.

    Parameters
    ----------
    cfg : SimConfig
        The run's configuration.
    n_runs : int
        Monte Carlo runs simulated together (>= 1).
    limit_bytes : int, optional
        Budget, bytes; default :func:`memory_limit`.

    Returns
    -------
    int
        The estimate (:func:`log_bytes`), bytes, when it fits.

    Raises
    ------
    LogTooLargeError
        One line: the estimate, the budget, and the smallest ``timing.log_every`` that fits
        (``--log-every`` / ``--set timing.log_every=K``), or to shorten the run.

    Examples
    --------
    >>> from analysis.engine.config import SimConfig, apply_overrides
    >>> cfg = apply_overrides(SimConfig(), {"timing.duration": 1e6, "flock.n_drones": 200})
    >>> try:
    ...     check_log_memory(cfg, 1, limit_bytes=8 << 30)
    ... except LogTooLargeError as exc:
    ...     print(str(exc).split("; ")[1])
    log fewer samples with --log-every 43 (--set timing.log_every=43) or shorten --duration
    """
    need = log_bytes(cfg, n_runs)
    limit = memory_limit() if limit_bytes is None else int(limit_bytes)
    if need <= limit:
        return need
    k = cfg.timing.log_every
    while log_bytes(dataclasses.replace(cfg, timing=dataclasses.replace(
            cfg.timing, log_every=k)), n_runs) > limit and k < 2**40:
        k *= 2
    lo, hi = max(cfg.timing.log_every, k // 2), k
    while lo < hi:  # smallest decimation that fits
        mid = (lo + hi) // 2
        fits = log_bytes(dataclasses.replace(cfg, timing=dataclasses.replace(
            cfg.timing, log_every=mid)), n_runs) <= limit
        lo, hi = (lo, mid) if fits else (mid + 1, hi)
    raise LogTooLargeError(
        f"the log of this run needs about {_gib(need)} ({log_samples(cfg):,} samples x "
        f"{cfg.flock.n_drones} drones x {n_runs} run(s)), more than the {_gib(limit)} "
        f"budget; log fewer samples with --log-every {lo} (--set timing.log_every={lo}) "
        "or shorten --duration"
    )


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
    z_ground: float = 0.0,
) -> dict[str, Any]:
    """The summary of run ``r``: the keys of ``summary.json`` (issue text and seed Sec. 3.5).

    ``dist_ok_fraction`` is the share of samples after the switch with min distance >= dist_thr;
    ``radius_ok_fraction`` the share of samples after ``settle_window`` seconds with radius <=
    radius_thr; ``settle_time`` the first time after the switch with radius <= radius_thr;
    ``longest_violation`` the longest stretch (s) with min distance below dist_thr;
    ``min_altitude`` the lowest world z of any drone after the switch;
    ``n_crashed``, ``crash_times``, ``crashed`` (:func:`crash_summary`: drones at or below the
    ground plane ``z_ground``, m, at any logged sample) and ``n_contacts``,
    ``first_contact_time``, ``contact`` (:func:`contact_summary`: drone pairs closer than
    2 r_drone);
    ``robustness`` the STL robustness of each flock specification
    (:mod:`analysis.formal.stl`: safety,
    compactness by ``settle_window``, target holding within ``r_tar`` for the last ``t_hold``
    seconds, no violation longer than ``tau``), over the samples after the switch.

    Warns
    -----
    ShortRunWarning
        When the run ends before ``settle_window``: the radius fields are then None.
    """
    after = run.times >= 0.0
    settled = run.times >= settle_window
    if not settled.any():
        warnings.warn(
            f"the run ends {float(run.times[-1]):g} s after the switch-on, before the settling "
            f"window of {settle_window:g} s (metrics.settle_window): radius_ok_fraction and "
            "max_radius_settled are undefined (null); run longer or lower "
            "metrics.settle_window",
            ShortRunWarning,
            stacklevel=2,
        )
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
        **crash_summary(run.times, run.positions[r], z_ground=z_ground),
        **contact_summary(run.times, run.positions[r], _r_drone(run), run.min_distance[r]),
        **fragment_summary(run, r),
        **field_summary(run, r, settle_window=settle_window),
        "robustness": _robustness(run, r, settle_window, r_tar, t_hold, tau),
        **shield_summary(run, r),
    }


def shield_summary(run: FlockRun, r: int = 0) -> dict[str, float | None]:
    """The shield's figures of run ``r``: ``shield_stop_fraction``, the share of its
    agent-ticks after the switch-on at which the shield stopped the agent, and
    ``shield_risk_spent``, the union bound on P(some pair closer than dist_thr) that the
    shield's error bound takes on the flight's readings (:class:`analysis.engine.shield_risk.
    ShieldRisk`; >= 1: no guarantee). Both None without a shield; the risk also None for a
    noise law without a Gaussian-mixture form.

    Examples
    --------
    >>> import numpy as np
    >>> run = FlockRun(*(np.zeros(1),) * 10, seeds=[0], config={}, shield_ticks=4,
    ...                shield_stops=np.array([6]), shield={"flight": 0.5})
    >>> shield_summary(run)  # one drone: 6 stops in 4 ticks is impossible, but it is counted
    {'shield_stop_fraction': 1.5, 'shield_risk_spent': 0.5}
    """
    if run.shield is None or run.shield_ticks == 0 or run.shield_stops.size == 0:
        return {"shield_stop_fraction": None, "shield_risk_spent": None}
    n = run.n_drones if run.positions.ndim == 4 else 1
    return {
        "shield_stop_fraction": float(run.shield_stops[r]) / (run.shield_ticks * n),
        "shield_risk_spent": run.shield.get("flight"),
    }


def fragment_summary(run: FlockRun, r: int, *, every: float = 1.0) -> dict[str, Any]:
    """Fragments of run ``r``: connected components of the neighbourhood graph.

    The graph is the config's neighbourhood rule on the true positions
    (:func:`ephemeral.metrics.neighbourhood_graph`: ``flock.neighbourhood``, ``r_h``, ``k``,
    ``flock.channels`` and ``range.max_range``), evaluated on samples after the switch about
    ``every`` seconds apart and at the last sample.

    Returns
    -------
    dict
        ``n_fragments`` and ``largest_fragment`` (drones) at the last sample,
        ``fragment_radii`` there (m, per fragment, largest fragment first: Eq. 24 on its
        drones) and ``max_fragments`` over the evaluated samples.
    """
    opts = graph_options(run)
    after = np.flatnonzero(run.times >= 0.0)
    if after.size == 0:
        after = np.array([run.times.size - 1])
    samples = _every(run.times, after, every)
    most = 0
    for i in samples:
        n_frag, labels = fragments(neighbourhood_graph(run.positions[r, i], **opts))
        most = max(most, n_frag)
    sizes = np.bincount(labels)
    radii = fragment_radii(run.positions[r, samples[-1]], labels)
    order = np.argsort(-sizes, kind="stable")
    return {
        "n_fragments": n_frag,
        "max_fragments": most,
        "largest_fragment": int(sizes.max()),
        "fragment_radii": [float(x) for x in radii[order]],
    }


def graph_options(run: FlockRun) -> dict[str, Any]:
    """The keyword arguments of :func:`ephemeral.metrics.neighbourhood_graph` for the run's
    config (its neighbourhood rule, channels and sensing range)."""
    flock = run.config.get("flock", {})
    max_range = run.config.get("range", {}).get("max_range", np.inf)
    return {
        "rule": flock.get("neighbourhood", "global"),
        "r_h": float(flock.get("r_h", 3.0)),
        "k": int(flock.get("k", 6)),
        "channels": flock.get("channels"),
        "max_range": np.inf if max_range is None else float(max_range),
    }


def _every(times: NDArray[np.float64], idx: NDArray[np.intp], every: float) -> list[int]:
    """The samples ``idx`` about ``every`` seconds apart, and the last one."""
    dt = float(np.median(np.diff(times))) if times.size > 1 else every
    stride = max(1, round(every / dt)) if dt > 0 else 1
    return sorted({*idx[::stride].tolist(), int(idx[-1])})


def field_summary(
    run: FlockRun, r: int, *, settle_window: float, every: float = 1.0
) -> dict[str, Any]:
    """The flocking field's metrics of run ``r`` after the settle window (not in the seed).

    On samples ``settle_window`` seconds or more after the switch, about ``every`` seconds
    apart, and the last sample: the order of the velocities (:func:`ephemeral.metrics.order`),
    the fragments of the neighbourhood graph (the config's rule on the true positions, as
    :func:`fragment_summary`) and its algebraic connectivity
    (:func:`ephemeral.metrics.algebraic_connectivity`, 0 when split).

    Returns
    -------
    dict
        ``order_settled`` and ``order_min_settled`` (mean and least order), ``
        fragments_settled_max`` (most fragments at one sample), ``largest_fragment_settled_min``
        (fewest drones in the largest fragment, drones), ``one_fragment_fraction`` (share of
        the samples with one fragment), ``lambda2_settled_min`` and ``lambda2_settled_mean``
        (links per drone), and ``field_series``: per sample ``t`` (s), ``order``,
        ``n_fragments``, ``largest_fragment`` and ``lambda2``. All None (the series empty)
        when the run ends before the settle window.

    Examples
    --------
    >>> t = np.array([0.0, 1.0]); pos = np.zeros((1, 2, 3, 3)); pos[..., 0] = [0.0, 1.0, 2.0]
    >>> vel = np.zeros_like(pos); vel[..., 0] = 1.0
    >>> run = FlockRun(t, pos, vel, *(np.zeros(1),) * 7, seeds=[0],
    ...                config={"flock": {"neighbourhood": "metric", "r_h": 1.5}})
    >>> s = field_summary(run, 0, settle_window=0.5)
    >>> s["order_settled"], s["fragments_settled_max"], round(s["lambda2_settled_min"], 9)
    (1.0, 1, 1.0)
    """
    idx = np.flatnonzero(run.times >= settle_window)
    series: dict[str, list[Any]] = {k: [] for k in ("t", "order", "n_fragments",
                                                    "largest_fragment", "lambda2")}  # fmt: skip
    if idx.size == 0:
        keys = ("order_settled", "order_min_settled", "fragments_settled_max",
                "largest_fragment_settled_min", "one_fragment_fraction", "lambda2_settled_min",
                "lambda2_settled_mean")  # fmt: skip
        return {**dict.fromkeys(keys), "field_series": series}
    opts = graph_options(run)
    samples = _every(run.times, idx, every)
    phi = order(run.velocities[r, samples])
    for i, o in zip(samples, phi.tolist(), strict=True):
        graph = neighbourhood_graph(run.positions[r, i], **opts)
        n_frag, labels = fragments(graph)
        series["t"].append(float(run.times[i]))
        series["order"].append(None if np.isnan(o) else float(o))
        series["n_fragments"].append(n_frag)
        series["largest_fragment"].append(int(np.bincount(labels).max()))
        series["lambda2"].append(algebraic_connectivity(graph))
    moving = [o for o in series["order"] if o is not None]
    return {
        "order_settled": float(np.mean(moving)) if moving else None,
        "order_min_settled": float(np.min(moving)) if moving else None,
        "fragments_settled_max": int(max(series["n_fragments"])),
        "largest_fragment_settled_min": int(min(series["largest_fragment"])),
        "one_fragment_fraction": float(np.mean(np.array(series["n_fragments"]) == 1)),
        "lambda2_settled_min": float(min(series["lambda2"])),
        "lambda2_settled_mean": float(np.mean(series["lambda2"])),
        "field_series": series,
    }


def _r_drone(run: FlockRun) -> float:
    """The drone radius of the run's config (``cost.r_drone``), m."""
    return float(run.config.get("cost", {}).get("r_drone", 0.07))


def crash_summary(
    times: NDArray[np.float64], positions: NDArray[np.float64], *, z_ground: float = 0.0
) -> dict[str, Any]:
    """Crashes into the ground found in a logged run.

    Parameters
    ----------
    times : ndarray, shape (T,)
        Sample times, s.
    positions : ndarray, shape (T, N, 3)
        True positions, world frame (z up), m.
    z_ground : float
        Height of the ground plane, m (the same world plane in every case, MARITIME too:
        see :mod:`dynamics.ground`).

    Returns
    -------
    dict
        ``n_crashed`` (drones with a sample at or below ``z_ground``), ``crashed``
        (``n_crashed > 0``) and ``crash_times``: ``[drone index, first such time in s]`` per
        crashed drone, earliest first.

    Examples
    --------
    >>> pos = np.zeros((3, 2, 3)); pos[:, :, 2] = [[1.0, 1.0], [0.4, -0.1], [0.0, -0.3]]
    >>> crash_summary(np.array([0.0, 0.5, 1.0]), pos)
    {'n_crashed': 2, 'crashed': True, 'crash_times': [[1, 0.5], [0, 1.0]]}
    """
    from dynamics.ground import first_below

    hit, idx = first_below(positions[..., 2], z_ground)
    crashes = sorted(
        ([int(j), float(times[idx[j]])] for j in np.flatnonzero(hit)), key=lambda c: (c[1], c[0])
    )
    return {"n_crashed": len(crashes), "crashed": bool(crashes), "crash_times": crashes}


def contact_summary(
    times: NDArray[np.float64],
    positions: NDArray[np.float64],
    r_drone: float,
    min_distance: NDArray[np.float64] | None = None,
    *,
    chunk: int | None = None,
) -> dict[str, Any]:
    """Drone-drone contacts (centre distance below ``2 r_drone``) found in a logged run.

    Parameters
    ----------
    times : ndarray, shape (T,)
        Sample times, s.
    positions : ndarray, shape (T, N, 3)
        True positions, world frame, m.
    r_drone : float
        Drone radius, m (> 0).
    min_distance : ndarray, shape (T,), optional
        The run's minimum pairwise distance (Eq. 22), m; when given, only samples where it is
        below ``2 r_drone`` are examined pair by pair.
    chunk : int, optional
        Samples per block of the pairwise computation; default: blocks of about 64 MB.

    Returns
    -------
    dict
        ``n_contacts`` (distinct drone pairs that touched at some sample), ``contact``
        (``n_contacts > 0``) and ``first_contact_time`` (s; None without contact).

    Examples
    --------
    >>> pos = np.zeros((2, 3, 3)); pos[:, 1, 0] = [1.0, 0.1]; pos[:, 2, 0] = 5.0
    >>> contact_summary(np.array([0.0, 0.1]), pos, 0.07)
    {'n_contacts': 1, 'contact': True, 'first_contact_time': 0.1}
    """
    if not r_drone > 0:
        raise ValueError(f"r_drone must be > 0 m, got {r_drone!r}")
    limit = 2.0 * r_drone
    n = positions.shape[1]
    if min_distance is not None:
        samples = np.flatnonzero(np.asarray(min_distance) < limit)
    else:
        samples = np.arange(positions.shape[0])
    if n > _TREE_ABOVE and chunk is None:
        return _contacts_tree(times, positions, samples, limit)
    step = chunk if chunk is not None else max(1, 8_000_000 // max(1, 3 * n * n))
    upper = np.triu(np.ones((n, n), dtype=bool), k=1)
    touched = np.zeros((n, n), dtype=bool)
    first: float | None = None
    for start in range(0, samples.size, step):
        block = positions[samples[start : start + step]]
        diff = block[:, :, None, :] - block[:, None, :, :]
        close = (np.einsum("tijk,tijk->tij", diff, diff) < limit * limit) & upper
        if first is None and close.any():
            first = float(times[samples[start + int(np.flatnonzero(close.any(axis=(1, 2)))[0])]])
        touched |= close.any(axis=0)
    n_contacts = int(np.count_nonzero(touched))
    return {"n_contacts": n_contacts, "contact": n_contacts > 0, "first_contact_time": first}


#: Flock size above which :func:`contact_summary` finds the close pairs with a k-d tree.
_TREE_ABOVE = 128


def _contacts_tree(times: NDArray[np.float64], positions: NDArray[np.float64],
                   samples: NDArray[np.intp], limit: float) -> dict[str, Any]:  # fmt: skip
    """:func:`contact_summary` of a large flock: the close pairs of each examined sample from
    a k-d tree, then kept when their squared distance is below ``limit**2`` (the dense test)."""
    touched: set[tuple[int, int]] = set()
    first: float | None = None
    for t in samples:
        pts = positions[t]
        pairs = cKDTree(pts).query_pairs(limit, output_type="ndarray")
        if pairs.size == 0:
            continue
        diff = pts[pairs[:, 0]] - pts[pairs[:, 1]]
        pairs = pairs[np.einsum("pk,pk->p", diff, diff) < limit * limit]
        if pairs.size and first is None:
            first = float(times[t])
        touched.update(map(tuple, pairs.tolist()))
    return {"n_contacts": len(touched), "contact": bool(touched), "first_contact_time": first}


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
