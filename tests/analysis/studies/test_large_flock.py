"""Large-flock study: its fragment counts partition the flock, its churn shares are shares,
and its scene summary is the rows' own."""

from __future__ import annotations

import numpy as np

from analysis.engine.config import apply_overrides, load_scenario
from analysis.studies.large_flock import STUDY, channel_churn, scene_summary
from analysis.studies.study import Case, CaseContext


def test_a_height_row_partitions_the_flock_at_every_sample() -> None:
    case = Case("t", {"kind": "height", "scene": "t", "scenario": "large-200", "height": 3.0,
                      "duration": 5.0}, (1,))  # fmt: skip
    row = STUDY.run_case(case, CaseContext())
    timeline = row["fragments_every_5s"]
    assert [s["t"] for s in timeline] == [0.0, 5.0]
    for s in timeline:
        assert sum(s["sizes"]) == 200 and len(s["sizes"]) == s["n_fragments"] >= 1
        assert s["sizes"] == sorted(s["sizes"], reverse=True)
        assert ("smallest" in s) == (s["n_fragments"] > 1)
    assert row["largest_fragment"] == timeline[-1]["sizes"][0]
    assert 0.0 < row["final_z_min"] <= row["final_z_max"]


def test_channel_churn_shares_lie_in_zero_one_and_cover_the_flight() -> None:
    cfg = apply_overrides(load_scenario("large-200"), {"timing.duration": 3.0,
                                                      "timing.hover_time": 0.5,
                                                      "flock.channels": 10,
                                                      "range.max_range": 10.0})  # fmt: skip
    blocks = channel_churn(cfg, 1)
    assert [(b["from_s"], b["to_s"]) for b in blocks] == [(0.0, 10.0)]
    for b in blocks:
        assert 0.0 <= b["changed_per_tick"] <= 1.0 and 0.0 <= b["predicted"] <= 1.0


def test_scene_summary_takes_the_worst_seed_by_the_figure_sense() -> None:
    rows = [{"seed": s, **dict.fromkeys(("n_crashed", "n_contacts", "n_fragments",
                                         "max_fragments", "largest_fragment",
                                         "max_radius_settled", "radius_thr",
                                         "centroid_target_error", "explore_fraction",
                                         "dist_ok_fraction"), float(s)),
             "min_distance": 1.0 / s} for s in (1, 2, 4)]  # fmt: skip
    out = scene_summary(rows)
    assert out["n_crashed"]["worst_seed"] == 4 and out["n_crashed"]["mean"] == 7.0 / 3.0
    assert out["min_distance"]["worst_seed"] == 4 and out["min_distance"]["worst"] == 0.25
    assert out["largest_fragment"]["worst_seed"] == 1  # fewer drones together is worse
    lo, hi = out["n_crashed"]["ci95"]
    assert 1.0 <= lo <= np.mean([1, 2, 4]) <= hi <= 4.0
