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


def test_target_configs_differ_only_by_the_literal_keys_and_the_noise() -> None:
    from analysis.studies.large_flock import LITERAL, target_config

    toml = target_config("large-200", "toml", "noiseless", 90.0)
    literal = target_config("large-200", "literal", "white 0.1 m", 90.0, 3.0)
    assert toml.cost.w_floor > 0.0 and toml.flock.spawn_layers > 1
    assert literal.cost.w_floor == LITERAL["cost.w_floor"] == 0.0
    assert literal.flock.spawn_layers == 1 and literal.flock.spawn_height == 3.0
    assert (toml.range.sigma, literal.range.sigma, literal.range.noise) == (0.0, 0.1, "white")
    assert toml.timing.duration == literal.timing.duration == 90.0
    assert toml.flock.target == literal.flock.target and toml.flock.k == literal.flock.k


def test_targets_met_counts_each_target_and_all_four() -> None:
    from analysis.studies.large_flock import targets_met

    base = {"n_crashed": 0, "n_contacts": 0, "fragments_settled_max": 1,
            "radius_ok_fraction": 0.9}  # fmt: skip
    rows = [base, {**base, "n_crashed": 3}, {**base, "fragments_settled_max": 2},
            {**base, "radius_ok_fraction": 0.89}, {**base, "radius_ok_fraction": None}]
    assert targets_met(rows) == {"no_crash": 4, "no_contact": 5, "one_fragment": 4,
                                 "radius_ok": 3, "all": 1, "runs": 5}  # fmt: skip


def test_a_target_row_holds_the_summary_figures() -> None:
    from analysis.studies.large_flock import TARGET_KEYS

    case = Case("t", {"kind": "target", "scene": "t", "scenario": "large-200", "form": "toml",
                      "noise": "noiseless", "duration": 2.0, "literal_height": 3.0}, (1,))
    row = STUDY.run_case(case, CaseContext())
    assert set(TARGET_KEYS) <= set(row) and row["seed"] == 1
    assert row["n_crashed"] == 0 and row["min_altitude"] > 0.5  # the block starts 1 m up
