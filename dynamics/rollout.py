"""Fused multi-step LLC + physics loop: the hot path of the closed-loop simulation.

:func:`rollout` runs ``n_steps`` of :func:`dynamics.llc.llc_command` followed by
:func:`dynamics.quadrotor.quad_step` for every drone, with the set-point held. Two backends
compute the same thing: a compiled numba kernel (one pass over steps and drones, no
temporaries) and a pure-numpy loop over steps that calls the same array cores as the public
single-step functions. They agree to rounding (tested to 1e-9).
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dynamics._kernels import (
    check_dt,
    check_setpoints,
    llc_from_velocity,
    step_arrays,
    velocity_setpoint,
)
from dynamics.llc import LLCState
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import QuadState
from ephemeral.errors import ShapeError

__all__ = ["NUMBA_AVAILABLE", "RolloutRecord", "rollout"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: True when numba can be imported (the "auto" backend then uses it).
NUMBA_AVAILABLE = importlib.util.find_spec("numba") is not None


@dataclass(frozen=True)
class RolloutRecord:
    """Per-sub-step record of a :func:`rollout` (leading shape ``S`` of the batch).

    Attributes
    ----------
    f_B
        ``(n_steps,) + S + (3,)`` true specific force in the body frame, m/s^2 (+g on body z at
        rest); feed it to :func:`dynamics.sensors.imu_measure`.
    omega_B
        ``(n_steps,) + S + (3,)`` true body angular rate, rad/s.
    pos_W
        ``(n_steps,) + S + (3,)`` position in W after each sub-step, m.
    dt
        Sub-step, s.
    """

    f_B: FloatArray
    omega_B: FloatArray
    pos_W: FloatArray
    dt: float


_KERNEL: Any = None
_prange: Any = range  # numba.prange once the kernel is compiled (see _get_kernel)
_block: Any = None  # the compiled _kernel_py (see _get_kernel)


def _trusted(cls: Any, **fields: FloatArray) -> Any:
    """Build a frozen state dataclass from arrays known to be valid, without re-checking."""
    obj = object.__new__(cls)
    for name, value in fields.items():
        object.__setattr__(obj, name, value)
    return obj


_PARALLEL_MIN = 64  # drones per call from which the threaded kernel pays off
_N_BLOCKS = 8


def _get_kernel() -> Any:
    """Compile (once, cached on disk) and return the numba kernel.

    The returned callable takes the arguments of :func:`_kernel_py` without ``lo, hi``; below
    ``_PARALLEL_MIN`` drones it runs the serial kernel, above it splits the drones into
    blocks run on numba's threads. Drones are independent, so results do not depend on the
    split.
    """
    global _KERNEL, _block, _prange
    if _KERNEL is None:
        import numba

        _block = numba.njit(cache=True, fastmath=False)(_kernel_py)
        _prange = numba.prange
        threaded = numba.njit(cache=True, fastmath=False, parallel=True)(_kernel_blocks_py)
        serial = _block

        def kernel(*args: Any) -> None:
            n = args[0].shape[0]
            if n >= _PARALLEL_MIN:
                threaded(_N_BLOCKS, *args)
            else:
                serial(0, n, *args)

        _KERNEL = kernel
    return _KERNEL


def _kernel_blocks_py(
    n_blocks: int,
    pos: FloatArray, vel: FloatArray, rpy: FloatArray, rate: FloatArray, thrust: FloatArray,
    vel_int: FloatArray, yaw_sp: FloatArray, sp: FloatArray, use_pos: bool, brake: BoolArray,
    n_steps: int, dt: float, att: FloatArray, veh: FloatArray, gains: FloatArray,
    f_out: FloatArray, w_out: FloatArray, p_out: FloatArray,
) -> None:  # fmt: skip
    """:func:`_kernel_py` over ``n_blocks`` blocks of drones, one block per thread."""
    n = pos.shape[0]
    for blk in _prange(n_blocks):
        _block(
            (blk * n) // n_blocks, ((blk + 1) * n) // n_blocks,
            pos, vel, rpy, rate, thrust, vel_int, yaw_sp, sp, use_pos, brake, n_steps, dt,
            att, veh, gains, f_out, w_out, p_out,
        )  # fmt: skip


def _kernel_py(
    lo: int, hi: int,
    pos: FloatArray, vel: FloatArray, rpy: FloatArray, rate: FloatArray, thrust: FloatArray,
    vel_int: FloatArray, yaw_sp: FloatArray, sp: FloatArray, use_pos: bool, brake: BoolArray,
    n_steps: int, dt: float, att: FloatArray, veh: FloatArray, gains: FloatArray,
    f_out: FloatArray, w_out: FloatArray, p_out: FloatArray,
) -> None:  # fmt: skip
    """Scalar loop over steps and the drones ``lo <= i < hi``; updates the arrays in place.

    ``att`` is (3, 3) rows a, b, c; ``veh`` = (mass, g, thrust_min, thrust_max, tau, drag,
    dc_roll, dc_pitch, dc_yaw, cmd_f_coef) with ``tau`` the thrust lag (0: none); ``gains`` =
    (kp_pos, vel_max, kp_vel, ki_vel, tilt_max, kp_vz, ki_vz, lim_xy, lim_z, compensate).
    ``brake`` (n,) marks the drones whose velocity set-point is zero on every axis whatever
    ``sp`` and ``use_pos`` say (a hard stop).
    """
    mass, g, t_min, t_max, tau, drag = veh[0], veh[1], veh[2], veh[3], veh[4], veh[5]
    f_coef = veh[9]
    decay = np.exp(-dt / tau) if tau > 0.0 else 0.0
    kp_pos, vmax, kp_v, ki_v, tilt = gains[0], gains[1], gains[2], gains[3], gains[4]
    kp_vz, ki_vz, lim_xy, lim_z, comp = gains[5], gains[6], gains[7], gains[8], gains[9]
    cmd = np.empty(3)
    err = np.empty(3)
    for i in range(lo, hi):  # drones are independent: drone-outer order keeps each in cache
        brk = brake[i]
        cr, sr = np.cos(rpy[i, 0]), np.sin(rpy[i, 0])
        cp, sp_ = np.cos(rpy[i, 1]), np.sin(rpy[i, 1])
        cy, sy = np.cos(rpy[i, 2]), np.sin(rpy[i, 2])
        for k in range(n_steps):
            # --- LLC (uses the trigonometry of the current attitude) ---------------------
            for j in range(3):
                if brk:
                    v_sp = 0.0
                elif use_pos:
                    v_sp = kp_pos * (sp[i, j] - pos[i, j])
                else:
                    v_sp = sp[i, j]
                v_sp = min(max(v_sp, -vmax), vmax)
                err[j] = v_sp - vel[i, j]
                lim = lim_z if j == 2 else lim_xy
                vel_int[i, j] = min(max(vel_int[i, j] + dt * err[j], -lim), lim)
            tilt_x = kp_v * err[0] + ki_v * vel_int[i, 0]
            tilt_y = kp_v * err[1] + ki_v * vel_int[i, 1]
            head_x = cy * tilt_x + sy * tilt_y
            head_y = -sy * tilt_x + cy * tilt_y
            cmd[1] = min(max(head_x, -tilt), tilt)
            cmd[0] = min(max(-head_y, -tilt), tilt)
            cmd[2] = yaw_sp[i]
            if comp > 0.5:
                for j in range(3):
                    cmd[j] = cmd[j] / veh[6 + j]
            acc_z = kp_vz * err[2] + ki_vz * vel_int[i, 2]
            t_cmd = mass * (g + acc_z) / (cr * cp)
            if comp > 0.5:
                t_cmd = t_cmd / f_coef
            # --- physics -----------------------------------------------------------------
            t_cmd = f_coef * min(max(t_cmd, t_min), t_max)
            thrust[i] = t_cmd + (thrust[i] - t_cmd) * decay
            for j in range(3):
                rate[i, j] = rate[i, j] + dt * (
                    att[0, j] * rpy[i, j] + att[1, j] * rate[i, j] + att[2, j] * cmd[j]
                )
            r_mid = rpy[i, 0] + 0.5 * dt * rate[i, 0]
            p_mid = rpy[i, 1] + 0.5 * dt * rate[i, 1]
            for j in range(3):
                rpy[i, j] = rpy[i, j] + dt * rate[i, j]
            cr, sr = np.cos(rpy[i, 0]), np.sin(rpy[i, 0])
            cp, sp_ = np.cos(rpy[i, 1]), np.sin(rpy[i, 1])
            cy, sy = np.cos(rpy[i, 2]), np.sin(rpy[i, 2])
            # Body axes in W (columns of R_WB).
            r00, r10, r20 = cy * cp, sy * cp, -sp_
            r01, r11, r21 = cy * sp_ * sr - sy * cr, sy * sp_ * sr + cy * cr, cp * sr
            r02, r12, r22 = cy * sp_ * cr + sy * sr, sy * sp_ * cr - cy * sr, cp * cr
            a_t = thrust[i] / mass
            vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
            f_out[k, i, 0] = -drag * (r00 * vx + r10 * vy + r20 * vz)
            f_out[k, i, 1] = -drag * (r01 * vx + r11 * vy + r21 * vz)
            f_out[k, i, 2] = -drag * (r02 * vx + r12 * vy + r22 * vz) + a_t
            vel[i, 0] = vx + dt * (a_t * r02 - drag * vx)
            vel[i, 1] = vy + dt * (a_t * r12 - drag * vy)
            vel[i, 2] = vz + dt * (a_t * r22 - drag * vz - g)
            for j in range(3):
                pos[i, j] = pos[i, j] + dt * vel[i, j]
                p_out[k, i, j] = pos[i, j]
            smr, cmr = np.sin(r_mid), np.cos(r_mid)
            smp, cmp_ = np.sin(p_mid), np.cos(p_mid)
            dr, dp, dy = rate[i, 0], rate[i, 1], rate[i, 2]
            w_out[k, i, 0] = dr - dy * smp
            w_out[k, i, 1] = dp * cmr + dy * smr * cmp_
            w_out[k, i, 2] = -dp * smr + dy * cmr * cmp_


def _rollout_numpy(
    quad: QuadState, llc_state: LLCState, pos_sp: FloatArray | None, vel_sp: FloatArray | None,
    n_steps: int, dt: float, p: CrazyflieParams, lp: LLCParams, brake: BoolArray | None,
) -> tuple[QuadState, LLCState, RolloutRecord]:  # fmt: skip
    pos, vel, rpy, rate, thrust = quad.pos, quad.vel, quad.rpy, quad.rpy_rate, quad.thrust
    vel_int = llc_state.vel_int
    shape = (n_steps, *quad.shape, 3)
    f_rec, w_rec, p_rec = np.empty(shape), np.empty(shape), np.empty(shape)
    for k in range(n_steps):
        v_sp = velocity_setpoint(pos, pos_sp, vel_sp, lp, brake)
        rpy_cmd, thrust_cmd, vel_int = llc_from_velocity(
            vel, rpy, vel_int, llc_state.yaw_sp, v_sp, dt, p, lp
        )
        pos, vel, rpy, rate, thrust, f_rec[k], w_rec[k] = step_arrays(
            pos, vel, rpy, rate, thrust, rpy_cmd, thrust_cmd, dt, p
        )
        p_rec[k] = pos
    return (
        QuadState(pos, vel, rpy, rate, thrust),
        LLCState(vel_int, llc_state.yaw_sp.copy()),
        RolloutRecord(f_rec, w_rec, p_rec, dt),
    )


@lru_cache(maxsize=32)
def _kernel_params(p: CrazyflieParams, lp: LLCParams) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The kernel's parameter vectors (attitude model, vehicle, LLC gains); read-only.

    Cached per parameter pair (frozen, hashable): the loop calls the kernel once per tick.
    """
    att = np.array([p.att_a, p.att_b, p.att_c], dtype=np.float64)
    veh = np.array(
        [p.mass, p.gravity, p.thrust_min, p.thrust_max, p.thrust_tau, p.drag, *p.att_dc_gain,
         p.cmd_f_coef]
    )  # fmt: skip
    gains = np.array(
        [lp.kp_pos, lp.vel_max, lp.kp_vel, lp.ki_vel, lp.tilt_max, lp.kp_vz, lp.ki_vz,
         lp.int_limit_xy, lp.int_limit_z, 1.0 if lp.compensate_dc_gain else 0.0]
    )  # fmt: skip
    for arr in (att, veh, gains):
        arr.flags.writeable = False
    return att, veh, gains


def _rollout_numba(
    quad: QuadState, llc_state: LLCState, pos_sp: FloatArray | None, vel_sp: FloatArray | None,
    n_steps: int, dt: float, p: CrazyflieParams, lp: LLCParams, brake: BoolArray | None,
) -> tuple[QuadState, LLCState, RolloutRecord]:  # fmt: skip
    shape = quad.shape
    n = int(np.prod(shape, dtype=np.int64))
    pos = quad.pos.reshape(n, 3).copy()
    vel = quad.vel.reshape(n, 3).copy()
    rpy = quad.rpy.reshape(n, 3).copy()
    rate = quad.rpy_rate.reshape(n, 3).copy()
    thrust = quad.thrust.reshape(n).copy()
    vel_int = llc_state.vel_int.reshape(n, 3).copy()
    yaw_sp = np.ascontiguousarray(llc_state.yaw_sp.reshape(n))
    use_pos = pos_sp is not None
    sp = pos_sp if use_pos else vel_sp
    assert sp is not None  # guaranteed by check_setpoints
    sp = np.ascontiguousarray(sp.reshape(n, 3))
    brk = np.zeros(n, dtype=np.bool_) if brake is None else np.ascontiguousarray(brake.reshape(n))
    att, veh, gains = _kernel_params(p, lp)
    f_rec = np.empty((n_steps, n, 3))
    w_rec = np.empty((n_steps, n, 3))
    p_rec = np.empty((n_steps, n, 3))
    _get_kernel()(
        pos, vel, rpy, rate, thrust, vel_int, yaw_sp, sp, use_pos, brk, n_steps, dt,
        att, veh, gains, f_rec, w_rec, p_rec,
    )  # fmt: skip
    v3 = (*shape, 3)
    r3 = (n_steps, *shape, 3)
    # The kernel's outputs are finite and well-shaped by construction: skip re-validation.
    return (
        _trusted(QuadState, pos=pos.reshape(v3), vel=vel.reshape(v3), rpy=rpy.reshape(v3),
                 rpy_rate=rate.reshape(v3), thrust=thrust.reshape(shape)),
        _trusted(LLCState, vel_int=vel_int.reshape(v3), yaw_sp=llc_state.yaw_sp.copy()),
        RolloutRecord(f_rec.reshape(r3), w_rec.reshape(r3), p_rec.reshape(r3), dt),
    )  # fmt: skip


def rollout(
    quad: QuadState,
    llc_state: LLCState,
    pos_sp_W: ArrayLike | None,
    vel_sp_W: ArrayLike | None,
    n_steps: int,
    dt: float,
    params: CrazyflieParams,
    llc_params: LLCParams,
    *,
    backend: str = "auto",
    brake: ArrayLike | None = None,
) -> tuple[QuadState, LLCState, RolloutRecord]:
    """Run ``n_steps`` of LLC + physics for all drones with a held set-point.

    Parameters
    ----------
    quad, llc_state
        Vehicle and controller states, leading shape ``S`` (e.g. ``(runs, drones)``).
    pos_sp_W, vel_sp_W
        ``S + (3,)`` held position set-point (m) or velocity set-point (m/s) in W; exactly one
        is given, the other is None.
    n_steps
        Number of sub-steps (>= 1).
    dt
        Sub-step, s (> 0); default rate of the model is 500 Hz.
    params, llc_params
        Vehicle and controller parameters.
    backend
        ``"numba"``, ``"numpy"`` or ``"auto"`` (numba when importable).
    brake
        ``S`` bool, or None (default: no drone brakes). The marked drones get a velocity
        set-point of zero on every axis instead of their set-point (the velocity loop brakes
        them, saturating at ``tilt_max``); the others keep theirs. With None, or all False,
        the result is that of the call without it.

    Returns
    -------
    quad, llc_state, record
        New states (inputs are not modified) and the :class:`RolloutRecord`.

    Raises
    ------
    ShapeError
        If a set-point, ``brake`` or the LLC state does not match ``S``.
    TypeError
        If ``brake`` is not of bool dtype.
    ValueError
        For ``n_steps < 1``, ``dt <= 0``, non-finite set-points, both or no set-point, an
        unknown backend, or ``"numba"`` when numba is not installed.

    Examples
    --------
    >>> import numpy as np
    >>> from dynamics.quadrotor import hover_state
    >>> from dynamics.llc import init_llc_state
    >>> p, lp = CrazyflieParams(), LLCParams()
    >>> q = hover_state(np.zeros((2, 5, 3)), p)
    >>> q2, s2, rec = rollout(q, init_llc_state(q), None, np.zeros((2, 5, 3)), 29, 0.002, p, lp)
    >>> rec.f_B.shape
    (29, 2, 5, 3)
    """
    if backend not in ("auto", "numba", "numpy"):
        raise ValueError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")
    if backend == "numba" and not NUMBA_AVAILABLE:
        raise ValueError("backend 'numba' requested but numba is not installed")
    if isinstance(n_steps, bool) or int(n_steps) != n_steps or n_steps < 1:
        raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")
    dt = check_dt(dt)
    if llc_state.yaw_sp.shape != quad.shape:
        raise ShapeError(
            f"llc_state must have leading shape {quad.shape}, found {llc_state.yaw_sp.shape}"
        )
    pos_sp, vel_sp = check_setpoints(quad.shape, pos_sp_W, vel_sp_W)
    brk = _check_brake(quad.shape, brake)
    use_numba = backend == "numba" or (backend == "auto" and NUMBA_AVAILABLE)
    run = _rollout_numba if use_numba else _rollout_numpy
    return run(quad, llc_state, pos_sp, vel_sp, int(n_steps), dt, params, llc_params, brk)


def _check_brake(shape: tuple[int, ...], brake: ArrayLike | None) -> BoolArray | None:
    """``brake`` as a bool array of shape ``shape``, or None when no drone brakes."""
    if brake is None:
        return None
    arr = np.asarray(brake)
    if arr.dtype != np.bool_:
        raise TypeError(f"brake must be a bool array of shape {shape}, got dtype {arr.dtype}")
    if arr.shape != shape:
        raise ShapeError(f"brake must have shape {shape}, found {arr.shape}")
    return arr if arr.any() else None
