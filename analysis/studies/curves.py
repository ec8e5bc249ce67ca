"""Every error-vs-noise curve from one call: ``python -m analysis curves [--quick] --out DIR``.

Curves 1-4 (open loop) and the consistency table come from :mod:`analysis.studies.openloop` and
:mod:`analysis.studies.consistency`. Curve 5 is the closed loop (the seed's Section 5 experiment,
scenario ``aerial-a``): flock quality against the range noise sigma,

* ``closed_loop_quality_vs_range_noise``: 5, 9 and 15 drones, white and pink ("low-pass", the
  authors') range noise, the seed's M/P estimator;
* ``closed_loop_predictors``: at one flock size and white noise, the M/P estimator against the
  exact-geometry oracle and the RLS and range-only EKF baselines
  (:mod:`analysis.engine.predictors`);
* ``closed_loop_shield_vs_range_noise``: the closed-loop default's range-only shield off and on
  (its error bound 3 sigma of the noise, ``shield.range_error`` unset), white noise, the same
  seeds; ``closed_loop_shield_paired.csv`` holds the paired differences (on - off) per seed
  with 95 % t-intervals. The other two curves fly without the shield (the rule's figures).

Flock quality per run (:func:`analysis.engine.results.run_summary`): ``dist_ok_fraction`` (share of
samples after the switch-on with min distance >= dist_thr, Eq. 22), ``radius_ok_fraction``
(share after the settle window with radius <= radius_thr, Eq. 24), the final centroid-target
distance and its mean after the settle window (m). Each CSV row is one grid cell with the
median and the 10 % and 90 % quantiles over seeds.

A study (:mod:`analysis.studies.study`, :data:`STUDY`): every closed-loop run is one cached
case ``(overrides, seed)`` under ``out_dir/cache/<code tag>/`` (one directory per version of
the source, :func:`analysis.engine.sweep.code_tag`): an interrupted ``curves`` run resumes and
recomputes only the runs that are missing. The open-loop curves are recomputed each time
(fixed seeds, deterministic).
"""

from __future__ import annotations

import sys
import textwrap
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from analysis.engine.claims import t_interval
from analysis.engine.config import NO_SHIELD, ConfigError, apply_overrides, load_scenario
from analysis.engine.io import OutputDir, output_dir, strict_json
from analysis.engine.loop import simulate
from analysis.engine.results import run_summary
from analysis.engine.sweep import SweepResult, code_tag, expand_grid, run_sweep, source_files
from analysis.report.openloop_figures import Row, write_csv
from analysis.studies.consistency import consistency_table
from analysis.studies.openloop import OPENLOOP_CURVES, openloop_curve, write_openloop_curve
from analysis.studies.study import (
    Case,
    CaseContext,
    CaseResult,
    QuickFlagStudy,
    cache_dir,
    key_sorted,
    require_ok,
    run_study,
)
from ephemeral.predictors import REGISTRY

__all__ = [
    "FULL",
    "METRICS",
    "MIN_CURVE_POINTS",
    "OPENLOOP_FILES",
    "PAIRED",
    "QUICK",
    "ClosedLoopGrid",
    "band_caption",
    "closed_loop_figure",
    "closed_loop_point",
    "code_tag",
    "measured_table",
    "paired_shield_rows",
    "planned_outputs",
    "plot_closed_loop",
    "run_curves",
    "run_noise_sweep",
    "run_predictor_sweep",
    "run_shield_sweep",
    "source_files",
    "summarise",
    "supported_predictors",
]

SCENARIO = "aerial-a"
#: The closed-loop predictor curve's predictors: the registry's references and baselines.
PREDICTORS = REGISTRY.names(family="reference") + REGISTRY.names(family="baseline")
METRICS = (
    ("dist_ok_fraction", "share of samples with min distance >= dist_thr [-]"),
    ("radius_ok_fraction", "share of settled samples with radius <= radius_thr [-]"),
    ("centroid_error_mean", "mean centroid-target distance after settling [m]"),
)
_EXTRA = ("centroid_target_error", "explore_fraction", "min_distance")
_NOISE_DIR = "closed_loop_noise"
_PRED_DIR = "closed_loop_predictors"
_SHIELD_DIR = "closed_loop_shield"


@dataclass(frozen=True)
class ClosedLoopGrid:
    """The closed-loop part of the curves (curve 5).

    Attributes
    ----------
    sizes : tuple of int
        Flock sizes |D| (>= 2 each).
    sigmas : tuple of float
        Range noise sigma values, m (>= 0 each).
    noises : tuple of str
        Range noise models (``"white"``, ``"pink"``, ``"gauss-markov"``).
    seeds : tuple of int
        Seeds of the noise sweep (distinct, >= 0); one closed-loop run each.
    duration : float
        Simulated time after the switch-on, s (> 0).
    settle_window : float
        Time after the switch-on from which the radius and the centroid error count, s
        (0 <= settle_window < duration).
    predictor_size : int
        Flock size of the predictor comparison.
    predictor_sigmas : tuple of float
        Sigma values of the predictor comparison (white noise), m.
    predictor_seeds : tuple of int
        Seeds of the predictor comparison.
    shield_sizes : tuple of int
        Flock sizes of the shield comparison (>= 2 each).
    shield_sigmas : tuple of float
        Sigma values of the shield comparison (white noise), m (>= 0 each).
    shield_seeds : tuple of int
        Seeds of the shield comparison; each flies once without and once with the shield.
    """

    sizes: tuple[int, ...]
    sigmas: tuple[float, ...]
    noises: tuple[str, ...]
    seeds: tuple[int, ...]
    duration: float
    settle_window: float
    predictor_size: int
    predictor_sigmas: tuple[float, ...]
    predictor_seeds: tuple[int, ...]
    shield_sizes: tuple[int, ...]
    shield_sigmas: tuple[float, ...]
    shield_seeds: tuple[int, ...]

    def __post_init__(self) -> None:
        sizes = (*self.sizes, *self.shield_sizes, self.predictor_size)
        if not self.sizes or not self.shield_sizes or any(n < 2 for n in sizes):
            raise ValueError(
                f"flock sizes must be >= 2, got {self.sizes}, {self.predictor_size}, "
                f"{self.shield_sizes}"
            )
        sigmas = (*self.sigmas, *self.predictor_sigmas, *self.shield_sigmas)
        if not self.sigmas or any(not s >= 0 for s in sigmas):
            raise ValueError(
                f"sigmas must be >= 0 m, got {self.sigmas}, {self.predictor_sigmas}, "
                f"{self.shield_sigmas}"
            )
        if not self.predictor_sigmas or not self.shield_sigmas or not self.noises:
            raise ValueError("predictor_sigmas, shield_sigmas and noises must not be empty")
        if not self.seeds or not self.predictor_seeds or not self.shield_seeds:
            raise ValueError("seeds, predictor_seeds and shield_seeds must not be empty")
        if not (self.duration > 0 and 0 <= self.settle_window < self.duration):
            raise ValueError(
                f"need duration > 0 and 0 <= settle_window < duration (s), got "
                f"{self.duration}, {self.settle_window}"
            )


#: Quick: four noise levels per curve on one seed (a quick look at the curves' shapes; the
#: bands need the full plan's seeds).
QUICK = ClosedLoopGrid(
    sizes=(5, 9, 15),
    sigmas=(0.0, 0.1, 0.2, 0.3),
    noises=("white", "pink"),
    seeds=(0,),
    duration=20.0,
    settle_window=10.0,
    predictor_size=5,
    predictor_sigmas=(0.0, 0.1, 0.2, 0.3),
    predictor_seeds=(0,),
    shield_sizes=(5,),
    shield_sigmas=(0.0, 0.1, 0.2, 0.3),
    shield_seeds=(0,),
)
FULL = ClosedLoopGrid(
    sizes=(5, 9, 15),
    sigmas=(0.0, 0.05, 0.1, 0.15, 0.2, 0.3),
    noises=("white", "pink"),
    seeds=tuple(range(20)),
    duration=60.0,
    settle_window=20.0,
    predictor_size=9,
    predictor_sigmas=(0.0, 0.1, 0.2, 0.3),
    predictor_seeds=tuple(range(10)),
    shield_sizes=(9, 15),
    shield_sigmas=(0.0, 0.05, 0.1, 0.2, 0.3),
    shield_seeds=tuple(range(10)),
)


def closed_loop_point(overrides: dict[str, Any], seed: int) -> dict[str, Any]:
    """One closed-loop run of scenario ``aerial-a`` with ``overrides``: the sweep's point.
    The shield is off unless ``overrides`` turn it on (``NO_SHIELD``: the curves are the
    predictors').

    Parameters
    ----------
    overrides : dict
        ``section.key`` config overrides (:func:`analysis.engine.config.apply_overrides`).
    seed : int
        Seed of the run.

    Returns
    -------
    dict
        The run summary (:func:`analysis.engine.results.run_summary`) plus ``centroid_error_mean``
        (m, after ``metrics.settle_window``) and ``wall_seconds``.

    Raises
    ------
    ConfigError
        For an override the configuration rejects.

    Examples
    --------
    >>> closed_loop_point({"timing.duration": 2.0}, 0)["n_drones"]  # doctest: +SKIP
    5
    """
    cfg = apply_overrides(load_scenario(SCENARIO), {**NO_SHIELD, **overrides})
    run = simulate(cfg, seeds=[seed])
    window = cfg.metrics.settle_window
    out = run_summary(run, 0, settle_window=window)
    settled = run.times >= window
    out["centroid_error_mean"] = float(np.mean(run.centroid_error[0, settled]))
    out["wall_seconds"] = float(run.wall_seconds)
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in out.items()}


def summarise(rows: Sequence[dict[str, Any]], by: Sequence[str]) -> list[Row]:
    """Median and 10-90 % band over seeds of every metric, one row per cell of ``by``.

    Parameters
    ----------
    rows : sequence of dict
        Sweep records (:func:`analysis.engine.sweep.load_results`); failed ones count in
        ``n_failed`` only.
    by : sequence of str
        Override keys that define a cell (e.g. ``"flock.n_drones"``, ``"range.sigma"``).

    Returns
    -------
    list of dict
        Keys: the last part of each ``by`` key (``n_drones``, ``sigma``, ...), then for each
        metric ``<name>_median``, ``<name>_p10``, ``<name>_p90``, then ``n_seeds`` and
        ``n_failed``. Cells in the order of first appearance. A metric that is None in a run
        (no sample) is left out of that cell's quantiles (NaN when none is left).

    Examples
    --------
    >>> recs = [{"overrides": {"flock.n_drones": 5}, "status": "ok",
    ...          "result": {"dist_ok_fraction": 0.9}}]
    >>> row = summarise(recs, ["flock.n_drones"])[0]
    >>> row["n_drones"], row["dist_ok_fraction_median"], row["n_seeds"]
    (5, 0.9, 1)
    """
    cells: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for rec in rows:
        cells.setdefault(tuple(rec["overrides"][k] for k in by), []).append(rec)
    out: list[Row] = []
    for cell, recs in cells.items():
        ok = [r["result"] for r in recs if r.get("status") == "ok"]
        row: Row = {k.split(".")[-1]: v for k, v in zip(by, cell, strict=True)}
        for name in (*(m for m, _ in METRICS), *_EXTRA):
            vals = np.array([r[name] for r in ok if r.get(name) is not None], dtype=float)
            # a metric absent from every run stays NaN
            if vals.size:
                p10, p50, p90 = np.percentile(vals, [10, 50, 90])
            else:
                p10 = p50 = p90 = float("nan")
            row |= {f"{name}_median": float(p50), f"{name}_p10": float(p10)}
            row[f"{name}_p90"] = float(p90)
        row |= {"n_seeds": len(ok), "n_failed": len(recs) - len(ok)}
        out.append(row)
    return out


def _fixed(grid: ClosedLoopGrid) -> dict[str, list[Any]]:
    return {
        "timing.duration": [grid.duration],
        "metrics.settle_window": [grid.settle_window],
    }


def _sweep(
    out_dir: Path, sweep: dict[str, list[Any]], seeds: Sequence[int], executor: str,
    scheduler: str | None, progress: bool,
) -> SweepResult:  # fmt: skip
    """The closed-loop points of ``sweep`` x ``seeds`` (:func:`closed_loop_point`), resumable."""
    return run_sweep(closed_loop_point, sweep, list(seeds), out_dir, executor=executor,
                     scheduler=scheduler, progress=progress)  # fmt: skip


def run_noise_sweep(
    out_dir: Path,
    grid: ClosedLoopGrid,
    *,
    executor: str = "process",
    progress: bool = False,
    scheduler: str | None = None,
) -> tuple[list[Row], SweepResult]:
    """Curve 5 proper: every size x noise model x sigma x seed with the M/P estimator.

    Writes the runs into ``out_dir`` (a sweep directory) and returns the summary rows
    (:func:`summarise` by ``n_drones``, ``noise``, ``sigma``) and the sweep's result.
    """
    res = _sweep(out_dir, _noise_grid(grid), list(grid.seeds), executor, scheduler, progress)
    return summarise(res.rows, _NOISE_BY), res


_NOISE_BY = ("flock.n_drones", "range.noise", "range.sigma", "search.predictor")
_PRED_BY = ("flock.n_drones", "range.noise", "search.predictor", "range.sigma")


def _noise_grid(grid: ClosedLoopGrid) -> dict[str, list[Any]]:
    return {
        "flock.n_drones": list(grid.sizes),
        "range.noise": list(grid.noises),
        "range.sigma": list(grid.sigmas),
        "search.predictor": ["estimator"],
        **_fixed(grid),
    }


def _predictor_grid(grid: ClosedLoopGrid, accepted: Sequence[str]) -> dict[str, list[Any]]:
    return {
        "flock.n_drones": [grid.predictor_size],
        "range.noise": ["white"],
        "search.predictor": list(accepted),
        "range.sigma": list(grid.predictor_sigmas),
        **_fixed(grid),
    }


def _shield_grid(grid: ClosedLoopGrid) -> dict[str, list[Any]]:
    return {
        "flock.n_drones": list(grid.shield_sizes),
        "range.noise": ["white"],
        "range.sigma": list(grid.shield_sigmas),
        "shield.enabled": [False, True],
        **_fixed(grid),
    }


def supported_predictors(names: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """Split predictor names into those the simulation's config accepts and those it rejects.

    Returns
    -------
    (accepted, rejected) : list of names, and name -> the configuration's error message.

    Examples
    --------
    >>> supported_predictors(["estimator", "nonsense"])[0]
    ['estimator']
    """
    base = load_scenario(SCENARIO)
    accepted: list[str] = []
    rejected: dict[str, str] = {}
    for name in names:
        try:
            apply_overrides(base, {"search.predictor": name})
        except ConfigError as exc:
            rejected[name] = str(exc)
        else:
            accepted.append(name)
    return accepted, rejected


def run_predictor_sweep(
    out_dir: Path,
    grid: ClosedLoopGrid,
    *,
    predictors: Sequence[str] = PREDICTORS,
    executor: str = "process",
    progress: bool = False,
    scheduler: str | None = None,
) -> tuple[list[Row], SweepResult | None, dict[str, str]]:
    """The predictor comparison: ``predictor_size`` drones, white noise, each accepted predictor.

    Predictors the simulation rejects (:func:`supported_predictors`) are skipped and returned
    with the reason. Returns the summary rows (by ``predictor``, ``sigma``), the sweep result
    (None when no predictor is accepted) and the skipped predictors.
    """
    accepted, rejected = supported_predictors(predictors)
    if not accepted:
        return [], None, rejected
    seeds = list(grid.predictor_seeds)
    res = _sweep(out_dir, _predictor_grid(grid, accepted), seeds, executor, scheduler, progress)
    return summarise(res.rows, _PRED_BY), res, rejected


_SHIELD_BY = ("flock.n_drones", "range.noise", "range.sigma", "shield.enabled")
#: The figures :func:`paired_shield_rows` pairs: shares [-] and the closest pair [m].
PAIRED = ("radius_ok_fraction", "dist_ok_fraction", "min_distance")


def _shield_label(row: Row) -> Row:
    """``enabled`` (True / False) as ``shield`` (``"on"`` / ``"off"``), in place in the order."""
    return {("shield" if k == "enabled" else k): (("on" if v else "off") if k == "enabled" else v)
            for k, v in row.items()}  # fmt: skip


def paired_shield_rows(records: Sequence[dict[str, Any]]) -> list[Row]:
    """Shield on minus off, paired by seed, per flock size and sigma.

    Parameters
    ----------
    records : sequence of dict
        Sweep records of :func:`run_shield_sweep` (``overrides`` with ``shield.enabled``,
        ``seed``, ``status``, ``result``). A seed counts only when both of its runs are ok.

    Returns
    -------
    list of dict
        Per cell: ``n_drones``, ``sigma`` (m), ``n_pairs``, then for each figure of
        :data:`PAIRED` ``<name>_off_mean``, ``<name>_on_mean``, ``<name>_diff_mean`` and the
        95 % t-interval of the paired difference over the seeds ``<name>_diff_lo``,
        ``<name>_diff_hi``, and ``<name>_on_worst`` with ``<name>_on_worst_seed`` (the
        lowest value with the shield). Cells in the order of first appearance.

    Examples
    --------
    >>> recs = [{"overrides": {"flock.n_drones": 5, "range.sigma": 0.1, "shield.enabled": on},
    ...          "seed": s, "status": "ok", "result": {"radius_ok_fraction": v,
    ...          "dist_ok_fraction": 1.0, "min_distance": 0.5}}
    ...         for s, on, v in [(0, False, 0.9), (0, True, 1.0), (1, False, 0.8), (1, True, 0.8)]]
    >>> row = paired_shield_rows(recs)[0]
    >>> row["n_pairs"], round(row["radius_ok_fraction_diff_mean"], 3)
    (2, 0.05)
    """
    cells: dict[tuple[Any, Any], dict[tuple[int, bool], dict[str, Any]]] = {}
    for rec in records:
        o = rec["overrides"]
        if rec.get("status") == "ok":
            cell = cells.setdefault((o["flock.n_drones"], o["range.sigma"]), {})
            cell[int(rec["seed"]), bool(o["shield.enabled"])] = rec["result"]
    out: list[Row] = []
    for (n, sigma), runs in cells.items():
        seeds = sorted({s for s, _ in runs if (s, False) in runs and (s, True) in runs})
        row: Row = {"n_drones": n, "sigma": sigma, "n_pairs": len(seeds)}
        for name in PAIRED:
            on = np.array([float(runs[s, True][name]) for s in seeds])
            off = np.array([float(runs[s, False][name]) for s in seeds])
            if not seeds:
                row |= {f"{name}_{k}": float("nan") for k in
                        ("off_mean", "on_mean", "diff_mean", "diff_lo", "diff_hi", "on_worst")}
                row[f"{name}_on_worst_seed"] = -1
                continue
            lo, hi = t_interval(on - off)
            worst = int(np.argmin(on))
            row |= {f"{name}_off_mean": float(off.mean()), f"{name}_on_mean": float(on.mean()),
                    f"{name}_diff_mean": float((on - off).mean()), f"{name}_diff_lo": lo,
                    f"{name}_diff_hi": hi, f"{name}_on_worst": float(on[worst]),
                    f"{name}_on_worst_seed": seeds[worst]}  # fmt: skip
        out.append(row)
    return out


def run_shield_sweep(
    out_dir: Path,
    grid: ClosedLoopGrid,
    *,
    executor: str = "process",
    progress: bool = False,
    scheduler: str | None = None,
) -> tuple[list[Row], list[Row], SweepResult]:
    """The closed-loop default's shield against range noise, off and on, on the same seeds.

    ``shield_sizes`` drones, white noise at each of ``shield_sigmas``, the M/P estimator; with
    the shield its error bound is its default, 3 sigma of the noise
    (:data:`analysis.engine.config.SIGMAS_PER_BOUND`; 0 for exact ranges), which no Gaussian
    noise respects. Returns the summary rows (:func:`summarise` by ``n_drones``, ``noise``,
    ``sigma``, ``shield``, the last ``"on"`` or ``"off"``), the paired rows
    (:func:`paired_shield_rows`) and the sweep's result.
    """
    res = _sweep(out_dir, _shield_grid(grid), list(grid.shield_seeds), executor, scheduler,
                 progress)  # fmt: skip
    rows = [_shield_label(r) for r in summarise(res.rows, _SHIELD_BY)]
    return rows, paired_shield_rows(res.rows), res


def band_caption(rows: Sequence[Row]) -> str:
    """What the shaded band of :func:`plot_closed_loop` is, with the real number of seeds.

    With fewer than 10 seeds per cell the 10 % and 90 % quantiles are interpolated between
    the extremes, so the caption names the count (the quick curves run 2 seeds).

    Examples
    --------
    >>> band_caption([{"n_seeds": 2}, {"n_seeds": 2}])
    'median and 10-90 % quantile band over 2 seeds'
    >>> band_caption([{"n_seeds": 1}, {"n_seeds": 3}])
    'median and 10-90 % quantile band over 1-3 seeds per point'
    """
    counts = sorted({int(r["n_seeds"]) for r in rows})
    if not counts:
        return "no runs"
    if len(counts) == 1:
        n = counts[0]
        return f"median and 10-90 % quantile band over {n} seed{'s' if n != 1 else ''}"
    return f"median and 10-90 % quantile band over {counts[0]}-{counts[-1]} seeds per point"


def closed_loop_figure(rows: Sequence[Row], *, series: Sequence[str], title: str) -> Any:
    """One panel per metric of :data:`METRICS` against sigma, median line and 10-90 % band.

    Parameters
    ----------
    rows : sequence of dict
        :func:`summarise` rows holding ``sigma`` and the ``series`` keys.
    series : sequence of str
        Row keys whose combination makes one line (e.g. ``("n_drones", "noise")``): colour
        per value of the first key, line style per value of the last.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Styled (:mod:`analysis.report.style`); the legend is outside the last panel.
    """
    from analysis.report.style import finish_figure, new_figure, series_colour

    fig, axes = new_figure("wide", 1, len(METRICS))
    keys = list(dict.fromkeys(tuple(r[k] for k in series) for r in rows))
    styles = ("-", "--", ":", "-.")
    first = list(dict.fromkeys(k[0] for k in keys))  # colour per first key, grid order
    last = list(dict.fromkeys(k[-1] for k in keys))  # line style per last key
    n_levels = len({_sigma(r) for r in rows})
    for j, key in enumerate(keys):
        sel = sorted((r for r in rows if tuple(r[k] for k in series) == key), key=_sigma)
        x = np.array([_sigma(r) for r in sel])
        colour = series_colour(first.index(key[0]))
        style = styles[last.index(key[-1]) % len(styles)]
        label = ", ".join(f"{k}={v}" for k, v in zip(series, key, strict=True))
        for i, (ax, (name, _)) in enumerate(zip(axes, METRICS, strict=True)):
            med = np.array([float(r[f"{name}_median"]) for r in sel])
            lo = np.array([float(r[f"{name}_p10"]) for r in sel])
            hi = np.array([float(r[f"{name}_p90"]) for r in sel])
            shown = label if i == len(METRICS) - 1 else f"_{label}"
            if n_levels < MIN_CURVE_POINTS:  # too few x values for a line: points and bars
                marker = "osD^"[last.index(key[-1]) % 4]  # the line style's stand-in
                _few_points(ax, x, med, lo, hi, colour=colour, offset=j - (len(keys) - 1) / 2,
                            label=shown, marker=marker)
                continue
            ax.plot(x, med, style, color=colour, marker="o", ms=3, label=shown)
            ax.fill_between(x, lo, hi, color=colour, alpha=0.12)
    for ax, (_, desc) in zip(axes, METRICS, strict=True):
        ax.set_xlabel("range noise sigma [m]")
        ax.set_ylabel(textwrap.fill(desc, 34))
    note = ""
    if n_levels < MIN_CURVE_POINTS:
        note = f"; quick: {n_levels} noise level{'s' if n_levels != 1 else ''}, drawn as points"
        levels = sorted({_sigma(r) for r in rows})
        for ax in axes:
            ax.set_xticks(levels, [f"{v:g}" for v in levels])
            ax.set_xlim(min(levels) - 0.05, max(levels) + 0.05)
    fig.suptitle(f"{title} ({band_caption(rows)}{note})")
    return finish_figure(fig, outside=[axes[-1]])


#: A series with fewer x values than this is drawn as points with bars, not as a line.
MIN_CURVE_POINTS = 3


def _few_points(ax: Any, x: np.ndarray, med: np.ndarray, lo: np.ndarray, hi: np.ndarray, *,
                colour: Any, offset: float, label: str, marker: str = "o") -> None:
    """Median markers with 10-90 % bars, each series shifted a little along x."""
    shift = 0.004 * offset  # m: side by side, not on top of each other
    ax.errorbar(x + shift, med, yerr=[med - lo, hi - med], fmt=marker, ms=4, capsize=2,
                color=colour, label=label)


def plot_closed_loop(rows: Sequence[Row], path: Path, *, series: Sequence[str], title: str) -> Path:
    """PNG of :func:`closed_loop_figure` at ``path``, written atomically; returns the path."""
    from analysis.report.style import save_figure

    return save_figure(closed_loop_figure(rows, series=series, title=title), path, finished=True)


def _sigma(row: Row) -> float:
    return float(row["sigma"])


def _log(progress: bool, text: str) -> None:
    if progress:
        print(text, file=sys.stderr, flush=True)


OPENLOOP_FILES = (
    "estimator_error_vs_range_noise.csv",
    "estimator_error_vs_range_noise.png",
    "imu_row_error.csv",
    "imu_row_error.png",
    "error_vs_s_thr.csv",
    "error_vs_s_thr_optimum.csv",
    "error_vs_s_thr.png",
    "neighbour_motion_bias.csv",
    "neighbour_motion_bias.png",
    "consistency.csv",
)
_CLOSED_FILES = (
    *(
        f"{name}.{ext}"
        for name in (
            "closed_loop_quality_vs_range_noise",
            "closed_loop_predictors",
            "closed_loop_shield_vs_range_noise",
        )
        for ext in ("csv", "png")
    ),
    "closed_loop_shield_paired.csv",
)


def planned_outputs(quick: bool) -> tuple[list[str], list[str]]:
    """Files and the cache folder :func:`run_curves` writes, relative to its output folder."""
    del quick  # the same files; the cache's point keys tell quick and full runs apart
    return [*OPENLOOP_FILES, *_CLOSED_FILES], [cache_dir()]


#: The closed-loop parts of the curves: name -> (grid builder, seeds of the grid).
_PARTS: dict[str, Callable[[ClosedLoopGrid], tuple[dict[str, list[Any]], tuple[int, ...]]]] = {
    "noise": lambda g: (_noise_grid(g), g.seeds),
    "predictors": lambda g: (_predictor_grid(g, supported_predictors(PREDICTORS)[0]),
                             g.predictor_seeds),
    "shield": lambda g: (_shield_grid(g), g.shield_seeds),
}


class CurvesStudy(QuickFlagStudy):
    """The curves (:mod:`analysis.studies.study`); ``STUDY`` is its instance.

    The plan is the quick flag (:data:`QUICK` or :data:`FULL`). Each open-loop curve 1-4
    (:func:`analysis.studies.openloop.openloop_curve`, its own child generator) and the
    consistency table is one cached case; every closed-loop run of curve 5 is one cached case,
    ``(overrides, seed)`` of its part's grid, whose records :func:`summarise` and
    :func:`paired_shield_rows` read as they read a sweep's.
    """

    name = "curves"
    help = "error-vs-noise curves, baselines, consistency (CSV + PNG)"
    quick_help = "small version (under a minute on 2 cores)"

    def outputs(self, plan: bool) -> list[str]:
        return planned_outputs(plan)[0]

    def cases(self, plan: bool, done: Mapping[str, CaseResult]) -> list[Case]:
        del done
        grid = QUICK if plan else FULL
        cases = [Case(f"open loop {name}", {"curve": name, "quick": plan})
                 for name in OPENLOOP_CURVES]  # fmt: skip
        cases.append(Case("consistency", {"quick": plan}))
        for part, make in _PARTS.items():
            sweep, seeds = make(grid)
            cases += [Case(f"{part} {p.key}", p.overrides, (p.seed,))
                      for p in expand_grid(sweep, seeds)]  # fmt: skip
        return cases

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        if "curve" in case.params:
            return openloop_curve(case.params["curve"], quick=bool(case.params["quick"]))
        if case.label == "consistency":
            rows = consistency_table(np.random.default_rng(0), quick=bool(case.params["quick"]))
            return {"rows": rows}
        point = closed_loop_point(dict(case.params), int(case.seeds[0]))
        return dict(key_sorted(strict_json(point)))  # as the sweep records held it

    def aggregate(self, plan: bool, results: Sequence[CaseResult]) -> dict[str, Any]:
        records: dict[str, list[dict[str, Any]]] = {part: [] for part in _PARTS}
        openloop: dict[str, Any] = {}
        for r in results:
            if "curve" in r.case.params or r.case.label == "consistency":
                require_ok([r], "open-loop curve")
                openloop[r.case.params.get("curve", "consistency")] = r.result
                continue
            rec: dict[str, Any] = {"overrides": dict(r.case.params), "seed": r.case.seeds[0]}
            rec |= {"status": "ok", "result": r.result} if r.ok else {"status": "failed",
                                                                      "error": r.error}
            records[r.case.label.split(" ", 1)[0]].append(rec)
        shield = records["shield"]
        for pred, why in supported_predictors(PREDICTORS)[1].items():
            _log(True, f"predictor {pred!r} skipped: the simulation rejects it ({why})")
        return {
            "openloop": openloop,
            "noise": summarise(records["noise"], _NOISE_BY),
            "predictors": summarise(records["predictors"], _PRED_BY),
            "shield": [_shield_label(r) for r in summarise(shield, _SHIELD_BY)],
            "paired": paired_shield_rows(shield),
        }

    def render(self, plan: bool, summary: dict[str, Any], stage: Path) -> None:
        grid = QUICK if plan else FULL
        for curve in OPENLOOP_CURVES:
            write_openloop_curve(curve, summary["openloop"][curve], stage)
        write_csv(summary["openloop"]["consistency"]["rows"], stage / "consistency.csv")
        name = "closed_loop_quality_vs_range_noise"
        write_csv(summary["noise"], stage / f"{name}.csv")
        plot_closed_loop(summary["noise"], stage / f"{name}.png", series=("n_drones", "noise"),
                         title="Closed loop, M/P estimator, AERIAL-A")  # fmt: skip
        if summary["predictors"]:
            name = "closed_loop_predictors"
            write_csv(summary["predictors"], stage / f"{name}.csv")
            plot_closed_loop(
                summary["predictors"], stage / f"{name}.png", series=("predictor", "noise"),
                title=f"Closed loop, {grid.predictor_size} drones, white noise, by predictor",
            )
        name = "closed_loop_shield_vs_range_noise"
        write_csv(summary["shield"], stage / f"{name}.csv")
        write_csv(summary["paired"], stage / "closed_loop_shield_paired.csv")
        plot_closed_loop(
            summary["shield"], stage / f"{name}.png", series=("n_drones", "shield"),
            title="Closed loop, AERIAL-A, white noise, shield off and on (bound 3 sigma)",
        )

    def describe(self, plan: bool, summary: dict[str, Any], out: Path) -> list[str]:
        print("\n".join(measured_table(summary)), file=sys.stderr)
        names = [*OPENLOOP_FILES]
        names += ["closed_loop_quality_vs_range_noise.csv",
                  "closed_loop_quality_vs_range_noise.png"]  # fmt: skip
        if summary["predictors"]:
            names += ["closed_loop_predictors.csv", "closed_loop_predictors.png"]
        names += ["closed_loop_shield_vs_range_noise.csv", "closed_loop_shield_vs_range_noise.png",
                  "closed_loop_shield_paired.csv"]  # fmt: skip
        return [str(out / n) for n in names]


def _values(rows: Sequence[Row], key: str) -> list[float]:
    return sorted({float(r[key]) for r in rows})


def _fmt(values: Sequence[float]) -> str:
    return ", ".join(f"{v:.3g}" for v in values)


def _openloop_lines(openloop: Mapping[str, Any]) -> list[str]:
    """Table lines of curves 1-4: each curve's x values and its headline figure."""
    lines = []
    rows = [r for r in openloop["error_vs_range_noise"]["rows"]
            if r["scene"] == "static" and r["estimator"] == "mp-lsq"]  # fmt: skip
    rows = sorted(rows, key=lambda r: (float(r["s_thr"]) != 0.35, float(r["sigma_range"])))
    rows = [r for r in rows if float(r["s_thr"]) == float(rows[0]["s_thr"])] if rows else rows
    lines.append(("estimator_error_vs_range_noise", "sigma (m)", _values(rows, "sigma_range"),
                  "M/P (lsq) RMSE, static, m: " + _fmt([float(r["rmse"]) for r in rows])))
    imu = [r for r in openloop["imu_quality"]["rows"]
           if float(r["accel_bias"]) == 0.0 and int(r["velocity_aiding"]) == 1]  # fmt: skip
    imu = sorted(imu, key=lambda r: float(r["accel_noise_density"]))
    lines.append(("imu_row_error", "accel noise density", _values(imu, "accel_noise_density"),
                  "row error RMS (no bias, aided), m: "
                  + _fmt([float(r["row_error_rms"]) for r in imu])))
    s_rows = sorted(openloop["error_vs_s_thr"]["rows"], key=lambda r: float(r["s_thr"]))
    best = openloop["error_vs_s_thr"]["summary"]
    lines.append(("error_vs_s_thr", "s_thr (m)", _values(s_rows, "s_thr"),
                  f"smallest RMSE {float(best['rmse_min']):.3g} m at s_thr "
                  f"{float(best['s_measured_min']):.3g} m"))
    n_rows = sorted(openloop["neighbour_motion"]["rows"], key=lambda r: float(r["speed_ratio"]))
    lines.append(("neighbour_motion_bias", "speed ratio", _values(n_rows, "speed_ratio"),
                  "M/P RMSE, m: " + _fmt([float(r["rmse"]) for r in n_rows])))
    return [f"{name:34} {xname} = {_fmt(xs)}; {head}" for name, xname, xs, head in lines]


def measured_table(summary: Mapping[str, Any]) -> list[str]:
    """What the curves measured, one line per curve: its x values and its headline figure.

    Curves 1-4 as in :func:`_openloop_lines`; each closed-loop curve gives its sigma values
    (m) and, per sigma, the range over its series of the median ``radius_ok_fraction``, with
    the number of seeds per point. A curve with fewer than :data:`MIN_CURVE_POINTS` x values
    is marked ``(points)``, as its figure draws it.
    """
    lines = ["what the curves measured (x values; headline figure):"]
    lines += [f"  {line}" for line in _openloop_lines(summary["openloop"])]
    for name, key in (("closed_loop_quality_vs_range_noise", "noise"),
                      ("closed_loop_predictors", "predictors"),
                      ("closed_loop_shield_vs_range_noise", "shield")):  # fmt: skip
        rows = summary[key]
        if not rows:
            continue
        sigmas = _values(rows, "sigma")
        spans = []
        for s in sigmas:
            med = [float(r["radius_ok_fraction_median"]) for r in rows if _sigma(r) == s]
            spans.append(f"{min(med):.2f}-{max(med):.2f}")
        seeds = sorted({int(r["n_seeds"]) for r in rows})
        mark = " (points)" if len(sigmas) < MIN_CURVE_POINTS else ""
        n_series = len(rows) // len(sigmas)
        lines.append(f"  {name + mark:34} sigma (m) = {_fmt(sigmas)}; median radius_ok over "
                     f"its {n_series} series: {', '.join(spans)} "
                     f"({'-'.join(map(str, seeds))} seeds per point)")
    return lines


#: The study, as registered (``python -m analysis curves``).
STUDY = CurvesStudy()


def run_curves(
    out_dir: Path | OutputDir,
    *,
    quick: bool,
    progress: bool = True,
    executor: str = "process",
    scheduler: str | None = None,
    force: bool = False,
) -> list[Path]:
    """Write every curve (CSV + PNG) and the consistency table into ``out_dir``.

    :func:`analysis.studies.study.run_study` of :data:`STUDY`.

    Parameters
    ----------
    out_dir : Path or OutputDir
        Output folder. Only the files of :func:`planned_outputs` and the cache folder
        ``cache/<code tag>`` are written there (each file moved into place when finished);
        a later call with the same code reuses the closed-loop runs (resume).
    quick : bool
        Tiny grids and short runs (:data:`QUICK`, under 3 minutes on 2 cores) instead of
        :data:`FULL`.
    progress : bool
        Progress bars and messages on stderr.
    executor, scheduler : str
        Executor of the closed-loop runs (:func:`analysis.engine.sweep.run_points`):
        ``"process"`` (default, one worker per core), ``"serial"`` or ``"dask"`` with the
        scheduler address ``tcp://HOST:PORT``.
    force : bool
        Overwrite files (and adopt the cache folder) at those paths that the toolkit did not
        write.

    Returns
    -------
    list of Path
        Every file written (open-loop curves, consistency, curve 5 CSV and PNG).

    Raises
    ------
    analysis.engine.io.OutputConflictError
        A path of :func:`planned_outputs` holds something the toolkit did not write (and
        ``force`` is False); raised before any computation.

    Examples
    --------
    >>> run_curves(Path("/tmp/curves"), quick=True, progress=False)  # doctest: +SKIP
    """
    out = output_dir(out_dir, command="curves", force=force, planned=planned_outputs(quick)[0],
                     planned_dirs=planned_outputs(quick)[1])  # fmt: skip
    summary = run_study(STUDY, out, quick, executor=executor, scheduler=scheduler,
                        progress=progress)  # fmt: skip
    return [Path(line) for line in STUDY.describe(quick, summary, out.folder)]
