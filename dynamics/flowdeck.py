"""Flow deck v2 model: PMW3901 optical flow and VL53L1x time-of-flight ranger (stateless).

The deck looks down along the body's -z axis at a flat floor (world z = 0). Per flow update
(period ``T = 1 / rate_hz``) it reports a pixel count per body axis and the ranger's
distance along the body axis, as the Crazyflie firmware's Kalman filter models them::

    d      = h / R22                                          distance to the floor, m
    n_x    = T Npix / thetapix (v_Bx / d - omega_By) + sigma_px w
    n_y    = T Npix / thetapix (v_By / d + omega_Bx) + sigma_px w
    d_meas = d + sigma_tof(d) w,   sigma_tof(d) = 0.0025 (1 + exp(2.92 (d - 2.5))) m

with ``h`` the true height, ``R22 = cos(roll) cos(pitch)`` (so ``v / d = v R22 / h``, the
firmware's form), ``Npix = 35`` pixels and ``thetapix = 0.71674`` rad (2 sin(21 deg), a 42 deg
aperture). Both readings are NaN (invalid) when ``d`` is outside the ranger's span
``[d_min, d_max]`` (the firmware saturates the height at 0.1 m; the VL53L1x reaches about 4 m)
or, with probability ``dropout``, over a floor without texture.

The onboard conversion (:func:`flow_velocity`) inverts the model with the gyro and the
measured distance::

    v_Bx = d_meas (n_x thetapix / (T Npix) + omega_By,gyro)
    v_By = d_meas (n_y thetapix / (T Npix) - omega_Bx,gyro)

and its noise per reading (:func:`flow_velocity_std`) is, to first order, independent terms
added in variance::

    d thetapix sigma_px / (T Npix)      pixel noise, grows linearly with the height
    d sigma_gyro                        gyro noise over one update (sigma_gyro = N_g / sqrt(T))
    |v| sigma_tof(d) / d                scale error of the distance

Sources: Npix, thetapix, the measurement equation and the 0.1 m saturation are the Crazyflie
firmware's (``kalmanCoreUpdateWithFlow``, ``mm_flow.c``); the ToF noise law is the firmware's
ranger noise model; the reach of about 4 m is the deck's VL53L1x (``shared`` reference facts,
section 3). The pixel noise is not a datasheet figure: the firmware's filter assumes 2.0
sensor counts per update with a resolution of 0.1 pixel per count (``FLOW_RESOLUTION``), i.e.
0.2 pixel, a deliberately conservative setting. The default ``pixel_sigma = 0.2`` takes that
setting as the sensor's true noise (an assumption; ``papers/gps_free_notes.md`` shows the
sensitivity to it, including the 2.0 pixel reading of older firmware).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import ShapeError, as_float_array, check_finite

__all__ = [
    "FlowDeckParams",
    "flow_pixels",
    "flow_velocity",
    "flow_velocity_std",
    "flowdeck_measure",
    "tof_sigma",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FlowDeckParams:
    """Flow deck v2 (PMW3901 flow sensor, VL53L1x ranger), firmware figures where known.

    Attributes
    ----------
    n_pix
        Pixels across the aperture, Npix (firmware: 35).
    theta_pix
        Aperture measure 2 sin(FOV / 2), rad (firmware: 0.71674 for 42 deg).
    rate_hz
        Flow (and ranger) update rate, Hz (firmware flow task: about 100 Hz). Must divide the
        IMU rate into a whole number of samples.
    pixel_sigma
        Std of the pixel count's noise per update, pixels (default 0.2: the firmware's filter
        setting, assumed to be the sensor's noise; see the module docstring).
    tof_sigma0, tof_gain, tof_knee
        The ranger's noise law ``sigma(d) = tof_sigma0 (1 + exp(tof_gain (d - tof_knee)))``:
        m, 1/m, m (firmware: 0.0025, 2.92, 2.5).
    d_min, d_max
        Span of distances to the floor where both readings are valid, m (0.1: the firmware's
        height saturation; 4.0: the VL53L1x's reach).
    dropout
        Probability in [0, 1) that a flow update is lost (low-texture floor); the ranger still
        reads.
    fusion_bias_factor
        Factor (dimensionless, > 0) on the random-walk density of the horizontal accelerometer
        bias that the fusion filter assumes (:func:`dynamics.flow_fusion.deck_fusion_noise`).
        Not a property of the deck: the filter's trust in its own bias model. 1 (default): the
        tilt leak of the gyro's white noise alone, as at hover; in flight the bias walks
        faster, and the flow-deck scenarios set 10 (``papers/gps_free_notes.md``, Section 7).
    """

    n_pix: float = 35.0
    theta_pix: float = 0.71674
    rate_hz: float = 100.0
    pixel_sigma: float = 0.2
    tof_sigma0: float = 0.0025
    tof_gain: float = 2.92
    tof_knee: float = 2.5
    d_min: float = 0.1
    d_max: float = 4.0
    dropout: float = 0.0
    fusion_bias_factor: float = 1.0

    def __post_init__(self) -> None:
        for name in ("n_pix", "theta_pix", "rate_hz", "d_max", "fusion_bias_factor"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("pixel_sigma", "tof_sigma0", "tof_gain", "d_min"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not math.isfinite(self.tof_knee):
            raise ValueError(f"tof_knee must be finite (m), got {self.tof_knee!r}")
        if not self.d_min < self.d_max:
            raise ValueError(f"d_min ({self.d_min} m) must be below d_max ({self.d_max} m)")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout!r}")

    @property
    def period(self) -> float:
        """Flow update period T, s."""
        return 1.0 / self.rate_hz

    @property
    def pixel_scale(self) -> float:
        """Pixels per unit angle moved in one update, ``T Npix / thetapix``, s/rad."""
        return self.period * self.n_pix / self.theta_pix


def tof_sigma(d: ArrayLike, params: FlowDeckParams) -> FloatArray:
    """The ranger's noise std at distance ``d`` (m), m.

    Examples
    --------
    >>> float(tof_sigma(2.5, FlowDeckParams()))
    0.005
    """
    d = as_float_array("d", d)
    return np.asarray(
        params.tof_sigma0 * (1.0 + np.exp(params.tof_gain * (d - params.tof_knee))),
        dtype=np.float64,
    )


def _check_vectors(v_B: ArrayLike, omega_B: ArrayLike, h: ArrayLike, r22: ArrayLike) -> tuple[
    FloatArray, FloatArray, FloatArray, FloatArray
]:
    v = as_float_array("v_B", v_B)
    w = as_float_array("omega_B", omega_B)
    hh = as_float_array("h", h)
    rr = as_float_array("r22", r22)
    if v.ndim < 1 or v.shape[-1] != 3 or w.shape != v.shape:
        raise ShapeError(f"v_B and omega_B must share a shape S + (3,), found {v.shape}, "
                         f"{w.shape}")  # fmt: skip
    if hh.shape != v.shape[:-1] or rr.shape != hh.shape:
        raise ShapeError(f"h and r22 must have shape {v.shape[:-1]}, found {hh.shape}, "
                         f"{rr.shape}")  # fmt: skip
    for name, arr in (("v_B", v), ("omega_B", w), ("h", hh), ("r22", rr)):
        check_finite(name, arr)
    if np.any(rr <= 0.0):
        raise ValueError("r22 must be > 0 (the deck must face the floor)")
    return v, w, hh, rr


def flow_pixels(
    v_B: ArrayLike, omega_B: ArrayLike, h: ArrayLike, r22: ArrayLike, params: FlowDeckParams
) -> FloatArray:
    """Noise-free pixel counts of one update (the firmware's measurement equation).

    Parameters
    ----------
    v_B, omega_B
        ``S + (3,)`` true body-frame velocity (m/s) and body rate (rad/s).
    h
        ``S`` true height above the floor, m.
    r22
        ``S`` ``cos(roll) cos(pitch)`` (> 0).
    params
        Deck model.

    Returns
    -------
    ndarray
        ``S + (2,)`` pixel counts ``(n_x, n_y)``, pixels; the distance clipped below at
        ``d_min`` as in the firmware.

    Examples
    --------
    >>> p = FlowDeckParams()
    >>> n = flow_pixels([[1.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]], [1.0], [1.0], p)
    >>> round(float(n[0, 0]), 4)  # 0.01 s * 35 / 0.71674 * (1 m/s / 1 m)
    0.4883
    """
    v, w, hh, rr = _check_vectors(v_B, omega_B, h, r22)
    d = np.maximum(hh / rr, params.d_min)
    k = params.pixel_scale
    return np.stack((k * (v[..., 0] / d - w[..., 1]), k * (v[..., 1] / d + w[..., 0])), axis=-1)


def flowdeck_measure(
    v_B: ArrayLike,
    omega_B: ArrayLike,
    h: ArrayLike,
    r22: ArrayLike,
    params: FlowDeckParams,
    rng: np.random.Generator,
) -> tuple[FloatArray, FloatArray]:
    """One update of the deck: pixel counts and ranger distance (stateless).

    Parameters
    ----------
    v_B, omega_B, h, r22
        As :func:`flow_pixels`; shapes ``S + (3,)``, ``S + (3,)``, ``S``, ``S``.
    params
        Deck model.
    rng
        Source of the noise. Every call draws ``S + (2,)`` pixel normals, ``S`` ranger normals
        and ``S`` uniforms (dropout), whatever the validity, so the stream does not depend on
        the flight.

    Returns
    -------
    pixels, distance
        ``S + (2,)`` pixel counts and ``S`` distances (m); NaN where the reading is invalid
        (distance outside ``[d_min, d_max]``; the pixels also on a dropout).

    Examples
    --------
    >>> p = FlowDeckParams(pixel_sigma=0.0, tof_sigma0=0.0)
    >>> px, d = flowdeck_measure([[0.5, 0, 0]], [[0, 0, 0]], [5.0], [1.0], p,
    ...                          np.random.default_rng(0))
    >>> bool(np.isnan(d[0])), bool(np.isnan(px[0, 0]))
    (True, True)
    """
    v, w, hh, rr = _check_vectors(v_B, omega_B, h, r22)
    shape = hh.shape
    w_px = rng.standard_normal((*shape, 2))
    w_d = rng.standard_normal(shape)
    u = rng.random(shape)
    d = hh / rr
    pixels = flow_pixels(v, w, hh, rr, params) + params.pixel_sigma * w_px
    dist = d + tof_sigma(d, params) * w_d
    valid = (d >= params.d_min) & (d <= params.d_max)
    pixels = np.where((valid & (u >= params.dropout))[..., None], pixels, np.nan)
    return pixels, np.where(valid, dist, np.nan)


def flow_velocity(
    pixels: ArrayLike, distance: ArrayLike, gyro_B: ArrayLike, params: FlowDeckParams
) -> FloatArray:
    """Body-frame horizontal velocity from one update (the onboard inversion).

    Parameters
    ----------
    pixels
        ``S + (2,)`` pixel counts (NaN when invalid).
    distance
        ``S`` measured distance to the floor, m (NaN when invalid); clipped below at ``d_min``.
    gyro_B
        ``S + (3,)`` gyro reading at the update, rad/s (rotation compensation).
    params
        Deck model.

    Returns
    -------
    ndarray
        ``S + (2,)`` body-frame ``(v_x, v_y)``, m/s; NaN where either reading is invalid.

    Examples
    --------
    >>> p = FlowDeckParams()
    >>> n = flow_pixels([[0.3, -0.2, 0.0]], [[0.1, 0.2, 0.0]], [1.5], [1.0], p)
    >>> v = flow_velocity(n, [1.5], [[0.1, 0.2, 0.0]], p)
    >>> np.round(v, 12).tolist()
    [[0.3, -0.2]]
    """
    n = as_float_array("pixels", pixels)
    d = as_float_array("distance", distance)
    g = as_float_array("gyro_B", gyro_B)
    if n.shape != (*d.shape, 2) or g.shape != (*d.shape, 3):
        raise ShapeError(f"pixels must have shape {(*d.shape, 2)} and gyro_B {(*d.shape, 3)}, "
                         f"found {n.shape}, {g.shape}")  # fmt: skip
    dd = np.maximum(d, params.d_min)
    k = params.pixel_scale
    return np.stack((dd * (n[..., 0] / k + g[..., 1]), dd * (n[..., 1] / k - g[..., 0])), axis=-1)


def flow_velocity_std(
    d: ArrayLike,
    params: FlowDeckParams,
    *,
    speed: ArrayLike = 0.0,
    gyro_noise_density: float = 0.0,
) -> FloatArray:
    """First-order std of one :func:`flow_velocity` reading per axis, m/s.

    ``sqrt((d thetapix sigma_px / (T Npix))^2 + (d N_g / sqrt(T))^2 + (speed sigma_tof(d) /
    d)^2)``: pixel noise, gyro noise of the rotation compensation (white noise of density
    ``N_g`` averaged over one update, an assumption: the firmware uses the latest gyro
    sample, which is noisier) and the distance's scale error.

    Parameters
    ----------
    d
        ``S`` distance to the floor, m (> 0).
    params
        Deck model.
    speed
        ``S`` (or scalar) speed along the axis, m/s.
    gyro_noise_density
        Gyro white-noise density, rad/s/sqrt(Hz).

    Examples
    --------
    >>> round(float(flow_velocity_std(1.0, FlowDeckParams())), 4)  # 0.2 px at 1 m
    0.4096
    """
    dd = as_float_array("d", d)
    if np.any(~(dd > 0.0)):
        raise ValueError("d must be > 0 m")
    s = as_float_array("speed", speed)
    pix = dd * params.pixel_sigma / params.pixel_scale
    gyr = dd * gyro_noise_density / math.sqrt(params.period)
    scale = np.abs(s) * tof_sigma(dd, params) / dd
    return np.asarray(np.sqrt(pix * pix + gyr * gyr + scale * scale), dtype=np.float64)
