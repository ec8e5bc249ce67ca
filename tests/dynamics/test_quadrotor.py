"""Tests of the point-mass-plus-attitude quadrotor model (dynamics.quadrotor)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given
from hypothesis import strategies as st

from dynamics.llc import init_llc_state
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import (
    QuadState,
    body_rates,
    hover_state,
    linearise_hover,
    quad_step,
    rotation_matrix,
)
from dynamics.rollout import rollout
from ephemeral.errors import ShapeError

P = CrazyflieParams()
DT = 1.0 / 500.0


def _run(state: QuadState, rpy_cmd: np.ndarray, thrust_cmd: np.ndarray, n: int, dt: float = DT):
    for _ in range(n):
        state = quad_step(state, rpy_cmd, thrust_cmd, dt, P).state
    return state


def test_hover_is_an_equilibrium() -> None:
    s0 = hover_state(np.array([[0.0, 0.0, 1.0], [2.0, -1.0, 3.0]]), P, yaw=[0.0, 1.0])
    cmd = s0.rpy.copy()
    cmd[..., 2] /= P.att_dc_gain[2]  # yaw command that holds yaw 1 rad
    out = quad_step(s0, cmd, np.full(2, P.hover_thrust), DT, P)
    s = _run(out.state, cmd, np.full(2, P.hover_thrust), 499)
    np.testing.assert_allclose(s.vel, 0.0, atol=1e-12)
    np.testing.assert_allclose(s.pos, s0.pos, atol=1e-12)
    np.testing.assert_allclose(out.f_B, [[0, 0, P.gravity]] * 2, atol=1e-12)


def test_free_fall_at_zero_thrust() -> None:
    s0 = QuadState(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)),
                   np.zeros(1))  # fmt: skip
    n = 500
    s = _run(s0, np.zeros((1, 3)), np.zeros(1), n)
    t = n * DT
    np.testing.assert_allclose(s.vel[0], [0, 0, -P.gravity * t], atol=1e-12)
    # Semi-implicit Euler: z_n = -g dt^2 n (n + 1) / 2, i.e. within g t dt of -g t^2 / 2.
    assert abs(s.pos[0, 2] + 0.5 * P.gravity * t**2) <= P.gravity * t * DT
    out = quad_step(s, np.zeros((1, 3)), np.zeros(1), DT, P)
    np.testing.assert_allclose(out.f_B, 0.0, atol=1e-15)


def test_thrust_command_is_saturated_not_rejected() -> None:
    s0 = hover_state(np.zeros((2, 3)), P)
    s = _run(s0, np.zeros((2, 3)), np.array([10.0, -5.0]), 1000)
    np.testing.assert_allclose(s.thrust, [P.thrust_max, P.thrust_min], atol=1e-9)


def test_thrust_lag_is_first_order() -> None:
    s0 = hover_state(np.zeros((1, 3)), P)
    target = P.hover_thrust + 0.05
    n = round(P.thrust_tau / DT)
    s = _run(s0, np.zeros((1, 3)), np.full(1, target), n)
    frac = (s.thrust[0] - P.hover_thrust) / 0.05
    assert frac == pytest.approx(1.0 - np.exp(-1.0), rel=1e-9)


def test_attitude_steady_state_is_dc_gain_times_command() -> None:
    s0 = hover_state(np.zeros((1, 3)), P)
    cmd = np.array([[0.05, -0.04, 0.1]])
    thr = np.full(1, P.hover_thrust)
    s = _run(s0, cmd, thr, 2000)
    np.testing.assert_allclose(s.rpy[0], cmd[0] * np.array(P.att_dc_gain), rtol=1e-6)


def test_specific_force_is_thrust_along_body_z_when_tilted() -> None:
    s0 = hover_state(np.zeros((1, 3)), P)
    s0 = QuadState(s0.pos, s0.vel, np.array([[0.2, -0.1, 0.7]]), s0.rpy_rate, s0.thrust)
    out = quad_step(s0, s0.rpy / np.array(P.att_dc_gain), s0.thrust, DT, P)
    np.testing.assert_allclose(out.f_B[0], [0, 0, out.state.thrust[0] / P.mass], atol=1e-12)


def test_drag_appears_in_specific_force() -> None:
    p = CrazyflieParams(drag=0.3)
    s0 = hover_state(np.zeros((1, 3)), p)
    s0 = QuadState(s0.pos, np.array([[1.0, 0.0, 0.0]]), s0.rpy, s0.rpy_rate, s0.thrust)
    out = quad_step(s0, np.zeros((1, 3)), s0.thrust, DT, p)
    np.testing.assert_allclose(out.f_B[0], [-0.3, 0.0, P.gravity], atol=1e-12)
    assert out.state.vel[0, 0] == pytest.approx(1.0 - 0.3 * DT)


@given(st.lists(st.floats(-1.2, 1.2), min_size=3, max_size=3))
def test_rotation_matrix_is_a_rotation(rpy: list[float]) -> None:
    R = rotation_matrix(rpy)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


@given(
    st.lists(st.floats(-1.2, 1.2), min_size=3, max_size=3),
    st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
)
def test_body_rates_match_finite_difference_of_rotation(rpy: list[float], rate: list[float]):
    h = 1e-6
    r = np.array(rpy)
    w = np.array(rate)
    R0, R1 = rotation_matrix(r - 0.5 * h * w), rotation_matrix(r + 0.5 * h * w)
    skew = R0.T @ (R1 - R0) / h  # ~ [omega_B]_x
    omega = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    np.testing.assert_allclose(body_rates(r, w), omega, atol=1e-5 * (1 + np.abs(w).max()))


def test_batched_step_equals_per_drone_steps() -> None:
    rng = np.random.default_rng(3)
    s = hover_state(rng.normal(size=(2, 3, 3)), P, yaw=rng.normal(size=(2, 3)))
    cmd = 0.1 * rng.normal(size=(2, 3, 3))
    thr = P.hover_thrust * (1 + 0.2 * rng.normal(size=(2, 3)))
    out = quad_step(s, cmd, thr, DT, P)
    for i in range(2):
        for j in range(3):
            sij = QuadState(s.pos[i, j][None], s.vel[i, j][None], s.rpy[i, j][None],
                            s.rpy_rate[i, j][None], s.thrust[i, j][None])  # fmt: skip
            oij = quad_step(sij, cmd[i, j][None], thr[i, j][None], DT, P)
            np.testing.assert_array_equal(oij.state.pos[0], out.state.pos[i, j])
            np.testing.assert_array_equal(oij.f_B[0], out.f_B[i, j])


def _linear_vs_nonlinear_rel_error(u: np.ndarray) -> np.ndarray:
    """Per-state max |nonlinear - linear| / max |linear| over 0.3 s with held input u."""
    A, B = linearise_hover(P)
    dt, n = 1e-4, 3000
    s = hover_state(np.zeros((1, 3)), P)
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((4, 17))]]) * dt)
    Ad, Bd = M[:13, :13], M[:13, 13:]
    x = np.zeros(13)
    x_nl, x_lin = [], []
    for _ in range(n):
        s = quad_step(s, u[None, :3], np.full(1, P.hover_thrust + u[3]), dt, P).state
        x_nl.append(np.concatenate([s.pos[0], s.vel[0], s.rpy[0], s.rpy_rate[0],
                                    [s.thrust[0] - P.hover_thrust]]))  # fmt: skip
        x = Ad @ x + Bd @ u
        x_lin.append(x)
    scale = np.abs(np.array(x_lin)).max(axis=0)
    err = np.abs(np.array(x_nl) - np.array(x_lin)).max(axis=0)
    return np.asarray(err / scale)


def test_linearisation_matches_nonlinear_model_for_small_inputs() -> None:
    """Relative mismatch below 2 % for inputs of ~0.01 rad, shrinking in proportion to the
    input amplitude (a second-order remainder, e.g. g (1 - cos roll cos pitch) on vz)."""
    u = np.array([0.01, -0.008, 0.005, 0.002])  # rad, rad, rad, N
    rel = _linear_vs_nonlinear_rel_error(u)
    rel_small = _linear_vs_nonlinear_rel_error(u / 4.0)
    assert np.all(rel < 0.02)
    worst = int(np.argmax(rel))
    assert rel_small[worst] < rel[worst] / 2.5


def test_halving_the_step_converges_at_first_order() -> None:
    """5 s closed-loop flight to a 0.7 m step: the dt -> dt/2 change is below 3 mm and the
    error halves with the step (Richardson ratio near 2, the first-order integrator)."""
    lp = LLCParams()

    def traj(dt: float) -> np.ndarray:
        q = hover_state(np.zeros((1, 3)), P)
        sp = np.array([[0.5, -0.3, 0.4]])
        n = round(5.0 / dt)
        _, _, rec = rollout(q, init_llc_state(q), sp, None, n, dt, P, lp)
        return rec.pos_W[:, 0, :]

    a, b, c = traj(DT), traj(DT / 2)[1::2], traj(DT / 4)[3::4]
    d1, d2 = np.abs(a - b).max(), np.abs(b - c).max()
    assert d1 < 3e-3
    assert 1.6 < d1 / d2 < 2.4


def test_bad_input_is_rejected() -> None:
    s = hover_state(np.zeros((2, 3)), P)
    with pytest.raises(ValueError, match="dt"):
        quad_step(s, np.zeros((2, 3)), np.zeros(2), 0.0, P)
    with pytest.raises(ShapeError, match="rpy_cmd"):
        quad_step(s, np.zeros((3, 3)), np.zeros(2), DT, P)
    with pytest.raises(ShapeError, match="thrust_cmd"):
        quad_step(s, np.zeros((2, 3)), np.zeros(3), DT, P)
    with pytest.raises(ValueError, match="finite"):
        quad_step(s, np.full((2, 3), np.nan), np.zeros(2), DT, P)
    with pytest.raises(ValueError, match="finite"):
        QuadState(s.pos, np.full((2, 3), np.inf), s.rpy, s.rpy_rate, s.thrust)
    with pytest.raises(ShapeError, match="vel"):
        QuadState(s.pos, np.zeros((3, 3)), s.rpy, s.rpy_rate, s.thrust)
    with pytest.raises(ShapeError, match="positions"):
        hover_state(np.zeros((2, 2)), P)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("mass", -0.1, "mass"),
        ("thrust_max", 0.2, "hover thrust"),
        ("thrust_tau", -0.01, "thrust_tau"),  # 0 is no lag (the fitted sets)
        ("cmd_f_coef", 0.0, "cmd_f_coef"),
        ("drag", -1.0, "drag"),
        ("att_a", (1.0, -1.0, -1.0), "stable"),
        ("att_c", (1.0, 1.0), "3 values"),
    ],
)
def test_params_are_validated(field: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CrazyflieParams(**{field: value})  # type: ignore[arg-type]
