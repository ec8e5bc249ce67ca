"""The callback-rate study of the authors' code: its cells, its table, its output file."""

from __future__ import annotations

import json

import pytest

from analysis.studies.authors_clock import (
    ablation_cells,
    cause_cells,
    cell_config,
    rate_cells,
    run_cell,
    table,
)
from analysis.studies.study import Case
from ephemeral import presets


def test_each_rate_turns_the_callback_counts_into_seconds() -> None:
    cells = rate_cells([250.0, 1000.0], [5, 9], [1, 2])
    assert [c.label for c in cells] == [
        "authors-code n=5 250 Hz", "authors-code n=5 1000 Hz",
        "authors-code n=9 250 Hz", "authors-code n=9 1000 Hz",
    ]  # fmt: skip
    est = cell_config(cells[1], 10.0).estimator_params()
    assert est.t_thr == pytest.approx(presets.AUTHORS_WINDOW_CALLBACKS / 1000.0)
    assert est.max_age == pytest.approx(presets.AUTHORS_AGE_CALLBACKS / 1000.0)


def test_pink_per_reading_keeps_the_windows_and_drops_the_callback_clock() -> None:
    cells = {c.label: c for c in ablation_cells([500.0], [5], [1])}
    pink = cell_config(cells["pink-per-reading n=5 500 Hz"], 10.0)
    full = cell_config(rate_cells([500.0], [5], [1])[0], 10.0)
    assert pink.authors.callback_hz is None and full.authors.callback_hz == 500.0
    assert pink.estimator_params().t_thr == pytest.approx(full.estimator_params().t_thr)
    assert pink.range_params().pink_step_hz != full.range_params().pink_step_hz
    assert "authors-seconds n=5" in cells


def _row(seed: int, radius_ok: float, *, contact: int = 0, crash: int = 0) -> dict[str, float]:
    return {"seed": seed, "radius_ok_fraction": radius_ok, "min_distance": 0.3,
            "dist_ok_fraction": 1.0, "explore_fraction": 0.1, "centroid_target_error": 0.2,
            "longest_violation": 0.5, "n_crashed": crash, "n_contacts": contact}  # fmt: skip


def test_the_table_counts_a_crashed_or_contacted_run_as_failed() -> None:
    runs = [_row(1, 1.0), _row(2, 0.98, contact=2), _row(3, 0.99, crash=1)]
    line = table([{"label": "x", "t_thr": 2.0, "runs": runs}]).splitlines()[2]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[2] == "0.990 (0.980, 2)"  # the run's own radius_ok, median and worst
    assert cells[3] == "0.000"  # two of three runs failed: their median is 0
    assert cells[-1] == "1 / 1"


def test_a_cell_flies_every_seed_with_its_figures() -> None:
    over = {"timing.hover_time": 0.5, "metrics.settle_window": 1.0}
    params = {"scenario": "authors-code", "n_drones": 3, "callback_hz": 250.0, "overrides": over}
    row = run_cell(Case("tiny", params, (1, 2)), 2.0)
    assert [r["seed"] for r in row["runs"]] == [1, 2]
    assert json.loads(json.dumps(row["runs"])) == row["runs"]  # JSON values only
    assert {"n_crashed", "n_contacts", "radius_ok_fraction"} <= set(row["runs"][0])
    assert row["overrides"] == over and row["t_thr"] == pytest.approx(
        presets.AUTHORS_WINDOW_CALLBACKS / 250.0)


def test_each_cause_changes_one_point_of_the_authors_code() -> None:
    cells = {c.label: cell_config(c, 10.0) for c in cause_cells([250.0], [5], [1])}
    full = cell_config(rate_cells([250.0], [5], [1])[0], 10.0)
    ramp, action = cells["ramp-floor n=5 250 Hz"], cells["position-action n=5 250 Hz"]
    assert full.cost.separation_floor == "flat" and ramp.cost.separation_floor == "ramp"
    assert full.search.action == "velocity" and action.search.action == "position"
    assert ramp.search == full.search and action.cost == full.cost
