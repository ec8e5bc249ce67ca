"""Generated tables of the GPS-free, dynamics, tuning and large-flock notes.

Each function takes the folder of the note and returns the table's markdown lines, read from
the results files under ``figures/`` (see :mod:`analysis.report.note_tables`, which imports
this module so that its tables are registered).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from analysis.report.note_tables import table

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
