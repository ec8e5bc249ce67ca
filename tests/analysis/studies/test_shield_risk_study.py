"""The shield-risk study: its plan, its interval and its margins table."""

from __future__ import annotations

import json

import pytest
from scipy import stats

from analysis.studies.parts import PartPlan
from analysis.studies.shield_risk import BOUNDS, NOISES, STUDY, clopper_pearson


def test_the_plan_flies_every_noise_and_bound_on_ten_seeds() -> None:
    cases = STUDY.part_cases(PartPlan("noise"))
    assert len(cases) == 2 * len(NOISES) * len(BOUNDS) * 2  # two batches of five seeds
    seeds = {c.label.rsplit("/", 1)[0]: set() for c in cases}
    for c in cases:
        seeds[c.label.rsplit("/", 1)[0]] |= set(c.seeds)
    assert all(s == set(range(100, 110)) for s in seeds.values())
    quick = STUDY.part_cases(PartPlan("noise", quick=True))
    assert {c.params["n_drones"] for c in quick} == {9} and len(quick) == 2 * 2 * len(BOUNDS)
    mc = STUDY.part_cases(PartPlan("mc"))
    assert sum(len(c.seeds) for c in mc) == 2 * 160
    assert {c.params["n_drones"] for c in mc} == {15}
    assert {c.params["duration"] for c in mc} == {120.0}


@pytest.mark.parametrize(("k", "n"), [(0, 100), (3, 40), (40, 40), (7, 1000)])
def test_the_interval_is_the_exact_binomial_one(k: int, n: int) -> None:
    lo, hi = clopper_pearson(k, n)
    ref = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    assert lo == pytest.approx(ref.low, abs=1e-9) and hi == pytest.approx(ref.high, abs=1e-9)


def test_the_margins_table_meets_its_budget(tmp_path) -> None:  # type: ignore[no-untyped-def]
    plan = PartPlan("margins", command="test")
    results = {c.label: STUDY.run_case(c, None) for c in STUDY.part_cases(plan)}  # type: ignore[arg-type]
    files = STUDY.files(plan, results)
    doc = json.loads(files["shield_risk_margins.json"])
    rows = {r["noise"]: r for r in doc["rows"]}
    white = rows["white0.1"]
    assert white["n_readings"] == 15 * 14 * 2069
    # the single-reading margin of 1e-3 over N readings: the inverse normal (another path)
    assert white["delta_single"] == pytest.approx(
        0.1 * stats.norm.isf(0.5e-3 / white["n_readings"]), rel=1e-6
    )
    for r in rows.values():
        assert r["delta_single"] > r["three_sigma"]  # the budget costs margin
        assert r["three_sigma_flight"] > 1.0  # the 3 sigma bound guarantees nothing
        if r["window_margin"] is not None:
            assert r["window_margin"] <= r["delta_single"]
