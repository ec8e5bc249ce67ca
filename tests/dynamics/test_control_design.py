"""Tests of the linear LLC analysis (dynamics.control_design)."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest

from dynamics.brake import directions26
from dynamics.control_design import (
    braking_per_speed,
    closed_loop_report,
    closed_loop_statespace,
    escape_bounds,
    graded_stop_lengths,
    hold_statespace,
    hover_statespace,
    stop_path_per_step,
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


@pytest.mark.slow
def test_stop_from_the_capped_speed_stays_within_the_linear_bound() -> None:
    """From 0.4 m/s in any of 26 directions the nonlinear stop flies at most the linear
    model's bound (the larger axis figure, 300 s) times the speed."""
    v0 = 0.4 * directions26()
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


def _linear_path_after(seq: np.ndarray, axis: str, seconds: float) -> float:
    """Path (m) from the start of the last tick of the displacement set-point sequence ``seq``
    (m per tick, then zeros), linear hold loop stepped at 1 ms (not the 2 ms of the code)."""
    dt, sub = 0.001, 58
    sys = control.c2d(hold_statespace(P, LP, axis), dt, method="zoh")
    phi, gam = np.asarray(sys.A), np.asarray(sys.B)[:, 0]
    x, path = np.zeros(phi.shape[0]), 0.0
    for k in range((len(seq) - 1) * sub + round(seconds / dt)):
        tick = k // sub
        if k % sub == 0:
            x_sp = float(x[0]) + (float(seq[tick]) if tick < len(seq) else 0.0)
        new = phi @ x + gam * x_sp
        if tick >= len(seq) - 1:
            path += 0.5 * (abs(x[1]) + abs(new[1])) * dt
        x = new
    return path


@pytest.mark.slow
def test_stop_path_per_step_bounds_a_linear_flight_by_superposition() -> None:
    """A single step flies P[0] after its tick; random set-point sequences fly at most
    ``sum_d |s_(k-d)| P[d]`` (the triangle inequality), and constant ones nearly that."""
    p = stop_path_per_step(P, LP, "x", horizon=100.0)
    assert np.all(np.diff(p) <= 0.0) and p[-1] >= 0.0
    assert _linear_path_after(np.array([1.0]), "x", 100.0) == pytest.approx(p[0], rel=1e-3)
    rng = np.random.default_rng(2)
    for _ in range(3):
        seq = rng.uniform(-0.2, 0.2, size=40)
        bound = float(np.sum(np.abs(seq[::-1]) * p[: len(seq)]))
        assert _linear_path_after(seq, "x", 100.0) <= bound
    steady = np.full(40, 0.1)
    assert _linear_path_after(steady, "x", 100.0) >= 0.9 * float(np.sum(0.1 * p[:40]))


def _graded_nonlinear_stop(
    dirs: np.ndarray, schedule: np.ndarray, seconds: float, reset: bool = False,
    params: CrazyflieParams = P,
) -> np.ndarray:  # fmt: skip
    """Path (m) of drones from hover flying, along ``dirs`` (D, 3), the set-point lengths of
    ``schedule`` (T, D) (m, signed, one per tick), then zero set-points for ``seconds``; the
    path counts from the start of tick T - 1 (the last non-zero one). ``reset``: every stopped
    tick starts with the horizontal velocity integrators zeroed. ``params``: the vehicle."""
    dt, tick_steps = 1.0 / 500.0, 29
    q = hover_state(np.zeros_like(dirs), params)
    llc = init_llc_state(q)
    path = np.zeros(len(dirs))
    n_set = schedule.shape[0]
    for k in range(n_set + round(seconds / (tick_steps * dt))):
        step = schedule[k] if k < n_set else np.zeros(len(dirs))
        if reset and k >= n_set:
            vel_int = llc.vel_int.copy()
            vel_int[..., :2] = 0.0
            llc = dataclasses.replace(llc, vel_int=vel_int)
        q_next, llc, rec = rollout(q, llc, q.pos + step[:, None] * dirs, None, tick_steps, dt,
                                   params, LP)  # fmt: skip
        if k >= n_set - 1:
            pos = np.concatenate([q.pos[None], rec.pos_W])
            path += np.linalg.norm(np.diff(pos, axis=0), axis=-1).sum(axis=0)
        q = q_next
    return path


@pytest.mark.slow
@pytest.mark.parametrize("caps", [(0.05, 0.12), (0.05, 0.1, 0.17), (0.05, 0.1, 0.2, 0.25)])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_graded_stop_lengths_bound_the_nonlinear_stop(caps: tuple[float, ...], sign: float) -> None:
    """A2g on the nonlinear model, 26 directions: 100 ticks at the top cap, then the memory
    (10 ticks) at class c's cap, along (sign 1) or against (-1) the earlier flight, then the
    stop: the path from the last move is within the linear L_c, and not far below it."""
    memory = 10
    ell = graded_stop_lengths(caps, memory)
    dirs = directions26()
    n, m = len(caps), len(dirs)
    schedule = np.concatenate([
        np.full((100, n * m), caps[-1]),
        sign * np.repeat(np.asarray(caps), m)[None].repeat(memory, axis=0),
    ])  # fmt: skip
    path = _graded_nonlinear_stop(np.tile(dirs, (n, 1)), schedule, 60.0).reshape(n, m)
    worst = path.max(axis=1)
    assert np.all(worst <= ell)
    assert np.all(worst >= 0.3 * ell)  # the bound is not vacuous


def _pattern_paths(stops: np.ndarray, hold: float = 20.0) -> np.ndarray:
    """Linear x channel, from rest: the path from the start of the last tick T - 1 on of a unit
    set-point issued at tick d (entry d; 0 where tick d is a stop), when ticks with
    ``stops`` (T,) set and every tick from T on are stops that zero the velocity integrator.
    All unit responses at once, one column each, simulated tick by tick (independent of
    :func:`stop_path_per_step`'s two-stage computation)."""
    dt, sub = 0.002, 29
    sysd = control.c2d(hold_statespace(P, LP, "x"), dt, method="zoh")
    phi, gam = np.asarray(sysd.A), np.asarray(sysd.B)[:, 0]
    n_ticks = len(stops)
    x = np.zeros((phi.shape[0], n_ticks))
    path = np.zeros(n_ticks)
    for j in range(n_ticks + round(hold / (sub * dt))):
        stop = j >= n_ticks or bool(stops[j])
        if stop:
            x[-1] = 0.0
        x_sp = x[0].copy()
        if not stop:
            x_sp[j] += 1.0
        for _ in range(sub):
            v0 = np.abs(x[1])
            x = phi @ x + np.outer(gam, x_sp)
            if j >= n_ticks - 1:
                path += 0.5 * (v0 + np.abs(x[1])) * dt
    return np.where(stops, 0.0, path)


@pytest.fixture(scope="module")
def reset_paths() -> np.ndarray:
    return stop_path_per_step(P, LP, "x", reset_integrator=True)


def test_reset_per_step_paths_agree_with_an_independent_simulation(
    reset_paths: np.ndarray,
) -> None:
    """With moves up to the last tick the per-step paths are the tick-by-tick simulation's."""
    direct = _pattern_paths(np.zeros(30, dtype=bool))[::-1]  # entry d: issued d ticks earlier
    assert np.allclose(direct, reset_paths[:30], rtol=1e-6, atol=1e-12)


def test_reset_on_stop_removes_the_integrator_tail(reset_paths: np.ndarray) -> None:
    """The slow mode the stop leaves without a reset (0.43 m/m beyond d = 10 on x) is gone:
    beyond d = 10 the reset stop flies less than a tenth of it; the first ticks differ little
    (the reset does not act before the first stopped tick)."""
    plain = stop_path_per_step(P, LP, "x")
    assert reset_paths[10:].sum() < 0.1 * plain[10:].sum()
    assert reset_paths[0] >= 0.9 * plain[0]


def test_reset_bound_holds_with_stops_between_the_moves(reset_paths: np.ndarray) -> None:
    """A2g with the reset for histories the per-step sum does not cover: random stops (with
    their resets) between the moves. Per stop pattern the worst path is ``sum_d cap_d
    P_pattern[d]`` (every move at its cap, signs matched); it stays within the bound from
    :func:`stop_path_per_step` for the graded caps (0.05, 0.12) m, memory 10."""
    rng = np.random.default_rng(11)
    caps, memory, n_ticks = (0.05, 0.12), 10, 40
    head, tail = reset_paths[:memory].sum(), reset_paths[memory:].sum()
    for trial in range(12):
        stops = rng.random(n_ticks) < rng.uniform(0.05, 0.6)
        stops[-1] = False  # the last move
        per_d = _pattern_paths(stops)[::-1]
        for cap in caps:
            cap_d = np.where(np.arange(n_ticks) < memory, cap, caps[-1])
            assert np.sum(cap_d * per_d) <= cap * head + caps[-1] * tail, (trial, stops)


@pytest.mark.slow
def test_graded_stop_lengths_with_reset_keep_the_vertical_integrator() -> None:
    """With ``reset_on_stop`` only x and y change: the bound lies between the plain one and
    the one with z reset as well."""
    caps = (0.05, 0.12)
    plain = graded_stop_lengths(caps, 10, P, LP)
    reset = graded_stop_lengths(caps, 10, P, LP, reset_on_stop=True)
    px = stop_path_per_step(P, LP, "x", reset_integrator=True)
    pz = stop_path_per_step(P, LP, "z", reset_integrator=True)
    p_all = np.hypot(px, pz)
    all_reset = np.asarray(caps) * p_all[:10].sum() + caps[-1] * p_all[10:].sum()
    assert np.all(all_reset < reset) and np.all(reset < plain)


@pytest.mark.slow
@pytest.mark.parametrize("caps", [(0.05, 0.12), (0.05, 0.1, 0.16), (0.05, 0.12, 0.2, 0.3, 0.42)])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_reset_stop_lengths_bound_the_nonlinear_stop(caps: tuple[float, ...], sign: float) -> None:
    """A2g with the reset on the nonlinear model, as the test without it: 26 directions, 100
    ticks at the top cap, 10 at class c's cap along or against, then the stop zeroing the
    horizontal integrators every tick: the path is within the linear L_c, and not far below."""
    memory = 10
    ell = graded_stop_lengths(caps, memory, reset_on_stop=True)
    dirs = directions26()
    n, m = len(caps), len(dirs)
    schedule = np.concatenate([
        np.full((100, n * m), caps[-1]),
        sign * np.repeat(np.asarray(caps), m)[None].repeat(memory, axis=0),
    ])  # fmt: skip
    path = _graded_nonlinear_stop(np.tile(dirs, (n, 1)), schedule, 60.0, reset=True)
    worst = path.reshape(n, m).max(axis=1)
    print("reset", caps, sign, np.round(worst, 4), np.round(ell, 4))
    assert np.all(worst <= ell)
    assert np.all(worst >= 0.3 * ell)  # the bound is not vacuous


@pytest.mark.slow
@pytest.mark.parametrize("wait", [10, 40])
def test_rest_and_escape_bounds_bound_the_nonlinear_stop(wait: int) -> None:
    """The inferred shield's class-0 and escape bounds on the nonlinear model with the reset,
    26 directions, 100 ticks at the top cap 0.42 m, then ``wait`` zero set-points (with the
    reset): the path from the last of them is within ``rest`` (L_0 at wait = memory = 10),
    and after one more move of 0.02 or 0.05 m within ``gain s + rest``
    (:func:`dynamics.control_design.escape_bounds`), and not far below."""
    top, dirs = 0.42, directions26()
    rest, gain = escape_bounds(top, wait, reset_on_stop=True)
    assert rest == pytest.approx(graded_stop_lengths((0.0, top), wait, reset_on_stop=True)[0])
    m = len(dirs)
    still = np.concatenate([np.full((100, m), top), np.zeros((wait - 1, m)),
                            np.full((1, m), 1e-12)])  # fmt: skip
    path = _graded_nonlinear_stop(dirs, still, 60.0, reset=True)
    print("rest", wait, round(float(path.max()), 4), round(rest, 4))
    assert 0.3 * rest <= path.max() <= rest
    for s in (0.02, 0.05):
        moved = np.concatenate([np.full((100, m), top), np.zeros((wait, m)), np.full((1, m), s)])
        path = _graded_nonlinear_stop(dirs, moved, 60.0, reset=True)
        print("escape", wait, s, round(float(path.max()), 4), round(gain * s + rest, 4))
        assert 0.3 * (gain * s + rest) <= path.max() <= gain * s + rest


@pytest.mark.slow
@pytest.mark.parametrize("name", ["p250", "l250"])
def test_fitted_sets_shipped_shield_bounds_the_nonlinear_stop(name: str) -> None:
    """The closed-loop shield's bounds shipped for a fitted vehicle set
    (:data:`ephemeral.presets.VEHICLE_SHIELDS`) hold on that set's nonlinear model, 26
    directions, with the reset: 100 ticks at the top cap, then the memory at class c's cap
    (along and against), then the stop, within L_c; 40 still ticks then a move of 0.05 m,
    within ``g s + R``; and the default's escape bound R = 0.028 m does not hold for the set's
    linear bound (so the default's shield is not reused)."""
    from dynamics.params import VEHICLE_PRESETS
    from ephemeral.presets import CLOSED_LOOP_SHIELD, VEHICLE_SHIELDS

    p, shield = VEHICLE_PRESETS[name], VEHICLE_SHIELDS[name]
    assert shield.caps is not None and shield.stop_lengths is not None
    assert shield.escape_rest is not None and shield.escape_gain is not None
    caps, ell = np.asarray(shield.caps), np.asarray(shield.stop_lengths)
    dirs = directions26()
    n, m = len(caps), len(dirs)
    for sign in (1.0, -1.0):
        schedule = np.concatenate([
            np.full((100, n * m), caps[-1]),
            sign * np.repeat(caps, m)[None].repeat(shield.memory, axis=0),
        ])  # fmt: skip
        path = _graded_nonlinear_stop(np.tile(dirs, (n, 1)), schedule, 60.0, True, p)
        worst = path.reshape(n, m).max(axis=1)
        print(name, sign, np.round(worst, 4), ell)
        assert np.all(worst <= ell) and np.all(worst >= 0.3 * ell)
    wait = shield.escape_wait or 0
    moved = np.concatenate([np.full((100, m), caps[-1]), np.zeros((wait, m)),
                            np.full((1, m), 0.05)])  # fmt: skip
    path = _graded_nonlinear_stop(dirs, moved, 60.0, True, p)
    bound = shield.escape_gain * 0.05 + shield.escape_rest
    print(name, "escape", round(float(path.max()), 4), bound)
    assert 0.3 * bound <= path.max() <= bound
    rest, _ = escape_bounds(caps[-1], wait, p, LP, reset_on_stop=True)
    assert CLOSED_LOOP_SHIELD.escape_rest is not None
    assert rest > CLOSED_LOOP_SHIELD.escape_rest
