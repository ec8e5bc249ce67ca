"""Cascaded low-level controller (the seed's LLC), Crazyflie-firmware-like.

Position P -> velocity PI -> commanded roll/pitch (horizontal) and collective thrust
(vertical), with the firmware's limits: each velocity set-point component capped at
``vel_max`` and the commanded roll and pitch at ``tilt_max``. The set-point is either a
position in W (the seed's action, a displacement added to the current position) or a velocity
in W (as the authors' code sends it).

State feedback uses the *true* quadrotor state. It stands for the drone's onboard state
estimate, which the seed's Gazebo simulator (CrazyS) also took from ground truth; the
estimator of the flocking method never sees it. The loop runs at every physics step
(500 Hz by default) rather than at the firmware's 100 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dynamics._kernels import check_dt, check_setpoints, llc_arrays
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import QuadState
from ephemeral.errors import ShapeError, as_float_array, check_finite

__all__ = ["LLCOutput", "LLCState", "init_llc_state", "llc_command"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LLCState:
    """Integrator state of the LLC for a batch of drones with leading shape ``S``.

    Attributes
    ----------
    vel_int
        ``S + (3,)`` integral of the velocity error in W, m (clamped, anti-windup).
    yaw_sp
        ``S`` yaw set-point, rad.
    """

    vel_int: FloatArray
    yaw_sp: FloatArray

    def __post_init__(self) -> None:
        vi = as_float_array("vel_int", self.vel_int)
        ys = as_float_array("yaw_sp", self.yaw_sp)
        check_finite("vel_int", vi)
        check_finite("yaw_sp", ys)
        if vi.shape != (*ys.shape, 3):
            raise ShapeError(f"vel_int must have shape {(*ys.shape, 3)}, found {vi.shape}")
        object.__setattr__(self, "vel_int", vi)
        object.__setattr__(self, "yaw_sp", ys)

    @classmethod
    def zeros(cls, shape: tuple[int, ...]) -> LLCState:
        """Zero integrators and zero yaw set-point for a batch of leading shape ``shape``.

        Examples
        --------
        >>> LLCState.zeros((2, 5)).vel_int.shape
        (2, 5, 3)
        """
        shape = tuple(int(n) for n in shape)
        return cls(np.zeros((*shape, 3)), np.zeros(shape))


class LLCOutput(NamedTuple):
    """Result of :func:`llc_command`.

    Attributes
    ----------
    rpy_cmd
        ``S + (3,)`` attitude command for the model's ``r_cmd`` input, rad.
    thrust_cmd
        ``S`` collective thrust command, N (not yet saturated; the vehicle saturates it).
    state
        The LLC state after this control step.
    """

    rpy_cmd: FloatArray
    thrust_cmd: FloatArray
    state: LLCState


def init_llc_state(quad: QuadState) -> LLCState:
    """Zero integrators, yaw set-point at the drones' current heading.

    Examples
    --------
    >>> import numpy as np
    >>> from dynamics.quadrotor import hover_state
    >>> s = init_llc_state(hover_state(np.zeros((4, 3)), CrazyflieParams()))
    >>> s.vel_int.shape
    (4, 3)
    """
    return LLCState(np.zeros((*quad.shape, 3)), quad.rpy[..., 2].copy())


def llc_command(
    quad: QuadState,
    llc_state: LLCState,
    pos_sp_W: ArrayLike | None,
    vel_sp_W: ArrayLike | None,
    dt: float,
    params: CrazyflieParams,
    llc_params: LLCParams,
) -> LLCOutput:
    """One control step of the cascaded LLC for all drones.

    Parameters
    ----------
    quad
        True vehicle state (stands for the onboard state estimate), leading shape ``S``.
    llc_state
        Integrator state, shape ``S``.
    pos_sp_W, vel_sp_W
        ``S + (3,)`` position set-point (m) or velocity set-point (m/s) in W; exactly one of
        them is given, the other is None.
    dt
        Control step, s (> 0); used by the integrator.
    params, llc_params
        Vehicle and controller parameters.

    Returns
    -------
    LLCOutput
        Attitude and thrust commands, new LLC state. The input state is not modified.

    Raises
    ------
    ShapeError
        If a set-point does not have shape ``S + (3,)`` or the states disagree in shape.
    ValueError
        If both or neither set-point is given, a set-point is not finite, or ``dt <= 0``.

    Examples
    --------
    >>> import numpy as np
    >>> from dynamics.quadrotor import hover_state
    >>> p, lp = CrazyflieParams(), LLCParams()
    >>> q = hover_state(np.zeros((1, 3)), p)
    >>> out = llc_command(q, init_llc_state(q), np.zeros((1, 3)), None, 0.002, p, lp)
    >>> bool(np.isclose(out.thrust_cmd[0], p.hover_command))
    True
    """
    dt = check_dt(dt)
    if llc_state.yaw_sp.shape != quad.shape:
        raise ShapeError(
            f"llc_state must have leading shape {quad.shape}, found {llc_state.yaw_sp.shape}"
        )
    pos_sp, vel_sp = check_setpoints(quad.shape, pos_sp_W, vel_sp_W)
    rpy_cmd, thrust_cmd, vel_int = llc_arrays(
        quad.pos, quad.vel, quad.rpy, llc_state.vel_int, llc_state.yaw_sp,
        pos_sp, vel_sp, dt, params, llc_params,
    )  # fmt: skip
    return LLCOutput(rpy_cmd, thrust_cmd, LLCState(vel_int, llc_state.yaw_sp.copy()))
