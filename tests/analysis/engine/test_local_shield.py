"""The shield in the closed loop on the ids of the sensing layer (ephemeral.shield.links)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from configs import sim_config

from analysis.engine import loop, stages
from analysis.engine.loop import simulate
from analysis.engine.results import FlockRun, run_summary


def _without_ids(monkeypatch: pytest.MonkeyPatch) -> None:
    """The loop's readings without the drone on each channel (the seed layout's order)."""
    real = stages.sense

    def sense(ctx: stages.LoopContext, ls: stages.LoopState, t: float) -> Any:
        reading, ls = real(ctx, ls, t)
        return dataclasses.replace(reading, links=None), ls

    monkeypatch.setattr(loop, "sense", sense)


def _summaries(run: FlockRun) -> list[dict[str, Any]]:
    return [run_summary(run, r, settle_window=2.0) for r in range(len(run.seeds))]


def test_a_15_drone_flight_is_the_same_with_and_without_ids(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """aerial-a with 15 drones, 0.05 m white range noise and the default shield, 6 s, two
    seeds: the flight with the ids of the seed's layout (the default) and without them have
    the same positions, set-points and summaries, to the bit; the shield stopped agents."""
    cfg = sim_config({"flock.n_drones": 15, "timing.duration": 6.0, "range.sigma": 0.05},
                     "aerial-a")  # fmt: skip
    with_ids = simulate(cfg, seeds=[3, 4])
    _without_ids(monkeypatch)
    without = simulate(cfg, seeds=[3, 4])
    assert with_ids.positions.tobytes() == without.positions.tobytes()
    assert with_ids.setpoints.tobytes() == without.setpoints.tobytes()
    assert _summaries(with_ids) == _summaries(without)
    assert 0 < int(with_ids.shield_stops.sum())


def test_a_local_flock_flies_with_the_shield_and_keeps_apart() -> None:
    """30 drones hearing their 5 nearest within 4 m (a channel's drone changes), the
    default shield with give-way on the ids, 6 s, two seeds: no contact and no pair below
    dist_thr, the shield stops some agent-ticks and lets others go, and the same seeds fly
    the same flight."""
    cfg = sim_config({"flock.n_drones": 30, "flock.channels": 5, "range.max_range": 4.0,
                      "flock.neighbourhood": "topological", "flock.k": 3,
                      "timing.duration": 6.0, "range.sigma": 0.0}, "aerial-a")  # fmt: skip
    assert cfg.agent_policy().shield is not None
    run = simulate(cfg, seeds=[1, 2])
    again = simulate(cfg, seeds=[1, 2])
    assert run.positions.tobytes() == again.positions.tobytes()
    for s in _summaries(run):
        assert s["n_contacts"] == 0 and s["min_distance"] >= run.dist_thr
        assert 0.0 < s["shield_stop_fraction"] < 1.0
    moved = np.linalg.norm(run.positions[:, -1] - run.positions[:, 0], axis=-1)
    assert np.median(moved) > 0.1
