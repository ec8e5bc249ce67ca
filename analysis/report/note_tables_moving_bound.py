"""The generated table of the moving-neighbour bound in ``papers/openloop_notes.md``.

``moving-bound-judged``: from ``figures/moving_bound/estimator_error_cells.csv`` (the cells
static ``s_thr = 0.35`` m and ``moving-1x`` of the error-vs-noise curve, written by
``python -m analysis.studies.openloop --cells 1 5 --out ...``), at ``sigma = 0.1`` m: each
estimator's error on every sample and on its ready samples, its coverage, the bound it is
judged against (:func:`analysis.studies.openloop_eval.judged_bound`) and the ratio of its
ready-sample error to that bound with the 95 % interval.
"""

from __future__ import annotations

import csv
from pathlib import Path

from analysis.report.notes import TABLES

__all__: list[str] = []

_CELLS = "figures/moving_bound/estimator_error_cells.csv"


def _cell(row: dict[str, str]) -> str:
    f = {k: float(row[k]) for k in ("rmse", "rmse_ready", "coverage", "crlb_judged",
                                     "ratio_judged", "ratio_judged_ci_low",
                                     "ratio_judged_ci_high")}  # fmt: skip
    return (f"{f['rmse']:.3f} | {f['rmse_ready']:.3f} | {f['coverage']:.3f} | "
            f"{row['judged_by']} {f['crlb_judged']:.4f} | {f['ratio_judged']:.2f} "
            f"[{f['ratio_judged_ci_low']:.2f}, {f['ratio_judged_ci_high']:.2f}]")  # fmt: skip


def moving_bound_judged(folder: Path) -> list[str]:
    """Static and moving-1x at 0.1 m: rmse, rmse_ready, coverage, judged bound, ratio."""
    with (folder / _CELLS).open(encoding="utf-8", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if float(r["sigma_range"]) == 0.1]
    by = {(r["scene"], r["estimator"]): r for r in rows}
    names = list(dict.fromkeys(r["estimator"] for r in rows))
    head = "rmse | rmse_ready | coverage | judged by (m) | ratio [95 % CI]"
    lines = [f"| estimator | static: {head} | moving-1x: {head} |",
             "|---" * 11 + "|"]  # fmt: skip
    for name in names:
        lines.append(f"| {name} | {_cell(by[('static', name)])} | "
                     f"{_cell(by[('moving-1x', name)])} |")  # fmt: skip
    return lines


TABLES["moving-bound-judged"] = moving_bound_judged
