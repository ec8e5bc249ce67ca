"""CSV and PNG output of the open-loop curves (matplotlib, Agg backend).

Every plot has labelled axes with units, a legend and a title; files are written atomically
(CSV) or in one call (PNG).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Row",
    "plot_error_vs_range_noise",
    "plot_error_vs_s_thr",
    "plot_imu_quality",
    "plot_neighbour_motion",
    "write_csv",
]

Row = dict[str, float | int | str]
FloatArray = NDArray[np.float64]


def write_csv(rows: list[Row], path: Path) -> Path:
    """Write rows (dicts with the same keys) as CSV, atomically (temporary file + rename).

    Examples
    --------
    >>> import tempfile
    >>> p = write_csv([{"a": 1, "b": 2.5}], Path(tempfile.mkdtemp()) / "t.csv")
    >>> p.read_text().splitlines()
    ['a,b', '1,2.5']
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)
    return path


def _col(rows: list[Row], key: str, where: dict[str, float] | None = None) -> FloatArray:
    sel = [r for r in rows if all(r[k] == v for k, v in (where or {}).items())]
    return np.array([r[key] for r in sel], dtype=float)


def _figure() -> tuple[Any, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=(7.0, 4.5), dpi=110)


def _save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_error_vs_range_noise(rows: list[Row], path: Path) -> Path:
    """PNG of curve 1: measured, analytic and CRLB per s_thr, and the baselines."""
    fig, ax = _figure()
    for i, s_thr in enumerate(sorted({float(r["s_thr"]) for r in rows})):
        w = {"s_thr": s_thr}
        x = _col(rows, "sigma_range", w)
        c = f"C{i}"
        ax.plot(x, _col(rows, "rmse", w), "o-", color=c, label=f"M/P measured, s_thr={s_thr} m")
        ax.plot(x, _col(rows, "rmse_analytic", w), "--", color=c, label="M/P first-order analytic")
        ax.plot(x, _col(rows, "crlb", w), ":", color=c, label="Cramer-Rao bound (linear model)")
        ax.plot(x, _col(rows, "rmse_rls", w), "s-.", color=c, ms=3, alpha=0.7, label="RLS")
    last = max(float(r["s_thr"]) for r in rows)
    x = _col(rows, "sigma_range", {"s_thr": last})
    ax.plot(x, _col(rows, "rmse_ekf", {"s_thr": last}), "k^-", ms=4, label="range-only EKF")
    ax.set_xlabel("range noise sigma [m]")
    ax.set_ylabel("RMS error of predicted range change [m]")
    ax.set_title("Open-loop estimator error vs range noise (static neighbours)")
    ax.legend(fontsize=6, ncol=2)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_imu_quality(rows: list[Row], path: Path) -> Path:
    """PNG of curve 2: row direction error vs accelerometer noise density."""
    fig, ax = _figure()
    i = 0
    for b in sorted({float(r["accel_bias"]) for r in rows}):
        for a in (0, 1):
            w = {"accel_bias": b, "velocity_aiding": a}
            x = _col(rows, "accel_noise_density", w)
            if x.size == 0:
                continue
            lab = f"bias {b} m/s^2, {'aided' if a else 'unaided'}"
            ax.plot(x, _col(rows, "row_error_rms", w), "o-", color=f"C{i}", label=f"{lab} (sim)")
            an = _col(rows, "row_error_rms_analytic", w)
            ax.plot(x, an, "--", color=f"C{i}", label="analytic")
            i += 1
    ax.set_xscale("symlog", linthresh=1e-3)
    ax.set_yscale("log")
    ax.set_xlabel("accelerometer noise density [m/s^2/sqrt(Hz)]")
    ax.set_ylabel("RMS row direction error |m_hat - m| [rad]")
    ax.set_title("Double-integration error in M's rows vs IMU quality")
    ax.legend(fontsize=6, ncol=2)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_error_vs_s_thr(rows: list[Row], summary: Row, path: Path) -> Path:
    """PNG of curve 3 with the derived and measured optima."""
    fig, ax = _figure()
    s = _col(rows, "s_thr")
    ax.plot(s, _col(rows, "rmse"), "o-", label=f"measured, sigma={summary['sigma_range']} m")
    ax.plot(s, _col(rows, "rmse_analytic"), "--", label="first-order analytic")
    ax.plot(s, _col(rows, "crlb"), ":", label="noise only (CRLB)")
    ax.plot(s, _col(rows, "rmse_noise_free"), "-.", label="noise-free (curvature, staleness)")
    s_curv = float(summary["s_star_curvature"])
    ax.axvline(s_curv, color="k", ls="--", lw=1, label="s* curvature-only")
    ax.axvline(float(summary["s_star_calibrated"]), color="g", ls="--", lw=1, label="s* calibrated")
    ax.axvline(float(summary["s_measured_min"]), color="r", lw=1, label="measured minimum")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("movement threshold s_thr [m]")
    ax.set_ylabel("RMS error of predicted range change [m]")
    ax.set_title("M/P error vs movement threshold at fixed range noise")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    return _save(fig, path)


def plot_neighbour_motion(rows: list[Row], path: Path) -> Path:
    """PNG of curve 4: error vs neighbour speed / own speed."""
    fig, ax = _figure()
    x = _col(rows, "speed_ratio")
    ax.plot(x, _col(rows, "rmse"), "o-", label="M/P measured")
    ax.plot(x, _col(rows, "rmse_analytic"), "--", label="M/P first-order analytic")
    ax.plot(x, _col(rows, "rmse_rls"), "s-", label="RLS")
    ax.plot(x, _col(rows, "rmse_ekf"), "^-", label="range-only EKF (static model)")
    ax.set_xlabel("neighbour speed / own speed [-]")
    ax.set_ylabel("RMS error of predicted range change [m]")
    ax.set_title("Neighbour-motion bias of the open-loop predictors")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)
