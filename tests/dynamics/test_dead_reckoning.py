"""Tests of strapdown dead reckoning (dynamics.dead_reckoning)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dynamics.dead_reckoning import (
    DeadReckoningState,
    calibrate_biases,
    dead_reckon,
    init_dead_reckoning,
    read_displacement,
)
from dynamics.imu import ImuParams, ImuState, imu_measure
from dynamics.llc import init_llc_state
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import hover_state, rotation_matrix
from dynamics.rollout import rollout
from ephemeral.errors import ShapeError

P = CrazyflieParams()
LP = LLCParams()
DT = 1.0 / 500.0


def test_noise_free_imu_reproduces_the_flown_trajectory() -> None:
    rng = np.random.default_rng(0)
    q = hover_state(rng.normal(size=(5, 3)), P, yaw=rng.uniform(-3, 3, 5))
    s = init_llc_state(q)
    dr = init_dead_reckoning(q.rpy, q.vel)
    start = q.pos.copy()
    total = np.zeros((5, 3))
    for _ in range(40):
        sp = q.pos + rng.uniform(-0.3, 0.3, (5, 3))
        q, s, rec = rollout(q, s, sp, None, 29, DT, P, LP)
        dr = dead_reckon(dr, rec.f_B, rec.omega_B, DT, g=P.gravity)
        du, dr = read_displacement(dr)
        total += du
    moved = np.abs(q.pos - start).max()
    assert moved > 0.1
    # O is aligned with W at the start, so with perfect samples u sums to the true motion;
    # the residual is the attitude-integration error (second order in the step).
    np.testing.assert_allclose(total, q.pos - start, atol=1e-4 * moved)
    np.testing.assert_allclose(dr.p_O, q.pos - start, atol=1e-4 * moved)
    np.testing.assert_allclose(dr.v_O, q.vel, atol=1e-3)


def _fly(q, s, dr, vel_sp, n_blocks, gyro_bias_z):
    """Fly n_blocks of 29 sub-steps; the IMU is perfect except a gyro z bias."""
    for _ in range(n_blocks):
        q, s, rec = rollout(q, s, None, np.array([vel_sp]), 29, DT, P, LP)
        gyr = rec.omega_B + np.array([0.0, 0.0, gyro_bias_z])
        dr = dead_reckon(dr, rec.f_B, gyr, DT, g=P.gravity)
    return q, s, dr


def test_gyro_z_bias_rotates_the_displacements_seen_in_o() -> None:
    """Hovering with a yaw-rate bias eps for 4 s turns frame O by 4 eps relative to W; a later
    flight along +x in W then appears in O along the heading angle +4 eps."""
    eps, n_hover = 0.05, 69  # 69 blocks of 29 steps = 4.0 s
    q = hover_state(np.zeros((1, 3)), P)
    s = init_llc_state(q)
    dr = init_dead_reckoning(q.rpy, q.vel)
    q, s, dr = _fly(q, s, dr, [0.0, 0.0, 0.0], n_hover, eps)
    psi = eps * n_hover * 29 * DT
    assert np.abs(dr.v_O).max() < 1e-9  # level hover: the yaw error alone is harmless
    _, dr = read_displacement(dr)
    start = q.pos.copy()
    q, s, dr = _fly(q, s, dr, [0.5, 0.0, 0.0], 40, 0.0)
    du, dr = read_displacement(dr)
    du_W = q.pos - start
    assert abs(du_W[0, 1]) < 1e-9 and du_W[0, 0] > 0.5
    np.testing.assert_allclose(du, du_W @ rotation_matrix([0.0, 0.0, psi]).T, atol=1e-5)
    assert math.atan2(du[0, 1], du[0, 0]) == pytest.approx(psi, abs=1e-4)


def _tilt(R: np.ndarray) -> float:
    return float(np.arccos(np.clip(R[0, 2, 2], -1.0, 1.0)))


def test_gyro_z_bias_during_a_manoeuvre_leaves_a_tilt_error() -> None:
    """A yaw-rate bias while pitched makes the pitch-back rotate about a turned axis, leaving a
    tilt error of about (peak pitch) x eps x (time pitched); level hover leaves none. The tilt
    error then drives a growing horizontal velocity error (not in the error model's laws)."""
    eps = 0.05
    q = hover_state(np.zeros((1, 3)), P)
    s = init_llc_state(q)
    dr = init_dead_reckoning(q.rpy, q.vel)
    _, _, hover = _fly(q, s, dr, [0.0, 0.0, 0.0], 40, eps)
    q2, _, moved = _fly(q, s, dr, [0.5, 0.0, 0.0], 40, eps)
    assert _tilt(hover.R_OB) < 1e-12
    true_tilt = float(np.hypot(q2.rpy[0, 0], q2.rpy[0, 1]))
    assert true_tilt < 1e-4  # cruising level
    assert _tilt(moved.R_OB) > 1e-3


def test_calibration_removes_constant_biases() -> None:
    imu = ImuParams(gyro_bias_std=0.0)
    bias = ImuState(np.tile([0.05, -0.03, 0.1], (400, 1)), np.tile([1e-3, -2e-3, 5e-4], (400, 1)))
    rng = np.random.default_rng(1)
    n_cal = 1000  # 2 s at 500 Hz
    f = np.broadcast_to([0.0, 0.0, P.gravity], (n_cal, 400, 3))
    acc, gyr = imu_measure(f, np.zeros_like(f), bias, imu, rng)
    ba, bg = calibrate_biases(acc, gyr, g=P.gravity)
    res_a = (ba - bias.accel_bias).ravel()
    res_g = (bg - bias.gyro_bias).ravel()
    sd_a = imu.accel_noise_density / math.sqrt(n_cal * DT)
    sd_g = imu.gyro_noise_density / math.sqrt(n_cal * DT)
    assert res_a.std() == pytest.approx(sd_a, rel=5 / math.sqrt(2 * res_a.size))
    assert res_g.std() == pytest.approx(sd_g, rel=5 / math.sqrt(2 * res_g.size))
    # Flying 0.5 s at hover: calibrated drift is far smaller than uncalibrated drift.
    acc, gyr = imu_measure(f[:250], np.zeros_like(f[:250]), bias, imu, rng)
    raw = init_dead_reckoning(np.zeros((400, 3)), np.zeros((400, 3)))
    cal = dataclasses.replace(raw, accel_bias=ba, gyro_bias=bg)
    e_raw = np.abs(dead_reckon(raw, acc, gyr, DT, g=P.gravity).p_O).mean()
    e_cal = np.abs(dead_reckon(cal, acc, gyr, DT, g=P.gravity).p_O).mean()
    assert e_cal < 0.1 * e_raw


def test_velocity_aiding_bounds_the_velocity_error() -> None:
    """With a noisy body-velocity measurement the velocity error stays at the measurement
    noise; pure inertial integration with an accelerometer bias lets it grow as b t."""
    n, b, sigma_v = 2500, 0.02, 0.05
    rng = np.random.default_rng(2)
    acc = np.broadcast_to([b, 0.0, P.gravity], (n, 300, 3))
    gyr = np.zeros((n, 300, 3))
    vmeas = sigma_v * rng.standard_normal((n, 300, 3))
    st = init_dead_reckoning(np.zeros((300, 3)), np.zeros((300, 3)))
    aided = dead_reckon(st, acc, gyr, DT, g=P.gravity, vel_meas=vmeas)
    free = dead_reckon(st, acc, gyr, DT, g=P.gravity)
    assert free.v_O[:, 0].mean() == pytest.approx(b * n * DT, rel=1e-9)
    assert aided.v_O.std() == pytest.approx(sigma_v, rel=0.05)
    # Position error of the aided estimate: a random walk of the noise, std sigma_v dt sqrt(n).
    assert aided.p_O.std() == pytest.approx(sigma_v * DT * math.sqrt(n), rel=0.1)


def test_read_displacement_resets_only_the_accumulator() -> None:
    st = init_dead_reckoning(np.zeros((2, 3)), np.array([[1.0, 0, 0], [0, 2.0, 0]]))
    acc = np.broadcast_to([0.0, 0.0, P.gravity], (10, 2, 3))
    st = dead_reckon(st, acc, np.zeros((10, 2, 3)), 0.01, g=P.gravity)
    du, st2 = read_displacement(st)
    np.testing.assert_allclose(du, [[0.1, 0, 0], [0, 0.2, 0]], atol=1e-12)
    np.testing.assert_array_equal(st2.disp, 0.0)
    np.testing.assert_array_equal(st2.p_O, st.p_O)
    np.testing.assert_allclose(st.disp, du)  # the input state is not modified


def test_attitude_stays_a_rotation_and_matches_constant_rate() -> None:
    st = init_dead_reckoning(np.zeros((1, 3)), np.zeros((1, 3)))
    w = np.array([0.3, -0.2, 0.5])
    n = 1000
    gyr = np.broadcast_to(w, (n, 1, 3))
    st = dead_reckon(st, np.zeros((n, 1, 3)), gyr, DT)
    R = st.R_OB[0]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    theta = np.linalg.norm(w) * n * DT
    axis = w / np.linalg.norm(w)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    expected = np.eye(3) + math.sin(theta) * K + (1 - math.cos(theta)) * K @ K
    np.testing.assert_allclose(R, expected, atol=1e-10)


def test_frame_o_starts_aligned_with_w() -> None:
    rpy = np.array([[0.1, -0.2, 1.3]])
    st = init_dead_reckoning(rpy, np.zeros((1, 3)))
    np.testing.assert_allclose(st.R_OB, rotation_matrix(rpy))
    np.testing.assert_array_equal(st.p_O, 0.0)


def test_bad_input_is_rejected_and_state_kept() -> None:
    st = init_dead_reckoning(np.zeros((2, 3)), np.zeros((2, 3)))
    good = np.zeros((4, 2, 3))
    with pytest.raises(ShapeError, match="accel_meas"):
        dead_reckon(st, np.zeros((4, 3, 3)), good, DT)
    with pytest.raises(ShapeError, match="gyro_meas"):
        dead_reckon(st, good, np.zeros((5, 2, 3)), DT)
    with pytest.raises(ShapeError, match="vel_meas"):
        dead_reckon(st, good, good, DT, vel_meas=np.zeros((4, 2, 2)))
    with pytest.raises(ValueError, match="dt"):
        dead_reckon(st, good, good, 0.0)
    with pytest.raises(ValueError, match="finite"):
        dead_reckon(st, np.full((4, 2, 3), np.nan), good, DT)
    with pytest.raises(ShapeError):
        calibrate_biases(np.zeros((0, 2, 3)), np.zeros((0, 2, 3)))
    with pytest.raises(ShapeError, match="v_O"):
        DeadReckoningState(st.R_OB, np.zeros((3, 3)), st.p_O, st.disp, st.accel_bias,
                           st.gyro_bias)  # fmt: skip
    np.testing.assert_array_equal(st.disp, 0.0)


@pytest.mark.parametrize("aided", [False, True])
def test_numba_and_numpy_backends_agree(aided: bool) -> None:
    pytest.importorskip("numba")
    rng = np.random.default_rng(8)
    st = init_dead_reckoning(0.2 * rng.normal(size=(3, 4, 3)), rng.normal(size=(3, 4, 3)))
    st = dataclasses.replace(st, accel_bias=0.1 * rng.normal(size=(3, 4, 3)),
                             gyro_bias=0.01 * rng.normal(size=(3, 4, 3)))  # fmt: skip
    acc = rng.normal(size=(57, 3, 4, 3)) + np.array([0.0, 0.0, 9.81])
    gyr = rng.normal(size=(57, 3, 4, 3))
    gyr[:3] = 1e-7 * rng.normal(size=(3, 3, 4, 3))  # exercise the small-angle branch
    vm = rng.normal(size=(57, 3, 4, 3)) if aided else None
    a = dead_reckon(st, acc, gyr, DT, vel_meas=vm, backend="numba")
    b = dead_reckon(st, acc, gyr, DT, vel_meas=vm, backend="numpy")
    for name in ("R_OB", "v_O", "p_O", "disp"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-9)
    assert np.abs(a.p_O).max() > 0.01
    with pytest.raises(ValueError, match="backend"):
        dead_reckon(st, acc, gyr, DT, backend="gpu")


def test_convenience_forms() -> None:
    """QuadState start, held velocity measurement, rpy readout and the take_increment alias."""
    from dynamics.dead_reckoning import take_increment

    q = hover_state(np.zeros((2, 3)), P, yaw=[0.3, -1.0])
    st = init_dead_reckoning(q)
    np.testing.assert_allclose(st.rpy, q.rpy, atol=1e-12)
    acc = np.broadcast_to([0.0, 0.0, P.gravity], (10, 2, 3))
    vb = np.array([[0.2, 0.0, 0.0], [0.0, 0.1, 0.0]])
    held = dead_reckon(st, acc, np.zeros((10, 2, 3)), DT, vel_meas=vb)
    full = dead_reckon(st, acc, np.zeros((10, 2, 3)), DT, vel_meas=np.broadcast_to(vb, (10, 2, 3)))
    np.testing.assert_array_equal(held.p_O, full.p_O)
    du, _ = take_increment(held)
    np.testing.assert_allclose(du, 10 * DT * (vb[:, None, :] @ st.R_OB.transpose(0, 2, 1))[:, 0])
    with pytest.raises(ValueError, match="vel_W"):
        init_dead_reckoning(q, np.zeros((2, 3)))
