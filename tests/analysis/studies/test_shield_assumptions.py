"""The shield-assumptions study: its cells sum its per-seed monitors, its counts are those of
a flight checked reading by reading, and its shares are the monitors'."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.studies.parts import PartPlan
from analysis.studies.shield_assumptions import NOISES, SCENES, STUDY
from analysis.studies.study import run_study

#: the short flights end before the settle window: their radius_ok is null, as it should be
pytestmark = pytest.mark.filterwarnings("ignore::analysis.engine.results.ShortRunWarning")


def test_the_full_plan_flies_every_scene_and_noise_on_ten_seeds() -> None:
    cases = STUDY.part_cases(PartPlan("noise"))
    seeds: dict[str, set[int]] = {c.label.rsplit("/", 1)[0]: set() for c in cases}
    for c in cases:
        seeds[c.label.rsplit("/", 1)[0]].update(c.seeds)
    assert len(seeds) == len(SCENES) * len(NOISES)
    assert all(s == set(range(10)) for s in seeds.values())
    quick = STUDY.part_cases(PartPlan("noise", quick=True))
    assert {c.params["n_drones"] for c in quick} == {9}
    assert all(c.seeds == (0, 1) for c in quick)


def test_the_count_cell_counts_what_a_reading_by_reading_check_counts(tmp_path: Path) -> None:
    plan = PartPlan("count", seeds=(1,), duration=3.0, command="test")
    run_study(STUDY, tmp_path, plan, executor="serial", progress=False)
    doc = json.loads((tmp_path / "shield_assumptions_count.json").read_text())
    (cell,) = doc["cells"]
    assert cell["range_error"] == pytest.approx(0.6)
    # independent count: a plain loop over the readings of the same flight
    cfg = apply_overrides(load_scenario("aerial-a"), {"flock.n_drones": 9, "range.sigma": 0.2,
                                                      "range.noise": "white",
                                                      "timing.duration": 3.0})  # fmt: skip
    long_, short, present = 0, 0, 0

    def check(ctx, ls, reading, decision) -> None:  # type: ignore[no-untyped-def]
        nonlocal long_, short, present
        pos = ls.quad.pos[0]
        for i in range(9):
            others = [j for j in range(9) if j != i]
            for c, j in enumerate(others):
                meas = reading.ranges[i, c]
                if np.isfinite(meas):
                    present += 1
                    e = meas - float(np.linalg.norm(pos[j] - pos[i]))
                    long_ += e > 0.6
                    short += e < -0.6

    simulate(cfg, seeds=[1], observer=check)
    assert cell["n_readings"] == present
    assert (cell["n_too_long"], cell["n_too_short"]) == (long_, short)
    assert cell["n_beyond"] == long_ + short
    (row,) = cell["rows"]
    assert cell["ticks_held_min"] == row["a1_readings"]["ticks_held"]
    assert 0.3 < cell["stop_fraction_median"] <= 1.0  # 0.6 m of error, 1.5 m apart
    md = (tmp_path / "shield_assumptions_count.md").read_text()
    assert f"| {present:,} |" in md


def test_white_counts_do_not_depend_on_sigma_at_three_sigma(tmp_path: Path) -> None:
    # the noise draws are shared between variants (analysis.engine.streams) and the bound is
    # 3 sigma, so the standardised errors and with them the counts beyond it are the same
    plan = PartPlan("noise", quick=True, seeds=(0,), duration=2.0,
                    only=("aerial-a/white0.1/", "aerial-a/white0.3/"))  # fmt: skip
    run_study(STUDY, tmp_path, plan, executor="serial", progress=False)
    cells = json.loads((tmp_path / "shield_assumptions.json").read_text())["cells"]
    assert [c["noise"] for c in cells] == ["white0.1", "white0.3"]
    assert cells[0]["n_too_long"] == cells[1]["n_too_long"]
    assert cells[0]["n_too_short"] == cells[1]["n_too_short"]
    assert cells[0]["predicted_beyond"] == pytest.approx(cells[1]["predicted_beyond"])
