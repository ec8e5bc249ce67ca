"""Shield diagnostics study: its files pair the variants seed by seed, and their figures are
the rows' own, recomputed here independently."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from analysis.studies.parts import PartPlan
from analysis.studies.shield_cost import VARIANTS, write_trial
from analysis.studies.shield_diagnostics import STUDY, TRIALS
from analysis.studies.study import run_study


def _t_ci(x: list[float]) -> tuple[float, float]:
    """95 % Student-t interval of the mean, from scipy (not the project's t_interval)."""
    a = np.asarray(x, dtype=float)
    if np.all(a == a[0]):
        return float(a[0]), float(a[0])
    half = stats.t.ppf(0.975, a.size - 1) * a.std(ddof=1) / np.sqrt(a.size)
    return float(a.mean() - half), float(a.mean() + half)


def test_a_trial_file_pairs_its_variants_and_a2g_holds_for_the_graded_shield(
    tmp_path: Path,
) -> None:
    only = ("shield_brake_aerial9_seeds0-9/off", "shield_brake_aerial9_seeds0-9/graded12")
    plan = PartPlan("brake", quick=True, seeds=(0, 1, 2), duration=21.0, only=only)
    run_study(STUDY, tmp_path, plan, executor="serial", progress=False)
    doc = json.loads((tmp_path / "shield_brake_aerial9_seeds0-9.json").read_text())
    rows = doc["rows"]
    assert set(rows) == {"off", "graded12"}
    assert [r["seed"] for r in rows["off"]] == [r["seed"] for r in rows["graded12"]] == [0, 1, 2]
    # the graded shield's assumption A2g in flight: each class's paths within its stop length
    assert all(r["a2g_excess"] <= 0.0 for r in rows["graded12"])
    diff = [g["radius_ok_fraction"] - o["radius_ok_fraction"]
            for g, o in zip(rows["graded12"], rows["off"], strict=True)]  # fmt: skip
    got = doc["summary"]["graded12"]["radius_ok_fraction"]["paired_diff_ci95"]
    np.testing.assert_allclose(got, _t_ci(diff), atol=1e-12)
    dist = [r["min_distance"] for r in rows["graded12"]]
    assert doc["summary"]["graded12"]["min_distance"]["worst"] == min(dist)


def test_the_default_file_pairs_shield_and_off_and_its_differences_are_the_rows(
    tmp_path: Path,
) -> None:
    plan = PartPlan("default", quick=True, seeds=(1, 2, 3), duration=21.0,
                    only=("local-metric15/",))  # fmt: skip
    run_study(STUDY, tmp_path, plan, executor="serial", progress=False)
    doc = json.loads((tmp_path / "shield_default_local-metric15_seeds1-3.json").read_text())
    by = {(r["variant"], r["seed"]): r for r in doc["rows"]}
    assert sorted(by) == sorted((v, s) for v in ("shield", "off") for s in (1, 2, 3))
    d = [by["shield", s]["radius_ok_fraction"] - by["off", s]["radius_ok_fraction"]
         for s in (1, 2, 3)]  # fmt: skip
    got = doc["summary"]["radius_ok_raw"]
    assert got["paired_diff"] == pytest.approx(np.mean(d), abs=1e-12)
    np.testing.assert_allclose(got["paired_diff_ci95"], _t_ci(d), atol=1e-12)
    crashed = [s for s in (1, 2, 3) if by["off", s]["n_crashed"] > 0]
    assert doc["summary"]["off"]["crashed_seeds"] == crashed


def test_every_trial_flies_off_and_graded12_on_the_same_seeds() -> None:
    for part, trials in TRIALS.items():
        for _prefix, run, _err, names in trials:
            assert names[:2] == ("off", "graded12"), (part, run[0])
    cases = STUDY.part_cases(PartPlan("inferred"))
    assert len({c.params["file"] for c in cases}) == 8  # the committed shield_inferred files
    assert all(len(c.seeds) in (10, 20, 30) for c in cases)


def test_a_trial_file_is_write_trials_file_but_for_its_command(tmp_path: Path) -> None:
    only = ("shield_brake_aerial9_seeds0-9/off", "shield_brake_aerial9_seeds0-9/graded12")
    plan = PartPlan("brake", seeds=(0, 1), duration=21.0, only=only, command="study")
    run_study(STUDY, tmp_path / "study", plan, executor="serial", progress=False)
    write_trial(tmp_path / "direct", "shield_brake", {k: VARIANTS[k] for k in ("off", "graded12")},
                (("aerial9_seeds0-9", "aerial-a", 9, 21.0, range(2)),), "study")  # fmt: skip
    name = "shield_brake_aerial9_seeds0-9.json"
    mine = (tmp_path / "study" / name).read_text()
    assert mine.rstrip("\n") == (tmp_path / "direct" / name).read_text()
