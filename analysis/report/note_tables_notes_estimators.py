"""Generated tables of the estimator notes (``openloop_notes.md``): consistency and the shield.

Each function takes the folder of the note and returns the table's markdown lines, read from
the results files under ``figures/``; :func:`analysis.report.note_tables.table` registers it.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from analysis.report.notes import register_table as table

__all__ = ["openloop_consistency", "shield_freeze", "shield_paired"]


_CONSISTENCY = "figures/curves/consistency.csv"
_SHIELD_PAIRED = "figures/curves/closed_loop_shield_paired.csv"
_SHIELD_FREEZE = "figures/shield_diagnostics/shield_freeze.json"


def _rows(folder: Path, name: str) -> list[dict[str, str]]:
    with (folder / name).open(encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def _mean(row: dict[str, str]) -> str:
    """A mean NEES / NIS, two decimals below 10, none above; bold when consistent."""
    value = float(row["mean"])
    shown = f"{value:.2f}" if value < 10 else f"{value:.0f}"
    return f"**{shown}**" if row["verdict"] == "consistent" else shown


@table("openloop-consistency")
def openloop_consistency(folder: Path) -> list[str]:
    """Mean NEES (NIS) per condition and filter, its 95 % band and verdict (consistency.csv).

    Bold: inside the band. The M/P column shows the band; the filters' columns NEES / NIS.
    """
    rows = _rows(folder, _CONSISTENCY)
    conditions = list(dict.fromkeys(r["condition"] for r in rows))
    lines = ["| condition | M/P NEES (n=1) [band], verdict | EKF NEES / NIS | UKF NEES / NIS |",
             "|---|---|---|---|"]  # fmt: skip
    for cond in conditions:
        cell = {(r["predictor"], r["test"]): r for r in rows if r["condition"] == cond}
        mp = cell[("M/P (first-order covariance)", "NEES")]
        mp_text = (f"{_mean(mp)} [{float(mp['band_lo']):.2f}, {float(mp['band_hi']):.2f}], "
                   f"{mp['verdict']}")  # fmt: skip
        filters = [" / ".join(_mean(cell[(f"filterpy {k}", test)]) for test in ("NEES", "NIS"))
                   for k in ("EKF", "UKF")]  # fmt: skip
        lines.append(f"| {cond} | {mp_text} | {' | '.join(filters)} |")
    return lines


def _paired_cell(row: dict[str, str]) -> str:
    """off -> on, paired difference [95 % CI], worst seed with the shield (its seed if < 1)."""
    m = "radius_ok_fraction"
    worst = float(row[f"{m}_on_worst"])
    seed = f" (seed {row[f'{m}_on_worst_seed']})" if worst < 1.0 else ""
    return (f"{float(row[f'{m}_off_mean']):.3f} -> {float(row[f'{m}_on_mean']):.3f}, "
            f"{float(row[f'{m}_diff_mean']):+.3f} [{float(row[f'{m}_diff_lo']):+.3f}, "
            f"{float(row[f'{m}_diff_hi']):+.3f}], {worst:.3f}{seed}")  # fmt: skip


@table("shield-paired")
def shield_paired(folder: Path) -> list[str]:
    """radius_ok with the default's shield off and on, paired by seed, 9 and 15 drones."""
    rows = _rows(folder, _SHIELD_PAIRED)
    by = {(int(r["n_drones"]), float(r["sigma"])): r for r in rows}
    sizes = sorted({n for n, _ in by})
    lines = ["| sigma (m) | " + " | ".join(f"{n} drones" for n in sizes) + " |",
             "|---" * (len(sizes) + 1) + "|"]  # fmt: skip
    for sigma in sorted({s for _, s in by}):
        cells = [_paired_cell(by[(n, sigma)]) for n in sizes]
        lines.append(f"| {sigma:g} | {' | '.join(cells)} |")
    return lines


@table("shield-freeze")
def shield_freeze(folder: Path) -> list[str]:
    """Share of agent-ticks stopped and exploring, and radius_ok, with the shield (without it)."""
    doc = json.loads((folder / _SHIELD_FREEZE).read_text(encoding="utf-8"))
    lines = ["| drones | sigma (m) | seeds | stopped | exploring | radius_ok |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for c in doc["cells"]:
        on, off = c["on"], c["off"]
        seeds = [r["seed"] for r in on["rows"]]
        lines.append(f"| {c['n_drones']} | {c['sigma']:g} | {min(seeds)}-{max(seeds)} | "
                     f"{on['stopped']:.2f} ({off['stopped']:.2f}) | "
                     f"{on['exploring']:.2f} ({off['exploring']:.2f}) | "
                     f"{on['radius_ok']:.3f} ({off['radius_ok']:.3f}) |")  # fmt: skip
    return lines
