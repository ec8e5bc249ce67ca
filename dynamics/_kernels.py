"""Pre-checked array cores of the vehicle model and its controller (internal).

The public single-step functions (:func:`dynamics.quadrotor.quad_step`,
:func:`dynamics.llc.llc_command`) check their input and then call these cores; the numpy
backend of :func:`dynamics.rollout.rollout` checks once and calls them every sub-step. They
take arrays known to be float64, finite and well-shaped, and do not check them again. Their
names are public within the package, so that no module takes another module's private name;
outside it, use the checked functions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dynamics.params import CrazyflieParams, LLCParams
from ephemeral.errors import ShapeError, as_float_array, check_finite

__all__ = [
    "body_rates_arrays",
    "check_dt",
    "check_setpoints",
    "llc_arrays",
    "llc_from_velocity",
    "rotation_arrays",
    "step_arrays",
    "thrust_decay",
    "velocity_setpoint",
]

FloatArray = NDArray[np.float64]


def rotation_arrays(rpy: FloatArray) -> FloatArray:
    """Unchecked core of :func:`dynamics.quadrotor.rotation_matrix`: ``(..., 3)`` roll, pitch,
    yaw (rad) to ``(..., 3, 3)`` ``R_WB``."""
    cr, cp, cy = np.cos(rpy[..., 0]), np.cos(rpy[..., 1]), np.cos(rpy[..., 2])
    sr, sp, sy = np.sin(rpy[..., 0]), np.sin(rpy[..., 1]), np.sin(rpy[..., 2])
    R = np.empty((*rpy.shape[:-1], 3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


def body_rates_arrays(rpy: FloatArray, rate: FloatArray) -> FloatArray:
    """Unchecked core of :func:`dynamics.quadrotor.body_rates`: ``(..., 3)`` angles (rad) and
    Euler-angle rates (rad/s) to the body rate in B, rad/s."""
    sr, cr = np.sin(rpy[..., 0]), np.cos(rpy[..., 0])
    sp, cp = np.sin(rpy[..., 1]), np.cos(rpy[..., 1])
    dr, dp, dy = rate[..., 0], rate[..., 1], rate[..., 2]
    return np.stack((dr - dy * sp, dp * cr + dy * sr * cp, -dp * sr + dy * cr * cp), axis=-1)


def check_dt(dt: float) -> float:
    """``dt`` as a float, s; :class:`ValueError` unless it is finite and > 0."""
    dt = float(dt)
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a finite number > 0 s, got {dt!r}")
    return dt


def thrust_decay(dt: float, tau: float) -> float:
    """Part of the thrust error left after a step of ``dt`` s with lag ``tau`` s (0: none)."""
    return float(np.exp(-dt / tau)) if tau > 0.0 else 0.0


def step_arrays(
    pos: FloatArray,
    vel: FloatArray,
    rpy: FloatArray,
    rate: FloatArray,
    thrust: FloatArray,
    rpy_cmd: FloatArray,
    thrust_cmd: FloatArray,
    dt: float,
    p: CrazyflieParams,
) -> tuple[FloatArray, ...]:
    """Unchecked array core of :func:`dynamics.quadrotor.quad_step` (shared with the numpy
    rollout)."""
    a = np.asarray(p.att_a)
    b = np.asarray(p.att_b)
    c = np.asarray(p.att_c)
    t_cmd = p.cmd_f_coef * np.clip(thrust_cmd, p.thrust_min, p.thrust_max)
    decay = thrust_decay(dt, p.thrust_tau)
    thrust_n = t_cmd + (thrust - t_cmd) * decay
    rate_n = rate + dt * (a * rpy + b * rate + c * rpy_cmd)
    rpy_n = rpy + dt * rate_n
    R = rotation_arrays(rpy_n)
    acc_thrust = (thrust_n / p.mass)[..., None] * R[..., :, 2]
    acc = acc_thrust - p.drag * vel
    acc[..., 2] -= p.gravity
    vel_n = vel + dt * acc
    pos_n = pos + dt * vel_n
    # Specific force in B: R^T (acc + g e_z) = (T/m) e_z - drag R^T v.
    f_B = -p.drag * np.einsum("...ji,...j->...i", R, vel)
    f_B[..., 2] += thrust_n / p.mass
    omega_B = body_rates_arrays(rpy + 0.5 * dt * rate_n, rate_n)
    return pos_n, vel_n, rpy_n, rate_n, thrust_n, f_B, omega_B


def llc_arrays(
    pos: FloatArray,
    vel: FloatArray,
    rpy: FloatArray,
    vel_int: FloatArray,
    yaw_sp: FloatArray,
    pos_sp: FloatArray | None,
    vel_sp: FloatArray | None,
    dt: float,
    p: CrazyflieParams,
    lp: LLCParams,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Unchecked array core of :func:`dynamics.llc.llc_command`."""
    v_sp = velocity_setpoint(pos, pos_sp, vel_sp, lp)
    return llc_from_velocity(vel, rpy, vel_int, yaw_sp, v_sp, dt, p, lp)


def velocity_setpoint(
    pos: FloatArray, pos_sp: FloatArray | None, vel_sp: FloatArray | None, lp: LLCParams,
    brake: NDArray[np.bool_] | None = None,
) -> FloatArray:  # fmt: skip
    """The velocity loop's set-point before the clip, m/s: the position law or ``vel_sp``;
    zero for the drones of ``brake`` (``S``, bool, or None: none)."""
    if pos_sp is not None:
        v_sp = lp.kp_pos * (pos_sp - pos)
    else:
        assert vel_sp is not None  # guaranteed by the callers' validation
        v_sp = vel_sp
    if brake is not None:
        v_sp = np.where(brake[..., None], 0.0, v_sp)
    return v_sp


def llc_from_velocity(
    vel: FloatArray, rpy: FloatArray, vel_int: FloatArray, yaw_sp: FloatArray,
    v_sp: FloatArray, dt: float, p: CrazyflieParams, lp: LLCParams,
) -> tuple[FloatArray, FloatArray, FloatArray]:  # fmt: skip
    """The velocity PI, tilt and thrust laws from the velocity set-point ``v_sp`` (m/s)
    (shared with the numpy rollout)."""
    v_sp = np.clip(v_sp, -lp.vel_max, lp.vel_max)
    err = v_sp - vel
    lim = np.array([lp.int_limit_xy, lp.int_limit_xy, lp.int_limit_z])
    vel_int_n = np.clip(vel_int + dt * err, -lim, lim)
    tilt_x = lp.kp_vel * err[..., 0] + lp.ki_vel * vel_int_n[..., 0]
    tilt_y = lp.kp_vel * err[..., 1] + lp.ki_vel * vel_int_n[..., 1]
    cy, sy = np.cos(rpy[..., 2]), np.sin(rpy[..., 2])
    head_x = cy * tilt_x + sy * tilt_y
    head_y = -sy * tilt_x + cy * tilt_y
    pitch_des = np.clip(head_x, -lp.tilt_max, lp.tilt_max)
    roll_des = np.clip(-head_y, -lp.tilt_max, lp.tilt_max)
    rpy_cmd = np.stack((roll_des, pitch_des, yaw_sp), axis=-1)
    if lp.compensate_dc_gain:
        rpy_cmd = rpy_cmd / np.asarray(p.att_dc_gain)
    acc_z = lp.kp_vz * err[..., 2] + lp.ki_vz * vel_int_n[..., 2]
    tilt_cos = np.cos(rpy[..., 0]) * np.cos(rpy[..., 1])
    thrust_cmd = p.mass * (p.gravity + acc_z) / tilt_cos
    if lp.compensate_dc_gain:
        thrust_cmd = thrust_cmd / p.cmd_f_coef  # exact with cmd_f_coef 1
    return rpy_cmd, thrust_cmd, vel_int_n


def check_setpoints(
    shape: tuple[int, ...], pos_sp_W: ArrayLike | None, vel_sp_W: ArrayLike | None
) -> tuple[FloatArray | None, FloatArray | None]:
    """The one given set-point (the other None) as a finite ``shape + (3,)`` float array.

    Raises :class:`ValueError` if both or neither is given or one is not finite, and
    :class:`~ephemeral.errors.ShapeError` on a wrong shape.
    """
    if (pos_sp_W is None) == (vel_sp_W is None):
        raise ValueError("give exactly one of pos_sp_W and vel_sp_W (the other must be None)")
    out: list[FloatArray | None] = []
    for name, value in (("pos_sp_W", pos_sp_W), ("vel_sp_W", vel_sp_W)):
        if value is None:
            out.append(None)
            continue
        arr = as_float_array(name, value)
        if arr.shape != (*shape, 3):
            raise ShapeError(f"{name} must have shape {(*shape, 3)}, found {arr.shape}")
        check_finite(name, arr)
        out.append(arr)
    return out[0], out[1]
