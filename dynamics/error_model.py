"""Analytic error of the displacement obtained by double integration (seed Eq. 3).

Per horizontal axis, for a window of length ``T`` that starts with zero position error
(reference.md section 4)::

    white accelerometer noise, density N      std  N T^(3/2) / sqrt(3)
    constant accelerometer bias b             b T^2 / 2
    accelerometer bias random walk K          std  K T^(5/2) / sqrt(20)
    velocity error dv at the window start     dv T
    constant gyro bias e (tilt error e t)     g e T^3 / 6

Independent random terms add in variance. A constant bias shifts the mean: pass a *known*
bias to :func:`displacement_error_bias`. A bias that is constant within a run but unknown
(drawn per run, e.g. the turn-on bias) is a zero-mean random variable across runs: pass its
spread to :func:`displacement_error_std`. Do not pass the same bias to both.

The gyro term assumes hover (specific force ``g e_z``); a bias about body y moves the
estimate along +x, one about body x along -y; the vertical axis has no first-order gyro term.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import as_float_array

__all__ = ["displacement_error_bias", "displacement_error_std", "inertial_velocity_error_std"]

FloatArray = NDArray[np.float64]


def _nonneg(name: str, value: ArrayLike) -> FloatArray:
    arr = as_float_array(name, value)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise ValueError(f"{name} must be finite and >= 0")
    return arr


def displacement_error_std(
    T: ArrayLike,
    *,
    accel_noise_density: ArrayLike = 0.0,
    accel_bias: ArrayLike = 0.0,
    accel_bias_rw: ArrayLike = 0.0,
    velocity_error_std: ArrayLike = 0.0,
    gyro_bias: ArrayLike = 0.0,
    g: float = 9.81,
) -> FloatArray:
    """Per-axis std of the displacement error after integrating for ``T`` seconds.

    Parameters
    ----------
    T
        Window length, s (>= 0); broadcasts with the other arguments.
    accel_noise_density
        White-noise density of the accelerometer, m/s^2/sqrt(Hz).
    accel_bias
        Spread (std across runs) of an unknown constant accelerometer bias, m/s^2.
    accel_bias_rw
        Bias random-walk density, m/s^3/sqrt(Hz).
    velocity_error_std
        Std of the velocity error at the window start, m/s.
    gyro_bias
        Spread of an unknown constant gyro bias about the perpendicular horizontal axis, rad/s.
    g
        Gravity, m/s^2.

    Returns
    -------
    ndarray
        Std of the displacement error, m.

    Raises
    ------
    ValueError
        If any argument is negative or not finite.

    Examples
    --------
    >>> float(displacement_error_std(3.0, accel_noise_density=1.0)) == 3.0
    True
    """
    T = _nonneg("T", T)
    n = _nonneg("accel_noise_density", accel_noise_density)
    b = _nonneg("accel_bias", accel_bias)
    k = _nonneg("accel_bias_rw", accel_bias_rw)
    dv = _nonneg("velocity_error_std", velocity_error_std)
    e = _nonneg("gyro_bias", gyro_bias)
    g_arr = _nonneg("g", g)
    var = (
        n**2 * T**3 / 3.0
        + (b * T**2 / 2.0) ** 2
        + k**2 * T**5 / 20.0
        + (dv * T) ** 2
        + (g_arr * e * T**3 / 6.0) ** 2
    )
    return np.asarray(np.sqrt(var))


def displacement_error_bias(
    T: ArrayLike, *, accel_bias: ArrayLike = 0.0, gyro_bias: ArrayLike = 0.0, g: float = 9.81
) -> FloatArray:
    """Mean displacement error along x after ``T`` seconds from known constant biases.

    Parameters
    ----------
    T
        Window length, s (>= 0).
    accel_bias
        Accelerometer bias along the axis, m/s^2 (signed).
    gyro_bias
        Gyro bias about body y for the x axis, rad/s (signed; for the y axis pass minus the
        bias about body x).
    g
        Gravity, m/s^2.

    Returns
    -------
    ndarray
        ``accel_bias T^2 / 2 + g gyro_bias T^3 / 6``, m.

    Examples
    --------
    >>> float(displacement_error_bias(2.0, accel_bias=0.5))
    1.0
    """
    T = _nonneg("T", T)
    b = as_float_array("accel_bias", accel_bias)
    e = as_float_array("gyro_bias", gyro_bias)
    if not (np.all(np.isfinite(b)) and np.all(np.isfinite(e)) and np.isfinite(g)):
        raise ValueError("accel_bias, gyro_bias and g must be finite")
    return np.asarray(b * T**2 / 2.0 + g * e * T**3 / 6.0)


def inertial_velocity_error_std(
    t: ArrayLike,
    *,
    accel_noise_density: ArrayLike = 0.0,
    gyro_noise_density: ArrayLike = 0.0,
    g: float = 9.81,
) -> FloatArray:
    """Per-axis velocity-error std after ``t`` seconds of unaided inertial flight at hover.

    ``sqrt(N_a^2 t + (g N_g)^2 t^3 / 3)``: the accelerometer white noise integrates to a
    velocity random walk, the gyro white noise to a tilt random walk whose gravity leak
    integrates once more. This is the ``velocity_error_std`` a window starting after ``t``
    seconds of flight inherits (feed it to :func:`displacement_error_std`).

    Parameters
    ----------
    t
        Flight time since the last exact velocity, s (>= 0).
    accel_noise_density
        m/s^2/sqrt(Hz).
    gyro_noise_density
        rad/s/sqrt(Hz).
    g
        Gravity, m/s^2.

    Returns
    -------
    ndarray
        Velocity-error std per horizontal axis, m/s.

    Examples
    --------
    >>> round(float(inertial_velocity_error_std(60.0, gyro_noise_density=2.4e-4)), 2)
    0.63
    """
    t = _nonneg("t", t)
    na = _nonneg("accel_noise_density", accel_noise_density)
    ng = _nonneg("gyro_noise_density", gyro_noise_density)
    g_arr = _nonneg("g", g)
    return np.asarray(np.sqrt(na**2 * t + (g_arr * ng) ** 2 * t**3 / 3.0))
