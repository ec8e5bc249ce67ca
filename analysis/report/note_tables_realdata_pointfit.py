"""The generated tables of the point fit in ``papers/realdata_notes.md`` (section 3b).

``realdata-pointfit``           the point fit and its variants on the flight's anchor and tag
                                channels (``figures/realdata/realdata.json``, written by
                                ``python -m analysis realdata``);
``realdata-pointfit-openloop``  the point fit against the open-loop evaluation's estimators
                                on the simulator's static and ``moving-1x`` scenes
                                (``figures/realdata/pointfit_sim/openloop.json``, written by
                                :func:`analysis.studies.realdata.pointfit_openloop`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from analysis.report.notes import register_table

__all__: list[str] = []


def _load(folder: Path, name: str) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((folder / name).read_text(encoding="utf-8"))
    return doc


def _ci(lo: float, hi: float) -> str:
    return f"[{lo:+.3f}, {hi:+.3f}]"


@register_table("realdata-pointfit")
def realdata_pointfit(folder: Path) -> list[str]:
    """The point fit, its variants and the range field on the flight, per channel class."""
    rows = [p for p in _load(folder, "figures/realdata/realdata.json")["predictors"]
            if p["name"].startswith("point-fit") or p["name"] == "field"]  # fmt: skip
    lines = ["| predictor | channels | rmse [m] | rmse_zero [m] | skill | 95 % interval | "
             "coverage | NEES |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for p in sorted(rows, key=lambda p: (p["channels"] != "static", -p["skill"])):
        nees = "-" if p["nees"] is None else f"{p['nees']:.1f}"
        lines.append(f"| {p['name']} | {p['channels']} | {p['rmse']:.3f} | {p['rmse_zero']:.3f} "
                     f"| {p['skill']:+.3f} | {_ci(*p['skill_ci'])} | {p['coverage']:.2f} | "
                     f"{nees} |")  # fmt: skip
    return lines


@register_table("realdata-pointfit-openloop")
def realdata_pointfit_openloop(folder: Path) -> list[str]:
    """Open-loop rmse (bootstrap interval over agents), skill, coverage and NEES per scene."""
    doc = _load(folder, "figures/realdata/pointfit_sim/openloop.json")
    lines = ["| scene | predictor | rmse [m] | 95 % interval | skill | 95 % interval | coverage "
             "| NEES | whole-history bound [m] |", "|---" * 9 + "|"]  # fmt: skip
    for r in doc["rows"]:
        nees = "-" if r["nees"] is None or r["nees"] != r["nees"] else f"{r['nees']:.2f}"
        lines.append(f"| {r['scene']} | {r['estimator']} | {r['rmse']:.4f} | "
                     f"[{r['rmse_ci_low']:.4f}, {r['rmse_ci_high']:.4f}] | {r['skill']:+.3f} | "
                     f"{_ci(r['skill_ci_low'], r['skill_ci_high'])} | {r['coverage']:.2f} | "
                     f"{nees} | {r['crlb_history']:.4f} |")  # fmt: skip
    return lines
