"""Generated tables of the GPS-free, dynamics, tuning and large-flock notes.

Each function takes the folder of the note and returns the table's markdown lines, read from
the results files under ``figures/`` (see :mod:`analysis.report.note_tables`, which imports
this module so that its tables are registered).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from analysis.report.notes import register_table as table

__all__: list[str] = []

# -- the flow-deck odometry (figures/gps_free_odometry/odometry.json,
#    python -m analysis gps-free --part odometry) ---------------------------------------------

_ODOMETRY = "figures/gps_free_odometry/odometry.json"


def _odometry(folder: Path) -> dict[str, Any]:
    cases: dict[str, Any] = json.loads((folder / _ODOMETRY).read_text(encoding="utf-8"))["cases"]
    return cases


@table("gps-free-odometry-laws")
def gps_free_odometry_laws(folder: Path) -> list[str]:
    """The error laws against the height, one table per pixel noise."""
    rows = _odometry(folder)["laws"]["laws"]
    lines: list[str] = []
    for px in dict.fromkeys(r["pixel_sigma"] for r in rows):
        if lines:
            lines.append("")
        lines += [
            f"pixel_sigma = {px:g} px",
            "",
            "| d [m] | ToF std [m] | flow reading std [m/s] | fused velocity std [m/s] | "
            "bias std [m/s^2] | window 0.5 s [m] | window 4 s [m] |",
            "|---|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {r['height']:g} | {r['tof_std']:.4f} | {r['flow_std']:.3f} | "
            f"{r['velocity_std']:.4f} | {r['bias_std']:.4f} | {r['window_0.5_std']:.4f} | "
            f"{r['window_4_std']:.3f} |"
            for r in rows
            if r["pixel_sigma"] == px
        ]
    return lines


@table("gps-free-hover")
def gps_free_hover(folder: Path) -> list[str]:
    """The hover Monte Carlo beside the filter and the window law, per height."""
    lines = [
        "| height | velocity error: measured / filter / steady state [m/s] | height error: "
        "measured / filter [m] | 4 s window: measured / law [m] |",
        "|---|---|---|---|",
    ]
    for label, h in _odometry(folder).items():
        if not label.startswith("hover "):
            continue
        lines.append(
            f"| {label.removeprefix('hover ')} | {h['velocity_error_std']:.4f} / "
            f"{h['velocity_filter_std']:.4f} / {h['velocity_steady_state_std']:.4f} | "
            f"{h['height_error_std']:.5f} / {h['height_filter_std']:.5f} | "
            f"{h['window_error_std']:.3f} / {h['window_law_std']:.3f} |"
        )
    return lines


@table("gps-free-flight-windows")
def gps_free_flight_windows(folder: Path) -> list[str]:
    """The closed loop's odometry error over sliding windows in flight, per odometry."""
    lines = [
        "| odometry | window [s] | error std x / y [m] (all windows) | windows inside 0.3-3 m | "
        "error std xy inside [m] | median height inside [m] |",
        "|---|---|---|---|---|---|",
    ]
    for label, by_window in _odometry(folder).items():
        if not label.startswith("flight "):
            continue
        for w, e in by_window.items():
            lines.append(
                f"| {label.removeprefix('flight ')} | {w} | {e['std_x']:.3f} / {e['std_y']:.3f} "
                f"| {e['band_fraction']:.2f} | {e['band_std_xy']:.3f} | "
                f"{e['band_median_height']:.2f} |"
            )
    return lines


# -- the flock of 1000 (figures/large_flock/large_flock_heights.json,
#    python -m analysis large-flock --part heights) --------------------------------------------

_HEIGHTS = "figures/large_flock/large_flock_heights.json"


def _mean_ci(summary: dict[str, Any], metric: str, spec: str) -> str:
    s = summary[metric]
    return f"{s['mean']:{spec}} [{s['ci95'][0]:{spec}}, {s['ci95'][1]:{spec}}]"


@table("large-flock-heights")
def large_flock_heights(folder: Path) -> list[str]:
    """Per scene: crashes, contacts, closest approach, fragments and radius over its seeds."""
    scenes = json.loads((folder / _HEIGHTS).read_text(encoding="utf-8"))["scenes"]
    lines = [
        "| scene | seeds | crashed drones | contacts (pairs) | min distance [m] | fragments at "
        "60 s | largest fragment | max radius after 20 s [m] | radius_thr [m] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, scene in scenes.items():
        s, rows = scene["summary"], scene["rows"]
        seeds = [r["seed"] for r in rows]
        crashed = (f"{_mean_ci(s, 'n_crashed', '.1f')}, worst seed "
                   f"{s['n_crashed']['worst_seed']}: {s['n_crashed']['worst']:.0f}"
                   if s["n_crashed"]["worst"] > 0 else "0 in every seed")  # fmt: skip
        fragments = [r["n_fragments"] for r in rows]
        lines.append(
            f"| {label} | {min(seeds)}-{max(seeds)} | {crashed} | "
            f"{_mean_ci(s, 'n_contacts', '.1f')}, worst seed {s['n_contacts']['worst_seed']}: "
            f"{s['n_contacts']['worst']:.0f} | {_mean_ci(s, 'min_distance', '.3f')} | "
            f"{s['n_fragments']['mean']:.1f} ({min(fragments)}-{max(fragments)}) | "
            f"{_mean_ci(s, 'largest_fragment', '.0f')} | "
            f"{_mean_ci(s, 'max_radius_settled', '.1f')} | {s['radius_thr']['mean']:.1f} |"
        )
    return lines
