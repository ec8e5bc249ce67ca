"""Tests of the fused LLC + physics rollout (dynamics.rollout)."""

from __future__ import annotations

import numpy as np
import pytest

from dynamics.llc import LLCState, init_llc_state, llc_command
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import QuadState, hover_state, quad_step
from dynamics.rollout import NUMBA_AVAILABLE, rollout
from ephemeral.errors import ShapeError

P = CrazyflieParams(drag=0.1)
LP = LLCParams()
DT = 1.0 / 500.0


def _random_state(rng: np.random.Generator, shape: tuple[int, ...]) -> tuple[QuadState, LLCState]:
    q = QuadState(
        rng.normal(size=(*shape, 3)),
        0.5 * rng.normal(size=(*shape, 3)),
        np.concatenate([0.2 * rng.normal(size=(*shape, 2)), rng.uniform(-3, 3, (*shape, 1))],
                       axis=-1),
        0.5 * rng.normal(size=(*shape, 3)),
        P.hover_thrust * (1.0 + 0.1 * rng.normal(size=shape)),
    )  # fmt: skip
    s = LLCState(0.1 * rng.normal(size=(*shape, 3)), rng.uniform(-3, 3, shape))
    return q, s


def _manual(q: QuadState, s: LLCState, pos_sp, vel_sp, n: int):
    f, w, p = [], [], []
    for _ in range(n):
        cmd = llc_command(q, s, pos_sp, vel_sp, DT, P, LP)
        out = quad_step(q, cmd.rpy_cmd, cmd.thrust_cmd, DT, P)
        q, s = out.state, cmd.state
        f.append(out.f_B)
        w.append(out.omega_B)
        p.append(q.pos)
    return q, s, np.array(f), np.array(w), np.array(p)


@pytest.mark.parametrize("mode", ["pos", "vel"])
def test_numpy_backend_equals_public_single_steps(mode: str) -> None:
    rng = np.random.default_rng(1)
    q, s = _random_state(rng, (2, 3))
    sp = rng.normal(size=(2, 3, 3))
    pos_sp, vel_sp = (sp, None) if mode == "pos" else (None, sp)
    qa, sa, rec = rollout(q, s, pos_sp, vel_sp, 17, DT, P, LP, backend="numpy")
    qb, sb, f, w, p = _manual(q, s, pos_sp, vel_sp, 17)
    np.testing.assert_allclose(qa.pos, qb.pos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sa.vel_int, sb.vel_int, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.f_B, f, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.omega_B, w, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.pos_W, p, rtol=0, atol=1e-12)


@pytest.mark.skipif(not NUMBA_AVAILABLE, reason="numba not installed")
@pytest.mark.parametrize("mode", ["pos", "vel"])
def test_numba_and_numpy_backends_agree(mode: str) -> None:
    rng = np.random.default_rng(2)
    q, s = _random_state(rng, (3, 5))
    sp = 2.0 * rng.normal(size=(3, 5, 3))  # large enough to hit the velocity and tilt caps
    pos_sp, vel_sp = (sp, None) if mode == "pos" else (None, sp)
    qa, sa, ra = rollout(q, s, pos_sp, vel_sp, 400, DT, P, LP, backend="numba")
    qb, sb, rb = rollout(q, s, pos_sp, vel_sp, 400, DT, P, LP, backend="numpy")
    for name in ("pos", "vel", "rpy", "rpy_rate", "thrust"):
        np.testing.assert_allclose(getattr(qa, name), getattr(qb, name), rtol=0, atol=1e-9)
    np.testing.assert_allclose(sa.vel_int, sb.vel_int, rtol=0, atol=1e-9)
    for name in ("f_B", "omega_B", "pos_W"):
        np.testing.assert_allclose(getattr(ra, name), getattr(rb, name), rtol=0, atol=1e-9)
    assert np.ptp(ra.pos_W[:, ..., 0]) > 0.1  # the drones did move


@pytest.mark.parametrize("backend", ["numpy", "auto"])
def test_record_shapes_and_inputs_untouched(backend: str) -> None:
    q = hover_state(np.zeros((2, 4, 3)), P)
    s = init_llc_state(q)
    pos_before = q.pos.copy()
    sp = np.ones((2, 4, 3))
    q2, _s2, rec = rollout(q, s, sp, None, 29, DT, P, LP, backend=backend)
    assert rec.f_B.shape == rec.omega_B.shape == rec.pos_W.shape == (29, 2, 4, 3)
    assert q2.shape == (2, 4)
    np.testing.assert_array_equal(rec.pos_W[-1], q2.pos)
    np.testing.assert_array_equal(q.pos, pos_before)
    np.testing.assert_array_equal(s.vel_int, 0.0)
    assert rec.dt == DT


def test_hover_record_reads_gravity_on_body_z() -> None:
    q = hover_state(np.zeros((3, 3)), CrazyflieParams())
    _, _, rec = rollout(q, init_llc_state(q), q.pos, None, 10, DT, CrazyflieParams(), LP)
    np.testing.assert_allclose(rec.f_B, np.broadcast_to([0, 0, 9.81], rec.f_B.shape), atol=1e-12)
    np.testing.assert_allclose(rec.omega_B, 0.0, atol=1e-12)


def test_bad_arguments_are_rejected() -> None:
    q = hover_state(np.zeros((2, 3)), P)
    s = init_llc_state(q)
    with pytest.raises(ValueError, match="backend"):
        rollout(q, s, q.pos, None, 3, DT, P, LP, backend="jax")
    with pytest.raises(ValueError, match="n_steps"):
        rollout(q, s, q.pos, None, 0, DT, P, LP)
    with pytest.raises(ValueError, match="n_steps"):
        rollout(q, s, q.pos, None, 2.5, DT, P, LP)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="dt"):
        rollout(q, s, q.pos, None, 3, 0.0, P, LP)
    with pytest.raises(ShapeError, match="vel_sp_W"):
        rollout(q, s, None, np.zeros((2, 2)), 3, DT, P, LP)
    with pytest.raises(ShapeError, match="llc_state"):
        rollout(q, init_llc_state(hover_state(np.zeros((3, 3)), P)), q.pos, None, 3, DT, P, LP)


@pytest.mark.parametrize("backend", ["numpy", "auto"])
@pytest.mark.parametrize("mode", ["pos", "vel"])
def test_brake_mask_all_false_changes_nothing(backend: str, mode: str) -> None:
    """Without a braking drone the result is bit for bit that of the call without the mask."""
    rng = np.random.default_rng(3)
    q, s = _random_state(rng, (2, 4))
    sp = rng.normal(size=(2, 4, 3))
    pos_sp, vel_sp = (sp, None) if mode == "pos" else (None, sp)
    qa, sa, ra = rollout(q, s, pos_sp, vel_sp, 50, DT, P, LP, backend=backend)
    qb, sb, rb = rollout(q, s, pos_sp, vel_sp, 50, DT, P, LP, backend=backend,
                         brake=np.zeros((2, 4), dtype=bool))  # fmt: skip
    for name in ("pos", "vel", "rpy", "rpy_rate", "thrust"):
        assert np.array_equal(getattr(qa, name), getattr(qb, name)), name
    assert np.array_equal(sa.vel_int, sb.vel_int)
    for name in ("f_B", "omega_B", "pos_W"):
        assert np.array_equal(getattr(ra, name), getattr(rb, name)), name


@pytest.mark.parametrize("backend", ["numpy", "auto"])
def test_braking_drones_fly_the_zero_velocity_law_and_the_others_their_setpoint(
    backend: str,
) -> None:
    """Drones are independent: the braked ones fly what a velocity set-point of zero gives
    them alone, the others what their position set-point gives them alone."""
    rng = np.random.default_rng(4)
    q, s = _random_state(rng, (6,))
    sp = q.pos + rng.normal(size=(6, 3))
    brake = np.array([True, False, True, True, False, False])
    qa, sa, ra = rollout(q, s, sp, None, 120, DT, P, LP, backend=backend, brake=brake)

    def part(mask: np.ndarray) -> tuple[QuadState, LLCState]:
        return (QuadState(q.pos[mask], q.vel[mask], q.rpy[mask], q.rpy_rate[mask],
                          q.thrust[mask]), LLCState(s.vel_int[mask], s.yaw_sp[mask]))  # fmt: skip

    _, sb, rb = rollout(*part(brake), None, np.zeros((3, 3)), 120, DT, P, LP, backend=backend)
    qc, _, rc = rollout(*part(~brake), sp[~brake], None, 120, DT, P, LP, backend=backend)
    np.testing.assert_allclose(ra.pos_W[:, brake], rb.pos_W, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ra.pos_W[:, ~brake], rc.pos_W, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sa.vel_int[brake], sb.vel_int, rtol=0, atol=1e-12)
    np.testing.assert_allclose(qa.vel[~brake], qc.vel, rtol=0, atol=1e-12)


@pytest.mark.skipif(not NUMBA_AVAILABLE, reason="numba not installed")
def test_numba_and_numpy_backends_agree_with_a_brake_mask() -> None:
    rng = np.random.default_rng(5)
    q, s = _random_state(rng, (3, 5))
    sp = 2.0 * rng.normal(size=(3, 5, 3))
    brake = rng.random((3, 5)) < 0.5
    qa, sa, ra = rollout(q, s, sp, None, 400, DT, P, LP, backend="numba", brake=brake)
    qb, sb, rb = rollout(q, s, sp, None, 400, DT, P, LP, backend="numpy", brake=brake)
    for name in ("pos", "vel", "rpy", "rpy_rate", "thrust"):
        np.testing.assert_allclose(getattr(qa, name), getattr(qb, name), rtol=0, atol=1e-9)
    np.testing.assert_allclose(sa.vel_int, sb.vel_int, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ra.pos_W, rb.pos_W, rtol=0, atol=1e-9)
    assert 0 < brake.sum() < brake.size


def test_bad_brake_masks_are_rejected() -> None:
    q = hover_state(np.zeros((2, 3)), P)
    s = init_llc_state(q)
    with pytest.raises(TypeError, match="bool"):
        rollout(q, s, q.pos, None, 3, DT, P, LP, brake=np.zeros(2))
    with pytest.raises(ShapeError, match="brake"):
        rollout(q, s, q.pos, None, 3, DT, P, LP, brake=np.zeros(3, dtype=bool))
