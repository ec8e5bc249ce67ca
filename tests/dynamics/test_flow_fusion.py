"""IMU and flow-deck fusion: Riccati steady state, hover Monte Carlo against the laws."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dynamics.dead_reckoning import dead_reckon, init_dead_reckoning, read_displacement
from dynamics.flow_fusion import (
    FlowFusionState,
    FusionNoise,
    flow_schedule,
    fuse_flow,
    horizontal_steady_state,
    init_flow_fusion,
    samples_per_update,
    window_error_std,
)
from dynamics.flowdeck import FlowDeckParams, flow_velocity, flow_velocity_std, flowdeck_measure
from dynamics.imu import ImuParams, imu_init, imu_measure
from ephemeral.errors import ShapeError

DT = 0.002
DECK = FlowDeckParams()
IMU = ImuParams(gyro_bias_std=0.0)


def _noise(p0: float = 1e-6) -> FusionNoise:
    return dataclasses.replace(FusionNoise.from_imu(IMU), p0_velocity=p0, p0_bias=p0)


def _hover_blocks(n_agents: int, h: float, seconds: float, rng: np.random.Generator,
                  noise: FusionNoise, dr=None, fs=None):  # type: ignore[no-untyped-def]
    """Hovering drones (true v = 0, omega = 0, level at height h) in blocks of 50 samples."""
    ist = imu_init((n_agents,), IMU, rng)
    dr = init_dead_reckoning(np.zeros((n_agents, 3)), np.zeros((n_agents, 3))) if dr is None else dr
    fs = init_flow_fusion((n_agents,), noise) if fs is None else fs
    per = samples_per_update(DT, DECK)
    for _ in range(round(seconds / (50 * DT))):
        f = np.broadcast_to([0.0, 0.0, 9.81], (50, n_agents, 3))
        acc, gyr = imu_measure(f, np.zeros((50, n_agents, 3)), ist, IMU, rng)
        ks = flow_schedule(fs.clock, 50, per)
        m = len(ks)
        px, d = flowdeck_measure(np.zeros((m, n_agents, 3)), np.zeros((m, n_agents, 3)),
                                 np.full((m, n_agents), h), np.ones((m, n_agents)), DECK, rng)
        vel = flow_velocity(px, d, gyr[ks], DECK)
        dr, fs = fuse_flow(dr, fs, (acc, gyr), DT, vel, d, DECK, noise)
    return dr, fs


def test_steady_state_is_a_fixed_point_of_the_filter_cycle() -> None:
    """One predict / update cycle of the covariance leaves the steady state unchanged."""
    noise = _noise(0.01)
    T = DECK.period
    F = np.array([[1.0, -T], [0.0, 1.0]])
    qa, qb = noise.accel_noise_density**2, noise.bias_density**2
    Q = np.array([[qa * T + qb * T**3 / 3, -qb * T**2 / 2], [-qb * T**2 / 2, qb * T]])
    r = float(flow_velocity_std(1.5, DECK, gyro_noise_density=noise.gyro_noise_density)) ** 2
    P, K = horizontal_steady_state(1.5, DECK, noise)
    prior = F @ P @ F.T + Q
    gain = prior[:, 0] / (prior[0, 0] + r)
    post = prior - np.outer(gain, gain) * (prior[0, 0] + r)
    np.testing.assert_allclose(post, P, rtol=1e-6)
    np.testing.assert_allclose(gain, K, rtol=1e-6)
    # the same filter run in the batch converges to it
    fs = init_flow_fusion((1,), noise)
    from dynamics.flow_fusion import _predict, _scalar_update

    Ph = fs.P_h
    for _ in range(20000):
        _, Ph = _scalar_update(_predict(Ph, F, Q), np.array([r]), np.array([True]))
    np.testing.assert_allclose(Ph[0], P, rtol=1e-3)


def test_hover_velocity_and_height_errors_match_the_filter_and_the_window_law() -> None:
    """The strapdown's real tilt leak is the random-walk bias the filter assumes."""
    h = 1.5
    noise = _noise()
    rng = np.random.default_rng(2024)
    dr, fs = _hover_blocks(200, h, 8.0, rng, noise)
    v_err = dr.v_O[:, :2].ravel()  # truth is zero
    assert np.std(v_err) == pytest.approx(float(np.sqrt(fs.P_h[0, 0, 0])), rel=0.12)
    h_err = fs.h_ref + dr.p_O[:, 2] - h
    assert np.std(h_err) == pytest.approx(float(np.sqrt(fs.P_z[0, 0, 0])), rel=0.12)
    _, dr = read_displacement(dr)
    dr, fs = _hover_blocks(200, h, 4.0, rng, noise, dr, fs)
    law = window_error_std(h, DECK, noise, 4.0)
    assert np.std(dr.disp[:, :2]) == pytest.approx(law, rel=0.2)
    # and the flow deck beats pure inertial dead reckoning by far over the same 12 s
    assert law < 0.15


def test_window_error_grows_with_height_and_window() -> None:
    noise = _noise(0.01)
    w = [[window_error_std(h, DECK, noise, t) for t in (0.5, 4.0)] for h in (0.5, 1.5, 3.0)]
    assert w[0][0] < w[1][0] < w[2][0]
    assert all(row[0] < row[1] for row in w)


def test_splitting_a_block_changes_nothing() -> None:
    """Two 29-sample blocks give the bits of one 58-sample block (the flow clock carries)."""
    rng = np.random.default_rng(9)
    noise = _noise(0.01)
    n = 4
    acc = np.array([0.0, 0.0, 9.81]) + 0.05 * rng.standard_normal((58, n, 3))
    gyr = 0.01 * rng.standard_normal((58, n, 3))
    per = samples_per_update(DT, DECK)
    ks = flow_schedule(0, 58, per)
    vel = 0.1 * rng.standard_normal((len(ks), n, 2))
    dist = rng.uniform(0.5, 2.0, (len(ks), n))
    dr0 = init_dead_reckoning(np.zeros((n, 3)), np.zeros((n, 3)))
    fs0 = init_flow_fusion((n,), noise)
    whole, fs_w = fuse_flow(dr0, fs0, (acc, gyr), DT, vel, dist, DECK, noise)
    m1 = len(flow_schedule(0, 29, per))
    half, fs_h = fuse_flow(dr0, fs0, (acc[:29], gyr[:29]), DT, vel[:m1], dist[:m1], DECK, noise)
    half, fs_h = fuse_flow(half, fs_h, (acc[29:], gyr[29:]), DT, vel[m1:], dist[m1:], DECK, noise)
    for name in ("R_OB", "v_O", "p_O", "disp", "accel_bias"):
        assert np.array_equal(getattr(whole, name), getattr(half, name)), name
    assert np.array_equal(fs_w.P_h, fs_h.P_h) and fs_w.clock == fs_h.clock == 58


def test_backends_agree() -> None:
    rng = np.random.default_rng(10)
    noise = _noise(0.01)
    acc = np.array([0.0, 0.0, 9.81]) + 0.05 * rng.standard_normal((40, 3, 3))
    gyr = 0.01 * rng.standard_normal((40, 3, 3))
    m = len(flow_schedule(0, 40, 5))
    vel, dist = 0.1 * rng.standard_normal((m, 3, 2)), rng.uniform(0.5, 2.0, (m, 3))
    dr0 = init_dead_reckoning(np.zeros((3, 3)), np.zeros((3, 3)))
    fs0 = init_flow_fusion((3,), noise)
    a, _ = fuse_flow(dr0, fs0, (acc, gyr), DT, vel, dist, DECK, noise, backend="numba")
    b, _ = fuse_flow(dr0, fs0, (acc, gyr), DT, vel, dist, DECK, noise, backend="numpy")
    np.testing.assert_allclose(a.v_O, b.v_O, atol=1e-9)
    np.testing.assert_allclose(a.disp, b.disp, atol=1e-9)


def test_invalid_readings_leave_pure_dead_reckoning_and_grow_the_covariance() -> None:
    rng = np.random.default_rng(12)
    noise = _noise(0.01)
    acc = np.array([0.0, 0.0, 9.81]) + 0.05 * rng.standard_normal((20, 2, 3))
    gyr = 0.01 * rng.standard_normal((20, 2, 3))
    dr0 = init_dead_reckoning(np.zeros((2, 3)), np.zeros((2, 3)))
    fs0 = init_flow_fusion((2,), noise)
    nan_v, nan_d = np.full((4, 2, 2), np.nan), np.full((4, 2), np.nan)
    fused, fs = fuse_flow(dr0, fs0, (acc, gyr), DT, nan_v, nan_d, DECK, noise)
    plain = dead_reckon(dr0, acc, gyr, DT)
    np.testing.assert_allclose(fused.v_O, plain.v_O, atol=1e-12)
    np.testing.assert_allclose(fused.disp, plain.disp, atol=1e-12)
    assert np.all(fs.P_h[:, 0, 0] > fs0.P_h[:, 0, 0])
    assert np.isnan(fs.h_ref).all()


def test_wrong_update_count_is_rejected_and_leaves_the_state() -> None:
    noise = _noise(0.01)
    dr0 = init_dead_reckoning(np.zeros((1, 3)), np.zeros((1, 3)))
    fs0 = init_flow_fusion((1,), noise)
    acc, gyr = np.tile([0.0, 0.0, 9.81], (10, 1, 1)), np.zeros((10, 1, 3))
    with pytest.raises(ShapeError, match="2 updates"):
        fuse_flow(dr0, fs0, (acc, gyr), DT, np.zeros((3, 1, 2)), np.ones((3, 1)), DECK, noise)
    assert fs0.clock == 0
    with pytest.raises(ValueError, match="whole number"):
        samples_per_update(0.003, DECK)
    with pytest.raises(ShapeError, match="P_h"):
        FlowFusionState(np.zeros((2, 2, 2)), np.zeros((1, 3, 3)), np.zeros(1))
