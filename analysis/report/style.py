"""One plotting style for every figure of the toolkit.

Every figure goes through three steps: :func:`new_figure` (a size from :data:`SIZES`, the
fonts of :data:`FONT_SIZES`, a constrained layout), the plotting itself with the colours of
:data:`ROLE_COLOURS` (one colour per role: measured quantity, threshold, target, ...) and
:func:`series_colour` for categories, and :func:`save_figure`, which applies the fonts and the
grid to every axes, places each legend in the corner of its axes that covers no data (outside
the axes, to the right, when no corner is free) and writes the PNG atomically.

A figure built elsewhere, e.g. with ``plt.subplots``, gets the same treatment by one call:
``save_figure(fig, path)``. :func:`figure_problems` lists what a reader would miss (an axis
label without a unit in brackets or parentheses, several labelled series without a legend, a
legend over the data); the figure tests call it.

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> fig, ax = new_figure("single")
>>> _ = ax.plot([0.0, 1.0, 2.0], [0.5, 0.4, 0.6], color=colour("measured"), label="d_min")
>>> _ = ax.axhline(0.28, **threshold_style(), label="dist_thr")
>>> _ = ax.set_xlabel("time [s]"), ax.set_ylabel("distance [m]")
>>> finish_figure(fig) is fig
True
>>> figure_problems(fig)
[]
>>> save_figure(fig, Path(tempfile.mkdtemp()) / "f.png").suffix
'.png'
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.collections import Collection, PathCollection
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import Bbox
from numpy.typing import NDArray

__all__ = [
    "DPI",
    "FONT_SIZES",
    "ROLE_COLOURS",
    "SIZES",
    "colour",
    "figure_problems",
    "finish_figure",
    "legend_data_overlap",
    "legend_entries",
    "new_figure",
    "place_legend",
    "proxy",
    "save_figure",
    "series_colour",
    "set_legend",
    "threshold_style",
]

DPI = 120
"""Resolution of every saved PNG, dots per inch."""

SIZES: dict[str, tuple[float, float]] = {
    "single": (6.4, 4.2),
    "square": (6.4, 5.6),
    "panels": (7.2, 5.6),
    "wide": (13.0, 4.4),
    "tall": (11.0, 8.6),
}
"""Figure sizes in inches: one panel, a map-like view, stacked panels, a row of panels,
a large stack of panels."""

FONT_SIZES: dict[str, float] = {
    "label": 9.0,
    "tick": 8.0,
    "legend": 8.0,
    "title": 10.0,
    "suptitle": 11.0,
    "note": 8.0,
}
"""Font sizes in points, by text role."""

ROLE_COLOURS: dict[str, str] = {
    "measured": "#0072B2",
    "secondary": "#009E73",
    "reference": "#6E6E6E",
    "threshold": "#D55E00",
    "target": "#CC79A7",
    "marker": "#000000",
    "event": "#9A9A9A",
}
"""One colour per role (Okabe-Ito palette, readable with the common colour-vision
deficiencies): the main measured quantity, a second one, a reference curve (e.g. centroid
to target), a threshold, the target, start/end markers, an event line (e.g. switch-on)."""

_SERIES = ("#0072B2", "#E69F00", "#009E73", "#56B4E9", "#CC79A7", "#000000", "#F0E442")
_CORNERS = ("upper right", "upper left", "lower left", "lower right")
_UNIT = re.compile(r"(\[[^\[\]]+\]|\((?:[^()]|\([^()]*\))+\))\s*$")
_POWER = re.compile(r"^\$\\mathdefault\{[\d.]*(\\times)?10\^\{[\N{MINUS SIGN}-]?\d+\}\}\$$")
_STEP_PX = 2.0  # spacing of the points that stand for a drawn line, display pixels
_PAD_PX = 3.0  # a legend closer than this to a data point counts as touching it


def colour(role: str) -> str:
    """The colour of a role of :data:`ROLE_COLOURS`.

    Raises
    ------
    KeyError
        If the role is unknown; the message lists the known ones.

    Examples
    --------
    >>> colour("threshold")
    '#D55E00'
    """
    try:
        return ROLE_COLOURS[role]
    except KeyError:
        raise KeyError(f"unknown colour role {role!r}; known: {', '.join(ROLE_COLOURS)}") from None


def series_colour(i: int) -> str:
    """Colour of the ``i``-th category (flock size, variant, ...), cycling after seven.

    Examples
    --------
    >>> series_colour(0) == series_colour(7)
    True
    """
    return _SERIES[i % len(_SERIES)]


def threshold_style() -> dict[str, Any]:
    """Line keywords of a threshold (dashed, the threshold colour).

    Examples
    --------
    >>> threshold_style()["ls"]
    '--'
    """
    return {"color": ROLE_COLOURS["threshold"], "ls": "--", "lw": 1.1}


def new_figure(
    size: str = "single",
    nrows: int = 1,
    ncols: int = 1,
    *,
    sharex: bool = False,
    projection: str | None = None,
) -> tuple[Figure, Any]:
    """A figure of a size of :data:`SIZES`, constrained layout, and its axes.

    The figure is not registered with pyplot: it needs no closing and touches no global state.

    Parameters
    ----------
    size : str
        Key of :data:`SIZES`.
    nrows, ncols : int
        Grid of axes.
    sharex : bool
        Share the x axis between panels (inner panels hide their x tick labels).
    projection : str, optional
        ``"3d"`` for a 3-D axes (only with one axes).

    Returns
    -------
    fig : Figure
    axes : Axes or ndarray of Axes
        One Axes for a 1 x 1 grid, else an array of shape (nrows, ncols) squeezed.

    Raises
    ------
    ValueError
        If ``size`` is unknown or a 3-D projection is asked for a grid.
    """
    if size not in SIZES:
        raise ValueError(f"unknown figure size {size!r}; known: {', '.join(SIZES)}")
    if projection is not None and (nrows, ncols) != (1, 1):
        raise ValueError(f"projection {projection!r} needs a 1 x 1 grid, got {nrows} x {ncols}")
    fig = Figure(figsize=SIZES[size], dpi=DPI, layout="constrained")
    if projection is not None:
        return fig, fig.add_subplot(projection=projection)
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=True)
    return fig, axes


def _is_3d(ax: Axes) -> bool:
    return getattr(ax, "name", "") == "3d"


def _labelled(ax: Axes) -> tuple[list[Artist], list[str]]:
    """The artists of ``ax`` a legend would show, and their labels."""
    handles, labels = ax.get_legend_handles_labels()
    return list(handles), list(labels)


def _densify(xy: NDArray[np.float64], step: float) -> NDArray[np.float64]:
    """Points along a polyline (display coordinates) no further apart than ``step`` pixels."""
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if len(xy) < 2:
        return xy
    seg = np.diff(xy, axis=0)
    n = np.maximum(1, np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / step).astype(int))
    n = np.minimum(n, 2000)  # a segment across the whole axes needs a few hundred at most
    frac = np.concatenate([np.arange(k) / k for k in n])
    start = np.repeat(xy[:-1], n, axis=0)
    return np.vstack([start + np.repeat(seg, n, axis=0) * frac[:, None], xy[-1:]])


def _line_points(line: Line2D) -> NDArray[np.float64]:
    xy = line.get_transform().transform(np.asarray(line.get_xydata(), dtype=float))
    if line.get_linestyle() in ("None", "none", "", " "):
        return np.asarray(xy, dtype=float)
    return _densify(np.asarray(xy, dtype=float), _STEP_PX)


def _collection_points(coll: Collection) -> tuple[NDArray[np.float64], list[Any]]:
    """Points standing for a collection, and the filled paths (display coordinates)."""
    points: list[NDArray[np.float64]] = []
    filled: list[Any] = []
    if isinstance(coll, PathCollection):  # scatter: markers at the offsets
        off = np.asarray(coll.get_offsets(), dtype=float)
        if off.size:
            points.append(coll.get_offset_transform().transform(off))
        return (np.vstack(points) if points else np.empty((0, 2))), filled
    trans = coll.get_transform()
    faces = coll.get_facecolor()
    has_face = len(faces) > 0 and float(np.max(np.asarray(faces)[:, 3])) > 0.0
    for path in coll.get_paths():
        disp = trans.transform_path(path)
        points.append(_densify(np.asarray(disp.vertices, dtype=float), _STEP_PX))
        if has_face:
            filled.append(disp)
    return (np.vstack(points) if points else np.empty((0, 2))), filled


def _data_geometry(ax: Axes) -> tuple[NDArray[np.float64], list[Any]]:
    """Display-coordinate points of everything drawn in ``ax``, and its filled areas."""
    points: list[NDArray[np.float64]] = [np.empty((0, 2))]
    filled: list[Any] = []
    for line in ax.get_lines():
        if line.get_visible():
            points.append(_line_points(line))
    for coll in ax.collections:
        if coll.get_visible():
            pts, fill = _collection_points(coll)
            points.append(pts)
            filled.extend(fill)
    for patch in ax.patches:
        if patch.get_visible():
            disp = patch.get_transform().transform_path(patch.get_path())
            points.append(_densify(np.asarray(disp.vertices, dtype=float), _STEP_PX))
            if patch.get_fill():
                filled.append(disp)
    return np.vstack(points), filled


def _overlap(box: Bbox, points: NDArray[np.float64], filled: Sequence[Any]) -> int:
    """How many data points, and sample points of ``box`` inside a filled area, ``box`` covers."""
    b = box.padded(_PAD_PX)
    inside = (
        (points[:, 0] >= b.x0) & (points[:, 0] <= b.x1) & (points[:, 1] >= b.y0)
        & (points[:, 1] <= b.y1)
    )
    count = int(np.count_nonzero(inside))
    if filled:
        gx, gy = np.meshgrid(np.linspace(b.x0, b.x1, 6), np.linspace(b.y0, b.y1, 4))
        grid = np.column_stack([gx.ravel(), gy.ravel()])
        for path in filled:
            count += int(np.count_nonzero(path.contains_points(grid)))
    return count


def legend_data_overlap(ax: Axes, legend: Legend | None = None) -> int:
    """How much of the data of ``ax`` the legend covers (0: none); the figure must be drawn.

    Counts the points, spaced :data:`_STEP_PX` pixels along every drawn line, marker and
    patch outline, that fall inside the legend box (padded by a few pixels), plus sample points
    of the box inside filled areas. A legend outside the axes counts as covering nothing.

    Parameters
    ----------
    ax : Axes
        A 2-D axes.
    legend : Legend, optional
        The legend to judge (default: the axes' own legend).

    Returns
    -------
    int
        0 when the legend covers no data (or there is no legend).
    """
    legend = legend if legend is not None else ax.get_legend()
    if legend is None:
        return 0
    box = legend.get_window_extent()
    if not box.overlaps(ax.get_window_extent()):
        return 0
    points, filled = _data_geometry(ax)
    return _overlap(box, points, filled)


def _legend(ax: Axes, handles: Sequence[Artist], labels: Sequence[str], **kw: Any) -> Legend:
    legend = ax.legend(handles, labels, fontsize=FONT_SIZES["legend"], framealpha=0.9, **kw)
    legend._style_entries = (list(handles), list(labels))  # type: ignore[attr-defined]
    return legend


def _legend_entries(ax: Axes, legend: Legend) -> tuple[list[Artist], list[str]]:
    """The original artists and labels behind an existing legend of ``ax``.

    A legend made by :func:`place_legend` remembers them; for any other legend each entry is
    matched by its text to the first unused labelled artist of ``ax`` (in drawing order, as
    matplotlib builds a legend), else the legend's own drawn handle stands in.
    """
    stored = getattr(legend, "_style_entries", None)
    if stored is not None:
        return list(stored[0]), list(stored[1])
    unused = list(zip(*_labelled(ax), strict=True))  # (artist, label), in drawing order
    labels = [t.get_text() for t in legend.get_texts()]
    handles: list[Artist] = []
    kept: list[str] = []
    for text, drawn in zip(labels, legend.legend_handles, strict=True):
        # the first artist not yet used with this label (labels may repeat, e.g. per colour)
        match = next((i for i, (_, label) in enumerate(unused) if label == text), None)
        handle = drawn if match is None else unused.pop(match)[0]
        if handle is not None:
            handles.append(handle)
            kept.append(text)
    return handles, kept


def _place_outside(ax: Axes, handles: Sequence[Artist], labels: Sequence[str]) -> Legend:
    if _is_3d(ax):  # below, in two columns: beside it the legend would shrink the 3-D box
        return _legend(ax, handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.07),
                       ncols=2)
    return _legend(
        ax, handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0
    )


def set_legend(ax: Axes, handles: Sequence[Artist], labels: Sequence[str]) -> Legend:
    """Give ``ax`` a legend of these entries; :func:`finish_figure` decides where it goes.

    For entries that are not artists of ``ax`` (e.g. a :func:`proxy` for many drone paths).
    """
    return _legend(ax, handles, labels, loc="upper right")


def place_legend(
    ax: Axes,
    handles: Sequence[Artist] | None = None,
    labels: Sequence[str] | None = None,
    *,
    outside: bool = False,
    drawn: bool = False,
) -> Legend | None:
    """Put the legend of ``ax`` in the corner that covers no data, else outside to the right.

    Each corner is tried in the order upper right, upper left, lower left, lower right; the
    first one whose box covers no data (:func:`legend_data_overlap`) wins. 3-D axes always
    get their legend outside, below the axes in two columns.

    Parameters
    ----------
    ax : Axes
    handles, labels : sequence, optional
        The entries (default: the labelled artists of ``ax``).
    outside : bool
        Skip the corners and put the legend outside.
    drawn : bool
        The figure was drawn since its layout last changed (saves a draw).

    Returns
    -------
    Legend or None
        None when there is nothing to show.
    """
    if handles is None or labels is None:
        handles, labels = _labelled(ax)
    if not handles:
        return None
    if outside or _is_3d(ax):
        return _place_outside(ax, handles, labels)
    fig = ax.get_figure(root=True)
    if fig is None:
        raise ValueError("the axes belong to no figure")
    if not drawn:
        fig.draw_without_rendering()  # the layout fixes the axes' place before boxes are measured
    points, filled = _data_geometry(ax)
    for corner in _CORNERS:
        legend = _legend(ax, handles, labels, loc=corner)
        if _overlap(legend.get_window_extent(), points, filled) == 0:
            return legend
    return _place_outside(ax, handles, labels)


def _style_texts(ax: Axes) -> None:
    ax.xaxis.label.set_fontsize(FONT_SIZES["label"])
    ax.yaxis.label.set_fontsize(FONT_SIZES["label"])
    ax.title.set_fontsize(FONT_SIZES["title"])
    ax.tick_params(labelsize=FONT_SIZES["tick"])
    if _is_3d(ax):
        ax.zaxis.label.set_fontsize(FONT_SIZES["label"])  # type: ignore[attr-defined]
    else:
        ax.grid(True, alpha=0.3, lw=0.6)


def finish_figure(fig: Figure, *, outside: Iterable[Axes] = ()) -> Figure:
    """Apply the style to a built figure: fonts, grid, and every legend placed anew.

    Every axes that has a legend, or more than one labelled series not already explained by
    the legend of another panel, gets its legend placed anew by :func:`place_legend` (with the
    entries of the existing legend, if any). A figure
    without a layout engine gets the constrained layout, so legends outside the axes are
    given room.

    Parameters
    ----------
    fig : Figure
    outside : iterable of Axes
        Axes whose legend goes outside without trying the corners.

    Returns
    -------
    Figure
        ``fig`` itself.
    """
    if fig.get_layout_engine() is None:
        fig.set_layout_engine("constrained")
    if fig.get_suptitle():
        fig.suptitle(fig.get_suptitle(), fontsize=FONT_SIZES["suptitle"])
    forced = set(map(id, outside))
    for ax in fig.axes:
        _style_texts(ax)
    drawn = False
    # series already explained by a legend of another panel need no second legend
    shown = {t for ax in fig.axes for t in legend_entries(ax)}
    for ax in fig.axes:
        old = ax.get_legend()
        if old is not None:
            handles, labels = _legend_entries(ax, old)
            old.remove()
        else:
            handles, labels = _labelled(ax)
            if set(labels) <= shown:
                continue
        if len(handles) > 1 or (handles and old is not None):
            shown.update(labels)
            if not drawn:
                fig.draw_without_rendering()
            legend = place_legend(ax, handles, labels, outside=id(ax) in forced, drawn=True)
            # a legend outside the axes moves the layout: measure again before the next one
            drawn = legend is not None and legend.get_bbox_to_anchor() is ax.bbox
    return fig


def save_figure(
    fig: Figure, path: Path, *, outside: Iterable[Axes] = (), finished: bool = False
) -> Path:
    """:func:`finish_figure`, then write ``path`` (PNG, :data:`DPI`) atomically.

    The image goes to a temporary file beside ``path`` and is renamed, so a crash leaves the
    old file or the new one. A figure made by pyplot is closed afterwards.

    Parameters
    ----------
    fig : Figure
    path : Path
        Output file; its suffix names the format (``.png``).
    outside : iterable of Axes
        Passed to :func:`finish_figure`.
    finished : bool
        The figure already went through :func:`finish_figure`; do not style it again.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    if not finished:
        finish_figure(fig, outside=outside)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=DPI, format=path.suffix.lstrip(".") or "png")
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        if fig.canvas.manager is not None:  # made by pyplot: release it
            import matplotlib.pyplot as plt

            plt.close(fig)
    return path


def _is_number(text: str) -> bool:
    """Whether a tick label reads as a number (plain, or a log axis's mathtext power of 10)."""
    if _POWER.match(text):
        return True
    try:
        float(text.replace("\N{MINUS SIGN}", "-").replace(",", ""))
    except ValueError:
        return False
    return True


def _shows_numbers(axis: Any) -> bool:
    """Whether an axis shows numeric tick labels (not category names, not hidden ones)."""
    texts = [t.get_text() for t in axis.get_ticklabels() if t.get_visible() and t.get_text()]
    return any(_is_number(text) for text in texts)


def _axis_problems(ax: Axes, where: str) -> list[str]:
    out = []
    axes = [("x", ax.xaxis), ("y", ax.yaxis)]
    if _is_3d(ax):
        axes.append(("z", ax.zaxis))  # type: ignore[attr-defined]
    for name, axis in axes:
        if not _shows_numbers(axis):
            continue
        label = axis.get_label().get_text()
        if not label:
            out.append(f"{where}: {name} axis has no label")
        elif not _UNIT.search(label):
            out.append(f"{where}: {name} label {label!r} has no unit in [] or ()")
    return out


def figure_problems(fig: Figure) -> list[str]:
    """What a reader of ``fig`` would miss; empty when the figure is fit to publish.

    Checks every visible axes: each axis showing numbers has a label ending in a unit in
    brackets or parentheses (``"distance [m]"``, ``"fraction (-)"``); more than one labelled
    series come with a legend (the axes' own, or one elsewhere in the figure showing the same
    labels); no legend covers data
    (:func:`legend_data_overlap`, 2-D axes only).

    Returns
    -------
    list of str
        One message per problem, naming the axes by index and title.
    """
    fig.draw_without_rendering()
    out: list[str] = []
    explained = {t.get_text() for legend in fig.legends for t in legend.get_texts()}
    explained.update(t for ax in fig.axes for t in legend_entries(ax))
    for i, ax in enumerate(fig.axes):
        if not ax.get_visible() or not ax.axison:
            continue
        where = f"axes {i} ({ax.get_title() or 'untitled'})"
        out.extend(_axis_problems(ax, where))
        _, labels = _labelled(ax)
        if len(labels) > 1 and ax.get_legend() is None and not set(labels) <= explained:
            out.append(f"{where}: {len(labels)} labelled series but no legend")
        if not _is_3d(ax) and ax.get_legend() is not None:
            covered = legend_data_overlap(ax)
            if covered:
                out.append(f"{where}: the legend covers {covered} data points")
    return out


def legend_entries(ax: Axes) -> list[str]:
    """The texts of the legend of ``ax`` (empty without a legend).

    Examples
    --------
    >>> fig, ax = new_figure()
    >>> _ = ax.plot([0, 1], [0, 1], label="a"), ax.plot([0, 1], [1, 0], label="b")
    >>> _ = place_legend(ax)
    >>> legend_entries(ax)
    ['a', 'b']
    """
    legend = ax.get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


def proxy(role: str, *, marker: str = "", ls: str = "-", label: str) -> Artist:
    """A legend entry for artists that carry no label themselves (e.g. many drone paths).

    Examples
    --------
    >>> proxy("marker", marker="o", ls="none", label="start").get_label()
    'start'
    """
    if ls == "fill":
        return Patch(color=colour(role), alpha=0.3, label=label)
    return Line2D([], [], color=colour(role), marker=marker, ls=ls, label=label)
