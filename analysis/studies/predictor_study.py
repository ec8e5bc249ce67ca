"""Which estimator should a flock fly: every predictor tuned alike, then scored on other seeds.

``python -m analysis predictors [--quick | --plan {priority,grid,full}] --out DIR``

1. **Tuning.** Every predictor of :data:`PREDICTORS` gets the same budget: the same number of
   candidate settings of its own main parameter (:data:`TUNING`), each flown on the tuning
   seeds in one condition (:attr:`StudyPlan.tuning_condition`); among the candidates with
   which the predictor itself decided (ready in at least :data:`MIN_READY` of the agent-ticks,
   rather than leaving the agents to their M/P fallback) the one with the best mean of
   ``dist_ok + radius_ok`` (ties: the larger mean minimum distance) is kept; if none flies,
   the most ready one.
2. **Scoring.** Each tuned predictor flies every (flock size, range noise kind, sigma) of the
   plan on the scoring seeds, which are disjoint from the tuning seeds.
3. **Report.** Per cell: median, 10 % and 90 % quantiles over seeds, and a bootstrap 95 %
   confidence interval of the mean (over the independent runs, one per seed) for
   ``dist_ok_fraction``, ``radius_ok_fraction``, ``min_distance``, ``centroid_target_error``,
   ``explore_fraction`` and the contact count; ``closed_loop_predictors.csv``,
   ``tuning.csv``, ``predictors.png`` (the oracle as the reference line) and ``study.md``.

Every flock flies without the shield (:data:`analysis.engine.config.NO_SHIELD`), so that its figures
are the predictor's. Seeds of one point are simulated in one batch; with the loop's per-run streams
each run is the same as if simulated alone. A study (:mod:`analysis.studies.study`): every
point is a resumable case record under ``DIR/cache/<code tag>/``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import json
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np

from analysis.engine.config import NO_SHIELD, apply_overrides, load_scenario
from analysis.engine.io import OutputDir, atomic_write_text, dumps_json, strict_json
from analysis.engine.loop import simulate
from analysis.engine.results import provenance, run_summary
from analysis.studies.study import Case, CaseContext, CaseResult, key_sorted, run_study
from ephemeral.predictors import REGISTRY

__all__ = [
    "EXPENSIVE",
    "EXPENSIVE_CELLS",
    "METRICS",
    "MIN_READY",
    "PLANS",
    "PREDICTORS",
    "PRIORITY_CELLS",
    "SIGMAS",
    "STUDY",
    "TUNING",
    "PredictorStudy",
    "StudyPlan",
    "best_candidate",
    "bootstrap_mean_ci",
    "full_plan",
    "grid_cells",
    "grid_plan",
    "priority_plan",
    "quick_plan",
    "ready_fraction",
    "recording",
    "run_predictor_study",
    "study_point",
]

#: Predictors compared (``search.predictor``): the entries of
#: :data:`ephemeral.predictors.REGISTRY` tagged ``"compared"``. ``"ekf-shared"`` uses a
#: communication channel the seed's method does not need and is the upper reference of the
#: others; ``"mp-unit"``, ``"wls-transported"`` and ``"field"`` are M/P variants.
PREDICTORS: Final = REGISTRY.names(tag="compared")

#: Predictors whose closed loop costs minutes per 10-seed point (tagged ``"slow"``: ``field``
#: 5.5-10 min, ``wls-transported`` 1.5-2.5 min at 9 drones on the shared 2-core machine):
#: :func:`priority_plan` and :func:`grid_plan` fly them in :data:`EXPENSIVE_CELLS` only.
EXPENSIVE: Final = REGISTRY.names(tag="slow")

#: The range noise levels of the comparison grid, m.
SIGMAS: Final = (0.0, 0.05, 0.1, 0.2, 0.3)

#: Each predictor's tuned parameter and its candidate values (the same count for every one).
TUNING: Final[dict[str, tuple[str, tuple[float, ...]]]] = {
    "estimator": ("estimator.t_thr", (2.0, 4.0, 8.0)),
    "oracle": ("estimator.t_thr", (4.0, 4.0, 4.0)),  # nothing to tune: the reference
    "rls": ("predictor.rls_forgetting", (0.6, 0.8, 0.95)),
    "ekf": ("predictor.q_acc", (0.05, 0.5, 5.0)),
    "ukf": ("predictor.q_acc", (0.05, 0.5, 5.0)),
    "ekf-shared": ("predictor.shared_sigma_du", (0.001, 0.005, 0.02)),
    "ekf-static": ("predictor.static_q_rate", (0.002, 0.02, 0.2)),
    # the M/P variants share the estimator's window parameters; the timeout is their main one
    "mp-unit": ("estimator.t_thr", (2.0, 4.0, 8.0)),
    "wls-transported": ("estimator.t_thr", (2.0, 4.0, 8.0)),
    # the field regression reads no window parameter: its memory is its main one
    "field": ("predictor.field_tau", (1.0, 1.5, 3.0)),
}

#: Tuning: a candidate counts as flying when its predictor was ready (decided itself, not the
#: agents' M/P fallback) in at least this share of agent-ticks; flying candidates rank above
#: the others whatever their score.
MIN_READY: Final = 0.5

#: Scored metrics: summary key -> label.
METRICS: Final = {
    "dist_ok_fraction": "dist_ok",
    "radius_ok_fraction": "radius_ok",
    "min_distance": "min distance [m]",
    "centroid_target_error": "final centroid error [m]",
    "explore_fraction": "explore fraction",
    "contact": "runs with contact",
    "crash": "runs with a crash",
    "ready_fraction": "ready fraction",
}


@dataclass(frozen=True)
class StudyPlan:
    """What the study flies.

    Attributes
    ----------
    predictors : tuple of str
        Names of :data:`PREDICTORS`.
    cells : tuple of (int, str, float)
        The conditions flown: (flock size >= 2, range noise kind ``"white"`` or ``"pink"``,
        range noise std in m >= 0); :func:`grid_cells` makes a full product.
    seeds : tuple of int
        Scoring seeds.
    tuning_seeds : tuple of int
        Tuning seeds, disjoint from ``seeds``.
    duration : float
        Flight time after the switch, s, > 0.
    tuning_condition : dict
        The overrides of the tuning runs (size, noise, sigma).
    only : dict
        Predictor name -> the cells it flies, a subset of ``cells`` (default: every cell);
        for predictors too costly to fly everywhere.
    """

    predictors: tuple[str, ...]
    cells: tuple[tuple[int, str, float], ...]
    seeds: tuple[int, ...]
    tuning_seeds: tuple[int, ...]
    duration: float
    tuning_condition: dict[str, Any] = field(
        default_factory=lambda: {"flock.n_drones": 9, "range.noise": "white", "range.sigma": 0.1}
    )
    only: dict[str, tuple[tuple[int, str, float], ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, cells in self.only.items():
            if name not in self.predictors or not set(cells) <= set(self.cells):
                raise ValueError(f"only: {name!r} must be a planned predictor flying planned "
                                 f"cells, got {cells}")
        unknown = [p for p in self.predictors if p not in PREDICTORS]
        if unknown or not self.predictors:
            raise ValueError(f"predictors must be among {PREDICTORS}, got {self.predictors}")
        if not self.cells:
            raise ValueError("cells must not be empty")
        for n, noise, sigma in self.cells:
            if n < 2 or noise not in ("white", "pink") or not sigma >= 0:
                raise ValueError(
                    "a cell is (size >= 2, 'white' or 'pink', sigma >= 0 m), "
                    f"got {(n, noise, sigma)}"
                )
        if not self.seeds or not self.tuning_seeds or set(self.seeds) & set(self.tuning_seeds):
            raise ValueError("scoring and tuning seeds must be non-empty and disjoint")
        if not self.duration > 0:
            raise ValueError(f"duration must be > 0 s, got {self.duration}")


def grid_cells(
    sizes: Sequence[int], noises: Sequence[str], sigmas: Sequence[float]
) -> tuple[tuple[int, str, float], ...]:
    """Every (size, noise, sigma) combination, in that nesting order."""
    return tuple((int(n), str(k), float(s)) for n in sizes for k in noises for s in sigmas)


#: The most informative part of the grid, flown first: the noise sweep at 9 drones in white
#: and pink noise, then 5 and 15 drones at 0.1 m (white).
PRIORITY_CELLS: Final = (
    grid_cells((9,), ("white", "pink"), SIGMAS) + grid_cells((5, 15), ("white",), (0.1,))
)

#: Where :func:`priority_plan` and :func:`grid_plan` fly the :data:`EXPENSIVE` predictors.
EXPENSIVE_CELLS: Final = ((9, "white", 0.1), (9, "white", 0.3))


def full_plan() -> StudyPlan:
    """Every predictor in every cell of sizes {5, 9, 15} x {white, pink} x :data:`SIGMAS`,
    10 seeds, 60 s; the :data:`PRIORITY_CELLS` first, so that the records of
    :func:`priority_plan` are reused (the sweep resumes)."""
    rest = [c for c in grid_cells((5, 9, 15), ("white", "pink"), SIGMAS)
            if c not in PRIORITY_CELLS]
    return StudyPlan(
        predictors=PREDICTORS,
        cells=PRIORITY_CELLS + tuple(rest),
        seeds=tuple(range(1, 11)),
        tuning_seeds=tuple(range(101, 104)),
        duration=60.0,
    )


def grid_plan() -> StudyPlan:
    """:func:`full_plan` with the :data:`EXPENSIVE` predictors in :data:`EXPENSIVE_CELLS`
    only: the whole grid for every predictor that costs seconds per point."""
    return dataclasses.replace(full_plan(), only={name: EXPENSIVE_CELLS for name in EXPENSIVE})


def priority_plan() -> StudyPlan:
    """:func:`full_plan` restricted to :data:`PRIORITY_CELLS`, and the :data:`EXPENSIVE`
    predictors to :data:`EXPENSIVE_CELLS`."""
    return StudyPlan(
        predictors=PREDICTORS,
        cells=PRIORITY_CELLS,
        seeds=tuple(range(1, 11)),
        tuning_seeds=tuple(range(101, 104)),
        duration=60.0,
        only={name: EXPENSIVE_CELLS for name in EXPENSIVE},
    )


def quick_plan() -> StudyPlan:
    """A minute's check: three predictors, 5 drones, white, two noise levels, 3 seeds, 20 s."""
    return StudyPlan(
        predictors=("estimator", "oracle", "ekf"),
        cells=grid_cells((5,), ("white",), (0.0, 0.1)),
        seeds=(1, 2, 3),
        tuning_seeds=(101,),
        duration=20.0,
        tuning_condition={"flock.n_drones": 5, "range.noise": "white", "range.sigma": 0.1},
    )


def study_point(overrides: dict[str, Any], seed: int) -> dict[str, Any]:
    """One sweep point: ``n_seeds`` consecutive seeds from ``seed`` in one batch.

    ``overrides`` holds the config overrides plus ``n_seeds``; returns one summary row per run
    (:func:`analysis.engine.results.run_summary`, with ``contact``: 1 if two drones came
    closer than 2 r_drone, else 0; ``crash``: 1 if a drone crashed, else 0; and
    ``ready_fraction``: the share of agent-ticks, after the first third of the run, at which
    the external predictor was ready, so that it and not the agent's own M/P basis decided;
    None for ``"estimator"``, which has no external predictor).
    """
    over = dict(overrides)
    n_seeds = int(over.pop("n_seeds"))
    cfg = apply_overrides(load_scenario("aerial-a"), {**NO_SHIELD, **over})
    with recording(cfg.search.predictor) as made:
        run = simulate(cfg, seeds=list(range(seed, seed + n_seeds)))
    ready = _ready_per_run(made[0].ready_log, run.n_runs) if made else [None] * run.n_runs
    rows = []
    after = run.times >= 0
    for r in range(run.n_runs):
        s = run_summary(run, r, settle_window=cfg.metrics.settle_window)
        s.pop("robustness", None)
        s["contact"] = int(np.min(run.min_distance[r, after]) < 2 * cfg.cost.r_drone)
        s["crash"] = int(bool(s.get("n_crashed", 0)))
        s["ready_fraction"] = ready[r]
        rows.append({k: (v.item() if isinstance(v, np.generic) else v) for k, v in s.items()})
    return {"runs": rows, "wall_seconds": run.wall_seconds}


def _ready_per_run(log: list[Any], n_runs: int, skip: float = 1.0 / 3.0) -> list[float | None]:
    """Per run, the mean of the logged (B,) readiness vectors after the first ``skip``."""
    if not log:
        return [None] * n_runs
    arr = np.asarray(log[int(len(log) * skip):] or log[-1:], dtype=float)  # (T, B)
    per = arr.reshape(arr.shape[0], n_runs, -1).mean(axis=(0, 2))
    return [float(v) for v in per]


def bootstrap_mean_ci(
    values: Sequence[float], rng: np.random.Generator, n_boot: int = 2000, level: float = 0.95
) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of the mean of independent values.

    Examples
    --------
    >>> lo, hi = bootstrap_mean_ci([1.0, 2.0, 3.0, 4.0], np.random.default_rng(0))
    >>> lo < 2.5 < hi
    True
    """
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return float("nan"), float("nan")
    idx = rng.integers(0, x.size, size=(n_boot, x.size))
    means = x[idx].mean(axis=1)
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [a, 1.0 - a])
    return float(lo), float(hi)


def _consecutive(seeds: Sequence[int]) -> int:
    s = list(seeds)
    if s != list(range(s[0], s[0] + len(s))):
        raise ValueError(f"study seeds must be consecutive, got {s}")
    return s[0]


def _tuning_cases(plan: StudyPlan) -> list[Case]:
    """Stage 1's cases: every candidate of every predictor on the tuning seeds."""
    cases = []
    for name in plan.predictors:
        key, values = TUNING[name]
        for value in sorted(set(values)):
            over = {"search.predictor": name, key: value, "timing.duration": plan.duration,
                    **plan.tuning_condition}  # fmt: skip
            cases.append(Case(f"tune {name} {key}={value}", over, tuple(plan.tuning_seeds)))
    return cases


def _tune(plan: StudyPlan, done: Mapping[str, CaseResult]
          ) -> tuple[dict[str, dict[str, Any]], list[dict[str, Any]]]:  # fmt: skip
    """Stage 1: the best candidate of each predictor on the tuning seeds, and the rows of
    ``tuning.csv``."""
    best: dict[str, dict[str, Any]] = {}
    rows: list[dict[str, Any]] = []
    base = apply_overrides(load_scenario("aerial-a"), NO_SHIELD)
    for name in plan.predictors:
        key, _ = TUNING[name]
        sec, fld = key.split(".")
        default = getattr(getattr(base, sec), fld)
        scored = []
        for case in (c for c in _tuning_cases(plan) if c.params["search.predictor"] == name):
            rec = done[case.label]
            if not rec.ok:
                continue
            runs = (rec.result or {})["runs"]
            score = float(np.mean([r["dist_ok_fraction"] + (r["radius_ok_fraction"] or 0.0)
                                   for r in runs]))
            dmin = float(np.mean([r["min_distance"] for r in runs]))
            ready = _mean_ready(runs)
            value = case.params[key]
            scored.append({"value": value, "score": score, "min_distance": dmin,
                           "ready": ready, "default": value == default})
            rows.append({"predictor": name, "parameter": key, "value": value,
                         "score": score, "mean_min_distance": dmin, "ready_fraction": ready})
        best[name] = {key: best_candidate(scored)} if scored else {}
    return best, rows


def best_candidate(scored: Sequence[dict[str, Any]]) -> Any:
    """The tuning rule: the ``value`` of the best of ``scored`` candidates.

    Each candidate has ``score`` (mean ``dist_ok + radius_ok``), ``min_distance`` (mean, m),
    ``ready`` (mean ready fraction) and ``default`` (bool). Candidates that fly (ready in at
    least :data:`MIN_READY` of the agent-ticks) come first, by score, then minimum distance,
    then the default; candidates that do not fly rank by readiness alone.

    Examples
    --------
    >>> best_candidate([
    ...     {"value": 5.0, "score": 2.0, "min_distance": 0.5, "ready": 0.01, "default": False},
    ...     {"value": 0.05, "score": 1.8, "min_distance": 0.4, "ready": 0.9, "default": False}])
    0.05
    """
    def key(c: dict[str, Any]) -> tuple[bool, float, float, bool]:
        flies = c["ready"] >= MIN_READY
        return (flies, c["score"] if flies else c["ready"], c["min_distance"] if flies else 0.0,
                bool(c["default"]))

    return max(scored, key=key)["value"]


def _mean_ready(runs: list[dict[str, Any]]) -> float:
    """Mean ready fraction of the runs; 1 for ``"estimator"`` (the M/P basis is the predictor
    itself, so nothing falls back)."""
    vals = [r["ready_fraction"] for r in runs if r.get("ready_fraction") is not None]
    return float(np.mean(vals)) if vals else 1.0


def _aggregate(rows: list[dict[str, Any]], cell: dict[str, Any]) -> dict[str, Any]:
    rng = np.random.default_rng(20261215)  # fixed: the CI is a pure function of the runs
    out = dict(cell)
    out["n_runs"] = len(rows)
    for key in METRICS:
        vals = [float(r[key]) for r in rows if r.get(key) is not None]
        if not vals:
            for suffix in ("median", "p10", "p90", "mean", "ci_low", "ci_high"):
                out[f"{key}_{suffix}"] = None
            continue
        p10, p50, p90 = np.percentile(vals, [10, 50, 90])
        lo, hi = bootstrap_mean_ci(vals, rng)
        out.update({f"{key}_median": float(p50), f"{key}_p10": float(p10),
                    f"{key}_p90": float(p90), f"{key}_mean": float(np.mean(vals)),
                    f"{key}_ci_low": lo, f"{key}_ci_high": hi})
    out["worst_seed_radius_ok"] = _worst(rows, "radius_ok_fraction")
    return out


def _worst(rows: list[dict[str, Any]], key: str) -> int | None:
    vals = [(r[key], r["seed"]) for r in rows if r.get(key) is not None]
    return min(vals)[1] if vals else None


def _scoring_cases(plan: StudyPlan, best: Mapping[str, Mapping[str, Any]]) -> list[Case]:
    """Stage 2's cases: every tuned predictor in every condition on the scoring seeds, cell by
    cell (so an interrupted run has the first cells for every predictor)."""
    cases = []
    for n, noise, sigma in plan.cells:
        for name in plan.predictors:
            if (n, noise, sigma) not in plan.only.get(name, plan.cells):
                continue
            over = {"search.predictor": name, **best[name], "flock.n_drones": n,
                    "range.noise": noise, "range.sigma": sigma,
                    "timing.duration": plan.duration}  # fmt: skip
            cases.append(Case(f"score {name} n{n} {noise} {sigma:g}", over, tuple(plan.seeds)))
    return cases


def _score(plan: StudyPlan, best: Mapping[str, dict[str, Any]],
           done: Mapping[str, CaseResult]) -> list[dict[str, Any]]:  # fmt: skip
    """Stage 2's cells (:func:`_aggregate` of each finished scoring case)."""
    cells = []
    for case in _scoring_cases(plan, best):
        rec = done[case.label]
        if not rec.ok:
            continue
        p = case.params
        cell = {"predictor": p["search.predictor"], "n_drones": p["flock.n_drones"],
                "noise": p["range.noise"], "sigma": p["range.sigma"],
                "tuned": json.dumps(best[p["search.predictor"]], sort_keys=True)}  # fmt: skip
        cells.append(_aggregate((rec.result or {})["runs"], cell))
    return cells


def _csv(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def plot_study(cells: list[dict[str, Any]], path: Path) -> Path:
    """PNG: dist_ok, radius_ok and min distance against sigma, one line per predictor (median
    over seeds), one row per (flock size, noise kind) flown at three or more noise levels (else
    the one with the most); the oracle is the dashed reference."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis.report.style import save_figure

    levels: dict[tuple[int, str], set[float]] = {}
    for c in cells:
        levels.setdefault((c["n_drones"], c["noise"]), set()).add(c["sigma"])
    conds = sorted(k for k, v in levels.items() if len(v) >= 3) or [
        max(levels, key=lambda k: len(levels[k]))]
    keys = ("dist_ok_fraction", "radius_ok_fraction", "min_distance")
    fig, grid = plt.subplots(len(conds), 3, figsize=(13.0, 3.6 * len(conds)), dpi=110,
                             squeeze=False)
    units = {"dist_ok_fraction": "fraction [-]", "radius_ok_fraction": "fraction [-]"}
    for axes, (n, kind) in zip(grid, conds, strict=True):
        sel = [c for c in cells if c["n_drones"] == n and c["noise"] == kind]
        for name in dict.fromkeys(c["predictor"] for c in cells):
            pts = sorted((c["sigma"], c) for c in sel if c["predictor"] == name)
            style = ({"color": "black", "ls": "--", "lw": 2.0} if name == "oracle"
                     else {"lw": 1.4})
            for ax, key in zip(axes, keys, strict=True):
                ys = [p[1][f"{key}_median"] for p in pts]
                ax.plot([p[0] for p in pts], [np.nan if y is None else y for y in ys],
                        marker="o", ms=3, label=name, **style)
        for ax, key in zip(axes, keys, strict=True):
            ax.set_xlabel("range noise sigma [m]")
            ax.set_ylabel(f"{METRICS[key]} {units.get(key, '')}".strip())
            ax.set_title(f"{n} drones, {kind} noise", fontsize=9)
    grid[0, -1].legend()
    fig.suptitle("Closed-loop predictors (median over seeds; oracle dashed)")
    return save_figure(fig, path, outside=[grid[0, -1]])  # the common style, written atomically


def _markdown(plan: StudyPlan, best: dict[str, dict[str, Any]], cells: list[dict[str, Any]]
              ) -> str:
    lines = ["# Closed-loop predictor comparison", "",
             f"Tuned on seeds {list(plan.tuning_seeds)} ({plan.tuning_condition}), scored on "
             f"seeds {list(plan.seeds)}; {plan.duration:g} s per run. Tuned values: "
             + ", ".join(f"{k}: {v}" for k, v in best.items()) + ".", "",
             "| predictor | drones | noise | sigma [m] | dist_ok median [p10, p90] | "
             "radius_ok median [p10, p90] | radius_ok mean (95 % CI) | min distance median [m] |"
             " contacts | worst seed |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def f(x: Any) -> str:
        return "-" if x is None else f"{x:.3f}"

    for c in cells:
        lines.append(
            f"| {c['predictor']} | {c['n_drones']} | {c['noise']} | {c['sigma']:g} | "
            f"{f(c['dist_ok_fraction_median'])} [{f(c['dist_ok_fraction_p10'])}, "
            f"{f(c['dist_ok_fraction_p90'])}] | {f(c['radius_ok_fraction_median'])} "
            f"[{f(c['radius_ok_fraction_p10'])}, {f(c['radius_ok_fraction_p90'])}] | "
            f"{f(c['radius_ok_fraction_mean'])} ({f(c['radius_ok_fraction_ci_low'])}-"
            f"{f(c['radius_ok_fraction_ci_high'])}) | {f(c['min_distance_median'])} | "
            f"{round((c['contact_mean'] or 0) * c['n_runs'])} / {c['n_runs']} | "
            f"{c['worst_seed_radius_ok']} |"
        )
    return "\n".join(lines) + "\n"


#: Files the study writes into its output folder (besides the resumable cache folder).
STUDY_FILES: Final = (
    "tuning.csv", "closed_loop_predictors.csv", "predictors.png", "study.md", "study.json",
)

#: The plans of ``--plan``.
PLANS: Final = {"priority": priority_plan, "grid": grid_plan, "full": full_plan}


class PredictorStudy:
    """The predictor study (:mod:`analysis.studies.study`); ``STUDY`` is its instance.

    Two phases: the tuning cases (:func:`_tuning_cases`), then, once they are done, the
    scoring cases of the tuned predictors (:func:`_scoring_cases`). The summary is
    ``{"study": <study.json>, "tuning": <rows of tuning.csv>}``.
    """

    name = "predictors"
    help = ("the closed-loop predictors (M/P, oracle, RLS, EKF, UKF, ...) tuned alike on "
            "tuning seeds, then compared on other seeds")  # fmt: skip
    quick_help = "small version (a few minutes)"
    workers: int | None = None

    def configure(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--plan", choices=tuple(PLANS), default="full",
                            help="full: every predictor on the whole grid; grid: the same "
                            "with the slow field and wls-transported in two cells only; "
                            "priority: the 9-drone noise sweeps and 5/15 drones at 0.1 m "
                            "(each resumes the records of the others)")

    def plan(self, args: argparse.Namespace) -> StudyPlan:
        return quick_plan() if args.quick else PLANS[args.plan]()

    def outputs(self, plan: StudyPlan) -> list[str]:
        return list(STUDY_FILES)

    def cases(self, plan: StudyPlan, done: Mapping[str, CaseResult]) -> list[Case]:
        tuning = _tuning_cases(plan)
        if any(c.label not in done for c in tuning):
            return tuning
        best, _ = _tune(plan, done)
        return [*tuning, *_scoring_cases(plan, best)]

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        point = study_point({**case.params, "n_seeds": len(case.seeds)},
                            _consecutive(case.seeds))  # fmt: skip
        return dict(key_sorted(strict_json(point)))  # as the sweep records held it, as ever

    def aggregate(self, plan: StudyPlan, results: Sequence[CaseResult]) -> dict[str, Any]:
        done = {r.case.label: r for r in results}
        best, rows = _tune(plan, done)
        cells = _score(plan, best, done)
        summary = {"plan": {k: (list(v) if isinstance(v, tuple) else v)
                            for k, v in plan.__dict__.items()},
                   "tuned": best, "cells": cells, "provenance": provenance()}  # fmt: skip
        return {"study": summary, "tuning": rows}

    def render(self, plan: StudyPlan, summary: dict[str, Any], stage: Path) -> None:
        doc = summary["study"]
        atomic_write_text(stage / "tuning.csv", _csv(summary["tuning"]))
        atomic_write_text(stage / "closed_loop_predictors.csv", _csv(doc["cells"]))
        if doc["cells"]:
            plot_study(doc["cells"], stage / "predictors.png")
        atomic_write_text(stage / "study.md", _markdown(plan, doc["tuned"], doc["cells"]))
        atomic_write_text(stage / "study.json", dumps_json(doc, indent=1))

    def describe(self, plan: StudyPlan, summary: dict[str, Any], out: Path) -> list[str]:
        doc = summary["study"]
        return [f"{len(doc['cells'])} cells; tuned: {doc['tuned']}",
                f"wrote {out / 'closed_loop_predictors.csv'} and {out / 'study.md'}"]


#: The study, as registered (``python -m analysis predictors``).
STUDY = PredictorStudy()


def run_predictor_study(
    out_dir: str | Path | OutputDir, *, quick: bool = False, plan: StudyPlan | None = None,
    progress: bool = False, force: bool = False, executor: str = "serial",
) -> dict[str, Any]:
    """Tune, score and report (see the module docstring); returns the summary written to
    ``study.json``.

    :func:`analysis.studies.study.run_study` of :data:`STUDY`. Only the study's own files
    (:data:`STUDY_FILES`) and its cache folder are written; a foreign file at one of those
    paths stops the study before any run unless ``force``
    (:class:`analysis.engine.io.OutputDir`).
    """
    plan = plan if plan is not None else (quick_plan() if quick else full_plan())
    result = run_study(STUDY, out_dir, plan, executor=executor, progress=progress, force=force)
    summary: dict[str, Any] = result["study"]
    return summary


class _Recording:
    """A predictor that passes everything through and notes its readiness at every tick."""

    def __init__(self, inner: Any) -> None:
        self._inner = inner
        self.ready_log: list[Any] = []

    def __getattr__(self, name: str) -> Any:  # n_agents, n_channels, share_odometry, ...
        return getattr(self._inner, name)

    def observe(self, t: float, ranges: Any, du: Any) -> None:
        self._inner.observe(t, ranges, du)

    @property
    def ready(self) -> Any:
        r = self._inner.ready
        self.ready_log.append(np.asarray(r, dtype=bool).copy())
        return r

    def predict(self, candidates: Any) -> Any:
        return self._inner.predict(candidates)


@contextmanager
def recording(name: str) -> Iterator[list[_Recording]]:
    """While active, the registry's predictor ``name`` is built wrapped in :class:`_Recording`;
    yields the list of the wrappers made (none for ``"estimator"``)."""
    made: list[_Recording] = []

    def wrap(inner: Any) -> Any:
        made.append(_Recording(inner))
        return made[-1]

    with REGISTRY.wrapped(name, wrap):
        yield made


def ready_fraction(
    overrides: dict[str, Any], seeds: Sequence[int], *, skip: float = 1.0 / 3.0
) -> float:
    """Share of agent-ticks at which the external predictor was ready (so it, not the agent's
    own M/P basis, decided), after the first ``skip`` of the run.

    Examples
    --------
    >>> ready_fraction({"search.predictor": "oracle", "timing.duration": 2.0}, [1])
    1.0
    """
    cfg = apply_overrides(load_scenario("aerial-a"), {**NO_SHIELD, **overrides})
    with recording(cfg.search.predictor) as made:
        simulate(cfg, seeds=list(seeds))
    log = np.asarray(made[0].ready_log, dtype=float)
    return float(np.mean(log[int(len(log) * skip) :]))
