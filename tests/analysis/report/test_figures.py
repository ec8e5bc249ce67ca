"""Every figure kind, rendered on a small run, read back as matplotlib objects.

Checked independently of :func:`analysis.report.style.figure_problems` (which is itself
checked at the end): each axis that shows numbers has a label ending in a unit in brackets or
parentheses, more than one labelled series come with a legend, and no legend box contains a
vertex of the plotted lines unless it lies outside the axes.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import FlockRun
from analysis.report import style
from analysis.report.plots import (
    compactness_vs_f_figure,
    metrics_figure,
    nice_length,
    save_run_figures,
    top_view_figure,
    trajectories_3d_figure,
)
from analysis.studies.curves import METRICS, closed_loop_figure
from analysis.studies.mitigations.report import mitigations_figure

UNIT = re.compile(r"(\[[^\[\]]+\]|\((?:[^()]|\([^()]*\))+\))\s*$")


@pytest.fixture(scope="module")
def run() -> FlockRun:
    cfg = apply_overrides(
        load_scenario("aerial-a"),
        {"flock.n_drones": 3, "timing.duration": 3.0, "timing.hover_time": 0.5},
    )
    return simulate(cfg, seeds=[1])


def _groups() -> list[dict[str, Any]]:
    """Aggregated mitigation rows for two variants, two flock sizes, two noises."""
    out = []
    for i, variant in enumerate(("literal", "default")):
        for n in (5, 9):
            for noise in ("noiseless", "white-0.1"):
                ok = 0.9 + 0.05 * i
                out.append({
                    "variant": variant, "n_drones": n, "noise": noise, "dist_thr": 0.28,
                    "dist_ok": {"median": ok, "min": ok - 0.1, "max": 1.0},
                    "radius_ok": {"median": 0.5 + 0.2 * i, "min": 0.2, "max": 0.9},
                    "min_distance": 0.2 + 0.1 * i, "min_distance_median": 0.5 + 0.1 * i,
                })  # fmt: skip
    return out


def _curve_rows() -> list[dict[str, Any]]:
    rows = []
    for n in (5, 9):
        for sigma in (0.0, 0.1, 0.2):
            row: dict[str, Any] = {"n_drones": n, "noise": "white", "sigma": sigma,
                                   "n_seeds": 2}
            for k, (name, _) in enumerate(METRICS):
                med = 0.9 - sigma - 0.05 * k
                row.update({f"{name}_median": med, f"{name}_p10": med - 0.05,
                            f"{name}_p90": med + 0.05})  # fmt: skip
            rows.append(row)
    return rows


def _claims_rows() -> list[dict[str, Any]]:
    """Claims rows of each panel of the compactness figure, with a logistic radius_ok in F."""
    out = []
    for i, (case, odo) in enumerate((("aerial-a", "truth"), ("aerial-a-white", "truth"),
                                     ("literal", "truth"), ("aerial-a-flow", "flowdeck"))):
        by_f = {f"{f:g}": {"median": float(1 / (1 + np.exp(-(f - 17 - 2 * i))))}
                for f in range(15, 31)}
        out.append({"case": case, "n_drones": 5, "odometry": odo, "radius_ok_by_F": by_f})
    return out  # fmt: skip


BUILDERS: dict[str, Callable[[FlockRun], Figure]] = {
    "compactness-vs-F": lambda run: compactness_vs_f_figure(_claims_rows()),
    "metrics": lambda run: metrics_figure(run, 0),
    "top": lambda run: top_view_figure(run, 0),
    "3d": lambda run: trajectories_3d_figure(run, 0),
    "mitigations": lambda run: mitigations_figure(_groups()),
    "closed-loop": lambda run: closed_loop_figure(
        _curve_rows(), series=("n_drones", "noise"), title="curve"
    ),
}


def _axes_list(ax: Axes) -> list[tuple[str, Any]]:
    axes = [("x", ax.xaxis), ("y", ax.yaxis)]
    if ax.name == "3d":
        axes.append(("z", ax.zaxis))  # type: ignore[attr-defined]
    return axes


def _numeric_ticks(axis: Any) -> bool:
    for tick in axis.get_ticklabels():
        text = tick.get_text().replace("\N{MINUS SIGN}", "-")
        if tick.get_visible() and re.fullmatch(r"-?\d+(\.\d*)?", text):
            return True
    return False


def _line_vertices(ax: Axes) -> np.ndarray:
    pts = [line.get_transform().transform(line.get_xydata()) for line in ax.get_lines()]
    return np.vstack([p for p in pts if len(p)]) if pts else np.empty((0, 2))


@pytest.fixture(params=sorted(BUILDERS))
def figure(request: pytest.FixtureRequest, run: FlockRun) -> Figure:
    fig = BUILDERS[request.param](run)
    fig.draw_without_rendering()
    return fig


def test_every_numeric_axis_is_labelled_with_a_unit(figure: Figure) -> None:
    checked = 0
    for ax in figure.axes:
        for name, axis in _axes_list(ax):
            if _numeric_ticks(axis):
                label = axis.get_label().get_text()
                assert UNIT.search(label), f"{name} label {label!r} has no unit"
                checked += 1
    assert checked >= 2


def test_several_series_come_with_a_legend(figure: Figure) -> None:
    with_legend = 0
    for ax in figure.axes:
        _, labels = ax.get_legend_handles_labels()
        if len(labels) > 1:
            assert ax.get_legend() is not None
        legend = ax.get_legend()
        if legend is not None:
            with_legend += 1
            assert all(t.get_text() for t in legend.get_texts())
    assert with_legend >= 1


def test_no_legend_covers_a_plotted_vertex(figure: Figure) -> None:
    for ax in figure.axes:
        legend = ax.get_legend()
        if legend is None or ax.name == "3d":
            continue
        box = legend.get_window_extent()
        if not box.overlaps(ax.get_window_extent()):
            continue  # outside the axes
        pts = _line_vertices(ax)
        inside = (
            (pts[:, 0] > box.x0) & (pts[:, 0] < box.x1) & (pts[:, 1] > box.y0)
            & (pts[:, 1] < box.y1)
        )
        assert not inside.any(), f"legend of {ax.get_title()!r} covers {inside.sum()} vertices"


@pytest.mark.slow
def test_the_style_module_finds_nothing_to_fix(figure: Figure) -> None:
    assert style.figure_problems(figure) == []


def test_top_view_legend_explains_the_markers(run: FlockRun) -> None:
    fig = top_view_figure(run, 0)
    texts = style.legend_entries(fig.axes[0])
    assert any(t.startswith("start") for t in texts)
    assert any(t.startswith("end") for t in texts)
    assert any(t.startswith("target") for t in texts)
    assert fig.axes[0].get_aspect() == 1.0  # equal scale on x and y


def test_3d_view_has_equal_scales_and_a_scale_bar(run: FlockRun) -> None:
    fig = trajectories_3d_figure(run, 0)
    ax = fig.axes[0]
    zlim = ax.get_zlim()  # type: ignore[attr-defined]
    spans = [np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(zlim)]
    np.testing.assert_allclose(spans, spans[0], rtol=1e-9)
    aspect = ax.get_box_aspect()  # type: ignore[attr-defined]
    np.testing.assert_allclose(aspect, aspect[0])  # a cube: the same length on screen
    bars = [t for t in style.legend_entries(ax) if t.startswith("scale bar")]
    assert bars == [f"scale bar: {nice_length(spans[0]):g} m"]
    assert any(t.get_text().endswith(" m") for t in ax.texts)
    texts = style.legend_entries(ax)
    assert any(t.startswith("start") for t in texts) and any(t.startswith("end") for t in texts)


def test_metrics_figure_shows_both_thresholds(run: FlockRun) -> None:
    fig = metrics_figure(run, 0)
    entries = [e for ax in fig.axes for e in style.legend_entries(ax)]
    assert f"dist_thr = {run.dist_thr:.2f} m" in entries
    assert f"radius_thr = {run.radius_thr:.2f} m" in entries


@pytest.mark.slow
def test_run_figures_are_written_without_leftovers(run: FlockRun, tmp_path: Path) -> None:
    paths = save_run_figures(run, 0, tmp_path, "tiny")
    assert [p.name for p in paths] == ["tiny_metrics.png", "tiny_top.png", "tiny_3d.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths)


def test_figure_problems_names_each_fault() -> None:
    fig, ax = style.new_figure()
    x = np.linspace(0.0, 1.0, 50)
    ax.plot(x, x, label="a")
    ax.plot(x, 1 - x, label="b")
    ax.set_xlabel("time")
    ax.set_ylabel("distance [m]")
    problems = style.figure_problems(fig)
    assert any("x label 'time' has no unit" in p for p in problems)
    assert any("2 labelled series but no legend" in p for p in problems)
    ax.set_xlabel("time [s]")
    ax.legend(loc="center")  # on the crossing of the two lines
    problems = style.figure_problems(fig)
    assert len(problems) == 1 and "legend covers" in problems[0]


def test_legend_goes_to_a_free_corner_else_outside() -> None:
    fig, ax = style.new_figure()
    x = np.linspace(0.0, 1.0, 100)
    ax.plot(x, 0.1 + 0.0 * x, label="low")
    ax.plot(x, 0.2 + 0.0 * x, label="lower")
    ax.set_ylim(0.0, 1.0)
    legend = style.place_legend(ax)
    assert legend is not None and style.legend_data_overlap(ax) == 0
    assert legend.get_window_extent().y0 > ax.get_window_extent().y0 + 0.5 * ax.bbox.height
    fig, ax = style.new_figure()
    grid = np.linspace(0.0, 1.0, 40)
    for k, y in enumerate(grid):  # lines everywhere: no corner is free
        ax.plot(grid, np.full_like(grid, y), color="k", label=f"l{k}" if k < 3 else None)
    legend = style.place_legend(ax)
    assert legend is not None
    fig.draw_without_rendering()
    assert legend.get_window_extent().x0 >= ax.get_window_extent().x1


@pytest.mark.parametrize(("span", "expected"), [(4.0, 1.0), (10.0, 2.0), (0.3, 0.05), (25, 5.0)])
def test_nice_length_is_round_and_at_most_a_quarter(span: float, expected: float) -> None:
    length = nice_length(span)
    assert length == expected and length <= span / 4.0
    mantissa = length / 10.0 ** np.floor(np.log10(length))
    assert round(mantissa, 9) in (1.0, 2.0, 5.0)


def test_unknown_style_names_are_rejected() -> None:
    with pytest.raises(ValueError, match="unknown figure size 'huge'"):
        style.new_figure("huge")
    with pytest.raises(KeyError, match="unknown colour role 'nope'"):
        style.colour("nope")


def test_restyling_keeps_each_legend_entry_with_its_own_line() -> None:
    """Labels may repeat (one per colour); the restyled legend must not mix up the lines."""
    fig, ax = style.new_figure()
    x = np.linspace(0.0, 1.0, 20)
    colours = ["#112233", "#445566", "#778899"]
    for k, c in enumerate(colours):
        ax.plot(x, x + k, color=c, label=f"measured {k}")
        ax.plot(x, x + k + 0.2, color=c, ls="--", label="analytic")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend()
    style.finish_figure(fig)
    legend = ax.get_legend()
    assert legend is not None
    got = [(t.get_text(), h.get_color()) for t, h in zip(legend.get_texts(),
                                                       legend.legend_handles, strict=True)]
    assert got == [(label, c) for c in colours
                   for label in (f"measured {colours.index(c)}", "analytic")]  # fmt: skip


def test_panels_with_the_same_series_share_one_legend() -> None:
    fig, axes = style.new_figure("wide", 1, 3)
    x = np.linspace(0.0, 1.0, 10)
    for ax in axes:
        for k in range(3):
            ax.plot(x, x * k, label=f"predictor {k}")
        ax.set_xlabel("sigma [m]")
        ax.set_ylabel("error [m]")
    axes[-1].legend()
    style.finish_figure(fig)
    assert [ax.get_legend() is not None for ax in axes] == [False, False, True]
    assert style.figure_problems(fig) == []


def test_each_drone_start_and_end_are_drawn_in_its_path_colour(run: FlockRun) -> None:
    from matplotlib.colors import to_rgba

    fig = top_view_figure(run, 0)
    ax = fig.axes[0]
    paths = [to_rgba(ln.get_color()) for ln in ax.get_lines()[: run.n_drones]]
    assert len(set(paths)) == run.n_drones  # one colour per drone
    starts, ends = ax.collections[:2]
    np.testing.assert_allclose(starts.get_edgecolors(), paths)
    np.testing.assert_allclose(ends.get_facecolors(), paths)
    np.testing.assert_allclose(starts.get_offsets(), run.positions[0][0, :, :2])
    np.testing.assert_allclose(ends.get_offsets(), run.positions[0][-1, :, :2])


def test_the_3d_target_star_is_drawn_on_top(run: FlockRun) -> None:
    fig = trajectories_3d_figure(run, 0)
    ax = fig.axes[0]
    assert ax.computed_zorder is False  # type: ignore[attr-defined]
    star = [c for c in ax.collections if c.get_label() == "target (final)"]
    others = [a.get_zorder() for a in [*ax.collections, *ax.get_lines()] if a not in star]
    assert len(star) == 1 and star[0].get_zorder() > max(others)
