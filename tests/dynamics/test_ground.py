"""The ground plane (dynamics.ground): crash detection, crash time, frozen crashed drones."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dynamics.ground import GroundState, apply_ground, first_below, init_ground
from dynamics.llc import init_llc_state
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import QuadState, hover_state
from dynamics.rollout import rollout
from ephemeral.errors import ShapeError

P, LP = CrazyflieParams(), LLCParams()


def _straight_descent(z0: float, speed: float, dt: float, n: int) -> np.ndarray:
    """Positions (n, 1, 3) of one drone sinking at ``speed`` m/s from height ``z0``."""
    t = dt * np.arange(1, n + 1)
    pos = np.zeros((n, 1, 3))
    pos[:, 0, 0] = 0.3 * t  # it also drifts along x
    pos[:, 0, 2] = z0 - speed * t
    return pos


@given(
    z0=st.floats(0.05, 3.0),
    speed=st.floats(0.2, 10.0),
    t_start=st.floats(-5.0, 100.0),
)
def test_crash_time_brackets_the_exact_touch_down(z0: float, speed: float, t_start: float):
    """A straight descent touches z = 0 at z0 / speed; the crash is the first sub-step at or
    after it, so it is reported within one sub-step after the exact time."""
    dt = 0.002
    n = int(np.ceil(z0 / speed / dt)) + 5
    path = _straight_descent(z0, speed, dt, n)
    quad = hover_state(path[-1], P)
    ground, out = apply_ground(init_ground((1,)), quad, path, t_start=t_start, dt=dt)
    exact = t_start + z0 / speed
    assert ground.crashed[0]
    assert exact - 1e-9 <= ground.t_crash[0] < exact + dt + 1e-9
    k = round((ground.t_crash[0] - t_start) / dt) - 1
    assert ground.pos_crash_W[0].tolist() == [path[k, 0, 0], 0.0, 0.0]
    assert out.pos[0].tolist() == ground.pos_crash_W[0].tolist()
    assert np.all(out.vel == 0.0) and out.thrust[0] == 0.0


def test_crashed_drones_stay_put_and_others_are_untouched():
    start = np.array([[[0.0, 0.0, 1.0], [2.0, 0.0, 0.3]]])  # (runs=1, drones=2, 3)
    quad = hover_state(start, P)
    llc = init_llc_state(quad)
    vel_sp = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, -1.5]]])  # drone 1 flies into the ground
    ground = init_ground(quad.shape)
    t, dt, sub = 0.0, 0.002, 29
    history = []
    for _ in range(60):
        quad_in = quad
        quad_free, llc, rec = rollout(quad_in, llc, None, vel_sp, sub, dt, P, LP)
        ground, quad = apply_ground(ground, quad_free, rec.pos_W, t_start=t, dt=dt)
        # the drone in the air is exactly what the physics made of it
        assert np.array_equal(quad.pos[0, 0], quad_free.pos[0, 0])
        assert np.array_equal(quad.vel[0, 0], quad_free.vel[0, 0])
        history.append((ground.crashed.copy(), ground.t_crash.copy(), quad.pos.copy()))
        t += sub * dt
    crashed, t_crash, pos = history[-1]
    assert crashed.tolist() == [[False, True]]
    assert pos[0, 1, 2] == 0.0 and np.all(pos[..., 2] >= 0.0)
    first = next(i for i, h in enumerate(history) if h[0][0, 1])
    for c, tc, p in history[first:]:  # from the crash on: same time, same place
        assert c[0, 1] and tc[0, 1] == t_crash[0, 1]
        assert np.array_equal(p[0, 1], pos[0, 1])
    assert 0.0 < t_crash[0, 1] < 60 * sub * dt
    assert abs(pos[0, 0, 2] - 1.0) < 0.05  # the hovering drone still hovers


def test_inputs_are_not_modified():
    path = _straight_descent(0.1, 1.0, 0.01, 20)
    quad = hover_state(path[-1], P)
    ground = init_ground((1,))
    before = (quad.pos.copy(), quad.vel.copy(), ground.crashed.copy(), path.copy())
    apply_ground(ground, quad, path, t_start=0.0, dt=0.01)
    assert np.array_equal(quad.pos, before[0]) and np.array_equal(quad.vel, before[1])
    assert np.array_equal(ground.crashed, before[2]) and np.array_equal(path, before[3])


def test_a_plane_at_another_height():
    path = _straight_descent(3.0, 1.0, 0.01, 150)  # sinks from 3 m to 1.5 m
    quad = hover_state(path[-1], P)
    ground, out = apply_ground(init_ground((1,), z_ground=2.0), quad, path, t_start=0.0,
                               dt=0.01)
    assert ground.crashed[0] and out.pos[0, 2] == 2.0
    assert 1.0 - 1e-9 <= ground.t_crash[0] < 1.01 + 1e-9


def test_first_below_on_series():
    z = np.array([[1.0, 0.1], [0.5, 0.0], [0.2, 0.3]])
    hit, idx = first_below(z)
    assert hit.tolist() == [False, True] and idx.tolist() == [0, 1]
    with pytest.raises(ShapeError, match="at least one sample"):
        first_below(np.zeros((0, 2)))


def test_bad_input_is_rejected():
    quad = hover_state(np.tile([0.0, 0.0, 1.0], (2, 1)), P)
    good = quad.pos[None]
    with pytest.raises(ShapeError, match="leading shape"):
        apply_ground(init_ground((3,)), quad, good, t_start=0.0, dt=0.002)
    with pytest.raises(ShapeError, match="pos_path_W must have shape"):
        apply_ground(init_ground((2,)), quad, quad.pos, t_start=0.0, dt=0.002)
    with pytest.raises(ValueError, match="dt must be > 0"):
        apply_ground(init_ground((2,)), quad, good, t_start=0.0, dt=0.0)
    with pytest.raises(ValueError, match="t_start must be a finite"):
        apply_ground(init_ground((2,)), quad, good, t_start=float("nan"), dt=0.002)
    with pytest.raises(ValueError, match="z_ground must be a finite"):
        init_ground((2,), z_ground=float("inf"))
    with pytest.raises(ShapeError, match="t_crash must have shape"):
        GroundState(np.zeros(2, bool), np.zeros(3), np.zeros((2, 3)))
    assert isinstance(quad, QuadState)
