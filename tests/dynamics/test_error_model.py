"""Monte Carlo checks of the double-integration error laws (dynamics.error_model).

Every check integrates IMU samples of a hovering drone (true specific force +g on body z, zero
rate, so the true displacement is zero) through :func:`dynamics.dead_reckoning.dead_reckon`
with one error source switched on, over a window of T = 0.5 s (the seed's t_thr) at 500 Hz,
starting from zero navigation error. Seeds are fixed; a sample of n errors estimates a std
with relative standard error 1/sqrt(2 n), under 1 % here, so the 5 % bands hold with a
wide margin while still failing a wrong exponent or constant.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dynamics.dead_reckoning import dead_reckon, init_dead_reckoning
from dynamics.error_model import (
    displacement_error_bias,
    displacement_error_std,
    inertial_velocity_error_std,
)
from dynamics.imu import ImuParams, ImuState, imu_advance, imu_init, imu_measure

G = 9.81
T = 0.5
RATE = 500.0
RUNS = 4000
QUIET = ImuParams(accel_noise_density=0.0, gyro_noise_density=0.0, gyro_bias_std=0.0,
                  rate_hz=RATE)  # fmt: skip


def _window_error(
    imu: ImuParams,
    state: ImuState,
    seed: int,
    *,
    v0: np.ndarray | None = None,
    duration: float = T,
    rate: float = RATE,
) -> np.ndarray:
    """(RUNS, 3) position error after ``duration`` of hover dead reckoning."""
    rng = np.random.default_rng(seed)
    runs = state.accel_bias.shape[0]
    n = round(duration * rate)
    dt = 1.0 / rate
    dr = init_dead_reckoning(np.zeros((runs, 3)), np.zeros((runs, 3)) if v0 is None else v0)
    f = np.zeros((1, runs, 3))
    f[..., 2] = G
    w = np.zeros((1, runs, 3))
    if imu.accel_bias_rw == 0.0 and imu.gyro_bias_rw == 0.0:
        acc, gyr = imu_measure(np.repeat(f, n, 0), np.repeat(w, n, 0), state, imu, rng)
        return dead_reckon(dr, acc, gyr, dt, g=G).p_O
    for _ in range(n):  # biases random-walk between samples
        acc, gyr = imu_measure(f, w, state, imu, rng)
        dr = dead_reckon(dr, acc, gyr, dt, g=G)
        state = imu_advance(state, imu, dt, rng)
    return dr.p_O


def _zero_state(runs: int = RUNS) -> ImuState:
    return ImuState(np.zeros((runs, 3)), np.zeros((runs, 3)))


def test_white_accelerometer_noise_law() -> None:
    imu = dataclasses.replace(QUIET, accel_noise_density=1.7e-3)
    err = _window_error(imu, _zero_state(), seed=1)
    law = float(displacement_error_std(T, accel_noise_density=1.7e-3))
    assert err.std(axis=0) == pytest.approx(np.full(3, law), rel=0.05)
    assert law == pytest.approx(1.7e-3 * T**1.5 / math.sqrt(3))


def test_constant_accelerometer_bias_law() -> None:
    b = np.array([0.02, -0.05, 0.01])
    err = _window_error(QUIET, ImuState(np.tile(b, (10, 1)), np.zeros((10, 3))), seed=2)
    np.testing.assert_allclose(err, np.tile(displacement_error_bias(T, accel_bias=b), (10, 1)),
                               rtol=0.05)  # fmt: skip
    # A bias that is constant in each run but random across runs is a spread, not a mean.
    imu = dataclasses.replace(QUIET, accel_bias_std=0.03)
    err = _window_error(imu, imu_init((RUNS,), imu, np.random.default_rng(3)), seed=4)
    law = float(displacement_error_std(T, accel_bias=0.03))
    assert err.std(axis=0) == pytest.approx(np.full(3, law), rel=0.05)
    assert np.abs(err.mean(axis=0)).max() < 5 * law / math.sqrt(RUNS)


@pytest.mark.slow
def test_accelerometer_bias_random_walk_law() -> None:
    imu = dataclasses.replace(QUIET, accel_bias_rw=0.05)
    err = _window_error(imu, _zero_state(2000), seed=5)
    law = float(displacement_error_std(T, accel_bias_rw=0.05))
    assert err.std(axis=0) == pytest.approx(np.full(3, law), rel=0.05)
    assert law == pytest.approx(0.05 * T**2.5 / math.sqrt(20))


def test_initial_velocity_error_law() -> None:
    rng = np.random.default_rng(6)
    v0 = 0.04 * rng.standard_normal((RUNS, 3))
    err = _window_error(QUIET, _zero_state(), seed=7, v0=v0)
    law = float(displacement_error_std(T, velocity_error_std=0.04))
    assert err.std(axis=0) == pytest.approx(np.full(3, law), rel=0.05)


def test_gyro_bias_law_through_tilt() -> None:
    e = 0.01  # rad/s
    state = ImuState(np.zeros((2, 3)), np.array([[0.0, e, 0.0], [e, 0.0, 0.0]]))
    err = _window_error(QUIET, state, seed=8)
    law = float(displacement_error_bias(T, gyro_bias=e, g=G))
    # A bias about body y moves the estimate along +x; one about body x along -y.
    assert err[0, 0] == pytest.approx(law, rel=0.05)
    assert err[1, 1] == pytest.approx(-law, rel=0.05)
    assert abs(err[0, 2]) < 0.01 * law  # no first-order vertical effect
    # Random gyro bias across runs: a spread on x and y.
    imu = dataclasses.replace(QUIET, gyro_bias_std=e)
    err = _window_error(imu, imu_init((RUNS,), imu, np.random.default_rng(9)), seed=10)
    law_std = float(displacement_error_std(T, gyro_bias=e, g=G))
    assert err[:, :2].std(axis=0) == pytest.approx(np.full(2, law_std), rel=0.05)


@pytest.mark.slow
def test_combined_model() -> None:
    """All sources at once: means from the known biases, spread from the random terms."""
    runs = 2000
    rng = np.random.default_rng(11)
    imu = ImuParams(accel_noise_density=5e-3, gyro_noise_density=0.0, accel_bias_rw=0.05,
                    rate_hz=RATE, gyro_bias_std=0.0)  # fmt: skip
    known_a, known_g = 0.01, 0.004
    spread_a, spread_g, dv = 0.02, 0.01, 0.01
    accel_bias = np.zeros((runs, 3))
    accel_bias[:, 0] = known_a
    accel_bias += spread_a * rng.standard_normal((runs, 3))
    gyro_bias = np.zeros((runs, 3))
    gyro_bias[:, 1] = known_g
    gyro_bias += spread_g * rng.standard_normal((runs, 3))
    v0 = dv * rng.standard_normal((runs, 3))
    err = _window_error(imu, ImuState(accel_bias, gyro_bias), seed=12, v0=v0)
    mean = float(displacement_error_bias(T, accel_bias=known_a, gyro_bias=known_g, g=G))
    std = float(displacement_error_std(T, accel_noise_density=5e-3, accel_bias=spread_a,
                                       accel_bias_rw=0.05, velocity_error_std=dv,
                                       gyro_bias=spread_g, g=G))  # fmt: skip
    assert err[:, 0].mean() == pytest.approx(mean, rel=0.10)
    assert err[:, :2].std(axis=0) == pytest.approx(np.full(2, std), rel=0.10)
    # Every term matters in this mix: dropping the largest one misses the 10 % band.
    smaller = float(
        displacement_error_std(
            T,
            accel_noise_density=5e-3,
            accel_bias=spread_a,
            accel_bias_rw=0.05,
            gyro_bias=spread_g,
            g=G,
        )
    )
    assert smaller < 0.9 * err[:, 0].std()  # fmt: skip


def test_velocity_error_growth_of_free_inertial_flight() -> None:
    """From zero error, pure inertial flight gains velocity error with std
    sqrt(N_a^2 t + (g N_g)^2 t^3 / 3) (accelerometer white noise, gyro angle random walk)."""
    rate, duration, runs = 100.0, 20.0, 300
    imu = ImuParams(rate_hz=rate, gyro_bias_std=0.0)  # BMI088-like noise densities
    rng = np.random.default_rng(13)
    dr = init_dead_reckoning(np.zeros((runs, 3)), np.zeros((runs, 3)))
    n = round(duration * rate)
    f = np.zeros((n, runs, 3))
    f[..., 2] = G
    acc, gyr = imu_measure(f, np.zeros_like(f), _zero_state(runs), imu, rng)
    dr = dead_reckon(dr, acc, gyr, 1.0 / rate, g=G)
    law = float(inertial_velocity_error_std(duration, accel_noise_density=1.7e-3,
                                            gyro_noise_density=2.4e-4, g=G))  # fmt: skip
    assert dr.v_O[:, :2].std() == pytest.approx(law, rel=0.1)


@pytest.mark.xfail(
    strict=True,
    reason="seed Sec. 2.1: 'this influence is limited, since integration times are small'. "
    "With pure inertial dead reckoning the velocity error at the window start grows as "
    "g N_g t^1.5 / sqrt(3); after 60 s of flight (BMI088-like gyro noise) a 0.5 s window's "
    "displacement error has std ~0.3 m, comparable to s_thr = 0.35 m.",
)
def test_seed_claim_window_error_stays_small_after_a_minute_of_flight() -> None:
    rate, t0, runs, s_thr = 100.0, 60.0, 200, 0.35
    imu = ImuParams(rate_hz=rate, gyro_bias_std=0.0)
    rng = np.random.default_rng(14)
    dr = init_dead_reckoning(np.zeros((runs, 3)), np.zeros((runs, 3)))
    n = round((t0 + T) * rate)
    f = np.zeros((n, runs, 3))
    f[..., 2] = G
    acc, gyr = imu_measure(f, np.zeros_like(f), _zero_state(runs), imu, rng)
    k0 = round(t0 * rate)
    dr = dead_reckon(dr, acc[:k0], gyr[:k0], 1.0 / rate, g=G)
    dr = dataclasses.replace(dr, disp=np.zeros_like(dr.disp))
    dr = dead_reckon(dr, acc[k0:], gyr[k0:], 1.0 / rate, g=G)
    window_error = dr.disp[:, :2]  # the hovering drone did not move
    assert window_error.std() < 0.1 * s_thr


def test_laws_reject_negative_parameters() -> None:
    with pytest.raises(ValueError, match="accel_noise_density"):
        displacement_error_std(1.0, accel_noise_density=-1.0)
    with pytest.raises(ValueError, match="T"):
        displacement_error_std(-1.0)
    with pytest.raises(ValueError, match="finite"):
        displacement_error_bias(1.0, accel_bias=np.nan)
    with pytest.raises(ValueError, match="gyro_noise_density"):
        inertial_velocity_error_std(1.0, gyro_noise_density=-1.0)
