"""Point-mass-plus-attitude quadrotor (Crazyflie 2.1), batched over any leading axes.

Model (world frame W, z up; Z-Y-X Euler angles, ``R_WB = Rz(yaw) Ry(pitch) Rx(roll)``)::

    p' = v
    v' = (T / m) R_WB e_z - g e_z - drag v
    r'' = a r + b r' + c r_cmd            (per axis: roll, pitch, yaw)
    T'  = (k_f sat(T_cmd) - T) / tau      (sat: clip to [thrust_min, thrust_max];
                                           k_f = cmd_f_coef; tau = 0: T = k_f sat(T_cmd))

Integrator (:func:`quad_step`), one step of length ``dt``: the thrust lag is discretised
exactly for a held command (with no lag the thrust takes its target within the step);
attitude, velocity and position use semi-implicit (symplectic) Euler in that order, so the
velocity update sees the new attitude and thrust, and the position update the new velocity.
The fastest mode is the attitude response (|lambda| = 17.9 rad/s for the
fitted roll/pitch set); at the default 500 Hz ``|lambda| dt = 0.036``, far inside the stability
limit ``|lambda| dt < 2`` of semi-implicit Euler, and the first-order error is checked by a
step-halving test.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dynamics._kernels import body_rates_arrays, check_dt, rotation_arrays, step_arrays
from dynamics.params import CrazyflieParams
from ephemeral.errors import ShapeError, as_float_array, check_finite

__all__ = [
    "STATE_LABELS",
    "QuadState",
    "StepOutput",
    "body_rates",
    "hover_state",
    "linearise_hover",
    "quad_step",
    "rotation_matrix",
]

FloatArray = NDArray[np.float64]

#: Order of the 13 entries of the linearised state (see :func:`linearise_hover`).
STATE_LABELS = (
    "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw",
    "roll_rate", "pitch_rate", "yaw_rate", "thrust",
)  # fmt: skip


@dataclass(frozen=True)
class QuadState:
    """State of a batch of quadrotors with leading shape ``S`` (e.g. ``(runs, drones)``).

    Attributes
    ----------
    pos
        ``S + (3,)`` position in W, m.
    vel
        ``S + (3,)`` velocity in W, m/s.
    rpy
        ``S + (3,)`` roll, pitch, yaw, rad (Z-Y-X convention).
    rpy_rate
        ``S + (3,)`` time derivatives of roll, pitch, yaw, rad/s (Euler rates, not body rates).
    thrust
        ``S`` collective thrust, N.

    Raises
    ------
    ShapeError
        If the fields do not share the leading shape ``S`` or lack the trailing axis of 3.
    ValueError
        If any entry is not finite.
    """

    pos: FloatArray
    vel: FloatArray
    rpy: FloatArray
    rpy_rate: FloatArray
    thrust: FloatArray

    def __post_init__(self) -> None:
        fields = {}
        for name in ("pos", "vel", "rpy", "rpy_rate", "thrust"):
            arr = as_float_array(name, getattr(self, name))
            check_finite(name, arr)
            fields[name] = arr
        lead = fields["thrust"].shape
        for name in ("pos", "vel", "rpy", "rpy_rate"):
            if fields[name].shape != (*lead, 3):
                raise ShapeError(
                    f"{name} must have shape {(*lead, 3)} (thrust's shape + (3,)), "
                    f"found {fields[name].shape}"
                )
        for name, arr in fields.items():
            object.__setattr__(self, name, arr)

    @property
    def shape(self) -> tuple[int, ...]:
        """Leading (batch) shape ``S``."""
        return tuple(self.thrust.shape)


class StepOutput(NamedTuple):
    """Result of :func:`quad_step`.

    Attributes
    ----------
    state
        The state after the step.
    f_B
        ``S + (3,)`` true specific force in the body frame during the step, m/s^2
        (``+g`` along body z at hover): what an ideal accelerometer reads.
    omega_B
        ``S + (3,)`` true body angular rate during the step, rad/s: what an ideal gyro reads.
    """

    state: QuadState
    f_B: FloatArray
    omega_B: FloatArray


def rotation_matrix(rpy: ArrayLike) -> FloatArray:
    """Rotation ``R_WB = Rz(yaw) Ry(pitch) Rx(roll)`` from body to world.

    Parameters
    ----------
    rpy
        ``(..., 3)`` roll, pitch, yaw, rad.

    Returns
    -------
    ndarray
        ``(..., 3, 3)``; columns are the body axes expressed in W.

    Examples
    --------
    >>> import numpy as np
    >>> R = rotation_matrix([0.0, 0.0, np.pi / 2])
    >>> np.round(R @ [1.0, 0.0, 0.0], 12).tolist()
    [0.0, 1.0, 0.0]
    """
    rpy = as_float_array("rpy", rpy)
    if rpy.shape[-1:] != (3,):
        raise ShapeError(f"rpy must have shape (..., 3), found {rpy.shape}")
    return rotation_arrays(rpy)


def body_rates(rpy: ArrayLike, rpy_rate: ArrayLike) -> FloatArray:
    """Body angular rate from Z-Y-X Euler angles and their rates.

    Parameters
    ----------
    rpy, rpy_rate
        ``(..., 3)`` angles (rad) and Euler-angle rates (rad/s).

    Returns
    -------
    ndarray
        ``(..., 3)`` angular rate of B relative to W, in B, rad/s.

    Examples
    --------
    >>> body_rates([0.0, 0.0, 0.0], [0.1, 0.2, 0.3]).tolist()
    [0.1, 0.2, 0.3]
    """
    rpy = as_float_array("rpy", rpy)
    rate = as_float_array("rpy_rate", rpy_rate)
    if rpy.shape[-1:] != (3,) or rate.shape != rpy.shape:
        raise ShapeError(
            f"rpy and rpy_rate must share a shape (..., 3), found {rpy.shape} and {rate.shape}"
        )
    return body_rates_arrays(rpy, rate)


def hover_state(
    positions: ArrayLike, params: CrazyflieParams, *, yaw: ArrayLike = 0.0
) -> QuadState:
    """Drones at rest, level, at hover thrust.

    Parameters
    ----------
    positions
        ``S + (3,)`` positions in W, m.
    params
        Vehicle parameters (for the hover thrust ``m g``).
    yaw
        Heading, rad; scalar or broadcastable to ``S``.

    Examples
    --------
    >>> s = hover_state(np.zeros((2, 3)), CrazyflieParams())
    >>> s.shape
    (2,)
    """
    pos = as_float_array("positions", positions)
    if pos.ndim < 1 or pos.shape[-1] != 3:
        raise ShapeError(f"positions must have shape (..., 3), found {pos.shape}")
    check_finite("positions", pos)
    lead = pos.shape[:-1]
    rpy = np.zeros((*lead, 3))
    rpy[..., 2] = np.broadcast_to(as_float_array("yaw", yaw), lead)
    return QuadState(
        pos=pos.copy(),
        vel=np.zeros((*lead, 3)),
        rpy=rpy,
        rpy_rate=np.zeros((*lead, 3)),
        thrust=np.full(lead, params.hover_thrust),
    )


def quad_step(
    state: QuadState,
    rpy_cmd: ArrayLike,
    thrust_cmd: ArrayLike,
    dt: float,
    params: CrazyflieParams,
) -> StepOutput:
    """Advance all drones by one step of length ``dt`` with held commands.

    Parameters
    ----------
    state
        Current state, leading shape ``S``.
    rpy_cmd
        ``S + (3,)`` commanded roll, pitch, yaw, rad (the ``r_cmd`` of the attitude model).
    thrust_cmd
        ``S`` commanded collective thrust, N. Saturated to ``[thrust_min, thrust_max]``; the
        thrust settles at ``cmd_f_coef`` times the saturated command.
    dt
        Step, s (> 0). 1/500 s is the intended value.
    params
        Vehicle parameters.

    Returns
    -------
    StepOutput
        New state, true specific force ``f_B`` and body rate ``omega_B`` for the step.

    Raises
    ------
    ShapeError
        If the commands do not match the state's shape ``S``.
    ValueError
        If ``dt <= 0`` or a command is not finite.

    Examples
    --------
    >>> p = CrazyflieParams()
    >>> s = hover_state(np.zeros((1, 3)), p)
    >>> out = quad_step(s, np.zeros((1, 3)), np.full(1, p.hover_thrust), 0.002, p)
    >>> bool(np.allclose(out.state.vel, 0.0)), round(float(out.f_B[0, 2]), 2)
    (True, 9.81)
    """
    dt = check_dt(dt)
    cmd = as_float_array("rpy_cmd", rpy_cmd)
    thr = as_float_array("thrust_cmd", thrust_cmd)
    if cmd.shape != (*state.shape, 3):
        raise ShapeError(f"rpy_cmd must have shape {(*state.shape, 3)}, found {cmd.shape}")
    if thr.shape != state.shape:
        raise ShapeError(f"thrust_cmd must have shape {state.shape}, found {thr.shape}")
    check_finite("rpy_cmd", cmd)
    check_finite("thrust_cmd", thr)
    pos, vel, rpy, rate, thrust, f_B, omega_B = step_arrays(
        state.pos, state.vel, state.rpy, state.rpy_rate, state.thrust, cmd, thr, dt, params
    )
    return StepOutput(QuadState(pos, vel, rpy, rate, thrust), f_B, omega_B)


def linearise_hover(params: CrazyflieParams) -> tuple[FloatArray, FloatArray]:
    """Small-deviation linearisation of the model about level hover (yaw 0).

    State ``x`` (13, order :data:`STATE_LABELS`): position, velocity, roll/pitch/yaw, their
    rates, thrust deviation from ``m g``. Input ``u`` (4): roll/pitch/yaw command, thrust
    command deviation from the hover command ``m g / cmd_f_coef``. ``x' = A x + B u``; at
    hover ``vx' = g pitch``, ``vy' = -g roll``, ``vz' = dT / m``,
    ``dT' = (cmd_f_coef u_T - dT) / tau``. With no thrust lag (``thrust_tau`` 0) the thrust
    deviation is ``cmd_f_coef u_T`` at once: ``vz' = cmd_f_coef u_T / m`` enters through B,
    and the thrust entry of the state is a constant no input or state reaches (its row and
    column of A are zero: one more pole at 0).

    Returns
    -------
    A, B
        ``(13, 13)`` and ``(13, 4)`` matrices (SI units).

    Examples
    --------
    >>> A, B = linearise_hover(CrazyflieParams())
    >>> A.shape, B.shape
    ((13, 13), (13, 4))
    """
    g, m = params.gravity, params.mass
    A = np.zeros((13, 13))
    B = np.zeros((13, 4))
    A[0:3, 3:6] = np.eye(3)
    A[3:6, 3:6] = -params.drag * np.eye(3)
    A[3, 7] = g
    A[4, 6] = -g
    A[6:9, 9:12] = np.eye(3)
    A[9:12, 6:9] = np.diag(params.att_a)
    A[9:12, 9:12] = np.diag(params.att_b)
    B[9:12, 0:3] = np.diag(params.att_c)
    if params.thrust_tau > 0.0:
        A[5, 12] = 1.0 / m
        A[12, 12] = -1.0 / params.thrust_tau
        B[12, 3] = params.cmd_f_coef / params.thrust_tau
    else:
        B[5, 3] = params.cmd_f_coef / m
    return A, B
