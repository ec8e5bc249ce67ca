"""The callback-rate assumption of the authors' code: where their method holds and where not.

The authors' node counts its window timeout (512) and row lifetime (2560) in odometry
callbacks and steps its pink range noise once per callback, but never states the callback
rate. This study flies the ``authors-code`` scenario (:func:`ephemeral.presets.authors_code`)
for a grid of assumed rates and flock sizes, and a few ablations that put one point of the
authors' code back to the earlier reading, and writes one JSON file of per-seed summaries
plus a Markdown table of their medians and worst seeds.

A study (:mod:`analysis.studies.study`): ``python -m analysis authors-clock --out DIR
[--part rates|ablations|causes] [--quick]`` writes ``authors_clock.json`` and
``authors_clock_<part>.md`` and prints the table.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from analysis.engine.config import SimConfig, apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import atomic_write_text, provenance, run_summary
from analysis.studies.study import Case, CaseContext, CaseResult, require_ok
from ephemeral import presets

__all__ = [
    "ABLATIONS",
    "CAUSES",
    "PARTS",
    "STUDY",
    "AuthorsClockPlan",
    "AuthorsClockStudy",
    "ablation_cells",
    "cause_cells",
    "cell_config",
    "rate_cells",
    "run_cell",
    "table",
]

#: Ablations: name -> overrides that put one point of the authors' code back to the earlier
#: reading (``authors.toml``) on top of the ``authors-code`` scenario.
ABLATIONS: dict[str, dict[str, Any]] = {
    "authors-code": {},
    "seed-three-row": {"estimator.exploration": "seed"},
    "random-sign": {"search.explore_sign": "random"},
    "raw-ranges": {"search.range_filter": None, "search.range_floor": 0.0},
    "lsq-displacement": {"estimator.slope": "lsq"},
    "similarity-readiness": {"estimator.readiness": "similarity"},
    "pink-per-reading": {},  # filled per rate by ablation_cells: the clock for the counts only
}

#: Causes: two points the authors' code shares with the earlier reading, each set to the
#: closed-loop default on top of ``authors-code``, to find why their drones touch.
CAUSES: dict[str, dict[str, Any]] = {
    "ramp-floor": {"cost.separation_floor": "ramp"},
    "position-action": {"search.action": "position"},
}

_KEYS = (
    "radius_ok_fraction",
    "min_distance",
    "dist_ok_fraction",
    "explore_fraction",
    "centroid_target_error",
    "longest_violation",
    "n_crashed",
    "n_contacts",
)


def _cell(label: str, scenario: str, n_drones: int, callback_hz: float | None,
          overrides: dict[str, Any], seeds: Sequence[int]) -> Case:  # fmt: skip
    """One configuration of the study: the scenario with a flock size, an assumed callback
    rate (Hz, None: the scenario's) and overrides, flown on ``seeds``."""
    params = {"scenario": scenario, "n_drones": n_drones, "callback_hz": callback_hz,
              "overrides": dict(overrides)}  # fmt: skip
    return Case(label, params, tuple(seeds))


def cell_config(cell: Case, duration: float) -> SimConfig:
    """The cell's scenario with the flock size, rate, duration and overrides applied."""
    p = cell.params
    over: dict[str, Any] = {"flock.n_drones": p["n_drones"], "timing.duration": duration}
    if p["callback_hz"] is not None:
        over["authors.callback_hz"] = p["callback_hz"]
    over.update(p["overrides"])
    return apply_overrides(load_scenario(p["scenario"]), over)


def rate_cells(
    rates: Sequence[float], sizes: Sequence[int], seeds: Sequence[int]
) -> list[Case]:
    """``authors-code`` at every assumed rate (Hz) and flock size."""
    return [
        _cell(f"authors-code n={n} {hz:g} Hz", "authors-code", n, float(hz), {}, seeds)
        for n in sizes
        for hz in rates
    ]


def ablation_cells(
    rates: Sequence[float], sizes: Sequence[int], seeds: Sequence[int]
) -> list[Case]:
    """Each of :data:`ABLATIONS` (except the full method) at the given rates and sizes, and
    the earlier reading (``authors``, seconds) at each size."""
    cells = [
        _cell(f"{name} n={n} {hz:g} Hz", "authors-code", n, float(hz),
              _ablation(name, float(hz)), seeds)
        for n in sizes
        for hz in rates
        for name in ABLATIONS
        if name != "authors-code"
    ]
    cells += [_cell(f"authors-seconds n={n}", "authors", n, None, {}, seeds) for n in sizes]
    return cells


def cause_cells(
    rates: Sequence[float], sizes: Sequence[int], seeds: Sequence[int]
) -> list[Case]:
    """Each of :data:`CAUSES` on top of ``authors-code`` at the given rates and sizes."""
    return [
        _cell(f"{name} n={n} {hz:g} Hz", "authors-code", n, float(hz), over, seeds)
        for n in sizes
        for hz in rates
        for name, over in CAUSES.items()
    ]  # fmt: skip


def _ablation(name: str, hz: float) -> dict[str, Any]:
    """The overrides of ablation ``name`` at the rate ``hz``."""
    if name == "pink-per-reading":  # same t_thr and max_age, pink filter stepped per reading
        return {
            "authors.callback_hz": None,
            "estimator.t_thr": presets.AUTHORS_WINDOW_CALLBACKS / hz,
            "estimator.max_age": presets.AUTHORS_AGE_CALLBACKS / hz,
        }
    return ABLATIONS[name]


def run_cell(cell: Case, duration: float) -> dict[str, Any]:
    """Fly one cell (all its seeds in one batch): its row of ``authors_clock.json``."""
    cfg = cell_config(cell, duration)
    t0 = time.perf_counter()
    run = simulate(cfg, seeds=list(cell.seeds))
    per_seed = [
        {k: run_summary(run, r, settle_window=cfg.metrics.settle_window)[k] for k in _KEYS}
        | {"seed": int(run.seeds[r])}
        for r in range(len(cell.seeds))
    ]
    p = cell.params
    return {
        "label": cell.label,
        "scenario": p["scenario"],
        "n_drones": p["n_drones"],
        "callback_hz": p["callback_hz"],
        "overrides": dict(p["overrides"]),
        "t_thr": cfg.estimator_params().t_thr,
        "max_age": cfg.estimator_params().max_age,
        "duration": duration,
        "wall_seconds": time.perf_counter() - t0,
        "runs": per_seed,
    }


def table(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown table per cell: median and worst seed of radius_ok, the median with crashed or
    contacted runs counted as 0, min distance, the longest violation of dist_thr (worst seed),
    explore fraction, and the runs with a crash or a contact (a pair closer than 2 r_drone)."""
    lines = [
        "| configuration | t_thr s | radius_ok median (worst, seed) | radius_ok median, "
        "crash/contact = 0 | min dist m median (worst, seed) | longest violation worst s "
        "| explore median | runs with crash / contact |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        runs = row["runs"]
        rad = np.array([r["radius_ok_fraction"] for r in runs], dtype=float)
        dmin = np.array([r["min_distance"] for r in runs], dtype=float)
        expl = np.array([r["explore_fraction"] for r in runs], dtype=float)
        crash = np.array([r.get("n_crashed", 0) > 0 for r in runs])
        contact = np.array([r.get("n_contacts", 0) > 0 for r in runs])
        w_rad, w_d = int(np.argmin(rad)), int(np.argmin(dmin))
        lines.append(
            f"| {row['label']} | {row['t_thr']:.2f} | {np.median(rad):.3f} "
            f"({rad[w_rad]:.3f}, {runs[w_rad]['seed']}) | "
            f"{np.median(np.where(crash | contact, 0.0, rad)):.3f} | {np.median(dmin):.2f} "
            f"({dmin[w_d]:.2f}, {runs[w_d]['seed']}) | "
            f"{max(r['longest_violation'] for r in runs):.2f} | {np.median(expl):.3f} | "
            f"{int(crash.sum())} / {int(contact.sum())} |"
        )
    return "\n".join(lines) + "\n"


PARTS: dict[str, Callable[[Sequence[float], Sequence[int], Sequence[int]], list[Case]]] = {
    "rates": rate_cells,
    "ablations": ablation_cells,
    "causes": cause_cells,
}


@dataclass(frozen=True)
class AuthorsClockPlan:
    """What the study flies.

    Attributes
    ----------
    part : str
        A key of :data:`PARTS`.
    rates : tuple of float
        Assumed callback rates, Hz (> 0).
    sizes : tuple of int
        Flock sizes (>= 2).
    seeds : tuple of int
        Seeds of every cell.
    duration : float
        s after the switch-on (> 0).
    """

    part: str
    rates: tuple[float, ...]
    sizes: tuple[int, ...]
    seeds: tuple[int, ...]
    duration: float

    def __post_init__(self) -> None:
        if self.part not in PARTS:
            raise ValueError(f"part must be one of {', '.join(PARTS)}, got {self.part!r}")
        if not self.rates or any(not r > 0 for r in self.rates):
            raise ValueError(f"--rates must be > 0 Hz, got {list(self.rates)}")
        if not self.sizes or any(n < 2 for n in self.sizes):
            raise ValueError(f"--sizes must be >= 2, got {list(self.sizes)}")
        if not self.seeds:
            raise ValueError("--seeds must be >= 1")
        if not self.duration > 0:
            raise ValueError(f"--duration must be > 0 s, got {self.duration}")


class AuthorsClockStudy:
    """The callback-rate study (:mod:`analysis.studies.study`); ``STUDY`` is its instance."""

    name = "authors-clock"
    help = "the authors' code at assumed odometry-callback rates, ablations and causes"
    quick_help = "2 seeds, 20 s, rates 250 and 1000"
    workers: int | None = None

    def configure(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--part", choices=tuple(PARTS), default="rates")
        parser.add_argument("--sizes", type=int, nargs="+", default=[5, 9, 15])
        parser.add_argument("--rates", type=float, nargs="+",
                            default=[100, 150, 200, 250, 300, 400, 500, 700, 1000])
        parser.add_argument("--seeds", type=int, default=10)
        parser.add_argument("--duration", type=float, default=120.0)

    def plan(self, args: argparse.Namespace) -> AuthorsClockPlan:
        if args.seeds < 1:
            raise ValueError(f"--seeds must be an integer >= 1, got {args.seeds}")
        seeds = tuple(range(1, 3 if args.quick else args.seeds + 1))
        duration = 20.0 if args.quick else float(args.duration)
        rates = (250.0, 1000.0) if args.quick else tuple(float(r) for r in args.rates)
        return AuthorsClockPlan(args.part, rates, tuple(args.sizes), seeds, duration)

    def outputs(self, plan: AuthorsClockPlan) -> list[str]:
        return ["authors_clock.json", f"authors_clock_{plan.part}.md"]

    def cases(self, plan: AuthorsClockPlan, done: Mapping[str, CaseResult]) -> list[Case]:
        del done
        cells = PARTS[plan.part](plan.rates, plan.sizes, plan.seeds)
        return [Case(c.label, {**c.params, "duration": plan.duration}, c.seeds) for c in cells]

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        params = {k: v for k, v in case.params.items() if k != "duration"}
        return run_cell(Case(case.label, params, case.seeds), float(case.params["duration"]))

    def aggregate(self, plan: AuthorsClockPlan, results: Sequence[CaseResult]
                  ) -> dict[str, Any]:  # fmt: skip
        require_ok(results, "cell")
        rows = [dict(r.result or {}) for r in results]
        return {"provenance": provenance(list(plan.seeds)), "cells": rows}

    def render(self, plan: AuthorsClockPlan, summary: dict[str, Any], stage: Path) -> None:
        atomic_write_text(stage / "authors_clock.json", json.dumps(summary, indent=1))
        atomic_write_text(stage / f"authors_clock_{plan.part}.md", table(summary["cells"]))

    def describe(self, plan: AuthorsClockPlan, summary: dict[str, Any], out: Path
                 ) -> list[str]:  # fmt: skip
        return table(summary["cells"]).splitlines()


#: The study, as registered (``python -m analysis authors-clock``).
STUDY = AuthorsClockStudy()
