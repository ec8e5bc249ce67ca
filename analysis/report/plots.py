"""Figures of a closed-loop run: the seed's Figure 5 (quality metrics over time), a top view and
a 3D view of the trajectories. Every function writes one PNG and returns its path."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from analysis.engine.results import FlockRun

__all__ = ["plot_metrics", "plot_top_view", "plot_trajectories_3d", "save_run_figures"]


def plot_metrics(run: FlockRun, r: int, path: Path, *, title: str = "") -> Path:
    """Min distance (Eq. 22) and radius (Eq. 24) over time with dist_thr and radius_thr lines."""
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    t = run.times
    ax1.plot(t, run.min_distance[r], color="tab:blue", lw=1.2, label="min distance (Eq. 22)")
    ax1.axhline(
        run.dist_thr, color="tab:red", ls="--", lw=1, label=f"dist_thr = {run.dist_thr:.2f} m"
    )
    ax1.set_ylabel("distance [m]")
    ax1.legend(loc="upper right", fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.plot(t, run.radius[r], color="tab:green", lw=1.2, label="radius (Eq. 24)")
    ax2.axhline(
        run.radius_thr, color="tab:red", ls="--", lw=1, label=f"radius_thr = {run.radius_thr:.2f} m"
    )
    ax2.plot(t, run.centroid_error[r], color="tab:gray", lw=1, label="centroid to target")
    ax2.set_ylabel("distance [m]")
    ax2.set_xlabel("time after switch-on [s]")
    ax2.legend(loc="upper right", fontsize=8)
    ax2.grid(alpha=0.3)
    for ax in (ax1, ax2):
        ax.axvline(0.0, color="k", lw=0.6, alpha=0.5)
    fig.suptitle(title or f"{run.n_drones} drones, seed {run.seeds[r]}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_top_view(run: FlockRun, r: int, path: Path, *, title: str = "") -> Path:
    """Trajectories seen from above (world x-y), start o, end x, target *."""
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    pos = run.positions[r]
    for j in range(run.n_drones):
        ax.plot(pos[:, j, 0], pos[:, j, 1], lw=0.8)
        ax.plot(pos[0, j, 0], pos[0, j, 1], "o", ms=4, color="k")
        ax.plot(pos[-1, j, 0], pos[-1, j, 1], "x", ms=6, color="k")
    ax.plot(run.targets[:, 0], run.targets[:, 1], "*", ms=12, color="tab:blue", label="target")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"top view, {run.n_drones} drones")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_trajectories_3d(run: FlockRun, r: int, path: Path, *, title: str = "") -> Path:
    """3D trajectories, start o, end x, target *."""
    fig = plt.figure(figsize=(6, 5.5))
    ax = fig.add_subplot(projection="3d")
    pos = run.positions[r]
    for j in range(run.n_drones):
        ax.plot(pos[:, j, 0], pos[:, j, 1], pos[:, j, 2], lw=0.8)
        ax.scatter(*pos[-1, j], marker="x", color="k", s=20)
    ax.scatter(*run.targets[-1], marker="*", color="tab:blue", s=80)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(title or f"3D view, {run.n_drones} drones")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def save_run_figures(run: FlockRun, r: int, out_dir: Path, stem: str) -> list[Path]:
    """All three figures of run ``r`` into ``out_dir`` as ``{stem}_metrics.png`` etc."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return [
        plot_metrics(run, r, out_dir / f"{stem}_metrics.png", title=stem),
        plot_top_view(run, r, out_dir / f"{stem}_top.png", title=stem),
        plot_trajectories_3d(run, r, out_dir / f"{stem}_3d.png", title=stem),
    ]
