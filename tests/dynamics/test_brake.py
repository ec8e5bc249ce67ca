"""Tests of the braking stop on the nonlinear model (dynamics.brake)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dynamics.brake import brake_paths, directions26, steady_flight
from dynamics.llc import LLCState, init_llc_state
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import QuadState, hover_state
from dynamics.rollout import rollout
from ephemeral.errors import ShapeError

P, LP = CrazyflieParams(), LLCParams()
DT = 1.0 / 500.0


def _hold_stop_path(q: QuadState, llc: LLCState, seconds: float) -> np.ndarray:
    """Path (m) under today's stop: every tick the position set-point is where the drone is."""
    path = np.zeros(q.shape[0])
    for _ in range(round(seconds / (29 * DT))):
        q_next, llc, rec = rollout(q, llc, q.pos.copy(), None, 29, DT, P, LP)
        full = np.concatenate([q.pos[None], rec.pos_W])
        path += np.linalg.norm(np.diff(full, axis=0), axis=-1).sum(axis=0)
        q = q_next
    return path


def test_steady_flight_flies_the_commanded_velocity() -> None:
    v = 0.6 * directions26()
    q, _ = steady_flight(v, P, LP)
    np.testing.assert_allclose(q.vel, v, atol=1e-2)  # the PI's slow mode is still settling
    np.testing.assert_allclose(q.rpy[:, :2], 0.0, atol=1e-3)


@pytest.mark.parametrize("steady", [True, False])
def test_braking_is_not_shorter_than_the_position_hold_stop_nor_below_physics(
    steady: bool,
) -> None:
    """From flight at 0.4 and 0.8 m/s in 26 directions (steady, or level with zero
    integrators) the braking stop flies more than the position loop's stop from the same
    states (that stop re-aims at the tick's position, i.e. commands a velocity back, which a
    zero velocity set-point does not), comes to rest, and no horizontal stop is shorter than
    the kinematic bound ``v^2 / (2 (g tan(tilt_max) + drag v))``."""
    d = directions26()
    for speed in (0.4, 0.8):
        v = speed * d
        brake, final = brake_paths(v, P, LP, seconds=60.0, steady=steady)
        if steady:
            q, llc = steady_flight(v, P, LP)
        else:
            q = dataclasses.replace(hover_state(np.zeros_like(v), P), vel=v.copy())
            llc = init_llc_state(q)
        hold = _hold_stop_path(q, llc, 60.0)
        assert np.all(brake > hold), speed
        assert final.max() < 1e-3
        flat = np.abs(d[:, 2]) < 1e-12
        decel = P.gravity * math.tan(LP.tilt_max) + P.drag * speed
        assert np.all(brake[flat] >= speed**2 / (2.0 * decel)), speed


def test_go_tick_adds_its_path() -> None:
    """A last go tick with the set-point ahead of the flight adds path, one behind it less."""
    d = directions26()
    v = 0.5 * d
    none, _ = brake_paths(v, seconds=30.0)
    ahead, _ = brake_paths(v, go_W=0.2 * d, seconds=30.0)
    behind, _ = brake_paths(v, go_W=-0.2 * d, seconds=30.0)
    assert np.all(ahead > none)
    assert np.all(behind < ahead)


def test_bad_inputs_are_rejected() -> None:
    with pytest.raises(ShapeError, match="vel_W"):
        brake_paths(np.zeros(3))
    with pytest.raises(ShapeError, match="go_W"):
        brake_paths(np.zeros((2, 3)), go_W=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        brake_paths(np.full((1, 3), np.nan))
