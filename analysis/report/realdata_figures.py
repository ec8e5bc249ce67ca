"""Figures of ``python -m analysis realdata`` (:mod:`analysis.studies.realdata`), in the
toolkit's style (:mod:`analysis.report.style`).

``error_density.png``
    Per link kind, the held-back errors' histogram (density, log scale) with every fitted
    model's density.
``qq.png``
    Per link kind, each model's quantiles against the held-back errors' quantiles.
``link_bias.png``
    Per link, the median error in the fitted blocks against the held-back blocks: a bias that
    persists lies on the diagonal.
``predictor_skill.png``
    Skill against predicting no change, with its bootstrap interval, per predictor, on the
    static (anchor) and moving (tag) channels.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from analysis.report.style import colour, new_figure, save_figure, series_colour, threshold_style
from dynamics.range_noise import noise_logpdf, noise_quantile
from dynamics.uwb_data import LINK_KINDS, FlightData

__all__ = ["save_realdata_figures"]

_TITLES = {"robot_robot": "robot-robot", "robot_anchor": "robot-anchor"}


def _kinds(flight: FlightData) -> dict[str, NDArray[np.bool_]]:
    rr = flight.robot_robot
    return {LINK_KINDS[0]: rr, LINK_KINDS[1]: ~rr}


def _density(
    result: dict[str, Any], flight: FlightData, fit: NDArray[np.bool_], path: Path
) -> Path:
    fig, axes = new_figure("wide", 1, 2)
    err = flight.error
    grid = np.linspace(-1.0, 2.0, 600)
    for ax, (kind, m) in zip(axes, _kinds(flight).items(), strict=True):
        e = err[m & ~fit]
        bins = np.linspace(-1.0, 2.0, 61)
        ax.hist(e, bins=bins, density=True, color=colour("reference"), alpha=0.45,
                label=f"held-back readings ({e.size})")  # fmt: skip
        models = [row for row in result["models"] if row["link"] == kind]
        for i, row in enumerate(models):
            dens = np.exp(noise_logpdf(row["name"], row["params"], grid))
            ax.plot(grid, dens, color=series_colour(i), lw=1.3,
                    label=f"{row['name']} ({row['loglik_per_reading']:+.2f} nats)")  # fmt: skip
        ax.set_yscale("log")
        ax.set_ylim(1e-3, 30.0)
        ax.set_xlabel("error, measured - motion capture [m]")
        ax.set_ylabel("density [1/m]")
        ax.set_title(f"{_TITLES[kind]}: held-back errors and fitted densities")
    return save_figure(fig, path)


def _qq(result: dict[str, Any], flight: FlightData, fit: NDArray[np.bool_], path: Path) -> Path:
    fig, axes = new_figure("wide", 1, 2)
    err = flight.error
    for ax, (kind, m) in zip(axes, _kinds(flight).items(), strict=True):
        e = np.sort(err[m & ~fit])
        probs = (np.arange(e.size) + 0.5) / e.size
        lim = (float(e[0]) - 0.05, float(e[-1]) + 0.05)
        ax.plot(lim, lim, **threshold_style(), label="equal quantiles")
        models = [row for row in result["models"] if row["link"] == kind]
        for i, row in enumerate(models):
            q = noise_quantile(row["name"], row["params"], probs)
            ax.plot(q, e, ".", ms=2.5, color=series_colour(i), label=row["name"])
        ax.set_xlim(-1.0, 2.0)
        ax.set_xlabel("model quantile [m]")
        ax.set_ylabel("held-back error quantile [m]")
        ax.set_title(f"{_TITLES[kind]}: QQ plot")
    return save_figure(fig, path)


def _link_bias(result: dict[str, Any], path: Path) -> Path:
    fig, ax = new_figure("square")
    rows = [r for r in result["link_bias"]
            if r["median_fit"] is not None and r["median_heldback"] is not None]  # fmt: skip
    vals = [v for r in rows for v in (r["median_fit"], r["median_heldback"])]
    lim = (min(vals, default=-0.1) - 0.02, max(vals, default=0.1) + 0.02)
    ax.plot(lim, lim, **threshold_style(), label="bias that persists")
    for i, kind in enumerate(LINK_KINDS):
        sel = [r for r in rows if r["kind"] == kind]
        ax.plot(
            [r["median_fit"] for r in sel],
            [r["median_heldback"] for r in sel],
            "o",
            ms=4,
            color=series_colour(i),
            label=f"{_TITLES[kind]} links ({len(sel)})",
        )
    ax.set_xlabel("median error, fitted blocks [m]")
    ax.set_ylabel("median error, held-back blocks [m]")
    ax.set_title("per-link bias: does it persist?")
    return save_figure(fig, path)


def _skill(result: dict[str, Any], path: Path) -> Path:
    fig, axes = new_figure("tall", 1, 2)
    for ax, channels in zip(axes, ("static", "moving"), strict=True):
        rows = [r for r in result["predictors"] if r["channels"] == channels]
        rows.sort(key=lambda r: r["skill"] if r["skill"] is not None else -np.inf)
        y = np.arange(len(rows))
        sk = np.array([r["skill"] if r["skill"] is not None else np.nan for r in rows])
        lo = np.array([r["skill_ci"][0] for r in rows], dtype=float)
        hi = np.array([r["skill_ci"][1] for r in rows], dtype=float)
        ax.errorbar(
            sk,
            y,
            xerr=[sk - lo, hi - sk],
            fmt="o",
            ms=4,
            color=colour("measured"),
            ecolor=colour("measured"),
            capsize=2,
            label="skill, 95 % interval",
        )
        ax.axvline(0.0, **threshold_style(), label="predicting no change")
        ax.set_yticks(y, [r["name"] for r in rows])
        ax.set_xlim(max(-1.5, float(np.nanmin(lo)) - 0.05), 1.0)
        ax.set_xlabel("skill, 1 - rmse / rmse_zero [-]")
        ax.set_title(f"{channels} channels ({'anchors' if channels == 'static' else 'tags'})")
    return save_figure(fig, path)


def save_realdata_figures(
    result: dict[str, Any], flight: FlightData, fit: NDArray[np.bool_], folder: Path
) -> list[Path]:
    """Write the four figures into ``folder``; returns their paths."""
    folder = Path(folder)
    return [
        _density(result, flight, fit, folder / "error_density.png"),
        _qq(result, flight, fit, folder / "qq.png"),
        _link_bias(result, folder / "link_bias.png"),
        _skill(result, folder / "predictor_skill.png"),
    ]
