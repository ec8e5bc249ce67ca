"""The reproduction report's claims: verdicts per run, and the table over seeds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from configs import sim_config

from analysis.engine.claims import case_summary, run_rows
from analysis.engine.results import FlockRun
from analysis.report.paper import _claims_table, _f_sensitivity, _run_holds, _verdict
from analysis.report.plots import compactness_vs_f_figure, plot_compactness_vs_f
from ephemeral.metrics import flock_radius, min_distance, radius_threshold


def _row(**kw: object) -> dict[str, object]:
    base: dict[str, object] = {
        "scenario": "aerial-a", "n_drones": 5, "seed": 1, "dist_ok_fraction": 1.0,
        "min_distance": 0.5, "longest_violation": 0.0, "radius_ok_fraction": 1.0,
        "max_radius_settled": 1.0, "radius_thr": 2.0, "centroid_target_error": 0.1,
        "n_crashed": 0, "n_contacts": 0,
    }  # fmt: skip
    base.update(kw)
    return base


def test_a_crash_fails_every_claim_and_a_contact_the_brief_one() -> None:
    assert all(_run_holds(_row(), what) for what in ("compact", "brief", "target"))
    crashed = _row(seed=2, n_crashed=1)
    assert not any(_run_holds(crashed, what) for what in ("compact", "brief", "target"))
    touched = _row(seed=2, n_contacts=1)
    assert not _run_holds(touched, "brief") and _run_holds(touched, "compact")
    groups = {("aerial-a", 5): [_row(), crashed, _row(seed=3)]}
    assert _verdict(groups, "aerial-a", (5, 9), "target") == "5: fails (2/3)"
    assert _verdict(groups, "other", (5,), "target") == "not run"


def _claims_rep() -> dict[str, object]:
    """Three still 3-drone runs, the second with a drone under the floor from t = 2.5 s."""
    cfg = sim_config({"metrics.settle_window": 1.0})
    times = np.linspace(-0.5, 4.0, 46)
    base = np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]])
    pos = np.broadcast_to(base, (3, times.size, 3, 3)).copy()
    pos[1, 30:, 2, 2] = -0.01
    run = FlockRun(
        times=times, positions=pos, velocities=np.zeros_like(pos), setpoints=np.zeros_like(pos),
        explored=np.zeros((3, times.size, 3), bool), ready=np.ones((3, times.size, 3), bool),
        min_distance=min_distance(pos), radius=flock_radius(pos),
        centroid_error=np.zeros((3, times.size)), targets=np.zeros((times.size, 3)),
        seeds=[1, 2, 3], config={}, dist_thr=0.28,
        radius_thr=radius_threshold(0.07, 3, 20.0, form="cube-root"),
    )  # fmt: skip
    claims = {**case_summary(run_rows(run, cfg, "still"), np.random.default_rng(0)),
              "runs": run_rows(run, cfg, "still")}  # fmt: skip
    return {"runs": [{"scenario": "still", "n_drones": 3, "longest_violation": 0.0}],
            "claims": [claims]}  # fmt: skip


def test_the_claims_table_counts_a_crashed_run_as_zero_and_names_its_seed() -> None:
    rep = _claims_rep()
    line = _claims_table(rep)[2]  # type: ignore[arg-type]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[:5] == ["still", "3", "truth", "3", "1 / 0"]
    assert cells[6] == "0.000 (2)"  # dist_ok worst: the crashed run, seed 2
    assert cells[9] == "1.000"  # median radius_ok: two of three runs still compact
    assert cells[10].startswith("0.667 ")  # mean with the crashed run as 0
    assert cells[-1] == "no (crash in 1)"
    rows = _f_sensitivity(rep)  # type: ignore[arg-type]
    assert rows[0].startswith("| case | drones | 15 | 16 ") and len(rows) == 3


def test_compactness_figure_splits_the_rows_and_rejects_none(tmp_path: Path) -> None:
    rep = _claims_rep()
    fig = compactness_vs_f_figure(rep["claims"])  # type: ignore[arg-type]
    panels = [ax for ax in fig.axes if ax.get_title()]
    # one group has rows: one panel, the row's line and the F = 20 marker; the compact
    # region is a shaded band, not a line that could be read as data
    assert [len(ax.get_lines()) for ax in panels] == [1 + 1]
    assert len(panels[0].patches) == 1
    assert "over 3 seeds" in panels[0].get_ylabel()
    assert "radius_ok" not in panels[0].get_ylabel()
    # four groups: four panels; within a panel one colour per scenario, one style per size
    base = rep["claims"][0]  # type: ignore[index]
    rows = [{**base, "case": case, "n_drones": n, "odometry": odo}
            for case, n, odo in [("a", 5, "truth"), ("a", 9, "truth"), ("b", 5, "truth"),
                                 ("literal", 5, "truth"), ("c", 9, "imu"),
                                 ("big", 200, "truth")]]
    fig = compactness_vs_f_figure(rows)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 4
    first = [ln for ln in panels[0].get_lines() if ln.get_marker() == "o"]
    assert [ln.get_color() for ln in first][:2] == [first[0].get_color()] * 2  # a, a
    assert first[2].get_color() != first[0].get_color()  # b
    assert first[0].get_linestyle() != first[1].get_linestyle()  # 5 and 9 drones
    path = plot_compactness_vs_f(rep["claims"], tmp_path / "c.png")  # type: ignore[arg-type]
    assert path.stat().st_size > 0 and list(tmp_path.iterdir()) == [path]
    with pytest.raises(ValueError, match="at least one claims row"):
        compactness_vs_f_figure([])
