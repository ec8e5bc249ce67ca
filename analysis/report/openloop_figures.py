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
    "PLOTTED",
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
    """Write with the toolkit's figure style (:func:`analysis.report.style.save_figure`)."""
    from analysis.report.style import save_figure

    path.parent.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, path)


#: Estimators drawn in the error-vs-noise figure (the CSV holds all of them).
PLOTTED = ("mp-difference", "mp-lsq", "wls-transported", "field", "rls", "ekf")


def plot_error_vs_range_noise(rows: list[Row], path: Path, s_thr: float | None = None) -> Path:
    """PNG of the error-vs-noise curve: one panel per scene, log axes.

    Per panel: the RMSE of the estimators of :data:`PLOTTED` with their 95 % bootstrap
    intervals (bars), predicting zero (grey), and the three bounds (black: same readings
    dotted, window readings dashed, history solid). ``s_thr`` selects the rows (default: the
    value closest to 0.35 m). The noise-free column (sigma 0) is left out of the log axis.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    values = sorted({float(r["s_thr"]) for r in rows})
    s_sel = min(values, key=lambda v: abs(v - 0.35)) if s_thr is None else s_thr
    scenes = list(dict.fromkeys(str(r["scene"]) for r in rows))
    n_levels = len({float(r["sigma_range"]) for r in rows if float(r["sigma_range"]) > 0})
    few = n_levels < 3  # too few noise levels for a line: points (the quick curve)
    fig, axes = plt.subplots(
        1, len(scenes), figsize=(4.2 * len(scenes), 4.4), dpi=110, squeeze=False, sharey=True
    )
    for ax, scene in zip(axes[0], scenes, strict=True):
        sel = [
            r
            for r in rows
            if r["scene"] == scene and float(r["s_thr"]) == s_sel and float(r["sigma_range"]) > 0
        ]
        for i, name in enumerate(PLOTTED):
            est = sorted(
                (r for r in sel if r["estimator"] == name), key=lambda r: float(r["sigma_range"])
            )
            if not est:
                continue
            x = np.array([float(r["sigma_range"]) for r in est])
            y = np.array([float(r["rmse"]) for r in est])
            lo = y - np.array([float(r["rmse_ci_low"]) for r in est])
            hi = np.array([float(r["rmse_ci_high"]) for r in est]) - y
            ax.errorbar(
                x * (1 + 0.02 * i),
                y,
                yerr=[lo, hi],
                fmt="o" if few else "o-",
                ms=3,
                lw=1,
                color=f"C{i}",
                label=name,
                capsize=2,
            )
        ref = sorted(
            (r for r in sel if r["estimator"] == PLOTTED[0]), key=lambda r: float(r["sigma_range"])
        )
        if ref:
            x = np.array([float(r["sigma_range"]) for r in ref])
            ax.plot(
                x,
                [float(r["rmse_zero"]) for r in ref],
                "s" if few else "-",
                color="0.6",
                lw=2,
                label="predict zero",
            )
            for key, style, lab in (
                ("crlb_same_readings", ":", "CRLB, M/P's end-point readings"),
                ("crlb_window_readings", "--", "CRLB, readings in M/P's windows"),
                ("crlb_history", "-", "CRLB, whole history"),
            ):
                yb = np.array([float(r[key]) for r in ref])
                if np.any(np.isfinite(yb)):
                    marker = {":": "v", "--": "^", "-": "_"}[style]  # points when few
                    ax.plot(x, yb, marker if few else style, color="k", lw=1, label=lab)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xticks([0.02, 0.05, 0.1, 0.2, 0.3], ["0.02", "0.05", "0.1", "0.2", "0.3"])
        ax.set_title(f"{scene}, s_thr = {s_sel} m", fontsize=9)
        ax.set_xlabel("range noise sigma [m]")
        ax.grid(alpha=0.3, which="both")
    axes[0][0].set_ylabel("RMS error of predicted range change [m]")
    axes[0][0].legend(fontsize=6)
    note = f"; quick: {n_levels} noise levels, drawn as points" if few else ""
    fig.suptitle(
        f"Open loop: prediction error and Cramer-Rao bounds (95 % bootstrap CIs{note})",
        fontsize=10,
    )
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
    ax.plot(s, _col(rows, "rmse_noise_linear"), ":", label="noise only (linear model)")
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
