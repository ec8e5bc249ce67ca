"""The closed-loop predictor study: equal tuning budgets, disjoint seeds, intervals, files."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from analysis.studies.predictor_study import (
    EXPENSIVE,
    MIN_READY,
    PREDICTORS,
    PRIORITY_CELLS,
    SIGMAS,
    TUNING,
    StudyPlan,
    best_candidate,
    bootstrap_mean_ci,
    full_plan,
    grid_cells,
    grid_plan,
    priority_plan,
    run_predictor_study,
    study_point,
)


def test_every_predictor_gets_the_same_tuning_budget() -> None:
    assert set(TUNING) == set(PREDICTORS)
    assert len({len(values) for _, values in TUNING.values()}) == 1


def test_bootstrap_interval_covers_the_mean_about_95_percent_of_the_time() -> None:
    rng = np.random.default_rng(3)
    hits = 0
    for _ in range(300):
        x = rng.normal(2.0, 1.0, size=20)
        lo, hi = bootstrap_mean_ci(x, rng, n_boot=500)
        hits += lo <= 2.0 <= hi
    # percentile bootstrap of 20 values under-covers slightly; binomial spread at 300 is ~1.3 %
    assert 0.88 <= hits / 300 <= 0.99


def test_plan_rejects_overlapping_seeds_and_unknown_predictors() -> None:
    good = {"predictors": ("estimator",), "cells": ((3, "white", 0.0),), "seeds": (1, 2),
            "tuning_seeds": (101,), "duration": 2.0}
    StudyPlan(**good)
    with pytest.raises(ValueError, match="disjoint"):
        StudyPlan(**{**good, "tuning_seeds": (2,)})
    with pytest.raises(ValueError, match="predictors"):
        StudyPlan(**{**good, "predictors": ("kalman",)})
    with pytest.raises(ValueError, match="cell"):
        StudyPlan(**{**good, "cells": ((1, "white", 0.0),)})
    with pytest.raises(ValueError, match="cell"):
        StudyPlan(**{**good, "cells": ((3, "brown", 0.0),)})


def test_a_point_batches_its_seeds_as_if_each_ran_alone() -> None:
    over = {"flock.n_drones": 3, "timing.duration": 2.0, "timing.hover_time": 0.5,
            "range.sigma": 0.05}
    batch = study_point({**over, "n_seeds": 2}, 4)["runs"]
    alone = study_point({**over, "n_seeds": 1}, 5)["runs"]
    assert [r["seed"] for r in batch] == [4, 5]
    assert batch[1]["min_distance"] == alone[0]["min_distance"]
    assert batch[1]["explore_fraction"] == alone[0]["explore_fraction"]


def test_tiny_study_writes_its_files(tmp_path: Path) -> None:
    plan = StudyPlan(
        predictors=("estimator", "oracle"), cells=grid_cells((3,), ("white",), (0.0, 0.1)),
        seeds=(1, 2), tuning_seeds=(101,), duration=3.0,
        tuning_condition={"flock.n_drones": 3, "range.noise": "white", "range.sigma": 0.1},
    )
    summary = run_predictor_study(tmp_path, plan=plan)
    for name in ("closed_loop_predictors.csv", "tuning.csv", "predictors.png", "study.md",
                 "study.json"):
        assert (tmp_path / name).is_file(), name
    rows = list(csv.DictReader((tmp_path / "closed_loop_predictors.csv").open()))
    assert len(rows) == 2 * 2  # predictors x sigmas
    for col in ("radius_ok_fraction_median", "radius_ok_fraction_p10", "radius_ok_fraction_ci_low",
                "dist_ok_fraction_ci_high", "min_distance_mean", "contact_mean", "n_runs"):
        assert col in rows[0]
    assert all(int(r["n_runs"]) == 2 for r in rows)
    tuning = list(csv.DictReader((tmp_path / "tuning.csv").open()))
    assert {r["predictor"] for r in tuning} == {"estimator", "oracle"}
    assert summary["tuned"]["estimator"]["estimator.t_thr"] in TUNING["estimator"][1]
    json.loads((tmp_path / "study.json").read_text(), parse_constant=lambda c: 1 / 0)


def test_full_plan_is_the_whole_grid_and_the_priority_plan_a_part_of_it() -> None:
    full, prio, grid = full_plan(), priority_plan(), grid_plan()
    assert grid.cells == full.cells and grid.only == prio.only
    grid = {(n, k, s) for n in (5, 9, 15) for k in ("white", "pink") for s in SIGMAS}
    assert set(full.cells) == grid and len(full.cells) == len(grid) == 30
    assert full.cells[: len(PRIORITY_CELLS)] == PRIORITY_CELLS  # flown first, then resumed
    assert set(prio.cells) <= set(full.cells) and not full.only
    assert set(prio.only) == set(EXPENSIVE)
    for plan in (full, prio):
        assert plan.predictors == PREDICTORS and len(plan.seeds) >= 10
        assert plan.seeds == full.seeds and plan.tuning_seeds == full.tuning_seeds
    # the 9-drone noise sweeps in both noises and 5 / 15 drones at 0.1 m are in the priority
    for cell in [(9, k, s) for k in ("white", "pink") for s in SIGMAS] + [(5, "white", 0.1),
                                                                          (15, "white", 0.1)]:
        assert cell in prio.cells, cell


def test_plan_restricts_a_predictor_only_to_planned_cells() -> None:
    good = {"predictors": ("estimator", "oracle"), "cells": ((3, "white", 0.0),),
            "seeds": (1, 2), "tuning_seeds": (101,), "duration": 2.0}
    StudyPlan(**good, only={"oracle": ((3, "white", 0.0),)})
    with pytest.raises(ValueError, match="only"):
        StudyPlan(**good, only={"oracle": ((5, "white", 0.0),)})
    with pytest.raises(ValueError, match="only"):
        StudyPlan(**good, only={"ekf": ((3, "white", 0.0),)})


def test_a_point_reports_readiness_and_crashes_per_run() -> None:
    over = {"flock.n_drones": 3, "timing.duration": 2.0, "timing.hover_time": 0.5,
            "n_seeds": 2}
    oracle = study_point({**over, "search.predictor": "oracle"}, 1)["runs"]
    own = study_point({**over, "search.predictor": "estimator"}, 1)["runs"]
    ekf = study_point({**over, "search.predictor": "ekf"}, 1)["runs"]
    assert [r["ready_fraction"] for r in oracle] == [1.0, 1.0]  # told the geometry throughout
    assert [r["ready_fraction"] for r in own] == [None, None]  # no external predictor
    # 2 s is too short for the M/P exploration to start any filter
    assert [r["ready_fraction"] for r in ekf] == [0.0, 0.0]
    for r in oracle + own + ekf:
        assert r["crash"] in (0, 1) and r["crash"] == int(r["n_crashed"] > 0)


def test_tuning_keeps_a_setting_with_which_the_predictor_itself_decides() -> None:
    def cand(value: float, score: float, ready: float, dmin: float = 0.5,
             default: bool = False) -> dict[str, object]:
        return {"value": value, "score": score, "min_distance": dmin, "ready": ready,
                "default": default}

    # a setting never ready (the M/P fallback flies) loses to one that flies, whatever the score
    assert best_candidate([cand(1, 2.0, 0.01), cand(2, 1.2, MIN_READY)]) == 2
    # among settings that fly: score, then minimum distance, then the default
    assert best_candidate([cand(1, 1.9, 0.9), cand(2, 2.0, 0.6)]) == 2
    assert best_candidate([cand(1, 2.0, 0.9, dmin=0.4), cand(2, 2.0, 0.6, dmin=0.6)]) == 2
    assert best_candidate([cand(1, 2.0, 0.9), cand(2, 2.0, 0.9, default=True)]) == 2
    # none flies: the most ready
    assert best_candidate([cand(1, 2.0, 0.1), cand(2, 0.5, 0.3)]) == 2
