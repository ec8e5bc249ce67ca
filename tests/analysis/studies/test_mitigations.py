"""Tests of analysis.studies.mitigations (plan, run, report): the mitigation study."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from analysis.engine.config import apply_overrides, config_keys, load_scenario
from analysis.engine.results import FlockRun
from analysis.studies.mitigations import (
    NOISES,
    VARIANTS,
    StudyPlan,
    attribute_violations,
    full_plan,
    quick_plan,
    run_mitigations,
    variant_config,
)
from analysis.studies.mitigations.report import (
    TABLE_COLUMNS,
    aggregate,
    best_per_condition,
    markdown_table,
    rank_variants,
)

HAS_FLOOR = "cost.separation_floor" in config_keys()

# --- a hand-built run with known violations ------------------------------------------------

DT = 0.1
N_HOVER = 5  # samples at negative times
T = 80


def _synthetic_run() -> FlockRun:
    """Two runs of three drones; drones 0 and 1 meet, drone 2 stays 10 m away.

    Run 0, pair (0, 1) distance (sample index = position in the arrays):
      sample 2 (hover, t < 0): 0.1 m, must not count;
      samples 10-14: 0.2 m (a 0.5 s pass inside the 1.49 m offset, violating);
      samples 30-49: 1.0 m (a 2 s stay inside the offset), of which 40-44 at 0.1 m (violating);
      elsewhere 3.0 m.
    Explore flags: drone 0 at 10-12, drone 1 at 8, drone 2 (not of the pair) at 41.
    Run 1: 3.0 m throughout, no exploration.
    """
    times = (np.arange(T) - N_HOVER).astype(np.float64) * DT
    d = np.full((2, T), 3.0)
    d[0, 2] = 0.1
    d[0, 10:15] = 0.2
    d[0, 30:50] = 1.0
    d[0, 40:45] = 0.1
    pos = np.zeros((2, T, 3, 3))
    pos[..., 1, 0] = d
    pos[..., 2, :] = (0.0, 10.0, 3.0)
    explored = np.zeros((2, T, 3), dtype=bool)
    explored[0, 10:13, 0] = True
    explored[0, 8, 1] = True
    explored[0, 41, 2] = True
    zeros = np.zeros((2, T))
    return FlockRun(
        times=times,
        positions=pos,
        velocities=np.zeros_like(pos),
        setpoints=np.zeros_like(pos),
        explored=explored,
        ready=np.ones_like(explored),
        min_distance=d,
        radius=zeros + 1.0,
        centroid_error=zeros,
        targets=np.zeros((T, 3)),
        seeds=[0, 1],
        config={"cost": {"r_drone": 0.07, "chi_sep": 1.35}},
        dist_thr=0.28,
        radius_thr=2.0,
    )


def test_attribution_counts_known_samples() -> None:
    att = attribute_violations(_synthetic_run(), dwell=1.0, lookback=1.0)
    assert att["sep_offset"] == pytest.approx(1.49)
    # 5 + 5 violating samples after the switch; the hover one is excluded
    assert att["n_violation"] == [10, 0]
    # drone 0 explores at 10, 11, 12 (3 violating samples); drone 2 is not of the pair
    assert att["n_explore"] == [3, 0]
    assert att["explore_share"][0] == pytest.approx(0.3)
    # drone 1 explored at sample 8, within 1 s of samples 10-14: all five of that pass
    assert att["n_explore_recent"] == [5, 0]
    # only the violations inside the 2 s stay are collapse; the 0.5 s pass is not
    assert att["n_collapse"] == [5, 0]
    assert att["collapse_share"][0] == pytest.approx(0.5)
    n_after = T - N_HOVER
    assert att["explore_baseline"][0] == pytest.approx(4 / n_after)
    assert att["zone_pair_fraction"][0] == pytest.approx(20 / (3 * n_after))
    # flags of the pair at samples 8, 10, 11, 12: "in the last 1 s" holds for samples 8-22
    assert att["explore_recent_baseline"][0] == pytest.approx(15 / n_after)
    # time inside the offset at the violations: 0.1-0.5 s in the pass, 1.1-1.5 s in the stay
    assert att["zone_time_median"][0] == pytest.approx(0.8)
    assert att["zone_time_median"][1] is None
    # a run without violations has no shares, and zero baseline without exploration
    assert att["explore_share"][1] is None and att["collapse_share"][1] is None
    assert att["explore_baseline"][1] == 0.0 and att["zone_pair_fraction"][1] == 0.0


def test_attribution_dwell_threshold_moves_the_pass_into_collapse() -> None:
    # with a 0.3 s dwell the 0.5 s pass counts as a stay too: all 10 violations collapse
    att = attribute_violations(_synthetic_run(), dwell=0.3)
    assert att["n_collapse"] == [10, 0]
    # with a 3 s dwell nothing does
    assert attribute_violations(_synthetic_run(), dwell=3.0)["n_collapse"] == [0, 0]


def test_attribution_lookback_zero_equals_instantaneous() -> None:
    att = attribute_violations(_synthetic_run(), lookback=0.0)
    assert att["n_explore_recent"] == att["n_explore"]


@pytest.mark.parametrize("kwargs", [{"dwell": 0.0}, {"dwell": np.inf}, {"lookback": -1.0}])
def test_attribution_rejects_bad_windows(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=r"dwell|lookback"):
        attribute_violations(_synthetic_run(), **kwargs)


# --- configs and plans ---------------------------------------------------------------------


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("noise", list(NOISES))
def test_every_variant_builds(variant: str, noise: str) -> None:
    cfg, dropped = variant_config(variant, 9, noise, 12.0)
    assert cfg.flock.n_drones == 9 and cfg.timing.duration == 12.0
    assert cfg.range.sigma == NOISES[noise]["range.sigma"]
    assert cfg.range.noise == "white"
    assert dropped == ([] if HAS_FLOOR else
                       [k for k in VARIANTS[variant] if k == "cost.separation_floor"])


def test_variants_differ_from_pair_ramp_only_where_stated() -> None:
    base, _ = variant_config("pair+ramp", 5, "noiseless", 10.0)
    assert base.estimator.replacement == "pair"
    literal, _ = variant_config("literal", 5, "noiseless", 10.0)
    assert literal.estimator.replacement == "paper"
    if HAS_FLOOR:
        assert literal.cost.separation_floor == "flat"
        assert base.cost.separation_floor == "ramp"
    assert variant_config("+age", 5, "noiseless", 10.0)[0].estimator.max_age == 2.6
    assert variant_config("+lsq", 5, "noiseless", 10.0)[0].estimator.slope == "lsq"
    assert variant_config("+sign", 5, "noiseless", 10.0)[0].search.explore_sign == "cost"
    assert variant_config("+veto", 5, "noiseless", 10.0)[0].search.veto_distance == 0.6
    assert variant_config("+cyclic", 5, "noiseless", 10.0)[0].search.schedule == "cyclic"
    assert variant_config("oracle", 5, "noiseless", 10.0)[0].search.predictor == "oracle"
    assert variant_config("+fresh", 5, "noiseless", 10.0)[0].estimator.replacement == "fresh"
    once = variant_config("+sign-once", 5, "noiseless", 10.0)[0]
    assert once.search.explore_sign == "cost-once"
    # the earlier base: differences, a 1.5 s window, no ageing, the authors' target weight
    for name in ("literal", "pair", "pair+ramp", "+sign", "+fresh", "oracle"):
        cfg = variant_config(name, 5, "noiseless", 10.0)[0]
        assert (cfg.estimator.slope, cfg.estimator.t_thr) == ("difference", 1.5)
        assert (cfg.estimator.max_age, cfg.cost.w_tar) == (None, 6000.0)
    authors, _ = variant_config("authors", 5, "white-0.1", 10.0)
    assert authors.search.action == "velocity" and authors.estimator.slope == "lsq"
    assert base.search.action == "position" and base.estimator.max_age is None


def test_default_variant_is_the_toolkit_default_and_each_ablation_removes_one_part() -> None:
    default, _ = variant_config("default", 9, "white-0.1", 10.0)
    shipped = apply_overrides(
        load_scenario("aerial-a"),
        {**NOISES["white-0.1"], "flock.n_drones": 9, "timing.duration": 10.0},
    )
    assert default.shield.enabled is False and shipped.shield.enabled is True
    assert default == dataclasses.replace(shipped, shield=default.shield)  # the rule, unshielded
    assert dataclasses.replace(default.shield, enabled=True) == shipped.shield
    removed = {
        "-fresh": ("estimator", "replacement", "pair"),
        "-lsq": ("estimator", "slope", "difference"),
        "-sign-once": ("search", "explore_sign", "cost"),
        "-window": ("estimator", "t_thr", 1.5),
        "-age": ("estimator", "max_age", None),
        "-w_tar": ("cost", "w_tar", 6000.0),
    }
    for name, (section, key, value) in removed.items():
        cfg, _ = variant_config(name, 9, "white-0.1", 10.0)
        assert getattr(getattr(default, section), key) != value
        assert getattr(getattr(cfg, section), key) == value
        assert dataclasses.replace(cfg, **{section: getattr(default, section)}) == default


def test_unknown_names_raise() -> None:
    with pytest.raises(KeyError, match="unknown variant"):
        variant_config("nope", 5, "noiseless", 1.0)
    with pytest.raises(KeyError, match="unknown noise"):
        variant_config("literal", 5, "pink", 1.0)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"variants": ("nope",)},
        {"variants": ()},
        {"noises": ("pink",)},
        {"drones": (1,)},
        {"n_seeds": 0},
        {"first_seed": -1},
        {"duration": 0.0},
        {"duration": float("nan")},
    ],
)
def test_plan_validation(kwargs: dict[str, Any]) -> None:
    good: dict[str, Any] = {"variants": ("literal",), "drones": (5,), "noises": ("noiseless",),
                            "n_seeds": 1, "first_seed": 0, "duration": 1.0}
    good.update(kwargs)
    with pytest.raises(ValueError):
        StudyPlan(**good)


def test_shipped_plans_cover_the_issue() -> None:
    for plan in (quick_plan(), full_plan()):
        assert plan.variants == tuple(VARIANTS)
        assert set(plan.drones) == {5, 9, 15} and set(plan.noises) == set(NOISES)
    assert full_plan().n_seeds >= 3 and full_plan().duration >= 60.0


# --- ranking and table ---------------------------------------------------------------------


def _group(variant: str, n: int, d_ok: float, r_ok: float, dmin: float) -> dict[str, object]:
    return {"variant": variant, "n_drones": n, "noise": "noiseless",
            "dist_ok": {"median": d_ok, "mean": d_ok, "min": d_ok, "max": d_ok},
            "radius_ok": {"median": r_ok, "mean": r_ok, "min": r_ok, "max": r_ok},
            "min_distance": dmin}


def test_ranking_orders_by_dist_ok_then_radius_ok_then_min_distance() -> None:
    groups = [
        _group("a", 5, 1.0, 0.5, 1.0), _group("a", 9, 1.0, 0.5, 1.0),
        _group("b", 5, 1.0, 0.9, 0.5), _group("b", 9, 1.0, 0.9, 0.5),
        _group("c", 5, 1.0, 0.9, 0.9), _group("c", 9, 0.99, 1.0, 0.9),  # worst dist_ok lower
        _group("d", 5, 1.0, 0.9, 0.6), _group("d", 9, 1.0, 0.9, 0.6),
        # one violating sample in 10^4 loses against none, whatever the compactness
        _group("e", 5, 0.9999, 1.0, 1.0), _group("e", 9, 0.9999, 1.0, 1.0),
        _group("oracle", 5, 1.0, 1.0, 2.0), _group("oracle", 9, 1.0, 1.0, 2.0),
    ]
    ranking = rank_variants(groups)
    order = [s["variant"] for s in ranking if not s["reference"]]
    assert order == ["d", "b", "a", "e", "c"]
    assert [s["rank"] for s in ranking if not s["reference"]] == [1, 2, 3, 4, 5]
    assert next(s for s in ranking if s["variant"] == "oracle")["rank"] is None
    best = {b["n_drones"]: b["best"] for b in best_per_condition(groups)}
    assert best == {5: "c", 9: "d"}


# --- a tiny closed-loop study --------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    plan = StudyPlan(("literal", "pair+ramp"), (3,), ("noiseless",), 2, 1, 3.0)
    out = tmp_path_factory.mktemp("mit") / "study"
    return run_mitigations(out, quick=True, plan=plan, executor="serial", progress=False)


def test_tiny_study_writes_every_file(tiny_study: Path) -> None:
    for name in ("mitigations.csv", "mitigations.md", "mitigations.json", "mitigations.png"):
        assert (tiny_study / name).is_file()
    assert (tiny_study / "mitigations.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    doc = json.loads((tiny_study / "mitigations.json").read_text())
    assert [g["variant"] for g in doc["groups"]] == ["literal", "pair+ramp"]
    assert "git_dirty" in doc["provenance"] and "git_commit" in doc["provenance"]
    assert len(doc["runs"]) == 4 and {r["seed"] for r in doc["runs"]} == {1, 2}
    for r in doc["runs"]:
        assert set(r["stl"]) >= {"safety", "bounded_violation", "compactness"}
        assert r["attribution"]["n_violation"] >= 0
        # the STL safety margin is the min distance minus dist_thr (both from the run)
        assert r["stl"]["safety"] == pytest.approx(r["min_distance"] - r["dist_thr"])
        assert (r["stl"]["safety"] >= 0) == (r["dist_ok_fraction"] == 1.0)
    with (tiny_study / "mitigations.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and {r["variant"] for r in rows} == {"literal", "pair+ramp"}


def test_tiny_study_table_columns(tiny_study: Path) -> None:
    text = (tiny_study / "mitigations.md").read_text()
    table = [ln for ln in text.splitlines() if ln.startswith("|")]
    header = [c.strip() for c in table[0].strip("|").split("|")]
    assert header == list(TABLE_COLUMNS)
    body = table[2:]
    assert len(body) == 2
    assert all(len(ln.strip("|").split("|")) == len(TABLE_COLUMNS) for ln in body)
    assert markdown_table(aggregate([])).splitlines()[0] == table[0]


def test_tiny_study_resumes_from_its_points(tiny_study: Path) -> None:
    # one cache directory, named by the hash of the source, holds the points
    from analysis.engine.sweep import code_tag

    (code_dir,) = (tiny_study / "cache").iterdir()
    assert code_dir.name == code_tag()
    before = {p.name: p.stat().st_mtime_ns for p in (code_dir / "points").iterdir()}
    assert len(before) == 2
    doc1 = json.loads((tiny_study / "mitigations.json").read_text())
    plan = StudyPlan(("literal", "pair+ramp"), (3,), ("noiseless",), 2, 1, 3.0)
    run_mitigations(tiny_study, quick=True, plan=plan, executor="serial", progress=False)
    after = {p.name: p.stat().st_mtime_ns for p in (code_dir / "points").iterdir()}
    assert before == after  # nothing recomputed
    doc2 = json.loads((tiny_study / "mitigations.json").read_text())
    assert doc1["groups"] == doc2["groups"]


def test_study_rejects_a_file_as_output(tmp_path: Path) -> None:
    target = tmp_path / "file"
    target.write_text("x")
    with pytest.raises(NotADirectoryError):
        run_mitigations(target, quick=True)
