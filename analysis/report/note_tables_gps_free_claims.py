"""Generated tables of the GPS-free claims in plain words and of the flow deck's height band.

Read from ``figures/gps_free_claims/claims.json`` (``python -m analysis gps-free --part
claims``) and ``figures/gps_free_band/band.json`` (``--part band``); see
:mod:`analysis.report.note_tables`, which imports this module so that its tables are
registered.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from analysis.report.notes import register_table as table

__all__: list[str] = []

_CLAIMS = "figures/gps_free_claims/claims.json"
_BAND = "figures/gps_free_band/band.json"


def _load(folder: Path, name: str) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((folder / name).read_text(encoding="utf-8"))
    return doc


def _word(holds: bool) -> str:
    return "holds" if holds else "**fails**"


@table("gps-free-claims")
def gps_free_claims(folder: Path) -> list[str]:
    """Each GPS-free case's two claims, worst seeds and the cause of its misses."""
    lines = [
        "| case | odometry | safety | worst dist_ok (seed) | crashed / contact runs | "
        "compactness | median radius_ok F=20 | worst radius_ok (seed) | median radius / "
        "radius_thr [m] | cause of the misses (runs) | median final drift [m] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for v in _load(folder, _CLAIMS)["verdicts"]:
        s, c = v["safety"], v["compact"]
        causes = ", ".join(f"{k} ({n})" for k, n in v["causes"].items()) or "-"
        drift = v["drift_xy_rms_median"]
        lines.append(
            f"| {v['case']} | {v['odometry']} | {_word(s['holds'])} | {s['worst']:.3f} "
            f"({s['worst_seed']}) | {v['n_crashed']} / {v['n_contact']} | "
            f"{_word(c['holds'])} | {v['median_radius_ok']:.3f} | {c['worst']:.3f} "
            f"({c['worst_seed']}) | {v['median_radius']:.2f} / {v['radius_thr']:.2f} | "
            f"{causes} | {'-' if drift is None else format(drift, '.2f')} |"
        )
    return lines


@table("gps-free-band")
def gps_free_band(folder: Path) -> list[str]:
    """The band part: per case the claims' figures and how the drift grows over the run."""
    doc = _load(folder, _BAND)
    runs = doc["runs"]
    at = " / ".join(f"{p[0]:.0f}" for p in runs[0]["drift_xy_rms_at"])
    lines = [
        "| case | median radius_ok F=20 | worst (seed) | crashed / contact | worst dist_ok | "
        f"min / max altitude [m] | deck band share, worst run | drift rms at {at} s [m, "
        "median of runs] | drift law at the end [m] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for v in doc["verdicts"]:
        rows = [r for r in runs if r["case"] == v["case"]]
        grow = np.median([[p[1] for p in r["drift_xy_rms_at"]] for r in rows], axis=0)
        law = np.median([r["drift_xy_law"] for r in rows])
        lines.append(
            f"| {v['case']} | {v['median_radius_ok']:.3f} | {v['compact']['worst']:.3f} "
            f"({v['compact']['worst_seed']}) | {v['n_crashed']} / {v['n_contact']} | "
            f"{v['safety']['worst']:.3f} | {min(r['min_altitude'] for r in rows):.2f} / "
            f"{max(r['max_altitude'] for r in rows):.2f} | {v['deck_valid_min']:.3f} | "
            + " / ".join(f"{g:.2f}" for g in grow)
            + f" | {law:.2f} |"
        )
    return lines


@table("gps-free-claims-words")
def gps_free_claims_words(folder: Path) -> list[str]:
    """Each case's verdict as a sentence (:func:`analysis.studies.gps_free_claims.
    verdict_text`, stored with the results)."""
    return [f"* {v['text']}" for v in _load(folder, _CLAIMS)["verdicts"]]
