"""Stop-paths study: its linear stop paths are the control-design module's, computed another
way, and its nonlinear rows order the stops as the physics does."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from analysis.studies.parts import PartPlan
from analysis.studies.stop_paths import STUDY, per_step
from analysis.studies.study import run_study
from dynamics.control_design import stop_path_per_step

#: A whole number of ticks (172 x 29 steps of 2 ms), so both codes integrate the same span.
HORIZON = 172 * 29 * 0.002


def test_plain_and_reset_stops_are_the_per_step_paths_of_control_design() -> None:
    for axis in ("x", "z"):
        for reset in (False, True):
            mine = per_step(axis, False, reset, 15, HORIZON)
            lib = stop_path_per_step(axis=axis, horizon=HORIZON, reset_integrator=reset)[:15]
            np.testing.assert_allclose(mine, lib, rtol=1e-12, atol=1e-15)


def test_the_variants_file_ranks_the_reset_below_the_plain_stop(tmp_path: Path) -> None:
    plan = PartPlan("variants", quick=True, duration=HORIZON, only=("plain", "reset"))
    run_study(STUDY, tmp_path, plan, executor="serial", progress=False)
    rows = {r["variant"]: r["per_axis"] for r in
            json.loads((tmp_path / "stop_variants.json").read_text())["rows"]}  # fmt: skip
    n_d = STUDY.part_cases(plan)[0].params["n_d"]
    for name, row in rows.items():  # the sums against control_design's per-step paths
        x = stop_path_per_step(axis="x", horizon=HORIZON, reset_integrator=name == "reset")[:n_d]
        z = stop_path_per_step(axis="z", horizon=HORIZON)[:n_d]
        for key, p in (("x", x), ("z", z), ("xz_z_kept", np.hypot(x, z))):
            assert row[key]["sum"] == pytest.approx(p.sum(), rel=1e-12)
            assert row[key]["beyond_d10"] == pytest.approx(p[10:].sum(), rel=1e-12)
            assert row[key]["p0"] == pytest.approx(p[0], rel=1e-12)
    # the reset cuts the velocity integrator's slow tail (papers/formal_notes.md 5.1; over
    # 10 s the tail has not grown to the 120 s figures, so only the order is asserted here)
    for key in ("sum", "beyond_d10"):
        assert rows["reset"]["x"][key] < rows["plain"]["x"][key]
    assert rows["reset"]["z"] == rows["plain"]["z"]  # z keeps its integrator


def test_a_go_tick_before_the_brake_lengthens_the_stop(tmp_path: Path) -> None:
    plan = PartPlan("brake", quick=True, duration=3.0, only=("speed0.4", "speed0.8"))
    run_study(STUDY, tmp_path, plan, executor="serial", progress=False)
    rows = json.loads((tmp_path / "stop_brake.json").read_text())["rows"]
    slow, fast = rows
    for r in rows:
        assert r["go_brake_steady"] > r["brake_steady"] > 0.0
    for key in ("brake_steady", "brake_level", "hold_steady", "hold_level"):
        assert fast[key] > slow[key]
