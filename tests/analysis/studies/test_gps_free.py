"""GPS-free claims study: its cases, and the flight window errors of its odometry."""

from __future__ import annotations

from analysis.engine.config import apply_overrides, load_scenario
from analysis.studies.gps_free import default_gps_free_cases, flight_window_errors


def test_default_cases_cover_the_issue_rows() -> None:
    labels = {c.label for c in default_gps_free_cases()}
    for want in ("aerial-a-imu n9", "aerial-a-flow n5", "aerial-a-flow n9", "aerial-a-flow n15",
                 "flocking n9", "flocking-flow n9"):  # fmt: skip
        assert want in labels
    flow = next(c for c in default_gps_free_cases() if c.label == "aerial-a-flow n15")
    assert flow.config(10.0).odometry.source == "flowdeck"


def test_flight_window_errors_vanish_with_ground_truth_and_not_with_the_flow_deck() -> None:
    over = {"flock.n_drones": 3, "timing.duration": 3.0, "timing.hover_time": 0.5}
    flow = apply_overrides(load_scenario("aerial-a-flow"), over)
    truth = apply_overrides(flow, {"odometry.source": "truth", "odometry.calibrate_bias": False})
    zero = flight_window_errors(truth, [1], windows=(0.5,))["0.5"]
    assert zero["std_x"] == zero["std_y"] == zero["std_z"] == 0.0
    err = flight_window_errors(flow, [1], windows=(0.5,))["0.5"]
    assert 0.0 < err["std_x"] < 0.2 and 0.0 < err["band_fraction"] <= 1.0
