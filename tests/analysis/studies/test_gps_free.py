"""GPS-free claims study: its cases, and the flight window errors of its odometry."""

from __future__ import annotations

from configs import sim_config

from analysis.engine.config import NO_SHIELD, apply_overrides, load_scenario
from analysis.studies.gps_free import (
    case_config,
    cohesion_cases,
    default_gps_free_cases,
    flight_window_errors,
    mitigation_cases,
)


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
