"""The generated tables of ``papers/robust_shield.md``, from ``figures/shield_risk/``.

The files are written by ``python -m analysis shield-risk --part P --out
papers/figures/shield_risk`` (:mod:`analysis.studies.shield_risk`); each table is the
study's own markdown table of its part, read back from the JSON:

``shield-risk-margins``  the bounds' margins and flight risks (``--part margins``);
``shield-risk-noise``    the flights under noise, off / 3 sigma / delta (``--part noise``);
``shield-risk-sweep``    the stop share against the margin with exact ranges (``--part sweep``);
``shield-risk-mc``       violations per flight by Monte Carlo (``--part mc``, ``shield_risk_mc/``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from analysis.report.notes import TABLES
from analysis.studies.shield_risk import margins_table, mc_table, noise_table, sweep_table

__all__: list[str] = []

_FOLDER = "figures/shield_risk"


def _register(name: str, stem: str, fn: Callable[[dict[str, Any]], list[str]],
              folder: str = _FOLDER) -> None:  # fmt: skip
    def table(note_folder: Path) -> list[str]:
        path = note_folder / folder / f"{stem}.json"
        doc = json.loads(path.read_text(encoding="utf-8"))
        return fn(doc)

    TABLES[name] = table


_register("shield-risk-margins", "shield_risk_margins", margins_table)
_register("shield-risk-noise", "shield_risk", noise_table)
_register("shield-risk-sweep", "shield_risk_sweep", sweep_table)
_register("shield-risk-mc", "shield_risk_mc", mc_table, folder="figures/shield_risk_mc")
