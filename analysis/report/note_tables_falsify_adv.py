"""Generated tables of ``falsification_notes.md``: the adversarial searches.

Read from ``figures/falsify_adversarial/<run>/`` (``summary.json`` and ``evaluations.jsonl`` of
``python -m analysis falsify --spec safety --out figures/falsify_adversarial/<run> ...``; the
commands are in the note). A case's *spawn margin* is its smallest spawn gap minus dist_thr
(m): what the safety robustness is if the closest pair never comes closer than it spawned.
For the adversarial spaces it is in each row (``spawn_margin``); for the older spaces it is
computed here from the case (:meth:`analysis.studies.falsify.FalsifyCase.spawn` on the
summary's scenario and overrides).
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from analysis.report.notes import register_table as table

__all__ = ["FOLDER", "RUNS", "run_rows"]

FOLDER = "figures/falsify_adversarial"
#: The runs of the table, in its order.
RUNS = (
    "default_seed41", "default_seed97", "bias045_seed41", "bias045_seed97",
    "de_default_seed41", "de_default_seed97", "de_bias045_seed41", "de_bias045_seed97",
    "anneal_default_seed41", "anneal_bias045_seed41", "default_budget200_seed41",
    "de_default_budget200_seed41", "tail_seed41",
    "old_default_seed41", "old_default_seed97", "old_wide_seed41", "old_wide_seed97",
)  # fmt: skip


@cache
def _base(scenario: str, overrides: str) -> Any:
    from analysis.engine.config import apply_overrides, load_scenario

    return apply_overrides(load_scenario(scenario), json.loads(overrides))


def _old_margin(case: dict[str, Any], summary: dict[str, Any]) -> float:
    from analysis.studies.falsify import FalsifyCase
    from ephemeral.metrics import dist_threshold

    c = dict(case)
    c["jitter"] = tuple(tuple(float(v) for v in row) for row in c["jitter"])
    base = _base(summary["scenario"], json.dumps(summary["overrides"], sort_keys=True))
    pos = FalsifyCase(**c).spawn(base)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.diag(np.full(len(pos), np.inf))
    return float(d.min()) - dist_threshold(base.cost.r_drone, base.metrics.r_safety)


def run_rows(folder: Path, run: str) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The summary of ``run`` and its evaluations, each with ``spawn_margin`` (m)."""
    path = folder / FOLDER / run
    summary = json.loads((path / "summary.json").read_text(encoding="utf-8"))
    rows = [json.loads(line) for line in
            (path / "evaluations.jsonl").read_text(encoding="utf-8").splitlines() if line]
    for r in rows:
        if "spawn_margin" not in r:
            r["spawn_margin"] = _old_margin(r["case"], summary)
    return summary, rows


def _fmt(x: float | None, spec: str = "+.3f") -> str:
    return "-" if x is None else format(x, spec)


@table("falsify_adversarial")
def falsify_adversarial(folder: Path) -> list[str]:
    """One row per run: violations, best robustness against its spawn margin, how far the
    cases came in from their spawn, and the coverage."""
    lines = [
        "| run | space | optimiser | `--set` | cases | violating | best robustness [m] "
        "| its spawn margin [m] | within 1 cm of their spawn margin | largest approach [m] "
        "| best robustness, spawns in motion [m] | 2-D cells (4 x 4) | halves visited |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run in RUNS:
        if not (folder / FOLDER / run / "summary.json").exists():
            continue
        s, rows = run_rows(folder, run)
        space = ("adversarial-tail" if s["search_space"].get("tail_prob_max") else "adversarial"
                 ) if "dimensions" in s else ("wide" if s["search_space"]["n_drones"] == [2, 15]
                                               else "default")
        best = min(rows, key=lambda r: r["robustness"])
        near = sum(abs(r["robustness"] - r["spawn_margin"]) < 0.01 for r in rows)
        approach = max(r["spawn_margin"] - r["robustness"] for r in rows)
        moving = [r["robustness"] for r in rows if r["case"].get("speed_frac", 0.0) > 0]
        cov = s.get("coverage")
        sets = ", ".join(f"{k}={v}" for k, v in s["overrides"].items()) or "-"
        lines.append(
            f"| `{run}` | {space} | {s.get('optimiser', 'hypothesis')} | {sets} | "
            f"{s['evaluated']} | {s['violations']} | {best['robustness']:+.3f} | "
            f"{best['spawn_margin']:+.3f} | {near} | {approach:.3f} | "
            f"{_fmt(min(moving) if moving else None)} | "
            f"{_fmt(cov['pairs_4x4'] if cov else None, '.2f')} | "
            f"{'-' if not cov else cov['halves']['cells']} |"
        )
    return lines


@table("falsify_adversarial_dimensions")
def falsify_adversarial_dimensions(folder: Path) -> list[str]:
    """The search vector of the tail space (every dimension of the adversarial space and the
    tail's proposal), with unit, bounds and grid step, from the run's ``summary.json``."""
    s, _ = run_rows(folder, "tail_seed41")
    lines = ["| dimension | unit | lower bound | upper bound | grid step | meaning |",
             "|---|---|---|---|---|---|"]
    for d in s["dimensions"]:
        lines.append(f"| `{d['name']}` | {d['unit']} | {d['lo']:g} | {d['hi']:g} | "
                     f"{d['step']:g} | {d['doc']} |")
    return lines


#: Search seeds of the ten-seed comparison (differential evolution, budget 40): the two of
#: the table above, then the eight under ``seeds/``.
SEEDS = (41, 97, 1, 2, 3, 4, 5, 6, 7, 8)


def _seed_run(seed: int, kind: str) -> str:
    return f"de_{kind}_seed{seed}" if seed in (41, 97) else f"seeds/de_{kind}_seed{seed}"


@table("falsify_adversarial_seeds")
def falsify_adversarial_seeds(folder: Path) -> list[str]:
    """Per search seed: differential evolution (budget 40) under the theorem's assumptions
    and with the planted bias; a last row with the totals and the worst seed."""
    lines = ["| search seed | violating (default) | best robustness [m] | lowest score "
             "| violating (`range.bias=0.45`) | best robustness, bias [m] |",
             "|---|---|---|---|---|---|"]
    total = [0, 0, 0, 0]
    worst: tuple[float, int] | None = None
    fewest: tuple[int, int] | None = None
    for seed in SEEDS:
        runs = [_seed_run(seed, k) for k in ("default", "bias045")]
        if not all((folder / FOLDER / r / "summary.json").exists() for r in runs):
            continue
        (d, _), (b, _) = run_rows(folder, runs[0]), run_rows(folder, runs[1])
        lines.append(f"| {seed} | {d['violations']} of {d['evaluated']} | "
                     f"{d['best_robustness']:+.3f} | {d['best_score']:.3f} | "
                     f"{b['violations']} of {b['evaluated']} | {b['best_robustness']:+.3f} |")
        total = [total[0] + d["violations"], total[1] + d["evaluated"],
                 total[2] + b["violations"], total[3] + b["evaluated"]]
        if worst is None or d["best_robustness"] < worst[0]:
            worst = (d["best_robustness"], seed)
        if fewest is None or b["violations"] < fewest[0]:
            fewest = (b["violations"], seed)
    if worst is not None and fewest is not None:
        lines.append(f"| all | {total[0]} of {total[1]} | worst {worst[0]:+.3f} (seed "
                     f"{worst[1]}) | | {total[2]} of {total[3]} | fewest {fewest[0]} "
                     f"(seed {fewest[1]}) |")
    return lines
