"""The set-point's height band (``odometry.height_band``) and the dead-reckoning drift keys."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from analysis.cli import main
from analysis.engine.config import NO_SHIELD, ConfigError, apply_overrides, load_scenario
from analysis.engine.drift import DriftRecorder, drift_law, drift_summary
from analysis.engine.loop import simulate
from analysis.engine.stages import height_band_setpoint
from dynamics.flow_fusion import FusionNoise, deck_fusion_noise
from dynamics.flowdeck import FlowDeckParams
from dynamics.imu import ImuParams

BAND = (0.5, 3.5)


def test_band_clips_only_the_vertical_step_that_leaves_the_band() -> None:
    # hand-solved: inside stays, 3.2 + 0.5 stops at 3.5, 0.7 - 0.4 stops at 0.5, 4.1 above the
    # band steps back to 3.5 whatever it asked, an unknown height keeps its step
    q = np.array([[0.1, -0.2, 0.3], [0.0, 0.4, 0.5], [0.2, 0.0, -0.4], [0.0, 0.0, 0.1],
                  [0.3, 0.3, 0.9]])  # fmt: skip
    h = np.array([1.0, 3.2, 0.7, 4.1, np.nan])
    before = q.copy()
    out = height_band_setpoint(q, h, BAND)
    np.testing.assert_allclose(out[:, 2], [0.3, 0.3, -0.2, -0.6, 0.9], atol=1e-12)
    assert np.array_equal(out[:, :2], q[:, :2])
    assert np.array_equal(q, before)  # the input is not modified


def test_band_keeps_every_known_height_inside_and_changes_nothing_that_stays() -> None:
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.0, 1.0, (4, 50, 3))
    h = rng.uniform(BAND[0], BAND[1], (4, 50))
    out = height_band_setpoint(q, h, BAND)
    z = h + out[..., 2]
    assert np.all((z >= BAND[0] - 1e-12) & (z <= BAND[1] + 1e-12))
    inside = (h + q[..., 2] >= BAND[0]) & (h + q[..., 2] <= BAND[1])
    assert inside.any() and (~inside).any()
    np.testing.assert_allclose(out[..., 2][inside], q[..., 2][inside], atol=1e-12)


@pytest.mark.parametrize("band", [[0.0, 3.0], [2.0, 1.0], [1.0, 1.0], [-1.0, 2.0],
                                  [1.0, float("inf")]])  # fmt: skip
def test_config_rejects_a_band_not_increasing_and_above_the_floor(band: list[float]) -> None:
    cfg = load_scenario("aerial-a")
    with pytest.raises(ConfigError, match="height_band"):
        apply_overrides(cfg, {"odometry.height_band": band})
    assert cfg.odometry.height_band is None  # default off, and the rejected call changed nothing


def _flight(band: list[float] | None, n: int = 5, duration: float = 20.0):  # type: ignore[no-untyped-def]
    over = {**NO_SHIELD, "flock.n_drones": n, "timing.duration": duration,
            "odometry.height_band": band}  # fmt: skip
    cfg = apply_overrides(load_scenario("aerial-a-flow"), over)
    rec = DriftRecorder()
    return simulate(cfg, seeds=[7, 8], observer=rec), rec


def test_flow_deck_flock_stays_in_a_tight_band_and_leaves_it_without() -> None:
    # the deck's own height estimate drives the band; the check reads the true heights
    band = [2.2, 2.8]
    run, _ = _flight(band)
    after = run.times >= 0.0
    z = run.positions[:, after, :, 2]
    assert z.min() >= band[0] - 0.1 and z.max() <= band[1] + 0.1
    free, _ = _flight(None)
    zf = free.positions[:, after, :, 2]
    assert zf.min() < band[0] - 0.3 or zf.max() > band[1] + 0.3


def test_drift_starts_at_zero_and_the_flow_deck_holds_it_near_its_law() -> None:
    _, rec = _flight(None, n=3, duration=10.0)
    times, err, heights = rec.trace()
    assert times[0] == 0.0 and np.allclose(err[:, 0], 0.0, atol=1e-9)
    assert err.shape == (2, times.size, 3, 3) and heights.shape == (2, times.size, 3)
    flow = drift_summary(rec, 0, law=0.1)
    assert len(flow["drift_xy_final"]) == 3 and flow["drift_time"] == times[-1]
    assert flow["drift_xy_over_law"] == pytest.approx(flow["drift_xy_rms_final"] / 0.1)
    over = {**NO_SHIELD, "flock.n_drones": 3, "timing.duration": 10.0}
    imu = apply_overrides(load_scenario("aerial-a-imu"), over)
    rec_imu = DriftRecorder()
    simulate(imu, seeds=[7, 8], observer=rec_imu)
    inertial = drift_summary(rec_imu, 0)
    # the deck's velocity fixes hold the drift near the fusion's own law (hover, at the
    # flock's 2.5 m; flight does somewhat worse), and below pure inertial (F10)
    deck = load_scenario("aerial-a-flow").flowdeck
    law = drift_law(2.5, float(times[-1]), deck, deck_fusion_noise(ImuParams(), deck))
    rms = np.sqrt(np.mean(np.sum(err[:, -1, :, :2] ** 2, axis=-1)))  # both runs
    assert 0.25 * law < rms < 2.0 * law
    assert inertial["drift_xy_rms_final"] > flow["drift_xy_rms_final"]


def test_no_drift_keys_with_ground_truth_odometry() -> None:
    over = {**NO_SHIELD, "flock.n_drones": 3, "timing.duration": 3.0}
    cfg = apply_overrides(load_scenario("aerial-a"), over)
    rec = DriftRecorder()
    simulate(cfg, seeds=[1], observer=rec)
    assert drift_summary(rec, 0) == {}
    with pytest.raises(ValueError, match="every"):
        DriftRecorder(0)


def test_fusion_bias_factor_scales_only_the_horizontal_bias_walk_and_is_validated() -> None:
    base = FusionNoise.from_imu(ImuParams())
    n = deck_fusion_noise(ImuParams(), FlowDeckParams(fusion_bias_factor=10.0))
    assert n.bias_density == pytest.approx(10.0 * base.bias_density)
    assert dataclasses.replace(n, bias_density=base.bias_density) == base
    assert deck_fusion_noise(ImuParams(), FlowDeckParams()) == base  # default: unchanged
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="fusion_bias_factor"):
            FlowDeckParams(fusion_bias_factor=bad)
    # the flow scenarios set it, the others keep the default
    assert load_scenario("aerial-a-flow").flowdeck.fusion_bias_factor == 10.0
    assert load_scenario("aerial-a-imu").flowdeck.fusion_bias_factor == 1.0


def test_simulate_summary_carries_each_drones_drift_with_the_flow_deck(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    args = ["simulate", "--scenario", "aerial-a-flow", "--drones", "3", "--duration", "2",
            "--set", "timing.hover_time=0.5", "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(args) == 0
    row = json.loads((out / "summary.json").read_text())["runs"][0]
    assert len(row["drift_xy_final"]) == len(row["drift_xy_max"]) == 3
    assert all(f <= m + 1e-12 for f, m in zip(row["drift_xy_final"], row["drift_xy_max"],
                                              strict=True))  # fmt: skip
    assert row["drift_xy_rms_final"] == pytest.approx(
        float(np.sqrt(np.mean(np.square(row["drift_xy_final"])))))
