"""GPS-free claims study: its cases, and the flight window errors of its odometry."""

from __future__ import annotations

import numpy as np
import pytest
from configs import sim_config

from analysis.engine.claims import case_summary
from analysis.engine.config import NO_SHIELD, apply_overrides, load_scenario
from analysis.studies.gps_free import (
    BAND_SEEDS,
    band_cases,
    case_config,
    claim_cases,
    cohesion_cases,
    default_gps_free_cases,
    flight_window_errors,
    mitigation_cases,
    planar_equilibrium,
)
from analysis.studies.gps_free_claims import claim_verdicts, run_cause
from ephemeral.decision.costs import CostWeights, cohesion, equilibrium_distance, separation


def test_default_cases_cover_the_issue_rows() -> None:
    labels = {c.label for c in default_gps_free_cases()}
    for want in ("aerial-a-imu n9", "aerial-a-flow n5", "aerial-a-flow n9", "aerial-a-flow n15",
                 "flocking n9", "flocking-flow n9"):  # fmt: skip
        assert want in labels
    flow = next(c for c in default_gps_free_cases() if c.label == "aerial-a-flow n15")
    assert case_config(flow, 10.0).odometry.source == "flowdeck"


def test_flight_window_errors_vanish_with_ground_truth_and_not_with_the_flow_deck() -> None:
    over = {"flock.n_drones": 3, "timing.duration": 3.0, "timing.hover_time": 0.5}
    flow = sim_config(over, "aerial-a-flow")
    truth = apply_overrides(flow, {"odometry.source": "truth", "odometry.calibrate_bias": False})
    zero = flight_window_errors(truth, [1], windows=(0.5,))["0.5"]
    assert zero["std_x"] == zero["std_y"] == zero["std_z"] == 0.0
    err = flight_window_errors(flow, [1], windows=(0.5,))["0.5"]
    assert 0.0 < err["std_x"] < 0.2 and 0.0 < err["band_fraction"] <= 1.0


def test_mitigation_cases_change_one_thing_each_against_the_shipped_scenario() -> None:
    cases = {c.label: case_config(c, 10.0) for c in mitigation_cases((5,))}
    base = cases["n5 flow (default)"]
    assert base.odometry.source == "flowdeck" and base.flock.n_drones == 5
    assert cases["n5 flow t_thr=2"].estimator.t_thr == 2.0 != base.estimator.t_thr
    assert cases["n5 flow px=0.1"].flowdeck.pixel_sigma == 0.1
    planar = cases["n5 flow planar w_elev=30000"]
    assert planar.flock.case == "AERIAL-G" and planar.cost.w_elev == 30000.0
    assert planar.odometry == base.odometry  # still flying on the deck
    ideal = cases["n5 ideal aiding 0.05"]
    assert ideal.odometry.source == "imu" and ideal.odometry.velocity_aiding_sigma == 0.05


def test_cohesion_cases_change_only_what_their_label_says_against_the_shipped_flocking() -> None:
    cases = {c.label: case_config(c, 10.0) for c in cohesion_cases((9,))}
    base = cases["flocking n9 shipped"]
    shipped = apply_overrides(load_scenario("flocking"),
                              {**NO_SHIELD, "flock.n_drones": 9, "timing.duration": 10.0})
    assert base == shipped
    assert base.cost.w_tar == 0.0 and base.cost.w_coh == 30.0
    assert cases["flocking n9 w_coh=960"] == apply_overrides(base, {"cost.w_coh": 960.0})
    assert cases["flocking n9 chi_sep=1.0 w_coh=240"] == apply_overrides(
        base, {"cost.chi_sep": 1.0, "cost.w_coh": 240.0})
    topo = cases["flocking n9 topological k=4"]
    assert topo.flock.rules.neighbourhood == "topological" and topo.flock.rules.k == 4
    assert topo.cost == base.cost
    flow = cases["flocking-flow n9 w_coh=960"]
    assert flow.odometry.source == "flowdeck" and flow.cost.w_coh == 960.0
    assert cases["flocking-flow n9 shipped"].cost == base.cost


def test_planar_equilibrium_of_two_and_three_agents_is_the_two_agent_distance() -> None:
    # Two agents: one neighbour at d, so the own gradient vanishes where
    # w_coh d (d - a)^3 = w_sep (equilibrium_distance, solved by brentq). Three agents: by
    # symmetry an equilateral triangle, each own gradient the mean of two equal pulls along
    # the sides, so the side solves the same equation; the radius is side / sqrt(3).
    for w in (CostWeights(), CostWeights(w_coh=960.0), CostWeights(chi_sep=0.8)):
        d_eq = equilibrium_distance(w)
        two = planar_equilibrium(2, w, np.random.default_rng(0))
        assert abs(two["min_distance"] - d_eq) < 1e-9 and abs(two["radius"] - d_eq / 2) < 1e-9
        three = planar_equilibrium(3, w, np.random.default_rng(1))
        x = np.asarray(three["positions"])
        sides = np.linalg.norm(x - np.roll(x, 1, axis=0), axis=1)
        assert np.allclose(sides, d_eq, atol=1e-9)
        assert abs(three["radius"] - d_eq / np.sqrt(3.0)) < 1e-9
        assert three["residual"] < 1e-8


def test_planar_equilibrium_is_a_fixed_point_of_the_agents_own_costs() -> None:
    # Against the cost code itself: at the returned positions, no agent lowers its own
    # cohesion + separation cost (costs.cohesion + costs.separation, a separate code path) by
    # a small move in any of 8 directions.
    w = CostWeights()
    out = planar_equilibrium(9, w, np.random.default_rng(3))
    x = np.asarray(out["positions"])
    assert out["residual"] < 1e-6
    h = 1e-4
    for i in range(9):
        others = np.delete(x, i, axis=0)

        def own(p: np.ndarray, others: np.ndarray = others) -> float:
            d = np.linalg.norm(others - p, axis=1)
            return float(cohesion(d, True, w) + separation(d, True, w))

        here = own(x[i])
        for ang in np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False):
            assert own(x[i] + h * np.array([np.cos(ang), np.sin(ang)])) >= here - 1e-9


def test_planar_equilibrium_rejects_what_has_no_bounded_fixed_point() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="n must be >= 2"):
        planar_equilibrium(1, CostWeights(), rng)
    with pytest.raises(ValueError, match="w_coh and w_sep must be > 0"):
        planar_equilibrium(3, CostWeights(w_coh=0.0), rng)


def test_claim_cases_are_every_gps_free_scenario_as_shipped_at_9_and_15() -> None:
    cases = {c.label: c for c in claim_cases()}
    shielded = cases.pop("aerial-a-flow n15 shield on")
    assert set(cases) == {f"{s} n{n}" for s in ("aerial-a-flow", "aerial-a-imu", "flocking",
                                                 "flocking-flow") for n in (9, 15)}  # fmt: skip
    for case in cases.values():
        assert case.seeds == tuple(range(1, 11)) and case.params["overrides"] == {}
        assert not case_config(case, 10.0).shield.enabled
    on = case_config(shielded, 10.0)
    assert on.shield.enabled
    assert apply_overrides(on, {"shield.enabled": False}) == case_config(
        cases["aerial-a-flow n15"], 10.0)
    flow = case_config(cases["aerial-a-flow n15"], 10.0)
    assert flow.odometry.height_band == (0.5, 3.5) and flow.flock.n_drones == 15
    assert case_config(cases["aerial-a-imu n9"], 10.0).odometry.height_band is None
    assert case_config(cases["flocking n9"], 10.0).odometry.height_band is None


def test_band_cases_differ_from_the_shipped_flow_scenario_by_the_band_alone() -> None:
    cases = {c.label: case_config(c, 10.0) for c in band_cases()}
    on, off = cases["aerial-a-flow n15 band 0.5-3.5 m"], cases["aerial-a-flow n15 band off"]
    assert off.odometry.height_band is None and on.odometry.height_band == (0.5, 3.5)
    assert apply_overrides(off, {"odometry.height_band": [0.5, 3.5]}) == on
    assert on.flowdeck.fusion_bias_factor == 10.0
    x1 = cases["aerial-a-flow n15 band 0.5-3.5 m bias x1"]
    assert apply_overrides(x1, {"flowdeck.fusion_bias_factor": 10.0}) == on
    assert not set(BAND_SEEDS) & set(range(1, 11))  # chosen on seeds the claims do not use


def _row(**kw: object) -> dict[str, object]:
    row: dict[str, object] = {"crashed": False, "contact": False, "dist_ok": 1.0,
                              "radius_ok_by_F": {"20": 1.0}, "odometry": "flowdeck",
                              "deck_valid_fraction": 1.0, "median_radius_settled": 2.0,
                              "radius_thr": 3.0}  # fmt: skip
    row.update(kw)
    return row


def test_run_cause_names_the_first_matching_cause_in_its_documented_order() -> None:
    assert run_cause(_row()) is None
    assert run_cause(_row(crashed=True, contact=True)) == "crash"
    assert run_cause(_row(contact=True)) == "contact"
    assert run_cause(_row(dist_ok=0.98, deck_valid_fraction=0.9)) == "left-band"
    assert run_cause(_row(radius_ok_by_F={"20": 0.5}, odometry="imu")) == "inertial"
    assert run_cause(_row(radius_ok_by_F={"20": 0.5}, median_radius_settled=3.5)) == "too-wide"
    assert run_cause(_row(radius_ok_by_F={"20": 0.9})) == "margin"
    # a crashed run fails even with perfect figures; a run at exactly the targets holds
    assert run_cause(_row(dist_ok=0.99, radius_ok_by_F={"20": 0.95})) is None


def test_verdicts_count_a_crashed_run_as_failing_both_claims() -> None:
    rows = [_row(case="c", scenario="s", n_drones=3, seed=s, predictor="estimator",
                 min_distance=0.5, max_radius_settled=2.5, growth={"slope": 0.0, "bounded": True},
                 radius_ok_by_F={f"{f}": 1.0 for f in range(15, 31)})
            for s in range(1, 11)]  # fmt: skip
    rows[3]["crashed"] = True
    summary = case_summary(rows, np.random.default_rng(0))
    v = claim_verdicts(summary, rows)
    assert not v["safety"]["holds"] and v["safety"]["worst_seed"] == 4
    assert v["compact"]["holds"]  # the median of nine 1.0 and one 0 is 1.0
    assert v["compact"]["worst"] == 0.0 and v["compact"]["worst_seed"] == 4
    assert v["causes"] == {"crash": 1} and v["cause"] == "crash"
    assert "safety fails" in v["text"] and "1 crashed" in v["text"]
