"""Quick curves: too few x values are drawn as points, and the run prints what it measured."""

from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from analysis.report import openloop_figures
from analysis.studies import curves


def _rows(sigmas: list[float], sizes: tuple[int, ...] = (5, 9)) -> list[dict[str, Any]]:
    rows = []
    for n in sizes:
        for s in sigmas:
            row: dict[str, Any] = {"n_drones": n, "noise": "white", "sigma": s, "n_seeds": 2}
            for k, (name, _) in enumerate(curves.METRICS):
                med = 0.5 + 0.1 * k + s + 0.01 * n
                row |= {f"{name}_median": med, f"{name}_p10": med - 0.05,
                        f"{name}_p90": med + 0.05}
            rows.append(row)
    return rows


def _data_lines(fig: Any) -> list[Any]:
    """Lines with a visible line style through more than one data point."""
    return [line for ax in fig.axes for line in ax.get_lines()
            if line.get_linestyle() not in ("None", "none", "", " ") and len(line.get_xdata()) > 1]


def test_two_noise_levels_are_points_with_a_note() -> None:
    fig = curves.closed_loop_figure(_rows([0.0, 0.2]), series=("n_drones", "noise"), title="T")
    title = fig._suptitle.get_text()
    assert "quick: 2 noise levels, drawn as points" in title
    assert _data_lines(fig) == []
    panel = fig.axes[0]
    assert len(panel.containers) == 2  # one errorbar per series
    lo, hi = panel.get_xlim()
    assert lo < 0.0 and hi > 0.2 and hi - lo < 0.5  # around the levels, not a 0.008 m span
    # the bars are the 10-90 % band: the first series' first bar spans p10..p90
    segments = panel.containers[0].lines[2][0].get_segments()
    assert segments[0][:, 1] == pytest.approx([0.5 + 0.05 - 0.05, 0.5 + 0.05 + 0.05])


def test_points_of_the_same_colour_differ_by_marker() -> None:
    rows = [dict(r, noise=noise) for r in _rows([0.0, 0.2], sizes=(5,))
            for noise in ("white", "pink")]
    fig = curves.closed_loop_figure(rows, series=("n_drones", "noise"), title="T")
    markers = [c.lines[0].get_marker() for c in fig.axes[0].containers]
    assert len(markers) == 2 and markers[0] != markers[1]


def test_one_noise_level_says_one_level() -> None:
    fig = curves.closed_loop_figure(_rows([0.1]), series=("n_drones", "noise"), title="T")
    assert "quick: 1 noise level, drawn as points" in fig._suptitle.get_text()
    lo, hi = fig.axes[0].get_xlim()
    assert hi - lo == pytest.approx(0.1)


def test_enough_noise_levels_stay_lines() -> None:
    sigmas = [0.0, 0.1, 0.2, 0.3]
    fig = curves.closed_loop_figure(_rows(sigmas), series=("n_drones", "noise"), title="T")
    assert "quick" not in fig._suptitle.get_text()
    lines = _data_lines(fig)
    assert len(lines) == 2 * len(curves.METRICS)
    assert all(list(line.get_xdata()) == sigmas for line in lines)


def test_open_loop_curve_with_two_levels_is_points(monkeypatch: pytest.MonkeyPatch,
                                                   tmp_path: Any) -> None:
    seen: list[Any] = []

    def keep(fig: Any, path: Any) -> Any:
        seen.append(fig)
        return path

    monkeypatch.setattr(openloop_figures, "_save", keep)
    rows: list[openloop_figures.Row] = []
    for s in (0.0, 0.1, 0.3):
        rows.append({"sigma_range": s, "s_thr": 0.35, "scene": "static",
                     "estimator": "mp-lsq", "rmse": 0.1 + s, "rmse_ci_low": 0.09 + s,
                     "rmse_ci_high": 0.11 + s, "rmse_zero": 0.2, "crlb_same_readings": 0.01,
                     "crlb_window_readings": 0.01, "crlb_history": 0.005})
    openloop_figures.plot_error_vs_range_noise(rows, tmp_path / "x.png")
    (fig,) = seen
    assert "quick: 2 noise levels, drawn as points" in fig._suptitle.get_text()
    assert _data_lines(fig) == []


def _summary() -> dict[str, Any]:
    def er(s: float, rmse: float, s_thr: float = 0.35, est: str = "mp-lsq") -> dict[str, Any]:
        return {"sigma_range": s, "s_thr": s_thr, "scene": "static", "estimator": est,
                "rmse": rmse}

    openloop = {
        "error_vs_range_noise": {"rows": [er(0.0, 0.09), er(0.3, 0.2), er(0.1, 0.12),
                                          er(0.1, 9.0, est="rls"), er(0.1, 7.0, s_thr=0.5)]},
        "imu_quality": {"rows": [
            {"accel_noise_density": d, "accel_bias": b, "velocity_aiding": a,
             "row_error_rms": 0.07 + d + b + (1 - a)}
            for d in (0.0, 0.01) for b in (0.0, 0.02) for a in (0, 1)]},
        "error_vs_s_thr": {"rows": [{"s_thr": 0.1}, {"s_thr": 0.6}, {"s_thr": 0.3}],
                           "summary": {"rmse_min": 0.0399, "s_measured_min": 0.6}},
        "neighbour_motion": {"rows": [{"speed_ratio": 0.5, "rmse": 0.2},
                                      {"speed_ratio": 0.0, "rmse": 0.05}]},
    }
    noise = [{"sigma": s, "radius_ok_fraction_median": v, "n_seeds": 2}
             for s, v in ((0.0, 1.0), (0.0, 0.8), (0.2, 0.5), (0.2, 0.9))]
    return {"openloop": openloop, "noise": noise, "predictors": [], "shield": noise[:2]}


def test_measured_table_by_hand() -> None:
    lines = curves.measured_table(_summary())
    text = "\n".join(lines)
    assert "sigma (m) = 0, 0.1, 0.3; M/P (lsq) RMSE, static, m: 0.09, 0.12, 0.2" in text
    assert "accel noise density = 0, 0.01; row error RMS (no bias, aided), m: 0.07, 0.08" in text
    assert "s_thr (m) = 0.1, 0.3, 0.6; smallest RMSE 0.0399 m at s_thr 0.6 m" in text
    assert "speed ratio = 0, 0.5; M/P RMSE, m: 0.05, 0.2" in text
    noise = next(line for line in lines if "closed_loop_quality" in line)
    assert "(points)" in noise  # two levels
    assert "median radius_ok over its 2 series: 0.80-1.00, 0.50-0.90 (2 seeds per point)" in noise
    assert not any("closed_loop_predictors" in line for line in lines)  # none measured
    shield = next(line for line in lines if "closed_loop_shield" in line)
    assert "sigma (m) = 0;" in shield and "2 series: 0.80-1.00 (" in shield


def test_describe_prints_the_table_on_stderr(capsys: pytest.CaptureFixture[str],
                                             tmp_path: Any) -> None:
    names = curves.STUDY.describe(True, _summary(), tmp_path)
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.splitlines() == curves.measured_table(_summary())
    assert all(name.startswith(str(tmp_path)) for name in names)
    assert np.all([("\n" not in n) for n in names])
