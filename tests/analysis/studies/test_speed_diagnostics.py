"""Speed-diagnostics study: the numba grid finds the k-d tree's neighbours, and the explore
share is the run summary's exploring fraction."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import run_summary
from analysis.studies.parts import PartPlan
from analysis.studies.speed_diagnostics import STUDY, grid_neighbours, kdtree_neighbours
from analysis.studies.study import run_study


@pytest.mark.parametrize(("n", "spacing", "seed"), [(50, 1.5, 0), (300, 1.5, 1), (40, 6.0, 2)])
def test_the_grid_finds_the_kdtree_neighbours(n: int, spacing: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    side = spacing * np.sqrt(n)
    pos = np.column_stack([rng.uniform(0, side, (n, 2)), rng.uniform(2.5, 3.5, n)])
    a, b = kdtree_neighbours(pos, 10, 4.0), grid_neighbours(pos, 10, 4.0)
    assert a.shape == b.shape == (n, 10)
    for i in range(n):
        assert set(a[i]) == set(b[i])
    # independent check: a brute-force count of the others within range
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    within = (d <= 4.0).sum(axis=1) - 1
    np.testing.assert_array_equal((b >= 0).sum(axis=1), np.minimum(within, 10))


def test_the_explore_share_is_the_summary_exploring_fraction(tmp_path: Path) -> None:
    plan = PartPlan("explore", quick=True, seeds=(1, 2), duration=3.0)
    run_study(STUDY, tmp_path, plan, executor="serial", progress=False)
    doc = json.loads((tmp_path / "speed_explore.json").read_text())
    cfg = apply_overrides(load_scenario("aerial-a"), {
        "timing.duration": 3.0, "timing.hover_time": 1.0, "flock.n_drones": 15,
        "metrics.settle_window": 1.0})  # fmt: skip
    for seed in (1, 2):
        run = simulate(cfg, seeds=[seed])
        want = run_summary(run, 0, settle_window=1.0)["explore_fraction"]
        assert doc["cases"][f"seed{seed}"]["share"] == pytest.approx(want, abs=1e-12)
    assert doc["mean"] == pytest.approx(np.mean([doc["cases"][f"seed{s}"]["share"]
                                                 for s in (1, 2)]))  # fmt: skip
