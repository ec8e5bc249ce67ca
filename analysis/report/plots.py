"""Figures of a closed-loop run: the seed's Figure 5 (quality metrics over time), a top view and
a 3-D view of the trajectories, in the style of :mod:`analysis.report.style`.

Each ``*_figure`` function builds and returns the matplotlib Figure (for tests and notebooks);
each ``plot_*`` function writes it as one PNG and returns its path.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from mpl_toolkits.mplot3d.axes3d import Axes3D
from numpy.typing import NDArray

from analysis.engine.results import FlockRun
from analysis.report.style import (
    ROLE_COLOURS,
    finish_figure,
    new_figure,
    proxy,
    save_figure,
    series_colour,
    set_legend,
    threshold_style,
)

__all__ = [
    "compactness_vs_f_figure",
    "metrics_figure",
    "nice_length",
    "plot_compactness_vs_f",
    "plot_metrics",
    "plot_top_view",
    "plot_trajectories_3d",
    "save_run_figures",
    "top_view_figure",
    "trajectories_3d_figure",
]

_TIME_LABEL = "time after switch-on [s]"


def _settle_window(run: FlockRun) -> float | None:
    value = run.config.get("metrics", {}).get("settle_window") if run.config else None
    return None if value is None else float(value)


def metrics_figure(run: FlockRun, r: int, *, title: str = "") -> Figure:
    """Min distance (Eq. 22) and radius (Eq. 24) of run ``r`` over time, with their thresholds.

    Top panel: the minimum pairwise distance and dist_thr (Eq. 23). Bottom panel: the flock
    radius, radius_thr (Eq. 25), the centroid's distance to the target, and the settling
    window during which the radius is not judged. The switch-on (t = 0 s) is a vertical line.

    Parameters
    ----------
    run : FlockRun
    r : int
        Index of the Monte Carlo run.
    title : str
        Figure title (default: flock size and seed).

    Returns
    -------
    Figure
        Styled (:func:`analysis.report.style.finish_figure`), ready to save.
    """
    fig, (ax1, ax2) = new_figure("panels", 2, 1, sharex=True)
    t = run.times
    ax1.plot(t, run.min_distance[r], color=ROLE_COLOURS["measured"], lw=1.2,
             label="min distance (Eq. 22)")
    ax1.axhline(run.dist_thr, **threshold_style(), label=f"dist_thr = {run.dist_thr:.2f} m")
    ax1.set_ylabel("min distance [m]")
    ax2.plot(t, run.radius[r], color=ROLE_COLOURS["secondary"], lw=1.2, label="radius (Eq. 24)")
    ax2.axhline(
        run.radius_thr, **threshold_style(), label=f"radius_thr = {run.radius_thr:.2f} m"
    )
    ax2.plot(t, run.centroid_error[r], color=ROLE_COLOURS["reference"], lw=1.0,
             label="centroid to target")
    window = _settle_window(run)
    if window is not None and window > 0:
        ax2.axvspan(0.0, min(window, float(t[-1])), color=ROLE_COLOURS["event"], alpha=0.15,
                    lw=0, label=f"settling ({window:g} s, radius not judged)")
    ax2.set_ylabel("distance [m]")
    ax2.set_xlabel(_TIME_LABEL)
    for ax, label in ((ax1, "switch-on"), (ax2, "_switch-on")):
        ax.axvline(0.0, color=ROLE_COLOURS["event"], lw=0.8, ls=":", label=label)
    fig.suptitle(title or f"{run.n_drones} drones, seed {run.seeds[r]}")
    return finish_figure(fig)


def _path_colours(n: int) -> NDArray[np.float64]:
    """One colour per drone path, (n, 4) RGBA: distinct hues that tell paths apart.

    Up to 20 drones the qualitative ``tab20`` map, in an order that puts dark and light
    shades of different hues next to each other; beyond that ``turbo`` sampled evenly (a
    large flock is read by its fragments, not drone by drone).

    Examples
    --------
    >>> c = _path_colours(15)
    >>> c.shape, bool(np.all(np.ptp(c[:, :3], axis=0) > 0.5))
    ((15, 4), True)
    >>> len({tuple(row) for row in c}) == 15
    True
    """
    n = max(n, 1)
    if n <= 20:
        order = [*range(0, 20, 2), *range(1, 20, 2)]  # the ten dark hues, then the light
        return np.asarray([colormaps["tab20"](i) for i in order[:n]], dtype=float)
    return np.asarray(colormaps["turbo"](np.linspace(0.05, 0.95, n)), dtype=float)


def _time_note(run: FlockRun) -> tuple[str, str]:
    return f"start (t = {run.times[0]:.1f} s)", f"end (t = {run.times[-1]:.1f} s)"


def top_view_figure(run: FlockRun, r: int, *, title: str = "") -> Figure:
    """Trajectories of run ``r`` seen from above (world x-y), with start, end and target.

    Every drone's path has its own colour; the legend explains the markers: a circle at
    each drone's first logged position, a cross at its last, a star at the final target (and
    the target's path when it moves).

    Returns
    -------
    Figure
        Styled (:func:`analysis.report.style.finish_figure`), ready to save.
    """
    fig, ax = new_figure("square")
    pos = run.positions[r]
    colours = _path_colours(run.n_drones)
    for j in range(run.n_drones):
        ax.plot(pos[:, j, 0], pos[:, j, 1], lw=0.9, color=colours[j])
    start, end = _time_note(run)
    mk = ROLE_COLOURS["marker"]
    # each drone's start and end in its path's colour, so the two can be matched
    ax.scatter(pos[0, :, 0], pos[0, :, 1], s=30, facecolors="white", edgecolors=colours,
               linewidths=1.4, zorder=3)
    ax.scatter(pos[-1, :, 0], pos[-1, :, 1], s=40, marker="x", c=colours, linewidths=1.8,
               zorder=3)
    ax.plot([], [], "o", ms=5, mfc="white", mec=mk, ls="none", label=start)
    ax.plot([], [], "x", ms=6, mew=1.5, color=mk, ls="none", label=end)
    targets = np.unique(run.targets[:, :2], axis=0)
    if len(targets) > 1:
        ax.plot(run.targets[:, 0], run.targets[:, 1], color=ROLE_COLOURS["target"], lw=1,
                ls="--", label="target path")
    ax.plot(*run.targets[-1, :2], "*", ms=16, color=ROLE_COLOURS["target"], mec="white",
            mew=1.0, ls="none", label="target (final)", zorder=4)
    ax.set_xlabel("x, world frame [m]")
    ax.set_ylabel("y, world frame [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title or f"top view, {run.n_drones} drones")
    handles, labels = ax.get_legend_handles_labels()
    paths = proxy("reference", label=_PATHS_LABEL)
    set_legend(ax, [paths, *handles], [_PATHS_LABEL, *labels])
    return finish_figure(fig)


_PATHS_LABEL = "drone paths (one colour each; start and end in the path's colour)"


def nice_length(span: float) -> float:
    """A round scale-bar length (1, 2 or 5 times a power of ten) near a quarter of ``span``.

    Parameters
    ----------
    span : float
        The extent the bar is drawn against, m (> 0).

    Examples
    --------
    >>> nice_length(4.0), nice_length(10.0), nice_length(0.3)
    (1.0, 2.0, 0.05)
    """
    if not span > 0:
        raise ValueError(f"span must be > 0, got {span}")
    target = span / 4.0
    power = 10.0 ** math.floor(math.log10(target))
    best = max((m for m in (1.0, 2.0, 5.0) if m * power <= target), default=1.0)
    return float(round(best * power, 12))


def _cube_limits(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """Centre and side of a cube holding every point (side at least 1 m)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    side = max(float(np.max(hi - lo)) * 1.1, 1.0)
    return (lo + hi) / 2.0, side


def _scale_bar(ax: Axes3D, centre: NDArray[np.float64], side: float) -> str:
    length = nice_length(side)
    x0, y0, z0 = centre - side / 2.0 + 0.05 * side
    label = f"scale bar: {length:g} m"
    ax.plot([x0, x0 + length], [y0, y0], [z0, z0], color=ROLE_COLOURS["marker"], lw=2.5,
            solid_capstyle="butt", label=label)
    ax.text(x0 + length / 2.0, y0, z0 + 0.04 * side, f"{length:g} m", ha="center",
            fontsize=8)
    return label


def trajectories_3d_figure(run: FlockRun, r: int, *, title: str = "") -> Figure:
    """3-D trajectories of run ``r`` on equal x, y, z scales, with a scale bar.

    The axes box is a cube of the same length on every axis, so distances read the same in
    every direction; a black bar of a round length (:func:`nice_length`) near the lower corner
    gives the scale. Markers as in :func:`top_view_figure`; the legend is outside the axes.

    Returns
    -------
    Figure
        Styled (:func:`analysis.report.style.finish_figure`), ready to save.
    """
    fig, ax = new_figure("square", projection="3d")
    ax.computed_zorder = False  # draw in the order below: the target star last, on top
    pos = run.positions[r]
    colours = _path_colours(run.n_drones)
    for j in range(run.n_drones):
        ax.plot(pos[:, j, 0], pos[:, j, 1], pos[:, j, 2], lw=0.8, color=colours[j], zorder=1)
    start, end = _time_note(run)
    ax.scatter(*pos[0].T, marker="o", s=22, facecolors="white", edgecolors=colours,
               depthshade=False, zorder=2)
    ax.scatter(*pos[-1].T, marker="x", s=30, c=colours, depthshade=False, zorder=2)
    ax.scatter(*run.targets[-1], marker="*", s=260, color=ROLE_COLOURS["target"],
               edgecolors="black", linewidths=0.8, label="target (final)", depthshade=False,
               zorder=5)
    centre, side = _cube_limits(np.vstack([pos.reshape(-1, 3), run.targets]))
    ax.set_xlim(centre[0] - side / 2, centre[0] + side / 2)
    ax.set_ylim(centre[1] - side / 2, centre[1] + side / 2)
    ax.set_zlim(centre[2] - side / 2, centre[2] + side / 2)
    ax.set_box_aspect((1.0, 1.0, 1.0), zoom=1.05)  # the cube fills the axes
    _scale_bar(ax, centre, side)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z (up) [m]")
    ax.set_title(title or f"3-D view, {run.n_drones} drones (equal scale on x, y, z)")
    handles, labels = ax.get_legend_handles_labels()
    mk = ROLE_COLOURS["marker"]
    ends = [Line2D([], [], marker="o", ms=5, mfc="white", mec=mk, ls="none"),
            Line2D([], [], marker="x", ms=6, mew=1.5, color=mk, ls="none")]
    paths = proxy("reference", label=_PATHS_LABEL)
    set_legend(ax, [paths, *ends, *handles], [_PATHS_LABEL, start, end, *labels])
    return finish_figure(fig)


def plot_metrics(run: FlockRun, r: int, path: Path, *, title: str = "") -> Path:
    """Write :func:`metrics_figure` to ``path`` (PNG); returns the path."""
    return save_figure(metrics_figure(run, r, title=title), path, finished=True)


def plot_top_view(run: FlockRun, r: int, path: Path, *, title: str = "") -> Path:
    """Write :func:`top_view_figure` to ``path`` (PNG); returns the path."""
    return save_figure(top_view_figure(run, r, title=title), path, finished=True)


def plot_trajectories_3d(run: FlockRun, r: int, path: Path, *, title: str = "") -> Path:
    """Write :func:`trajectories_3d_figure` to ``path`` (PNG); returns the path."""
    return save_figure(trajectories_3d_figure(run, r, title=title), path, finished=True)


def save_run_figures(run: FlockRun, r: int, out_dir: Path, stem: str) -> list[Path]:
    """All three figures of run ``r`` into ``out_dir`` as ``{stem}_metrics.png`` etc."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return [
        plot_metrics(run, r, out_dir / f"{stem}_metrics.png", title=stem),
        plot_top_view(run, r, out_dir / f"{stem}_top.png", title=stem),
        plot_trajectories_3d(run, r, out_dir / f"{stem}_3d.png", title=stem),
    ]


_N_STYLES = {5: "-", 9: "--", 15: ":"}


def _seed_note(rows: list[dict[str, Any]]) -> str:
    """``"median over the 10 seeds"``, or ``"one seed"`` when there is nothing to take a
    median over, or ``"median over 3-10 seeds"``."""
    counts = sorted({int(c["n_seeds"]) for c in rows if "n_seeds" in c})
    if not counts:
        return "median over the seeds"
    if counts == [1]:
        return "one seed"
    span = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
    return f"median over {span} seeds"


def _compactness_panel(ax: Any, rows: list[dict[str, Any]], title: str, target: float) -> None:
    cases = list(dict.fromkeys(c["case"] for c in rows))
    handles, labels = [], []
    for c in rows:
        fs = sorted(float(f) for f in c["radius_ok_by_F"])
        med = [c["radius_ok_by_F"][f"{f:g}"]["median"] for f in fs]
        (line,) = ax.plot(fs, med, color=series_colour(cases.index(c["case"])),
                          ls=_N_STYLES.get(int(c["n_drones"]), "-."), marker="o", ms=2.5,
                          lw=1.3)  # fmt: skip
        handles.append(line)
        labels.append(f"{c['case']}, {c['n_drones']} drones")
    band = ax.axhspan(target, 1.03, color="0.9", zorder=0, lw=0)
    ax.axvline(20.0, color="0.55", lw=0.8, ls=(0, (1, 2)))
    ax.text(20.2, 0.02, "F = 20 (the claims)", fontsize=7, color="0.35", rotation=90,
            va="bottom")
    ax.set_xlabel("radius factor F [-]")
    ax.set_ylabel(f"share of time compact, {_seed_note(rows)} [-]")
    ax.set_ylim(-0.03, 1.03)
    ax.set_title(title)
    if handles:
        set_legend(ax, [*handles, band], [*labels, f"compact region (>= {target})"])


def compactness_vs_f_figure(claims: list[dict[str, Any]], *, target: float = 0.95) -> Figure:
    """Median ``radius_ok`` (share of time the flock is within radius_thr) against the radius
    factor F, one line per claims row.

    Within a panel each scenario has its own colour and each flock size its own line style
    (5 solid, 9 dashed, 15 dotted, others dash-dot); the region counted as compact is shaded,
    so it cannot be read as a data line. The y label says over how many seeds the median is
    taken ("one seed" in quick mode).

    Parameters
    ----------
    claims : list of dict
        Per-case summaries of :func:`analysis.engine.claims.case_summary` (each with
        ``radius_ok_by_F``: F as text -> ``{"median": ...}``, ``n_seeds``; crashed or
        contacted runs enter as 0), e.g. the ``claims`` of the reproduction's
        ``summary.json``.
    target : float
        Median radius_ok at which a row counts as compact (the shaded region).

    Returns
    -------
    Figure
        Styled (legends placed outside the data). Up to four panels: the default method with
        true odometry, the seed's literal and the authors' sets, the rows with IMU or
        flow-deck odometry, and the large flocks (100 drones and more); empty groups are left
        out.

    Raises
    ------
    ValueError
        Without any row.
    """
    if not claims:
        raise ValueError("plot_compactness_vs_f needs at least one claims row")
    literal = ("literal", "authors", "authors-code")

    def large(c: dict[str, Any]) -> bool:
        return int(c["n_drones"]) >= 100

    groups = {
        "default method, true odometry": [
            c for c in claims if c["odometry"] == "truth" and c["case"] not in literal
            and not large(c)],
        "seed literal and authors' sets": [
            c for c in claims if c["odometry"] == "truth" and c["case"] in literal],
        "IMU / flow-deck odometry": [
            c for c in claims if c["odometry"] != "truth" and not large(c)],
        "large flocks": [c for c in claims if large(c)],
    }
    panels = {k: v for k, v in groups.items() if v}
    n = len(panels)
    fig, grid = new_figure("tall" if n > 2 else "wide", 2 if n > 2 else 1, 2 if n > 1 else 1)
    axes = list(np.atleast_1d(grid).ravel())
    for ax in axes[n:]:
        ax.remove()
    for ax, (title, rows) in zip(axes, panels.items(), strict=False):
        _compactness_panel(ax, rows, title, target)
    fig.suptitle("the flock's compactness against the radius factor F: "
                 "radius_thr = F r_drone |D|^1/3, seed Eq. (25)")
    return finish_figure(fig, outside=axes[:n])


def plot_compactness_vs_f(
    claims: list[dict[str, Any]], path: Path, *, target: float = 0.95
) -> Path:
    """:func:`compactness_vs_f_figure` written to ``path`` (PNG); returns ``path``."""
    return save_figure(compactness_vs_f_figure(claims, target=target), path, finished=True)
