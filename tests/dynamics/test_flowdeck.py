"""Flow deck v2 model: the firmware's measurement equation by hand, validity, noise laws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynamics.flowdeck import (
    FlowDeckParams,
    flow_pixels,
    flow_velocity,
    flow_velocity_std,
    flowdeck_measure,
    tof_sigma,
)
from dynamics.quadrotor import rotation_matrix


def test_pixel_counts_match_the_firmware_equation_by_hand() -> None:
    p = FlowDeckParams()
    roll, pitch = 0.1, -0.05
    r22 = math.cos(roll) * math.cos(pitch)
    v, w, h = (0.4, -0.3, 0.05), (0.1, 0.2, 0.05), 1.2
    n = flow_pixels(np.array([v]), np.array([w]), np.array([h]), np.array([r22]), p)[0]
    # firmware: dt Npix / thetapix * (v_x R22 / z - omega_y) and (v_y R22 / z + omega_x)
    scale = 0.01 * 35.0 / 0.71674
    assert n[0] == pytest.approx(scale * (0.4 * r22 / 1.2 - 0.2), rel=1e-12)
    assert n[1] == pytest.approx(scale * (-0.3 * r22 / 1.2 + 0.1), rel=1e-12)


def test_onboard_inversion_recovers_the_body_velocity_noise_free() -> None:
    rng = np.random.default_rng(3)
    p = FlowDeckParams()
    v = rng.uniform(-1.0, 1.0, (50, 3))
    w = rng.uniform(-2.0, 2.0, (50, 3))
    h = rng.uniform(0.3, 3.5, 50)
    rpy = rng.uniform(-0.3, 0.3, (50, 3))
    r22 = rotation_matrix(rpy)[:, 2, 2]
    n = flow_pixels(v, w, h, r22, p)
    est = flow_velocity(n, h / r22, w, p)
    np.testing.assert_allclose(est, v[:, :2], rtol=1e-12, atol=1e-12)


def test_a_pure_rotation_reads_as_zero_velocity_after_compensation() -> None:
    p = FlowDeckParams()
    w = np.array([[0.0, 0.5, 0.0]])
    n = flow_pixels(np.zeros((1, 3)), w, np.array([1.0]), np.array([1.0]), p)
    assert n[0, 0] == pytest.approx(-p.pixel_scale * 0.5)
    assert flow_velocity(n, np.array([1.0]), w, p)[0] == pytest.approx([0.0, 0.0], abs=1e-15)


def test_readings_are_invalid_outside_the_rangers_span_and_on_dropouts() -> None:
    p = FlowDeckParams(pixel_sigma=0.0, tof_sigma0=0.0)
    h = np.array([0.05, 0.5, 3.9, 4.1, 6.0])
    px, d = flowdeck_measure(np.zeros((5, 3)), np.zeros((5, 3)), h, np.ones(5), p,
                             np.random.default_rng(0))  # fmt: skip
    assert np.isnan(d).tolist() == [True, False, False, True, True]
    assert np.isnan(px[:, 0]).tolist() == [True, False, False, True, True]
    # tilted: the ranger reads along the body axis, d = h / R22, so 3.9 m at 20 deg is out
    r22 = math.cos(math.radians(20.0))
    _, d_tilt = flowdeck_measure(np.zeros((1, 3)), np.zeros((1, 3)), np.array([3.9]),
                                 np.array([r22]), p, np.random.default_rng(0))  # fmt: skip
    assert np.isnan(d_tilt[0])
    lossy = FlowDeckParams(dropout=0.5)
    px, d = flowdeck_measure(np.zeros((4000, 3)), np.zeros((4000, 3)), np.full(4000, 1.0),
                             np.ones(4000), lossy, np.random.default_rng(1))  # fmt: skip
    assert not np.isnan(d).any()
    assert np.isnan(px[:, 0]).mean() == pytest.approx(0.5, abs=0.03)


def test_tof_noise_follows_the_firmware_law() -> None:
    p = FlowDeckParams()
    assert float(tof_sigma(2.5, p)) == pytest.approx(0.005)
    rng = np.random.default_rng(7)
    for h in (1.0, 3.5):
        _, d = flowdeck_measure(np.zeros((20000, 3)), np.zeros((20000, 3)), np.full(20000, h),
                                np.ones(20000), p, rng)  # fmt: skip
        law = 0.0025 * (1.0 + math.exp(2.92 * (h - 2.5)))
        assert np.std(d - h) == pytest.approx(law, rel=0.03)


@pytest.mark.parametrize("h", [0.5, 1.5, 3.0])
def test_flow_velocity_noise_matches_the_derived_law(h: float) -> None:
    """Pixel noise, gyro noise over one update and ranger scale error, against Monte Carlo."""
    p = FlowDeckParams()
    n_g = 2.4e-4
    rng = np.random.default_rng(11)
    m = 20000
    v = np.tile([0.8, 0.0, 0.0], (m, 1))
    px, d = flowdeck_measure(v, np.zeros((m, 3)), np.full(m, h), np.ones(m), p, rng)
    gyro = n_g / math.sqrt(p.period) * rng.standard_normal((m, 3))
    err = flow_velocity(px, d, gyro, p) - v[:, :2]
    law_x = float(flow_velocity_std(h, p, speed=0.8, gyro_noise_density=n_g))
    law_y = float(flow_velocity_std(h, p, speed=0.0, gyro_noise_density=n_g))
    assert np.std(err[:, 0]) == pytest.approx(law_x, rel=0.03)
    assert np.std(err[:, 1]) == pytest.approx(law_y, rel=0.03)
    # the pixel term dominates and grows linearly with the height
    assert law_y == pytest.approx(h * 0.2 * 0.71674 / (0.01 * 35.0), rel=0.01)


def test_measuring_draws_fixed_shapes_whatever_the_validity() -> None:
    p = FlowDeckParams()
    a, b = np.random.default_rng(4), np.random.default_rng(4)
    flowdeck_measure(np.zeros((3, 3)), np.zeros((3, 3)), np.full(3, 9.0), np.ones(3), p, a)
    flowdeck_measure(np.zeros((3, 3)), np.zeros((3, 3)), np.full(3, 1.0), np.ones(3), p, b)
    assert a.random() == b.random()


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [("rate_hz", 0.0, "rate_hz"), ("pixel_sigma", -1.0, "pixel_sigma"),
     ("d_min", 5.0, "below d_max"), ("dropout", 1.0, "dropout")],
)  # fmt: skip
def test_invalid_parameters_are_rejected(field: str, value: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        FlowDeckParams(**{field: value})


def test_a_deck_facing_away_from_the_floor_is_rejected() -> None:
    with pytest.raises(ValueError, match="r22"):
        flow_pixels(np.zeros((1, 3)), np.zeros((1, 3)), [1.0], [-0.5], FlowDeckParams())
