"""Running the mitigation study: cause attribution of close encounters and the sweep points.

See :mod:`analysis.studies.mitigations` for what the study compares and how it executes.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from analysis.engine.config import SimConfig
from analysis.engine.io import OutputDir, output_dir, strict_json
from analysis.engine.loop import simulate
from analysis.engine.results import FlockRun, run_summary
from analysis.engine.sweep import run_sweep
from analysis.formal.stl import SpecThresholds, evaluate_specs
from analysis.studies.mitigations.plan import (
    _DT_EPS,
    StudyPlan,
    full_plan,
    quick_plan,
    variant_config,
)
from analysis.studies.mitigations.report import write_outputs
from analysis.studies.study import (
    Case,
    CaseContext,
    CaseResult,
    cache_dir,
    key_sorted,
    require_ok,
    run_study,
)

__all__ = [
    "MITIGATION_FILES",
    "STUDY",
    "MitigationsStudy",
    "attribute_violations",
    "run_mitigations",
    "run_plan",
    "run_point",
]


# --- cause attribution -------------------------------------------------------------------


def _stays(mask: NDArray[np.bool_]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Runs of True along the last axis of ``mask`` (M, T), labelled per sample.

    Returns ``(length, elapsed)``, both (M, T) in samples: for a True sample, the length of
    the run it belongs to and its 1-based position in that run; 0 for False samples.
    """
    m, t = mask.shape
    padded = np.zeros((m, t + 2), dtype=np.int8)
    padded[:, 1:-1] = mask
    step = np.diff(padded, axis=1)
    rows, starts = np.nonzero(step == 1)
    _, stops = np.nonzero(step == -1)  # both row-major sorted: they pair up
    marks = np.zeros((m, t + 1), dtype=np.int64)
    np.add.at(marks, (rows, starts), stops - starts)
    np.add.at(marks, (rows, stops), -(stops - starts))
    length = np.cumsum(marks, axis=1)[:, :t]
    idx = np.arange(t)
    first = np.full((m, t), -1, dtype=np.int64)
    first[rows, starts] = starts
    run_start = np.maximum.accumulate(first, axis=1)
    elapsed = np.where(mask, idx - run_start + 1, 0)
    return length, elapsed


def _recent(flags: NDArray[np.bool_], k: int) -> NDArray[np.bool_]:
    """``out[..., t, :]``: any of ``flags[..., t-k .. t, :]`` (time on axis -2)."""
    c = np.cumsum(flags, axis=-2, dtype=np.int64)
    shifted = np.zeros_like(c)
    if k + 1 < c.shape[-2]:
        shifted[..., k + 1 :, :] = c[..., : -(k + 1), :]
    return np.asarray((c - shifted) > 0)


def attribute_violations(
    run: FlockRun, *, dwell: float = 1.0, lookback: float = 1.0
) -> dict[str, Any]:
    """Which cause accompanies each sample with min distance below dist_thr (Eqs. 22-23).

    Only samples after the switch-on (t >= 0) count. For each sample, the *closest pair* is the
    pair of drones at the minimum distance.

    Parameters
    ----------
    run
        A simulated flock; uses ``positions`` (R, T, N, 3), ``explored`` (R, T, N),
        ``min_distance`` (R, T), ``times`` (T,) (uniformly sampled), ``dist_thr`` and the
        config's ``cost.r_drone`` and ``cost.chi_sep``.
    dwell
        A pair inside the separation offset counts as *collapsed* when its stay there lasts
        longer than this, s (> 0).
    lookback
        Window for the "explored recently" share, s (>= 0).

    Returns
    -------
    dict
        Lists of length R (one entry per run) unless stated:

        ``n_violation`` (int)
            Samples with min distance < dist_thr.
        ``n_explore``, ``explore_share``
            Of those, how many (and which share) had one of the closest pair exploring at that
            sample (its set-point came from an exploration move).
        ``n_explore_recent``, ``explore_recent_share``
            The same with exploring at any sample in the last ``lookback`` seconds.
        ``explore_baseline``, ``explore_recent_baseline``
            The same two shares over *all* samples after the switch: what they would be if
            exploration were unrelated to the violations.
        ``n_collapse``, ``collapse_share``
            Violating samples whose closest pair stays inside ``sep_offset`` for longer than
            ``dwell`` (the flat-floor collapse zone of Eq. 17).
        ``zone_time_median``
            Median, over the violating samples, of how long the closest pair has been inside
            ``sep_offset`` without a break up to that sample, s: long under the flat floor
            (the pair sits in the zone), short when it is pushed out at once.
        ``zone_pair_fraction``
            Share of (pair, sample) entries after the switch that are inside such a stay.
        ``sep_offset`` (float), ``dwell`` (float), ``lookback`` (float)
            ``2 r_drone + chi_sep`` (m) and the two windows (s).

        Shares are None for a run without violating samples.

    Raises
    ------
    ValueError
        If ``dwell`` is not > 0 or ``lookback`` < 0, or the run has fewer than 2 samples.

    Examples
    --------
    >>> from analysis.engine.loop import simulate
    >>> cfg, _ = variant_config("pair+ramp", 3, "noiseless", 2.0)
    >>> att = attribute_violations(simulate(cfg, seeds=[0]))
    >>> len(att["n_violation"]), att["sep_offset"]
    (1, 1.49)
    """
    if not (math.isfinite(dwell) and dwell > 0):
        raise ValueError(f"dwell must be a finite number > 0 s, got {dwell}")
    if not (math.isfinite(lookback) and lookback >= 0):
        raise ValueError(f"lookback must be a finite number >= 0 s, got {lookback}")
    times = np.asarray(run.times, dtype=float)
    if times.shape[0] < 2:
        raise ValueError(f"the run needs at least 2 samples, found {times.shape[0]}")
    dt = float(np.median(np.diff(times)))
    cost = run.config["cost"]
    sep_offset = 2.0 * float(cost["r_drone"]) + float(cost["chi_sep"])

    pos = np.asarray(run.positions, dtype=float)  # (R, T, N, 3)
    n_runs, n_t, n = pos.shape[0], pos.shape[1], pos.shape[2]
    iu, ju = np.triu_indices(n, 1)
    d_pairs = np.linalg.norm(pos[..., iu, :] - pos[..., ju, :], axis=-1)  # (R, T, P)
    closest = np.argmin(d_pairs, axis=-1)  # (R, T)
    ci, cj = iu[closest][..., None], ju[closest][..., None]

    explored = np.asarray(run.explored, dtype=bool)
    pair_expl = (
        np.take_along_axis(explored, ci, -1) | np.take_along_axis(explored, cj, -1)
    )[..., 0]
    recent = _recent(explored, round(lookback / dt))
    pair_recent = (np.take_along_axis(recent, ci, -1) | np.take_along_axis(recent, cj, -1))[..., 0]

    after = times >= -_DT_EPS
    violating = (np.asarray(run.min_distance) < run.dist_thr) & after  # (R, T)
    in_zone = (d_pairs < sep_offset) & after[None, :, None]
    length, elapsed = _stays(np.moveaxis(in_zone, 1, -1).reshape(-1, n_t))
    long_stay = np.moveaxis(length.reshape(n_runs, -1, n_t), -1, 1) * dt > dwell + _DT_EPS
    collapsed = np.take_along_axis(long_stay, closest[..., None], -1)[..., 0]
    stay_time = np.moveaxis(elapsed.reshape(n_runs, -1, n_t), -1, 1) * dt
    closest_stay = np.take_along_axis(stay_time, closest[..., None], -1)[..., 0]  # (R, T), s

    n_viol = violating.sum(axis=1)
    counts = {
        "explore": (pair_expl & violating).sum(axis=1),
        "explore_recent": (pair_recent & violating).sum(axis=1),
        "collapse": (collapsed & violating).sum(axis=1),
    }
    out: dict[str, Any] = {"n_violation": [int(v) for v in n_viol]}
    for name, cnt in counts.items():
        out[f"n_{name}"] = [int(c) for c in cnt]
        out[f"{name}_share"] = [
            float(c / v) if v > 0 else None for c, v in zip(cnt, n_viol, strict=True)
        ]
    out["explore_baseline"] = [float(x) for x in pair_expl[:, after].mean(axis=1)]
    out["explore_recent_baseline"] = [float(x) for x in pair_recent[:, after].mean(axis=1)]
    out["zone_time_median"] = [
        float(np.median(closest_stay[r][violating[r]])) if n_viol[r] > 0 else None
        for r in range(n_runs)
    ]
    out["zone_pair_fraction"] = [float(x) for x in long_stay[:, after].mean(axis=(1, 2))]
    out.update({"sep_offset": round(sep_offset, 12), "dwell": dwell, "lookback": lookback})
    return out


# --- the study -----------------------------------------------------------------------------


def _stl(run: FlockRun, r: int, cfg: SimConfig) -> dict[str, float | None]:
    """STL robustness of run ``r`` after the switch (:func:`analysis.formal.stl.evaluate_specs`)."""
    after = run.times >= -_DT_EPS
    span = float(run.times[after][-1] - run.times[after][0])
    met = cfg.metrics
    th = SpecThresholds(
        dist_thr=run.dist_thr,
        radius_thr=run.radius_thr,
        r_tar=float(getattr(met, "r_tar", 1.0)),
        t_switch=0.0,
        t_settle=min(met.settle_window, span),
        t_hold=min(float(getattr(met, "t_hold", 10.0)), span / 2.0),
        tau=float(getattr(met, "tau", 1.0)),
    )
    rob = evaluate_specs(
        run.times[after], run.min_distance[r, after], run.radius[r, after],
        run.centroid_error[r, after], th,
    )
    return {k: (float(v) if math.isfinite(float(v)) else None) for k, v in rob.items()}


def _point(overrides: dict[str, Any], seed: int) -> dict[str, Any]:
    """Sweep point: one variant, size and noise; ``n_seeds`` seeds from ``seed`` together."""
    seeds = list(range(seed, seed + int(overrides["n_seeds"])))
    return run_point(overrides["variant"], int(overrides["n_drones"]), overrides["noise"],
                     float(overrides["duration"]), seeds)  # fmt: skip


def run_point(
    variant: str, n: int, noise: str, duration: float, seeds: Sequence[int]
) -> dict[str, Any]:
    """One variant, size and noise, flown on ``seeds`` together for ``duration`` s.

    Returns the point's record: ``variant``, ``n_drones``, ``noise``, ``dropped_keys``
    (:func:`variant_config`), ``wall_seconds`` and ``runs`` (one row per seed: the run's
    summary, ``radius_ratio``, ``attribution`` and ``stl``).
    """
    cfg, dropped = variant_config(variant, n, noise, duration)
    run = simulate(cfg, seeds=list(seeds))
    att = attribute_violations(run)
    rows = []
    for r in range(run.n_runs):
        summary = run_summary(run, r, settle_window=cfg.metrics.settle_window)
        summary.pop("robustness", None)  # computed below with this study's thresholds
        settled = summary["max_radius_settled"]
        row: dict[str, Any] = {
            "variant": variant,
            "noise": noise,
            **summary,
            "radius_ratio": None if settled is None else settled / run.radius_thr,
            "attribution": {
                k: (v[r] if isinstance(v, list) else v) for k, v in att.items()
            },
            "stl": _stl(run, r, cfg),
        }
        rows.append(row)
    return {
        "variant": variant,
        "n_drones": n,
        "noise": noise,
        "dropped_keys": dropped,
        "wall_seconds": run.wall_seconds,
        "runs": rows,
    }


def run_plan(
    plan: StudyPlan,
    sweep_dir: str | Path,
    *,
    progress: bool = True,
    executor: str = "process",
    workers: int | None = 2,
    scheduler: str | None = None,
) -> list[dict[str, Any]]:
    """Run (or resume) the points of ``plan``; returns one record per point, in plan order.

    Parameters
    ----------
    plan
        The study.
    sweep_dir
        Directory of the resumable sweep (:func:`analysis.engine.sweep.run_sweep`).
    progress
        Show a progress bar (points).
    executor, workers
        Passed to :func:`analysis.engine.sweep.run_sweep` (default: 2 worker processes).

    Returns
    -------
    list of dict
        The point results (``variant``, ``n_drones``, ``noise``, ``dropped_keys``,
        ``wall_seconds``, ``runs``: one row per seed).

    Raises
    ------
    RuntimeError
        If a point failed (its error is in the message).

    Examples
    --------
    >>> import tempfile
    >>> plan = StudyPlan(("oracle",), (3,), ("noiseless",), 1, 0, 2.0)
    >>> with tempfile.TemporaryDirectory() as d:
    ...     points = run_plan(plan, d, progress=False, executor="serial")
    >>> [(p["variant"], len(p["runs"])) for p in points]
    [('oracle', 1)]
    """
    grid: dict[str, list[Any]] = {
        "variant": list(plan.variants),
        "n_drones": list(plan.drones),
        "noise": list(plan.noises),
        "n_seeds": [plan.n_seeds],
        "duration": [plan.duration],
    }
    res = run_sweep(
        _point, grid, [plan.first_seed], sweep_dir,
        executor=executor, workers=workers, progress=progress, scheduler=scheduler,
    )
    failed = [r for r in res.rows if r.get("status") != "ok"]
    if failed:
        err = failed[0]["error"]
        raise RuntimeError(
            f"{len(failed)} mitigation point(s) failed, first {failed[0]['overrides']}: "
            f"{err['type']}: {err['message']}"
        )
    return [dict(r["result"]) for r in res.rows]


MITIGATION_FILES = ("mitigations.json", "mitigations.csv", "mitigations.md", "mitigations.png")


def _case_label(variant: str, n: int, noise: str) -> str:
    return f"{variant} n{n} {noise}"


class MitigationsStudy:
    """The mitigation study (:mod:`analysis.studies.study`); ``STUDY`` is its instance.

    One case per (variant, flock size, noise), in plan order, flying the plan's seeds
    together; the summary is the list of point records (:func:`run_point`), which
    :func:`analysis.studies.mitigations.report.write_outputs` turns into the files.
    """

    name = "mitigations"
    help = ("the seed's claim per mitigation variant: dist_thr, compactness, cause "
            "attribution (exploration / flat floor / estimator)")  # fmt: skip
    quick_help = "small version (about a minute on 2 cores)"
    workers: int | None = 2

    def configure(self, parser: argparse.ArgumentParser) -> None:
        # fmt: off
        parser.add_argument("--variants", default=None,
                            help="comma-separated variant names (default: all, in table order)")
        parser.add_argument("--drones", default=None,
                            help="comma-separated flock sizes (default 5,9,15)")
        parser.add_argument("--seeds", type=int, default=None,
                            help="seeds per point (default 5; quick 2)")
        parser.add_argument("--first-seed", type=int, default=None,
                            help="first seed (default 1)")
        parser.add_argument("--duration", type=float, default=None,
                            help="simulated seconds after the switch-on (default 90; quick 30)")
        # fmt: on

    def plan(self, args: argparse.Namespace) -> StudyPlan:
        """``--quick`` or the full plan, with the given parts replaced."""
        plan = quick_plan() if args.quick else full_plan()
        changes: dict[str, Any] = {}
        if args.variants:
            changes["variants"] = tuple(v.strip() for v in args.variants.split(",") if v.strip())
        if args.drones:
            try:
                changes["drones"] = tuple(int(v) for v in args.drones.split(","))
            except ValueError as exc:
                raise ValueError(f"--drones expects comma-separated integers ({exc})") from exc
        if args.seeds is not None:
            if args.seeds < 1:
                raise ValueError(f"--seeds must be an integer >= 1, got {args.seeds}")
            changes["n_seeds"] = args.seeds
        if args.first_seed is not None:
            if args.first_seed < 0:
                raise ValueError(f"--first-seed must be an integer >= 0, got {args.first_seed}")
            changes["first_seed"] = args.first_seed
        if args.duration is not None:
            changes["duration"] = args.duration
        return dataclasses.replace(plan, **changes)

    def outputs(self, plan: StudyPlan) -> list[str]:
        return list(MITIGATION_FILES)

    def cases(self, plan: StudyPlan, done: Mapping[str, CaseResult]) -> list[Case]:
        del done
        return [
            Case(_case_label(v, n, noise),
                 {"variant": v, "n_drones": n, "noise": noise, "duration": plan.duration},
                 tuple(plan.seeds))
            for v in plan.variants for n in plan.drones for noise in plan.noises
        ]  # fmt: skip

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        p = case.params
        point = run_point(p["variant"], int(p["n_drones"]), p["noise"], float(p["duration"]),
                          case.seeds)  # fmt: skip
        return dict(key_sorted(strict_json(point)))  # as the sweep records held it, as ever

    def aggregate(self, plan: StudyPlan, results: Sequence[CaseResult]) -> dict[str, Any]:
        require_ok(results, "mitigation point")
        return {"points": [dict(r.result or {}) for r in results]}

    def render(self, plan: StudyPlan, summary: dict[str, Any], stage: Path) -> None:
        write_outputs(summary["points"], plan, stage)

    def describe(self, plan: StudyPlan, summary: dict[str, Any], out: Path) -> list[str]:
        return [str(out)]


#: The study, as registered (``python -m analysis mitigations``).
STUDY = MitigationsStudy()


def run_mitigations(
    out_dir: str | Path | OutputDir,
    *,
    quick: bool,
    progress: bool = True,
    executor: str = "process",
    plan: StudyPlan | None = None,
    scheduler: str | None = None,
    force: bool = False,
) -> Path:
    """Run the mitigation study and write its table, data and figure into ``out_dir``.

    :func:`analysis.studies.study.run_study` of :data:`STUDY`.

    Parameters
    ----------
    out_dir
        Output directory (created). Receives ``mitigations.csv`` (one row per run),
        ``mitigations.md`` (the table per variant, size and noise), ``mitigations.json``
        (plan, variants, groups, ranking, every run with its attribution and STL robustness,
        provenance), ``mitigations.png`` and the resumable cache of the points in
        ``cache/<code tag>/`` (:func:`analysis.studies.study.cache_dir`). Nothing else in it
        is touched.
    quick
        :func:`quick_plan` instead of :func:`full_plan`.
    progress
        Show a progress bar.
    executor, scheduler
        Passed to :func:`analysis.engine.sweep.run_points` (two worker processes).
    plan
        Overrides the plan chosen by ``quick`` (e.g. for tests).
    force
        Overwrite those files (and adopt the cache folder) when the toolkit did not write
        them.

    Returns
    -------
    Path
        ``out_dir``.

    Raises
    ------
    NotADirectoryError
        If ``out_dir`` exists and is a file.
    analysis.engine.io.OutputConflictError
        One of those paths holds something the toolkit did not write (and ``force`` is
        False); raised before any run.
    RuntimeError
        If a point failed.

    Examples
    --------
    Quick study (under two minutes on two cores)::

        run_mitigations("out/mitigations", quick=True)
    """
    chosen = plan if plan is not None else (quick_plan() if quick else full_plan())
    out = output_dir(out_dir, command="mitigations", force=force, planned=MITIGATION_FILES,
                     planned_dirs=[cache_dir()])  # fmt: skip
    run_study(STUDY, out, chosen, executor=executor, scheduler=scheduler, progress=progress)
    return out.folder
