"""Strapdown dead reckoning: the agent's own displacement from its IMU (seed Eq. 3).

Per IMU sample ``k`` (step ``dt``), with the estimated biases removed::

    R_OB <- R_OB Exp((gyro_k - b_g) dt)                   attitude (Rodrigues)
    v_O  <- v_O + dt (R_OB (accel_k - b_a) - g e_z)        no velocity aiding
    v_O  <- R_OB vel_meas_k                                 with a body-frame velocity measurement
    p_O  <- p_O + dt v_O ;  u <- u + dt v_O                 seed Eq. (3): u = int v dt

The update order (attitude, velocity, position) matches :func:`dynamics.quadrotor.quad_step`,
so noise-free samples from a rollout reproduce the true trajectory up to the attitude
integration error.

Frame O is the agent's odometry frame: it coincides with W (axes parallel, origin at the
start position) at :func:`init_dead_reckoning` and drifts from W as yaw (and tilt) errors
accumulate. Displacements are reported in O, as the estimator consumes them; a gyro z bias
rotates them away from the world-frame displacements.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dynamics.dead_reckoning_kernel import get_kernel
from dynamics.quadrotor import QuadState, rotation_matrix
from ephemeral.errors import ShapeError, as_float_array, check_finite

__all__ = [
    "DeadReckoningState",
    "calibrate_biases",
    "dead_reckon",
    "exp_so3",
    "init_dead_reckoning",
    "read_displacement",
    "take_increment",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class DeadReckoningState:
    """Inertial navigation state of a batch of agents, leading shape ``S``, in frame O.

    Attributes
    ----------
    R_OB
        ``S + (3, 3)`` estimated attitude (body to odometry frame).
    v_O
        ``S + (3,)`` estimated velocity, m/s.
    p_O
        ``S + (3,)`` estimated position, m (origin at the start position).
    disp
        ``S + (3,)`` displacement accumulated since the last :func:`read_displacement`, m.
    accel_bias
        ``S + (3,)`` accelerometer bias estimate subtracted from every sample, m/s^2.
    gyro_bias
        ``S + (3,)`` gyro bias estimate subtracted from every sample, rad/s.
    """

    R_OB: FloatArray
    v_O: FloatArray
    p_O: FloatArray
    disp: FloatArray
    accel_bias: FloatArray
    gyro_bias: FloatArray

    def __post_init__(self) -> None:
        R = as_float_array("R_OB", self.R_OB)
        check_finite("R_OB", R)
        if R.ndim < 2 or R.shape[-2:] != (3, 3):
            raise ShapeError(f"R_OB must have shape S + (3, 3), found {R.shape}")
        object.__setattr__(self, "R_OB", R)
        want = (*R.shape[:-2], 3)
        for name in ("v_O", "p_O", "disp", "accel_bias", "gyro_bias"):
            arr = as_float_array(name, getattr(self, name))
            check_finite(name, arr)
            if arr.shape != want:
                raise ShapeError(f"{name} must have shape {want}, found {arr.shape}")
            object.__setattr__(self, name, arr)

    @property
    def shape(self) -> tuple[int, ...]:
        """Leading (batch) shape ``S``."""
        return tuple(self.v_O.shape[:-1])

    @property
    def rpy(self) -> FloatArray:
        """``S + (3,)`` estimated roll, pitch, yaw in O (Z-Y-X convention), rad."""
        R = self.R_OB
        roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
        pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
        yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
        return np.stack((roll, pitch, yaw), axis=-1)


def init_dead_reckoning(
    rpy_W: ArrayLike | QuadState, vel_W: ArrayLike | None = None
) -> DeadReckoningState:
    """Start frame O aligned with W at the drones' current (true) pose.

    Parameters
    ----------
    rpy_W
        ``S + (3,)`` true roll, pitch, yaw at start, rad; or a :class:`QuadState`, whose
        attitude and velocity are then used (``vel_W`` must be None).
    vel_W
        ``S + (3,)`` true velocity at start, m/s (zero for the seed's hovering start).

    Examples
    --------
    >>> st = init_dead_reckoning(np.zeros((5, 3)), np.zeros((5, 3)))
    >>> st.R_OB.shape
    (5, 3, 3)
    """
    if isinstance(rpy_W, QuadState):
        if vel_W is not None:
            raise ValueError("give vel_W only with an attitude array, not with a QuadState")
        quad = rpy_W
        rpy_W, vel_W = quad.rpy, quad.vel
    if vel_W is None:
        raise ValueError("vel_W is required when rpy_W is an attitude array")
    rpy = as_float_array("rpy_W", rpy_W)
    vel = as_float_array("vel_W", vel_W)
    if rpy.ndim < 1 or rpy.shape[-1] != 3 or vel.shape != rpy.shape:
        raise ShapeError(f"rpy_W and vel_W must share a shape S + (3,), found {rpy.shape}, "
                         f"{vel.shape}")  # fmt: skip
    zeros = np.zeros(rpy.shape)
    return DeadReckoningState(rotation_matrix(rpy), vel.copy(), zeros, zeros, zeros, zeros)


def exp_so3(phi: FloatArray) -> FloatArray:
    """Rotation matrices ``Exp(phi)`` (..., 3, 3) for rotation vectors ``phi`` (..., 3), rad.

    Examples
    --------
    >>> bool(np.allclose(exp_so3(np.array([0.0, 0.0, np.pi / 2]))[0, 1], -1.0))
    True
    """
    theta2 = np.einsum("...i,...i->...", phi, phi)
    theta = np.sqrt(theta2)
    small = theta < 1e-4
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    x, y, z = phi[..., 0], phi[..., 1], phi[..., 2]
    K = np.zeros((*phi.shape[:-1], 3, 3))
    K[..., 0, 1], K[..., 0, 2] = -z, y
    K[..., 1, 0], K[..., 1, 2] = z, -x
    K[..., 2, 0], K[..., 2, 1] = -y, x
    out: FloatArray = a[..., None, None] * K + b[..., None, None] * (K @ K)
    out[..., 0, 0] += 1.0
    out[..., 1, 1] += 1.0
    out[..., 2, 2] += 1.0
    return out


_NUMBA_AVAILABLE = importlib.util.find_spec("numba") is not None


def _dead_reckon_numba(
    state: DeadReckoningState, acc: FloatArray, gyr: FloatArray, vm: FloatArray | None,
    dt: float, g: float,
) -> DeadReckoningState:  # fmt: skip
    shape = state.shape
    n = int(np.prod(shape, dtype=np.int64))
    steps = acc.shape[0]
    R = state.R_OB.reshape(n, 3, 3).copy()
    v = state.v_O.reshape(n, 3).copy()
    p = state.p_O.reshape(n, 3).copy()
    u = state.disp.reshape(n, 3).copy()
    ba = np.ascontiguousarray(state.accel_bias.reshape(n, 3))
    bg = np.ascontiguousarray(state.gyro_bias.reshape(n, 3))
    a = np.ascontiguousarray(acc.reshape(steps, n, 3))
    w = np.ascontiguousarray(gyr.reshape(steps, n, 3))
    m = np.zeros((1, 1, 3)) if vm is None else np.ascontiguousarray(vm.reshape(steps, n, 3))
    get_kernel()(R, v, p, u, ba, bg, a, w, m, vm is not None, dt, float(g))
    v3 = (*shape, 3)
    return dataclasses.replace(
        state, R_OB=R.reshape(*shape, 3, 3), v_O=v.reshape(v3), p_O=p.reshape(v3),
        disp=u.reshape(v3),
    )  # fmt: skip


def _check_block(name: str, value: ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    arr = as_float_array(name, value)
    if arr.ndim != len(shape) + 2 or arr.shape[1:] != (*shape, 3):
        raise ShapeError(f"{name} must have shape (n,) + {(*shape, 3)}, found {arr.shape}")
    check_finite(name, arr)
    return arr


def dead_reckon(
    state: DeadReckoningState,
    accel_meas: ArrayLike,
    gyro_meas: ArrayLike,
    dt: float,
    *,
    g: float = 9.81,
    vel_meas: ArrayLike | None = None,
    backend: str = "auto",
) -> DeadReckoningState:
    """Integrate a block of IMU samples for all agents (seed Eq. 3).

    Parameters
    ----------
    state
        Navigation state, leading shape ``S``.
    accel_meas, gyro_meas
        ``(n,) + S + (3,)`` accelerometer (m/s^2, specific force in B) and gyro (rad/s) samples.
    dt
        Sample interval, s (> 0).
    g
        Gravity removed in O, m/s^2.
    vel_meas
        Optional ``(n,) + S + (3,)`` body-frame velocity measurements (m/s, e.g. an optical-flow
        deck), or ``S + (3,)`` for one measurement held over the block; when given they replace
        the integrated velocity (velocity aiding). Body frame, not W: the agent cannot know W.
    backend
        ``"numba"``, ``"numpy"`` or ``"auto"`` (numba when importable); same results to
        rounding.

    Returns
    -------
    DeadReckoningState
        The new state; ``disp`` has grown by this block's displacement.

    Raises
    ------
    ShapeError
        If the sample blocks do not have shape ``(n,) + S + (3,)``.
    ValueError
        If ``dt <= 0``, a sample is not finite, or the backend is unknown or unavailable.

    Examples
    --------
    >>> st = init_dead_reckoning(np.zeros((1, 3)), [[1.0, 0.0, 0.0]])
    >>> acc = np.tile([0.0, 0.0, 9.81], (10, 1, 1))
    >>> st = dead_reckon(st, acc, np.zeros((10, 1, 3)), 0.01)
    >>> np.round(st.disp, 12).tolist()
    [[0.1, 0.0, 0.0]]
    """
    if backend not in ("auto", "numba", "numpy"):
        raise ValueError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")
    if backend == "numba" and not _NUMBA_AVAILABLE:
        raise ValueError("backend 'numba' requested but numba is not installed")
    dt = float(dt)
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a finite number > 0 s, got {dt!r}")
    if not (np.isfinite(g) and g > 0.0):
        raise ValueError(f"g must be a finite number > 0, got {g!r}")
    acc = _check_block("accel_meas", accel_meas, state.shape)
    gyr = _check_block("gyro_meas", gyro_meas, state.shape)
    if gyr.shape != acc.shape:
        raise ShapeError(f"gyro_meas must have shape {acc.shape}, found {gyr.shape}")
    vm = None
    if vel_meas is not None:
        vm = as_float_array("vel_meas", vel_meas)
        if vm.shape == (*state.shape, 3):
            vm = np.broadcast_to(vm, acc.shape)
        vm = _check_block("vel_meas", vm, state.shape)
    if vm is not None and vm.shape != acc.shape:
        raise ShapeError(f"vel_meas must have shape {acc.shape}, found {vm.shape}")
    if backend == "numba" or (backend == "auto" and _NUMBA_AVAILABLE):
        return _dead_reckon_numba(state, acc, gyr, vm, dt, g)
    R, v, p, u = state.R_OB, state.v_O, state.p_O, state.disp
    rot = exp_so3((gyr - state.gyro_bias) * dt)
    f = acc - state.accel_bias
    for k in range(acc.shape[0]):
        R = R @ rot[k]
        if vm is None:
            a_O = np.einsum("...ij,...j->...i", R, f[k])
            a_O[..., 2] -= g
            v = v + dt * a_O
        else:
            v = np.einsum("...ij,...j->...i", R, vm[k])
        p = p + dt * v
        u = u + dt * v
    return dataclasses.replace(state, R_OB=R, v_O=v, p_O=p, disp=u)


def read_displacement(state: DeadReckoningState) -> tuple[FloatArray, DeadReckoningState]:
    """Return the displacement accumulated since the last read and reset the accumulator.

    Returns
    -------
    disp, state
        ``S + (3,)`` displacement in O (m) and the state with ``disp`` zeroed.

    Examples
    --------
    >>> st = init_dead_reckoning(np.zeros((2, 3)), np.zeros((2, 3)))
    >>> du, st = read_displacement(st)
    >>> du.shape
    (2, 3)
    """
    return state.disp.copy(), dataclasses.replace(state, disp=np.zeros_like(state.disp))


take_increment = read_displacement  #: alias of :func:`read_displacement`


def calibrate_biases(
    accel_meas: ArrayLike, gyro_meas: ArrayLike, *, g: float = 9.81
) -> tuple[FloatArray, FloatArray]:
    """Pre-flight bias estimates from samples taken level and at rest (or in steady hover).

    The accelerometer bias is the mean reading minus ``g e_z`` (a level attitude is assumed,
    so a tilt at rest is absorbed into the horizontal bias); the gyro bias is the mean
    reading. With white noise of density ``N`` at rate ``f`` over ``n`` samples, the residual
    bias std is ``N / sqrt(n / f)``: 2 s at 500 Hz leaves 1.2e-3 m/s^2 and 1.7e-4 rad/s for the
    BMI088-like defaults. Assign the result with ``dataclasses.replace(state, accel_bias=...,
    gyro_bias=...)``.

    Parameters
    ----------
    accel_meas, gyro_meas
        ``(n,) + S + (3,)`` samples, m/s^2 and rad/s (n >= 1).

    Returns
    -------
    accel_bias, gyro_bias
        ``S + (3,)`` estimates.

    Examples
    --------
    >>> a = np.tile([0.01, 0.0, 9.81], (100, 1, 1))
    >>> ba, bg = calibrate_biases(a, np.zeros((100, 1, 3)))
    >>> bool(np.allclose(ba, [[0.01, 0.0, 0.0]]))
    True
    """
    acc = as_float_array("accel_meas", accel_meas)
    gyr = as_float_array("gyro_meas", gyro_meas)
    if acc.ndim < 2 or acc.shape[0] < 1 or acc.shape[-1] != 3 or gyr.shape != acc.shape:
        raise ShapeError(
            f"accel_meas and gyro_meas must share a shape (n,) + S + (3,) with n >= 1, "
            f"found {acc.shape}, {gyr.shape}"
        )
    check_finite("accel_meas", acc)
    check_finite("gyro_meas", gyr)
    ba = acc.mean(axis=0)
    ba[..., 2] -= g
    return ba, gyr.mean(axis=0)
