"""Tests of the linear LLC analysis (dynamics.control_design)."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest

from dynamics.control_design import (
    braking_per_speed,
    closed_loop_report,
    closed_loop_statespace,
    hover_statespace,
    velocity_peak_gain,
)
from dynamics.llc import init_llc_state
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import hover_state
from dynamics.rollout import rollout

P = CrazyflieParams()
LP = LLCParams()


def test_open_loop_poles_are_the_model_modes() -> None:
    poles = hover_statespace(P).poles()
    a, b = P.att_a[0], P.att_b[0]
    attitude = np.roots([1.0, -b, -a])
    for pole in attitude:
        assert np.min(np.abs(poles - pole)) < 1e-8
    assert np.min(np.abs(poles + 1.0 / P.thrust_tau)) < 1e-8


def test_open_loop_integrator_count() -> None:
    # x, y, z and vx, vy, vz are pure integrators with no drag.
    poles = hover_statespace(P).poles()
    assert np.sum(np.abs(poles) < 1e-9) == 6


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_default_gains_are_stable_with_margins(axis: str) -> None:
    r = closed_loop_report(P, LP, axis)
    assert r.stable
    assert r.phase_margin > 30.0
    assert r.gain_margin > 2.0
    assert r.overshoot < 10.0
    assert 0.1 < r.rise_time < r.settling_time < 3.0
    assert r.inner_phase_margin > r.phase_margin  # closing the outer loop costs phase


def test_gain_margin_predicts_instability() -> None:
    """Scaling both velocity-PI gains just inside/outside the reported margin flips stability."""
    gm = closed_loop_report(P, LP, "x").gain_margin
    inside = dataclasses.replace(LP, kp_vel=0.9 * gm * LP.kp_vel, ki_vel=0.9 * gm * LP.ki_vel)
    outside = dataclasses.replace(LP, kp_vel=1.1 * gm * LP.kp_vel, ki_vel=1.1 * gm * LP.ki_vel)
    assert closed_loop_report(P, inside, "x").stable
    assert not closed_loop_report(P, outside, "x").stable


def test_phase_margin_is_that_of_the_loop_gain() -> None:
    r = closed_loop_report(P, LP, "x")
    # Check against an independent frequency sweep of the same loop built by hand.
    s = control.tf("s")
    dc = P.att_dc_gain[1]
    att = P.att_c[1] / (s**2 - P.att_b[1] * s - P.att_a[1])
    loop = (LP.kp_vel + LP.ki_vel / s) / dc * att * P.gravity * (LP.kp_pos / s**2 + 1 / s)
    w = np.logspace(-1, 2, 20000)
    mag = np.abs(loop(1j * w))
    k = int(np.argmin(np.abs(mag - 1.0)))
    pm = 180.0 + np.degrees(np.angle(loop(1j * w[k])))
    assert r.crossover == pytest.approx(w[k], rel=1e-3)
    assert r.phase_margin == pytest.approx(pm, abs=0.1)


@pytest.mark.parametrize(("axis", "index"), [("x", 0), ("y", 1), ("z", 2)])
def test_nonlinear_small_step_agrees_with_linear(axis: str, index: int) -> None:
    step, dt, n = 0.02, 1.0 / 500.0, 1500
    sp = np.zeros((1, 3))
    sp[0, index] = step
    q = hover_state(np.zeros((1, 3)), P)
    _, _, rec = rollout(q, init_llc_state(q), sp, None, n, dt, P, LP)
    t = dt * np.arange(n + 1)
    lin = control.forced_response(closed_loop_statespace(P, LP, axis), T=t, U=np.full(n + 1, step))
    y_lin = np.asarray(lin.outputs)[1:]
    # Discretisation at 500 Hz and the second-order terms stay below 1 % of the step.
    assert np.abs(rec.pos_W[:, 0, index] - y_lin).max() < 0.01 * step
    assert y_lin[-1] == pytest.approx(step, rel=0.01)


def test_bad_axis_is_rejected() -> None:
    with pytest.raises(ValueError, match="axis"):
        closed_loop_report(P, LP, "w")


def _nonlinear_stop(v0: np.ndarray, seconds: float, tick_steps: int = 29) -> tuple[
    np.ndarray, np.ndarray
]:
    """Path (m) and final speed of drones in steady flight at ``v0`` (D, 3) m/s whose
    position set-point is, every tick, the position they are at (the shield's stop)."""
    dt = 1.0 / 500.0
    q = dataclasses.replace(hover_state(np.zeros_like(v0), P), vel=v0.copy())
    llc = init_llc_state(q)
    path = np.zeros(len(v0))
    for _ in range(round(seconds / (tick_steps * dt))):
        q_next, llc, rec = rollout(q, llc, q.pos.copy(), None, tick_steps, dt, P, LP)
        pos = np.concatenate([q.pos[None], rec.pos_W])
        path += np.linalg.norm(np.diff(pos, axis=0), axis=-1).sum(axis=0)
        q = q_next
    return path, np.linalg.norm(q.vel, axis=-1)


@pytest.mark.parametrize(("axis", "index"), [("x", 0), ("z", 2)])
def test_braking_per_speed_agrees_with_the_nonlinear_model_at_low_speed(
    axis: str, index: int
) -> None:
    """At 0.05 m/s no limit is active: the nonlinear stop flies the linear figure."""
    v0 = np.zeros((1, 3))
    v0[0, index] = 0.05
    path, _ = _nonlinear_stop(v0, 60.0)
    lin = braking_per_speed(P, LP, axis, horizon=60.0)
    assert path[0] == pytest.approx(0.05 * lin, rel=0.03)


def test_stop_from_the_capped_speed_stays_within_the_linear_bound() -> None:
    """From 0.4 m/s in any of 26 directions the nonlinear stop flies at most the linear
    model's bound (the larger axis figure, 300 s) times the speed."""
    dirs = np.array([d for d in np.ndindex(3, 3, 3) if d != (1, 1, 1)], dtype=float) - 1.0
    v0 = 0.4 * dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    path, _ = _nonlinear_stop(v0, 60.0)
    bound = 0.4 * max(braking_per_speed(P, LP, "x"), braking_per_speed(P, LP, "z"))
    assert path.max() <= bound
    assert path.max() > 0.5 * bound  # the bound is not vacuous


def test_velocity_peak_gain_bounds_the_nonlinear_speed() -> None:
    """A velocity set-point step of 0.3 m/s: the nonlinear speed peaks within gain * 0.3."""
    dt, n = 1.0 / 500.0, 5000
    for index, axis in ((0, "x"), (2, "z")):
        vsp = np.zeros((1, 3))
        vsp[0, index] = 0.3
        q = hover_state(np.zeros((1, 3)), P)
        _, _, rec = rollout(q, init_llc_state(q), None, vsp, n, dt, P, LP)
        peak = np.abs(np.diff(rec.pos_W[:, 0, index]) / dt).max()
        gain = velocity_peak_gain(P, LP, axis)
        assert peak <= 0.3 * gain * 1.01
        assert peak >= 0.3  # it reaches the set-point
