"""Tests of the cascaded low-level controller (dynamics.llc)."""

from __future__ import annotations

import numpy as np
import pytest

from dynamics.llc import LLCState, init_llc_state, llc_command
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import QuadState, hover_state, rotation_matrix
from dynamics.rollout import rollout
from ephemeral.errors import ShapeError

P = CrazyflieParams()
LP = LLCParams()
DT = 1.0 / 500.0


def test_at_set_point_commands_hover() -> None:
    q = hover_state(np.array([[1.0, 2.0, 3.0]]), P, yaw=0.4)
    out = llc_command(q, init_llc_state(q), q.pos, None, DT, P, LP)
    assert out.thrust_cmd[0] == pytest.approx(P.hover_thrust)
    np.testing.assert_allclose(out.rpy_cmd[0, :2], 0.0, atol=1e-15)
    assert out.rpy_cmd[0, 2] * P.att_dc_gain[2] == pytest.approx(0.4)


def test_tilt_command_is_saturated() -> None:
    q = hover_state(np.zeros((2, 3)), P)
    vel_sp = np.array([[50.0, -50.0, 0.0], [0.0, 0.0, 0.0]])
    out = llc_command(q, init_llc_state(q), None, vel_sp, DT, P, LP)
    tilt = out.rpy_cmd[0, :2] * np.array(P.att_dc_gain[:2])
    # The set-point is first capped at 1 m/s; kp 25 deg per m/s then asks 25 deg, capped at 20.
    np.testing.assert_allclose(np.abs(tilt), LP.tilt_max, rtol=1e-12)
    assert tilt[1] > 0.0 and tilt[0] > 0.0  # +x needs +pitch; -y needs +roll
    np.testing.assert_allclose(out.rpy_cmd[1], 0.0, atol=1e-15)


def test_velocity_set_point_is_capped() -> None:
    q = hover_state(np.zeros((1, 3)), P)
    far = np.array([[30.0, -30.0, 30.0]])
    q2, _, _rec = rollout(q, init_llc_state(q), far, None, 2500, DT, P, LP)
    assert np.all(np.abs(q2.vel) < LP.vel_max * 1.05)
    assert np.all(np.abs(q2.vel) > LP.vel_max * 0.95)


def test_velocity_set_point_is_tracked() -> None:
    q = hover_state(np.zeros((3, 3)), P, yaw=[0.0, 1.0, -2.0])
    vsp = np.array([[0.3, 0.0, 0.0], [0.0, -0.4, 0.1], [0.2, 0.2, -0.2]])
    q2, _, _ = rollout(q, init_llc_state(q), None, vsp, 2500, DT, P, LP)
    np.testing.assert_allclose(q2.vel, vsp, atol=0.01 * 0.4)


def test_position_set_point_is_reached() -> None:
    rng = np.random.default_rng(5)
    q = hover_state(rng.normal(size=(4, 3)), P, yaw=rng.uniform(-3, 3, 4))
    sp = q.pos + rng.uniform(-0.5, 0.5, (4, 3))
    q2, _, _ = rollout(q, init_llc_state(q), sp, None, 3000, DT, P, LP)
    np.testing.assert_allclose(q2.pos, sp, atol=5e-3)
    np.testing.assert_allclose(q2.vel, 0.0, atol=5e-3)


def test_closed_loop_is_equivariant_under_rotation_about_z() -> None:
    """Rotating the initial heading and the set-point by psi rotates the trajectory by psi."""
    psi = 0.9
    Rz = rotation_matrix([0.0, 0.0, psi])
    q1 = hover_state(np.zeros((1, 3)), P)
    q2 = hover_state(np.zeros((1, 3)), P, yaw=psi)
    sp = np.array([[0.4, -0.2, 0.1]])
    _a, _, ra = rollout(q1, init_llc_state(q1), sp, None, 800, DT, P, LP)
    _b, _, rb = rollout(q2, init_llc_state(q2), sp @ Rz.T, None, 800, DT, P, LP)
    np.testing.assert_allclose(rb.pos_W, ra.pos_W @ Rz.T, atol=1e-9)
    # Body-frame quantities do not change.
    np.testing.assert_allclose(rb.f_B, ra.f_B, atol=1e-9)


def test_integrator_is_clamped() -> None:
    q = hover_state(np.zeros((1, 3)), P)
    s = LLCState(np.zeros((1, 3)), np.zeros(1))
    lp = LLCParams(int_limit_xy=0.01, int_limit_z=0.02)
    for _ in range(100):
        s = llc_command(q, s, None, np.array([[1.0, -1.0, 1.0]]), DT, P, lp).state
    np.testing.assert_allclose(s.vel_int[0], [0.01, -0.01, 0.02])


def test_rejected_call_leaves_state_unchanged() -> None:
    q = hover_state(np.zeros((2, 3)), P)
    s = LLCState(np.full((2, 3), 0.1), np.zeros(2))
    before = s.vel_int.copy()
    with pytest.raises(ValueError, match="exactly one"):
        llc_command(q, s, np.zeros((2, 3)), np.zeros((2, 3)), DT, P, LP)
    with pytest.raises(ValueError, match="exactly one"):
        llc_command(q, s, None, None, DT, P, LP)
    with pytest.raises(ShapeError, match="pos_sp_W"):
        llc_command(q, s, np.zeros((3, 3)), None, DT, P, LP)
    with pytest.raises(ValueError, match="finite"):
        llc_command(q, s, None, np.full((2, 3), np.nan), DT, P, LP)
    with pytest.raises(ValueError, match="dt"):
        llc_command(q, s, np.zeros((2, 3)), None, -1.0, P, LP)
    with pytest.raises(ShapeError, match="llc_state"):
        llc_command(q, LLCState(np.zeros((3, 3)), np.zeros(3)), np.zeros((2, 3)), None, DT, P, LP)
    np.testing.assert_array_equal(s.vel_int, before)
    # A successful call does not modify its input either.
    llc_command(q, s, np.ones((2, 3)), None, DT, P, LP)
    np.testing.assert_array_equal(s.vel_int, before)


def test_thrust_compensates_tilt() -> None:
    q0 = hover_state(np.zeros((1, 3)), P)
    q = QuadState(q0.pos, q0.vel, np.array([[0.2, 0.1, 0.0]]), q0.rpy_rate, q0.thrust)
    out = llc_command(q, init_llc_state(q), None, np.zeros((1, 3)), DT, P, LP)
    assert out.thrust_cmd[0] * np.cos(0.2) * np.cos(0.1) == pytest.approx(P.hover_thrust)


@pytest.mark.parametrize(
    ("field", "value"),
    [("kp_pos", 0.0), ("vel_max", -1.0), ("tilt_max", 2.0), ("ki_vel", -0.1), ("kp_vz", np.nan)],
)
def test_llc_params_are_validated(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        LLCParams(**{field: value})  # type: ignore[arg-type]


def test_zeros_state_holds_yaw_zero() -> None:
    s = LLCState.zeros((2, 3))
    assert s.vel_int.shape == (2, 3, 3) and s.yaw_sp.shape == (2, 3)
    q = hover_state(np.zeros((2, 3, 3)), P, yaw=0.5)
    q2, _, _ = rollout(q, s, q.pos, None, 1500, DT, P, LP)
    np.testing.assert_allclose(q2.rpy[..., 2], 0.0, atol=1e-3)  # turns to the zero set-point
