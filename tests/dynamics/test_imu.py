"""Tests of the IMU model (dynamics.imu). Statistical bands are about 5 standard errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynamics.imu import ImuParams, ImuState, imu_advance, imu_init, imu_measure
from dynamics.llc import init_llc_state
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import hover_state
from dynamics.rollout import rollout
from ephemeral.errors import ShapeError


def test_imu_at_rest_reads_plus_g_on_body_z() -> None:
    p = CrazyflieParams()
    q = hover_state(np.zeros((4, 3)), p)
    _, _, rec = rollout(q, init_llc_state(q), q.pos, None, 50, 0.002, p, LLCParams())
    imu = ImuParams()
    st = imu_init((4,), imu, np.random.default_rng(0))
    acc, _gyr = imu_measure(rec.f_B, rec.omega_B, st, imu, np.random.default_rng(1))
    n = acc.shape[0] * 4
    sd = imu.accel_noise_density * math.sqrt(imu.rate_hz)
    mean = acc.reshape(-1, 3).mean(axis=0)
    np.testing.assert_allclose(mean, [0.0, 0.0, p.gravity], atol=5 * sd / math.sqrt(n))


@pytest.mark.parametrize("rate", [100.0, 1000.0])
def test_white_noise_std_is_density_times_root_rate(rate: float) -> None:
    p = ImuParams(rate_hz=rate, gyro_bias_std=0.0)
    st = imu_init((50,), p, np.random.default_rng(0))
    f = np.zeros((400, 50, 3))
    acc, gyr = imu_measure(f, f, st, p, np.random.default_rng(2))
    n = acc.size
    assert acc.std() / (p.accel_noise_density * math.sqrt(rate)) == pytest.approx(
        1.0, abs=5 / math.sqrt(2 * n)
    )
    assert gyr.std() / (p.gyro_noise_density * math.sqrt(rate)) == pytest.approx(
        1.0, abs=5 / math.sqrt(2 * n)
    )


def test_bias_is_constant_in_a_block_and_random_walks_between() -> None:
    p = ImuParams(accel_noise_density=0.0, gyro_noise_density=0.0, accel_bias_std=0.05,
                  accel_bias_rw=0.01, gyro_bias_rw=0.002)  # fmt: skip
    st = imu_init((20000,), p, np.random.default_rng(0))
    acc, _gyr = imu_measure(np.zeros((3, 20000, 3)), np.zeros((3, 20000, 3)), st, p,
                           np.random.default_rng(1))  # fmt: skip
    np.testing.assert_array_equal(acc[0], acc[2])
    np.testing.assert_array_equal(acc[0], st.accel_bias)
    st2 = imu_advance(st, p, 4.0, np.random.default_rng(3))
    n = st.accel_bias.size
    da = (st2.accel_bias - st.accel_bias).std()
    dg = (st2.gyro_bias - st.gyro_bias).std()
    assert da / (0.01 * 2.0) == pytest.approx(1.0, abs=5 / math.sqrt(2 * n))
    assert dg / (0.002 * 2.0) == pytest.approx(1.0, abs=5 / math.sqrt(2 * n))
    assert st.accel_bias.std() == pytest.approx(0.05, rel=5 / math.sqrt(2 * n))


def test_measure_does_not_change_state_and_is_reproducible() -> None:
    p = ImuParams(accel_bias_std=0.1)
    st = imu_init((3,), p, np.random.default_rng(0))
    before = st.accel_bias.copy()
    f = np.zeros((5, 3, 3))
    a1, _ = imu_measure(f, f, st, p, np.random.default_rng(9))
    a2, _ = imu_measure(f, f, st, p, np.random.default_rng(9))
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(st.accel_bias, before)


def test_bad_imu_input() -> None:
    p = ImuParams()
    st = imu_init((3,), p, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    with pytest.raises(ShapeError, match="f_B"):
        imu_measure(np.zeros((5, 4, 3)), np.zeros((5, 4, 3)), st, p, rng)
    with pytest.raises(ShapeError, match="f_B"):
        imu_measure(np.zeros((5, 3, 3)), np.zeros((4, 3, 3)), st, p, rng)
    with pytest.raises(ValueError, match="finite"):
        imu_measure(np.full((3, 3), np.nan), np.zeros((3, 3)), st, p, rng)
    with pytest.raises(ValueError, match="duration"):
        imu_advance(st, p, -1.0, rng)
    with pytest.raises(ValueError, match="accel_noise_density"):
        ImuParams(accel_noise_density=-1.0)
    with pytest.raises(ValueError, match="rate_hz"):
        ImuParams(rate_hz=0.0)
    with pytest.raises(ShapeError):
        ImuState(np.zeros((3, 3)), np.zeros((2, 3)))
