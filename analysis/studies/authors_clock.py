"""The callback-rate assumption of the authors' code: where their method holds and where not.

The authors' node counts its window timeout (512) and row lifetime (2560) in odometry
callbacks and steps its pink range noise once per callback, but never states the callback
rate. This study flies the ``authors-code`` scenario (:func:`ephemeral.presets.authors_code`)
for a grid of assumed rates and flock sizes, and a few ablations that put one point of the
authors' code back to the earlier reading, and writes one JSON file of per-seed summaries
plus a Markdown table of their medians and worst seeds.

Run ``python -m analysis.studies.authors_clock --out DIR [--quick]``; ``papers/authors_notes.md``
quotes the command and its table.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from analysis.engine.config import SimConfig, apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import atomic_write_text, provenance, run_summary
from ephemeral import presets

__all__ = [
    "ABLATIONS",
    "CAUSES",
    "Cell",
    "ablation_cells",
    "cause_cells",
    "rate_cells",
    "run_cells",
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


@dataclass(frozen=True)
class Cell:
    """One configuration of the study: a label, the scenario, overrides and seeds."""

    label: str
    scenario: str
    n_drones: int
    callback_hz: float | None
    overrides: tuple[tuple[str, Any], ...]
    seeds: tuple[int, ...]

    def config(self, duration: float) -> SimConfig:
        """The scenario with the flock size, rate, duration and overrides applied."""
        over: dict[str, Any] = {"flock.n_drones": self.n_drones, "timing.duration": duration}
        if self.callback_hz is not None:
            over["authors.callback_hz"] = self.callback_hz
        over.update(dict(self.overrides))
        return apply_overrides(load_scenario(self.scenario), over)


def rate_cells(
    rates: Sequence[float], sizes: Sequence[int], seeds: Sequence[int]
) -> list[Cell]:
    """``authors-code`` at every assumed rate (Hz) and flock size."""
    return [
        Cell(f"authors-code n={n} {hz:g} Hz", "authors-code", n, float(hz), (), tuple(seeds))
        for n in sizes
        for hz in rates
    ]


def ablation_cells(
    rates: Sequence[float], sizes: Sequence[int], seeds: Sequence[int]
) -> list[Cell]:
    """Each of :data:`ABLATIONS` (except the full method) at the given rates and sizes, and
    the earlier reading (``authors``, seconds) at each size."""
    cells = [
        Cell(f"{name} n={n} {hz:g} Hz", "authors-code", n, float(hz),
             tuple(_ablation(name, float(hz)).items()), tuple(seeds))
        for n in sizes
        for hz in rates
        for name in ABLATIONS
        if name != "authors-code"
    ]
    cells += [Cell(f"authors-seconds n={n}", "authors", n, None, (), tuple(seeds)) for n in sizes]
    return cells


def cause_cells(
    rates: Sequence[float], sizes: Sequence[int], seeds: Sequence[int]
) -> list[Cell]:
    """Each of :data:`CAUSES` on top of ``authors-code`` at the given rates and sizes."""
    return [
        Cell(f"{name} n={n} {hz:g} Hz", "authors-code", n, float(hz),
             tuple(over.items()), tuple(seeds))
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


def run_cells(cells: Sequence[Cell], duration: float, out: Path) -> list[dict[str, Any]]:
    """Fly every cell (all its seeds in one batch) and write ``out/authors_clock.json``.

    The file is rewritten after every cell, so a long run can be read while it goes on.
    """
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    for cell in cells:
        cfg = cell.config(duration)
        t0 = time.perf_counter()
        run = simulate(cfg, seeds=list(cell.seeds))
        per_seed = [
            {k: run_summary(run, r, settle_window=cfg.metrics.settle_window)[k] for k in _KEYS}
            | {"seed": int(run.seeds[r])}
            for r in range(len(cell.seeds))
        ]
        rows.append(
            {
                "label": cell.label,
                "scenario": cell.scenario,
                "n_drones": cell.n_drones,
                "callback_hz": cell.callback_hz,
                "overrides": dict(cell.overrides),
                "t_thr": cfg.estimator_params().t_thr,
                "max_age": cfg.estimator_params().max_age,
                "duration": duration,
                "wall_seconds": time.perf_counter() - t0,
                "runs": per_seed,
            }
        )
        payload = {"provenance": provenance(list(cells[0].seeds)), "cells": rows}
        atomic_write_text(out / "authors_clock.json", json.dumps(payload, indent=1))
    return rows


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


def main(argv: Sequence[str] | None = None) -> None:
    """Command line: ``python -m analysis.studies.authors_clock --out DIR [--part P] [--quick]``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--part", choices=("rates", "ablations", "causes"), default="rates")
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 9, 15])
    ap.add_argument("--rates", type=float, nargs="+",
                    default=[100, 150, 200, 250, 300, 400, 500, 700, 1000])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--quick", action="store_true", help="2 seeds, 20 s, rates 250 and 1000")
    args = ap.parse_args(argv)
    seeds = list(range(1, 3 if args.quick else args.seeds + 1))
    duration = 20.0 if args.quick else args.duration
    rates = [250.0, 1000.0] if args.quick else args.rates
    make = {"rates": rate_cells, "ablations": ablation_cells, "causes": cause_cells}[args.part]
    rows = run_cells(make(rates, args.sizes, seeds), duration, args.out)
    text = table(rows)
    atomic_write_text(args.out / f"authors_clock_{args.part}.md", text)
    print(text)


if __name__ == "__main__":
    main()
