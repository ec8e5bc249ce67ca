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


def _knob_trace(name: str, key: str, value: float) -> list[np.ndarray]:
    """What predictor ``name`` built as the study builds it (``key`` set to ``value``) says on a
    fixed scene: predictions and readiness every 8 ticks after 4 s of 30 s at 17 Hz.

    Two agents wander, fast and slow in turns (so that windows time out or not), two
    neighbours drift and the last channel is a fixed target; 0.1 m white range noise."""
    from analysis.engine.config import apply_overrides, load_scenario
    from analysis.engine.predictors import closed_loop_predictor
    from ephemeral.predictors import make_predictor

    cfg = apply_overrides(load_scenario("aerial-a"),
                          {"search.predictor": name, key: value, "range.sigma": 0.1})
    B, K, dt = 2, 3, 1.0 / 17.0
    pred = closed_loop_predictor(cfg, B, K) or make_predictor(
        name, B, K, cfg.estimator_params(), 0.1, params=cfg.predictor)
    rng = np.random.default_rng(7)
    t_all = np.arange(510) * dt
    # a third of the time slow: a window then takes about 4 s to close
    speed = np.where(np.sin(2 * np.pi * t_all / 9.0) > -0.3, 0.3, 0.08)
    heading = np.cumsum(rng.normal(scale=0.5, size=(t_all.size, B, 3)), axis=0)  # wanders
    vel = heading / np.linalg.norm(heading, axis=-1, keepdims=True) * speed[:, None, None]
    jitter = rng.normal(scale=0.01, size=vel.shape)  # m per tick, as the candidate moves
    own = np.cumsum(vel * dt + jitter, axis=0)  # (T, B, 3)
    nb = np.array([[3.0, 1.0, 0.5], [-2.0, 2.5, -0.4], [0.5, -4.0, 0.0]])
    drift = np.array([[0.05, 0.02, 0.0], [-0.03, 0.04, 0.01], [0.0, 0.0, 0.0]])
    U = np.array([[0.3, 0.0, 0.0], [0.0, -0.2, 0.1], [0.1, 0.1, -0.3]])
    out = []
    for i, t in enumerate(t_all):
        rel = nb[None] + drift[None] * t - own[i][:, None, :]
        ranges = np.linalg.norm(rel, axis=-1) + 0.1 * rng.normal(size=(B, K))
        du = own[i] - own[i - 1] if i else np.zeros((B, 3))
        if hasattr(pred, "share_odometry"):
            pred.share_odometry(np.broadcast_to(drift * dt, (B, K, 3)))
        pred.observe(float(t), np.maximum(ranges, 0.0), du)
        if t > 4.0 and i % 8 == 0:
            out += [np.asarray(pred.ready, dtype=float), np.asarray(pred.predict(U))]
    return out


@pytest.mark.parametrize("name", PREDICTORS)
def test_every_tuned_knob_changes_what_its_predictor_predicts(name: str) -> None:
    """A tuning budget spent on a parameter the predictor does not read is no budget: the
    smallest and the largest candidate must give different predictions or readiness on one
    fixed scene (the oracle, the reference, has one candidate and nothing to tune)."""
    key, values = TUNING[name]
    if name == "oracle":
        assert len(set(values)) == 1
        return
    section, fld = key.split(".")
    if section == "predictor":
        from ephemeral.predictors import REGISTRY

        assert fld in REGISTRY[name].reads, f"{name} does not declare {fld}"
    lo = _knob_trace(name, key, min(values))
    hi = _knob_trace(name, key, max(values))
    same = all(np.array_equal(a, b, equal_nan=True) for a, b in zip(lo, hi, strict=True))
    assert not same, f"{name}: {key} in {values} does not change the predictions"
