"""Tests of the named vehicle sets (dynamics.params: CF21, P250, L250) and what they change."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from dynamics.control_design import closed_loop_report
from dynamics.llc import init_llc_state, llc_command
from dynamics.params import CF21, L250, P250, VEHICLE_NAMES, CrazyflieParams, LLCParams
from dynamics.quadrotor import hover_state, linearise_hover, quad_step
from dynamics.rollout import NUMBA_AVAILABLE, rollout

#: The default set with the yaw placeholder it had before the fitted yaw (-100, -20, 100).
PLACEHOLDER_YAW = dataclasses.replace(
    CF21, att_a=(*CF21.att_a[:2], -100.0), att_b=(*CF21.att_b[:2], -20.0),
    att_c=(*CF21.att_c[:2], 100.0),
)  # fmt: skip


def test_names_and_lookup() -> None:
    assert VEHICLE_NAMES == ("cf21", "p250", "l250")
    assert CrazyflieParams.preset("cf21") == CrazyflieParams()
    assert CrazyflieParams.preset("p250") is P250
    with pytest.raises(ValueError, match="unknown vehicle preset 'x500'; known: cf21, p250"):
        CrazyflieParams.preset("x500")


def test_every_axis_of_every_set_is_fitted() -> None:
    """No set keeps the old yaw placeholder; cf21's attitude is P250's on every axis."""
    for name in VEHICLE_NAMES:
        p = CrazyflieParams.preset(name)
        assert (p.att_a[2], p.att_b[2], p.att_c[2]) != (-100.0, -20.0, 100.0), name
    assert (CF21.att_a, CF21.att_b, CF21.att_c) == (P250.att_a, P250.att_b, P250.att_c)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_default_flight_does_not_see_the_yaw_fit(backend: str) -> None:
    """Yaw starts at 0 and the LLC holds it there: a closed-loop flight on the default set is
    bit for bit the one with the former yaw placeholder (so no stored result moves)."""
    if backend == "numba" and not NUMBA_AVAILABLE:
        pytest.skip("numba not installed")
    lp = LLCParams()
    sp = np.array([[0.5, -0.3, 0.4], [-0.2, 0.1, -0.3]])
    runs = []
    for p in (CF21, PLACEHOLDER_YAW):
        q = hover_state(np.zeros((2, 3)), p)
        runs.append(rollout(q, init_llc_state(q), sp, None, 1500, 0.002, p, lp, backend=backend))
    (qa, _, ra), (qb, _, rb) = runs
    np.testing.assert_array_equal(ra.pos_W, rb.pos_W)
    np.testing.assert_array_equal(qa.rpy, qb.rpy)
    assert np.all(qa.rpy[..., 2] == 0.0)


def test_yaw_fit_is_felt_where_yaw_moves() -> None:
    """The sets differ where yaw is excited: a 0.3 rad yaw command settles at the fitted DC
    gain 502.58 / 284.28 = 1.768 times it (the placeholder: 1.0)."""
    for p, dc in ((CF21, 502.58 / 284.28), (PLACEHOLDER_YAW, 1.0)):
        s = hover_state(np.zeros((1, 3)), p)
        for _ in range(2000):
            s = quad_step(s, np.array([[0.0, 0.0, 0.3]]), np.array([p.hover_command]), 0.002,
                          p).state  # fmt: skip
        assert s.rpy[0, 2] == pytest.approx(0.3 * dc, rel=1e-6)


@pytest.mark.parametrize("p", [P250, L250], ids=["p250", "l250"])
def test_llc_hover_command_is_weight_over_the_thrust_mapping(p: CrazyflieParams) -> None:
    """At hover the LLC commands m g / cmd_f_coef (hand values), and the drone stays put."""
    want = {0.0318: 0.0318 * 9.81 / 0.98275823, 0.0328: 0.0328 * 9.81 / 1.023224599403443}
    q = hover_state(np.zeros((1, 3)), p)
    out = llc_command(q, init_llc_state(q), np.zeros((1, 3)), None, 0.002, p, LLCParams())
    assert out.thrust_cmd[0] == pytest.approx(want[p.mass], rel=1e-12)
    s = quad_step(q, out.rpy_cmd, out.thrust_cmd, 0.002, p).state
    assert np.abs(s.vel).max() < 1e-12


def test_fitted_sets_cannot_hover_without_their_limits() -> None:
    """The per-motor limit 4 x 0.12 N gives a thrust of 1.51 weights for P250 (hand value);
    a mass the mapped limit cannot lift is refused."""
    assert P250.max_thrust / P250.hover_thrust == pytest.approx(0.48 * 0.98275823 / 0.311958,
                                                                rel=1e-5)  # fmt: skip
    with pytest.raises(ValueError, match="must exceed the hover thrust"):
        dataclasses.replace(P250, mass=0.049)


@pytest.mark.parametrize("p", [P250, L250], ids=["p250", "l250"])
def test_no_lag_linearisation_matches_the_nonlinear_model(p: CrazyflieParams) -> None:
    """With thrust_tau = 0 the thrust command enters vz' through B (cmd_f_coef / m): the
    linear model follows the nonlinear one within 2 % for 0.01 rad / 2 mN inputs over 0.3 s."""
    A, B = linearise_hover(p)
    assert B[5, 3] == pytest.approx(p.cmd_f_coef / p.mass)
    dt, n = 1e-4, 3000
    u = np.array([0.01, -0.008, 0.005, 0.002])
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((4, 17))]]) * dt)
    Ad, Bd = M[:13, :13], M[:13, 13:]
    s, x = hover_state(np.zeros((1, 3)), p), np.zeros(13)
    nl, lin = [], []
    for _ in range(n):
        s = quad_step(s, u[None, :3], np.array([p.hover_command + u[3]]), dt, p).state
        nl.append(np.concatenate([s.pos[0], s.vel[0], s.rpy[0], s.rpy_rate[0]]))
        x = Ad @ x + Bd @ u
        lin.append(x[:12])
    scale = np.abs(np.array(lin)).max(axis=0)
    rel = np.abs(np.array(nl) - np.array(lin)).max(axis=0) / scale
    assert np.all(rel < 0.02)


def test_llc_margins_on_the_fitted_sets() -> None:
    """The LLC stays stable with margins on every set (figures in papers/dynamics_notes.md):
    phase margin above 45 deg and gain margin above 4 on every channel."""
    for name in VEHICLE_NAMES:
        for axis in ("x", "y", "z"):
            r = closed_loop_report(CrazyflieParams.preset(name), LLCParams(), axis)
            assert r.stable, (name, axis)
            assert r.phase_margin > 45.0 and r.gain_margin > 4.0, (name, axis)
