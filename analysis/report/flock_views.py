"""Pictures of a big flock at one instant: a top view and a side view, every drone a dot
coloured by its fragment (connected component of the neighbourhood graph), and an animation
of the same two views over the flight (a GIF, written on request: ``simulate --animate``).

Paths, as :mod:`analysis.report.plots` draws them, turn into a tangle above a few dozen
drones; dots at one instant, with the ground and the target drawn in, show what a person
looks for in a flock of hundreds: one body or several, how far it sits above the ground.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Final

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from analysis.engine.results import FlockRun, graph_options
from analysis.report.style import ROLE_COLOURS, finish_figure, new_figure, save_figure
from ephemeral.metrics import fragments, neighbourhood_graph

__all__ = [
    "BIG_FLOCK",
    "animate_fragments",
    "fragment_colours",
    "fragment_labels",
    "fragment_views_figure",
    "plot_fragment_views",
]

#: Flock size from which ``simulate`` writes the fragment views beside its other figures.
BIG_FLOCK: Final = 50

#: Fragment colours, largest fragment first (colour-blind-safe, none of them the target's or
#: the ground's; the seventh and later share the last, grey).
_FRAGMENT_COLOURS: Final = ("#0072B2", "#E69F00", "#009E73", "#56B4E9", "#F0E442", "#882255",
                            "#999999")  # fmt: skip


def fragment_labels(run: FlockRun, r: int, i: int) -> NDArray[np.intp]:
    """Fragment of each drone of run ``r`` at sample ``i``, ranked by size: 0 is the largest
    fragment (ties: the one holding the lowest drone index first), shape (N,)."""
    graph = neighbourhood_graph(run.positions[r, i], **graph_options(run))
    _, labels = fragments(graph)
    sizes = np.bincount(labels)
    first = np.full(sizes.size, labels.size)
    np.minimum.at(first, labels, np.arange(labels.size))
    rank = np.empty(sizes.size, dtype=np.intp)
    rank[np.lexsort((first, -sizes))] = np.arange(sizes.size)
    return np.asarray(rank[labels], dtype=np.intp)


def fragment_colours(ranks: NDArray[np.intp]) -> list[str]:
    """A colour per drone from its fragment rank (:func:`fragment_labels`).

    Examples
    --------
    >>> fragment_colours(np.array([0, 1, 0, 9]))[1:]
    ['#E69F00', '#0072B2', '#999999']
    """
    last = len(_FRAGMENT_COLOURS) - 1
    return [_FRAGMENT_COLOURS[min(int(k), last)] for k in ranks]


def _sample(run: FlockRun, t: float | None) -> int:
    return run.times.size - 1 if t is None else int(np.argmin(np.abs(run.times - t)))


def _limits(run: FlockRun, r: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Axis limits covering every drone after the switch, the target and the ground, m."""
    after = run.times >= 0.0
    pts = run.positions[r][after].reshape(-1, 3)
    lo = np.minimum(pts.min(axis=0), run.targets.min(axis=0))
    hi = np.maximum(pts.max(axis=0), run.targets.max(axis=0))
    lo[2] = min(lo[2], 0.0)
    pad = 0.05 * float(np.max(hi - lo)) + 0.5
    return lo - pad, hi + pad


def _title(run: FlockRun, r: int, i: int, ranks: NDArray[np.intp]) -> str:
    n_frag = int(ranks.max()) + 1
    return (f"t = {run.times[i]:.1f} s: {run.n_drones} drones, {n_frag} fragment"
            f"{'s' if n_frag > 1 else ''}, lowest {run.positions[r, i, :, 2].min():.2f} m, "
            f"closest pair {run.min_distance[r, i]:.2f} m")  # fmt: skip


def _draw(axes: Any, run: FlockRun, r: int, i: int) -> tuple[list[Any], NDArray[np.intp]]:
    """Both views of sample ``i`` on ``axes`` (top, side); the two scatters and the ranks."""
    p = run.positions[r, i]
    ranks = fragment_labels(run, r, i)
    cols = fragment_colours(ranks)
    lo, hi = _limits(run, r)
    top, side = axes
    dots = [top.scatter(p[:, 0], p[:, 1], s=6, c=cols, linewidths=0),
            side.scatter(p[:, 0], p[:, 2], s=6, c=cols, linewidths=0)]  # fmt: skip
    tgt = run.targets[i]
    star = {"marker": "*", "ms": 12, "color": ROLE_COLOURS["target"], "ls": "none"}
    top.plot(tgt[0], tgt[1], **star, label="target")
    side.plot(tgt[0], tgt[2], **star, label="target")
    side.axhline(0.0, color=ROLE_COLOURS["marker"], lw=1.2, label="ground (z = 0)")
    for ax, (a, b) in ((top, (0, 1)), (side, (0, 2))):
        ax.set_xlim(lo[a], hi[a])
        ax.set_ylim(lo[b], hi[b])
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x, world frame [m]")
    top.set_ylabel("y, world frame [m]")
    side.set_ylabel("z (height) [m]")
    top.set_title("from above")
    side.set_title("from the side")
    return dots, ranks


def fragment_views_figure(run: FlockRun, r: int = 0, *, t: float | None = None) -> Figure:
    """Top and side views of run ``r`` at the sample nearest ``t`` (s; default the last),
    each drone a dot in its fragment's colour (largest fragment blue, then orange, green...).

    Returns
    -------
    Figure
        Styled (:func:`analysis.report.style.finish_figure`), ready to save.
    """
    fig, axes = new_figure("wide", 1, 2)
    i = _sample(run, t)
    _, ranks = _draw(axes, run, r, i)
    sizes = np.bincount(ranks)
    for k in range(min(sizes.size, 3)):  # legend entries for the three largest fragments
        axes[0].scatter([], [], s=12, c=_FRAGMENT_COLOURS[k],
                        label=f"fragment {k + 1}: {sizes[k]} drones")  # fmt: skip
    fig.suptitle(_title(run, r, i, ranks))
    return finish_figure(fig)


def plot_fragment_views(run: FlockRun, r: int, path: Path, *, t: float | None = None) -> Path:
    """Write :func:`fragment_views_figure` to ``path`` (PNG); returns the path."""
    return save_figure(fragment_views_figure(run, r, t=t), path, finished=True)


def animate_fragments(run: FlockRun, r: int, path: Path, *, every: float = 0.5,
                      fps: int = 10) -> Path:  # fmt: skip
    """Write an animated GIF of :func:`fragment_views_figure` over the flight after the
    switch, one frame about ``every`` seconds of flight, ``fps`` frames per second
    (matplotlib's FuncAnimation and its pillow writer); returns ``path``.

    Raises
    ------
    ValueError
        If ``every`` or ``fps`` is not positive, or ``path`` does not end in ``.gif``.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter

    path = Path(path)
    if not every > 0 or fps < 1 or path.suffix != ".gif":
        raise ValueError(f"need every > 0 s, fps >= 1 and a .gif path, got every={every}, "
                         f"fps={fps}, path={path}")  # fmt: skip
    after = np.flatnonzero(run.times >= 0.0)
    dt = float(np.median(np.diff(run.times))) if run.times.size > 1 else every
    frames = after[:: max(1, round(every / dt))] if after.size else np.array([0])
    fig, axes = new_figure("wide", 1, 2)
    dots, ranks = _draw(axes, run, r, int(frames[0]))
    title = fig.suptitle(_title(run, r, int(frames[0]), ranks))
    finish_figure(fig)

    def update(i: int) -> list[Any]:
        p = run.positions[r, i]
        ranks = fragment_labels(run, r, i)
        cols = fragment_colours(ranks)
        for dot, xy in zip(dots, (p[:, [0, 1]], p[:, [0, 2]]), strict=True):
            dot.set_offsets(xy)
            dot.set_facecolors(cols)
        title.set_text(_title(run, r, i, ranks))
        return [*dots, title]

    anim = FuncAnimation(fig, update, frames=[int(i) for i in frames], blit=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.gif")
    try:
        anim.save(tmp, writer=PillowWriter(fps=fps), dpi=80)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
