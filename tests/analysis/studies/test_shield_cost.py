"""The shield in closed-loop flight: its assumptions hold in the runs, and the study pairs seeds.

Assumptions of :mod:`ephemeral.agent.shield` checked on the nonlinear closed loop (capped
variant of :data:`analysis.studies.shield_cost.VARIANTS`, noiseless AERIAL-A scene, 9 drones):
A1 (reading error within ``range_error`` = 0: the scene's range model has no noise, bias,
outliers or dropouts), A2 (speed within ``speed_limit`` and path after a non-zero set-point
within ``stop_length``), A3 (at rest at the switch-on, pairs apart by at least dist_thr) and the
conclusion (no sample below dist_thr, no contact).
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import contact_summary
from analysis.studies.shield_cost import VARIANTS, longest_stop_path, shield_cost, summarise

SEEDS = [0, 1, 2]


@pytest.fixture(scope="module")
def shielded():  # type: ignore[no-untyped-def]
    over = {"flock.n_drones": 9, "timing.duration": 30.0, "shield.range_error": 0.0,
            **VARIANTS["capped"]}  # fmt: skip
    cfg = apply_overrides(load_scenario("aerial-a"), over)
    return cfg, simulate(cfg, seeds=SEEDS)


def test_assumed_bounds_hold_in_flight(shielded) -> None:  # type: ignore[no-untyped-def]
    cfg, run = shielded
    shield = cfg.agent_policy().shield
    assert shield is not None
    rng = cfg.range
    # A1: exact readings, so an error bound of 0 m holds
    assert (rng.sigma, rng.bias, rng.scale_bias, rng.outlier_prob, rng.dropout_prob) == (
        0.0, 0.0, 0.0, 0.0, 0.0,
    )  # fmt: skip
    after = run.times >= 0.0
    speed = np.linalg.norm(run.velocities[:, after], axis=-1)
    assert speed.max() <= shield.speed_limit  # A2, speed
    for r in range(len(SEEDS)):
        assert longest_stop_path(run, r) <= shield.stop_length  # A2, path
    at_switch = int(np.flatnonzero(after)[0])
    assert np.linalg.norm(run.velocities[:, at_switch], axis=-1).max() < 1e-6  # A3, rest
    assert run.min_distance[:, at_switch].min() >= shield.dist_thr  # A3, apart


def test_no_pair_closer_than_dist_thr(shielded) -> None:  # type: ignore[no-untyped-def]
    cfg, run = shielded
    after = run.times >= 0.0
    assert run.min_distance[:, after].min() >= cfg.agent_policy().shield.dist_thr
    for r in range(len(SEEDS)):
        c = contact_summary(run.times, run.positions[r], cfg.vehicle.r_drone,
                            run.min_distance[r])  # fmt: skip
        assert c["n_contacts"] == 0


def test_longest_stop_path_counts_the_path_after_a_move(shielded) -> None:  # type: ignore[no-untyped-def]
    """An independent count, drone by drone: path summed from each move to the next."""
    _, run = shielded
    after = run.times >= 0.0
    worst = 0.0
    for i in range(run.positions.shape[2]):
        pos = run.positions[1][after][:, i]
        moving = np.any(run.setpoints[1][after][:, i] != 0.0, axis=-1)
        path, started = 0.0, False
        for t in range(len(pos) - 1):
            if moving[t]:
                path, started = 0.0, True
            path += float(np.linalg.norm(pos[t + 1] - pos[t]))
            if started:
                worst = max(worst, path)
    assert worst > 0.0
    assert longest_stop_path(run, 1) == pytest.approx(worst, rel=1e-9)


def test_study_pairs_the_seeds_and_reports_differences() -> None:
    variants = {"off": VARIANTS["off"], "capped": VARIANTS["capped"]}
    rows = shield_cost("aerial-a", [3, 4], n_drones=5, duration=20.0, variants=variants)
    assert [r["seed"] for r in rows["off"]] == [r["seed"] for r in rows["capped"]] == [3, 4]
    s = summarise(rows)
    assert "paired_diff_ci95" in s["capped"]["min_distance"]
    assert "paired_diff_ci95" not in s["off"]["min_distance"]
    lo, hi = s["capped"]["max_speed"]["ci95"]
    assert lo <= s["capped"]["max_speed"]["mean"] <= hi
