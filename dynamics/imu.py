"""IMU model: accelerometer (specific force in B) and gyro (body rate), BMI088-like.

Per sample, for a block of ``n`` samples at ``rate_hz``::

    accel = f_B + b_a + N_a sqrt(rate_hz) w        (m/s^2; reads +g on body z at rest)
    gyro  = omega_B + b_g + N_g sqrt(rate_hz) w    (rad/s)

with noise densities ``N``, white ``w``, and biases that stay constant during a block and
random-walk between blocks in :func:`imu_advance` (``b += K sqrt(duration) w``). Measuring never
changes the state. Default figures are typical BMI088 data-sheet values (reference.md section
3), unverified: accelerometer 1.7e-3 m/s^2/sqrt(Hz), gyro 2.4e-4 rad/s/sqrt(Hz), gyro bias
stability 2 deg/h (used as the spread of the turn-on gyro bias).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import ShapeError, as_float_array, check_finite

__all__ = ["ImuParams", "ImuState", "imu_advance", "imu_init", "imu_measure"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ImuParams:
    """IMU noise and bias model (defaults BMI088-like, unverified).

    Attributes
    ----------
    accel_noise_density
        Accelerometer white-noise density, m/s^2/sqrt(Hz).
    gyro_noise_density
        Gyro white-noise density, rad/s/sqrt(Hz).
    accel_bias_std
        Spread of the turn-on accelerometer bias drawn by :func:`imu_init`, m/s^2.
    gyro_bias_std
        Spread of the turn-on gyro bias, rad/s (default 2 deg/h).
    accel_bias_rw
        Accelerometer bias random-walk density, m/s^3/sqrt(Hz).
    gyro_bias_rw
        Gyro bias random-walk density, rad/s^2/sqrt(Hz).
    rate_hz
        Sample rate, Hz; must equal ``1 / dt`` of the samples fed to :func:`imu_measure`.
    """

    accel_noise_density: float = 1.7e-3
    gyro_noise_density: float = 2.4e-4
    accel_bias_std: float = 0.0
    gyro_bias_std: float = math.radians(2.0) / 3600.0
    accel_bias_rw: float = 0.0
    gyro_bias_rw: float = 0.0
    rate_hz: float = 500.0

    def __post_init__(self) -> None:
        for name in (
            "accel_noise_density", "gyro_noise_density", "accel_bias_std", "gyro_bias_std",
            "accel_bias_rw", "gyro_bias_rw",
        ):  # fmt: skip
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0.0):
            raise ValueError(f"rate_hz must be a finite number > 0, got {self.rate_hz!r}")


@dataclass(frozen=True)
class ImuState:
    """Current IMU biases, batch shape ``S``.

    Attributes
    ----------
    accel_bias
        ``S + (3,)`` accelerometer bias in B, m/s^2.
    gyro_bias
        ``S + (3,)`` gyro bias in B, rad/s.
    """

    accel_bias: FloatArray
    gyro_bias: FloatArray

    def __post_init__(self) -> None:
        ab = as_float_array("accel_bias", self.accel_bias)
        gb = as_float_array("gyro_bias", self.gyro_bias)
        check_finite("accel_bias", ab)
        check_finite("gyro_bias", gb)
        if ab.ndim < 1 or ab.shape[-1] != 3 or gb.shape != ab.shape:
            raise ShapeError(
                f"accel_bias and gyro_bias must share a shape S + (3,), found {ab.shape}, "
                f"{gb.shape}"
            )
        object.__setattr__(self, "accel_bias", ab)
        object.__setattr__(self, "gyro_bias", gb)


def imu_init(shape: tuple[int, ...], params: ImuParams, rng: np.random.Generator) -> ImuState:
    """Draw turn-on biases for IMUs of batch shape ``S`` (``shape``).

    Examples
    --------
    >>> st = imu_init((15,), ImuParams(), np.random.default_rng(0))
    >>> st.gyro_bias.shape
    (15, 3)
    """
    full = (*tuple(int(n) for n in shape), 3)
    return ImuState(
        params.accel_bias_std * rng.standard_normal(full),
        params.gyro_bias_std * rng.standard_normal(full),
    )


def imu_measure(
    f_B: ArrayLike,
    omega_B: ArrayLike,
    imu_state: ImuState,
    params: ImuParams,
    rng: np.random.Generator,
) -> tuple[FloatArray, FloatArray]:
    """Accelerometer and gyro readings for a block of true samples (state unchanged).

    Parameters
    ----------
    f_B, omega_B
        ``(n,) + S + (3,)`` (or ``S + (3,)`` for one sample) true specific force (m/s^2) and
        body rate (rad/s), e.g. a :class:`dynamics.rollout.RolloutRecord`'s fields.
    imu_state
        Biases, shape ``S + (3,)``; constant over the block.
    params
        IMU model.
    rng
        Source of the white noise.

    Returns
    -------
    accel_meas, gyro_meas
        Same shape as the inputs, m/s^2 and rad/s.

    Raises
    ------
    ShapeError
        If the trailing shape of the samples is not the state's ``S + (3,)``.
    ValueError
        If a sample is not finite.

    Examples
    --------
    >>> p = ImuParams(accel_noise_density=0.0, gyro_noise_density=0.0, gyro_bias_std=0.0)
    >>> st = imu_init((1,), p, np.random.default_rng(0))
    >>> a, g = imu_measure(np.array([[0, 0, 9.81]]), np.zeros((1, 3)), st, p,
    ...                    np.random.default_rng(1))
    >>> a.tolist()
    [[0.0, 0.0, 9.81]]
    """
    f = as_float_array("f_B", f_B)
    w = as_float_array("omega_B", omega_B)
    s = imu_state.accel_bias.shape
    if f.shape != w.shape or f.ndim not in (len(s), len(s) + 1) or f.shape[-len(s) :] != s:
        raise ShapeError(
            f"f_B and omega_B must have shape (n,) + {s} or {s}, found {f.shape}, {w.shape}"
        )
    check_finite("f_B", f)
    check_finite("omega_B", w)
    root_rate = math.sqrt(params.rate_hz)
    accel = (
        f
        + imu_state.accel_bias
        + params.accel_noise_density * root_rate * (rng.standard_normal(f.shape))
    )
    gyro = (
        w
        + imu_state.gyro_bias
        + params.gyro_noise_density * root_rate * (rng.standard_normal(w.shape))
    )
    return accel, gyro


def imu_advance(
    imu_state: ImuState, params: ImuParams, duration: float, rng: np.random.Generator
) -> ImuState:
    """Random-walk the biases over ``duration`` seconds (> 0); returns a new state.

    Examples
    --------
    >>> p = ImuParams(accel_bias_rw=1e-3)
    >>> st = imu_init((2,), p, np.random.default_rng(0))
    >>> imu_advance(st, p, 0.058, np.random.default_rng(1)).accel_bias.shape
    (2, 3)
    """
    duration = float(duration)
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration must be a finite number > 0 s, got {duration!r}")
    root = math.sqrt(duration)
    shape = imu_state.accel_bias.shape
    return ImuState(
        imu_state.accel_bias + params.accel_bias_rw * root * rng.standard_normal(shape),
        imu_state.gyro_bias + params.gyro_bias_rw * root * rng.standard_normal(shape),
    )
