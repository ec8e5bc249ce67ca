"""Range sensor and altimeter models; the IMU lives in :mod:`dynamics.imu` (re-exported here).

Every stochastic function takes a ``numpy.random.Generator``. Measuring never changes sensor
state: correlated noise and the update clock move only in the explicit ``*_advance`` step.

Range sensor, one reading per channel (other agents, targets, obstacles on the last axis K)::

    fresh = r (1 + scale_bias) + bias + e + outlier           (NaN outside [min, max] range)
    e     = sigma w                                      "white"
          = x,  x' = -x / tau + sigma sqrt(2 / tau) w'    "gauss-markov" (stationary std sigma)
          = 19.7 (y + sigma w / 50),                     "pink" (the authors' recipe)
            y[k] = 0.995 y[k-1] + 0.005 sigma w[k]
          = b_link + (c + s_c w  or, w.p. p_t,  m_t + s_t w)   "uwb" (fitted to real UWB)

``w`` are standard normal draws, outliers add an exponential with mean ``outlier_magnitude``
(positive, NLOS-like). With an update rate, a fresh reading is taken when the sensor is due and
held otherwise; the pink filter steps once per update. The pink recipe's stationary std is
``19.7 sigma sqrt(0.005 / 1.995 + 1 / 2500) = 1.062 sigma`` (0.106 m for sigma 0.1 m, the
reference's "about 0.11 m"), at any update rate; its correlation time is 200 updates
(11.8 s at 17 Hz).

In the authors' simulator the pink filter steps once per odometry callback, not once per
published reading (``distance_measurement_sim.cpp``, lines 301-306, inside the odometry
callback; publication is rate-limited at lines 389-397). ``pink_step_hz`` models that: the
filter then takes ``pink_step_hz * dt`` steps per advance of ``dt`` seconds, aggregated exactly
(``y <- a^n y + (1 - a) sigma sqrt((1 - a^2n) / (1 - a^2)) w``, one draw per entry), so its
correlation time is 200 callbacks (0.2 s at 1 kHz) and its stationary std is unchanged.

``"uwb"`` is the two-component mixture with a constant bias per link of
:mod:`dynamics.range_noise` (``mixture-link-bias``), fitted by maximum likelihood to the
robot-robot readings of a real flight (the MILUV segment shipped in ``dynamics/data/miluv``;
``python -m analysis realdata``): a narrow core (``uwb_core_mean``, ``uwb_core_std``) and, with
probability ``uwb_tail_prob`` per reading, a wide positive tail (``uwb_tail_mean``,
``uwb_tail_std``; non-line-of-sight readings), plus a bias per channel drawn once from
``N(0, uwb_link_bias_std^2)`` when the sensor state is made (held in ``corr``, never
advanced). Its defaults are the fit's. ``sigma`` is not used by it; :attr:`noise_scale` (the
core's std) stands for it where a single scale is needed (the shield's default bound, the
predictors' assumed noise). It is heavy-tailed in the sense that matters: its std
(:attr:`RangeSensorParams.noise_std`, 0.16 m) is 2.4 times the core's, and no
multiple of the core's std bounds it (the tail's std alone is 0.28 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dynamics.imu import ImuParams, ImuState, imu_advance, imu_init, imu_measure
from ephemeral.errors import ShapeError, as_float_array, check_finite

__all__ = [
    "PINK_COEFF",
    "PINK_GAIN",
    "AltimeterParams",
    "ImuParams",
    "ImuState",
    "RangeSensorParams",
    "RangeSensorState",
    "altimeter_measure",
    "altimeter_sigma",
    "imu_advance",
    "imu_init",
    "imu_measure",
    "init_range_state",
    "range_advance",
    "range_due",
    "range_init",
    "range_measure",
]

FloatArray = NDArray[np.float64]

PINK_COEFF = 0.995  #: IIR coefficient of the authors' "pink" range noise
PINK_GAIN = 19.7  #: gain of the authors' "pink" range noise
_PINK_WHITE_DIV = 50.0
_NOISE_MODELS = ("white", "gauss-markov", "pink", "uwb")
#: The ``"uwb"`` model's maximum-likelihood fit to the shipped flight's robot-robot readings
#: (fitted half: the even 2 s blocks; ``python -m analysis realdata``, ``realdata.json``
#: ``models``, name ``mixture-link-bias``, link ``robot_robot``), m and probability.
UWB_FIT: dict[str, float] = {
    "core_mean": -0.0222,
    "core_std": 0.0670,
    "tail_prob": 0.2134,
    "tail_mean": 0.1533,
    "tail_std": 0.2807,
    "link_bias_std": 0.0227,
}


def _nonneg(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def _prob(name: str, value: float) -> None:
    if not (0.0 <= value <= 1.0):
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")


@dataclass(frozen=True)
class RangeSensorParams:
    """Range sensor model (UWB-like).

    Attributes
    ----------
    sigma
        Noise scale, m (std of the white or Gauss-Markov noise; input std of the pink recipe).
    noise
        ``"white"``, ``"gauss-markov"`` or ``"pink"``.
    tau
        Correlation time of the Gauss-Markov noise, s (> 0).
    bias
        Constant bias, m.
    scale_bias
        Range-proportional bias, fraction of the range (> -1).
    outlier_prob
        Probability of an outlier per reading.
    outlier_magnitude
        Mean of the positive (exponential) outlier excess, m.
    dropout_prob
        Probability that a reading is missing (NaN).
    rate_hz
        Update rate, Hz; readings are held between updates. None: fresh at every call.
    min_range, max_range
        Readings for true ranges outside ``[min_range, max_range]`` are NaN, m.
    pink_step_hz
        ``"pink"`` only: rate at which the pink filter steps, Hz (> 0), independent of the
        update rate (the authors' odometry callback rate). None: one step per update.
    uwb_core_mean, uwb_core_std
        ``"uwb"`` only: mean and std of the mixture's core, m (std > 0).
    uwb_tail_prob
        ``"uwb"`` only: probability that a reading comes from the tail, in [0, 1].
    uwb_tail_mean, uwb_tail_std
        ``"uwb"`` only: mean and std of the tail, m (std > 0).
    uwb_link_bias_std
        ``"uwb"`` only: std of the constant bias of each channel, m (>= 0).
    """

    sigma: float = 0.1
    noise: str = "white"
    tau: float = 1.0
    bias: float = 0.0
    scale_bias: float = 0.0
    outlier_prob: float = 0.0
    outlier_magnitude: float = 0.0
    dropout_prob: float = 0.0
    rate_hz: float | None = None
    min_range: float = 0.0
    max_range: float = math.inf
    pink_step_hz: float | None = None
    uwb_core_mean: float = UWB_FIT["core_mean"]
    uwb_core_std: float = UWB_FIT["core_std"]
    uwb_tail_prob: float = UWB_FIT["tail_prob"]
    uwb_tail_mean: float = UWB_FIT["tail_mean"]
    uwb_tail_std: float = UWB_FIT["tail_std"]
    uwb_link_bias_std: float = UWB_FIT["link_bias_std"]

    def __post_init__(self) -> None:
        _nonneg("sigma", self.sigma)
        for name in ("uwb_core_mean", "uwb_tail_mean"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite (m), got {getattr(self, name)!r}")
        for name in ("uwb_core_std", "uwb_tail_std"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0 m, got {value!r}")
        _prob("uwb_tail_prob", self.uwb_tail_prob)
        _nonneg("uwb_link_bias_std", self.uwb_link_bias_std)
        if self.noise not in _NOISE_MODELS:
            raise ValueError(f"noise must be one of {_NOISE_MODELS}, got {self.noise!r}")
        if not (math.isfinite(self.tau) and self.tau > 0.0):
            raise ValueError(f"tau must be a finite number > 0 s, got {self.tau!r}")
        if not math.isfinite(self.bias):
            raise ValueError(f"bias must be finite, got {self.bias!r}")
        if not (math.isfinite(self.scale_bias) and self.scale_bias > -1.0):
            raise ValueError(f"scale_bias must be finite and > -1, got {self.scale_bias!r}")
        _prob("outlier_prob", self.outlier_prob)
        _nonneg("outlier_magnitude", self.outlier_magnitude)
        _prob("dropout_prob", self.dropout_prob)
        if self.rate_hz is not None and not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"rate_hz must be None or a finite number > 0, got {self.rate_hz!r}")
        if self.pink_step_hz is not None and not (
            math.isfinite(self.pink_step_hz) and self.pink_step_hz > 0
        ):
            raise ValueError(
                f"pink_step_hz must be None or a finite number > 0 Hz, got {self.pink_step_hz!r}"
            )
        _nonneg("min_range", self.min_range)
        if not self.max_range > self.min_range:
            raise ValueError(
                f"max_range must exceed min_range, got {self.max_range} <= {self.min_range}"
            )


    @property
    def noise_scale(self) -> float:
        """The noise's single scale, m: ``sigma``, or for ``"uwb"`` the core's std (what the
        shield's default bound and the predictors' assumed noise are made of)."""
        return self.uwb_core_std if self.noise == "uwb" else self.sigma

    @property
    def noise_std(self) -> float:
        """Stationary std of the noise term, m (outliers and constant biases excluded; for
        ``"uwb"`` the link bias included: ``sqrt(E var + var of the means + link var)``).

        Examples
        --------
        >>> round(RangeSensorParams(noise="uwb").noise_std, 3)
        0.161
        """
        if self.noise == "uwb":
            q = self.uwb_tail_prob
            mean = (1 - q) * self.uwb_core_mean + q * self.uwb_tail_mean
            second = (1 - q) * (self.uwb_core_std**2 + self.uwb_core_mean**2) + q * (
                self.uwb_tail_std**2 + self.uwb_tail_mean**2
            )
            return math.sqrt(second - mean**2 + self.uwb_link_bias_std**2)
        if self.noise == "pink":
            a = PINK_COEFF
            return PINK_GAIN * self.sigma * math.sqrt((1 - a) / (1 + a) + 1 / _PINK_WHITE_DIV**2)
        return self.sigma


@dataclass(frozen=True)
class RangeSensorState:
    """State of the range sensors of a batch of agents, leading shape ``S``, K channels.

    Attributes
    ----------
    corr
        ``S + (K,)`` correlated-noise filter state, m (Gauss-Markov value or pink IIR output).
    held
        ``S + (K,)`` last reading, held between updates, m (NaN before the first).
    time_to_next
        ``S`` time until the next update, s (<= 0: due now).
    """

    corr: FloatArray
    held: FloatArray
    time_to_next: FloatArray

    def __post_init__(self) -> None:
        corr = as_float_array("corr", self.corr)
        held = as_float_array("held", self.held)
        ttn = as_float_array("time_to_next", self.time_to_next)
        check_finite("corr", corr)
        check_finite("time_to_next", ttn)
        if corr.ndim < 1 or held.shape != corr.shape or corr.shape[:-1] != ttn.shape:
            raise ShapeError(
                f"corr and held must have shape S + (K,) and time_to_next S; found "
                f"{corr.shape}, {held.shape}, {ttn.shape}"
            )
        object.__setattr__(self, "corr", corr)
        object.__setattr__(self, "held", held)
        object.__setattr__(self, "time_to_next", ttn)


def _corr_stationary_std(params: RangeSensorParams) -> float:
    if params.noise == "uwb":  # the per-channel constant bias
        return params.uwb_link_bias_std
    if params.noise == "gauss-markov":
        return params.sigma
    if params.noise == "pink":
        a = PINK_COEFF
        return params.sigma * math.sqrt((1.0 - a) / (1.0 + a))
    return 0.0


def init_range_state(
    shape: tuple[int, ...], params: RangeSensorParams, rng: np.random.Generator
) -> RangeSensorState:
    """Sensors with stationary correlated noise, due for an update now.

    Parameters
    ----------
    shape
        ``S + (K,)``: batch shape and number of channels.

    Examples
    --------
    >>> st = init_range_state((5, 4), RangeSensorParams(), np.random.default_rng(0))
    >>> st.corr.shape, st.time_to_next.shape
    ((5, 4), (5,))
    """
    shape = tuple(int(n) for n in shape)
    if len(shape) < 1:
        raise ShapeError(f"shape must be S + (K,) with at least one axis, found {shape}")
    corr = _corr_stationary_std(params) * rng.standard_normal(shape)
    return RangeSensorState(corr, np.full(shape, np.nan), np.zeros(shape[:-1]))


range_init = init_range_state  #: alias of :func:`init_range_state`


def range_due(state: RangeSensorState) -> NDArray[np.bool_]:
    """``S`` boolean: which sensors take a fresh reading at this instant."""
    return np.asarray(state.time_to_next <= 1e-12)


def range_measure(
    true_ranges: ArrayLike,
    state: RangeSensorState,
    params: RangeSensorParams,
    rng: np.random.Generator,
) -> FloatArray:
    """Readings for the true ranges at this instant (does not change ``state``).

    Parameters
    ----------
    true_ranges
        ``S + (K,)`` true ranges, m; NaN is allowed (missing channel) and stays NaN.
    state
        Sensor state, same shape.
    params
        Sensor model.
    rng
        Source of the white, outlier and dropout draws (drawn for every entry, due or not,
        and skipped for a term whose parameter is zero).

    Returns
    -------
    ndarray
        ``S + (K,)`` readings, m; NaN for dropouts and for ranges out of the sensor's span;
        the held reading where the sensor is not due.

    Raises
    ------
    ShapeError
        If ``true_ranges`` does not match the state.
    ValueError
        If a true range is negative or infinite.

    Examples
    --------
    >>> p = RangeSensorParams(sigma=0.0, bias=0.1)
    >>> st = init_range_state((1, 2), p, np.random.default_rng(0))
    >>> range_measure([[1.0, 2.0]], st, p, np.random.default_rng(1)).tolist()
    [[1.1, 2.1]]
    """
    r = as_float_array("true_ranges", true_ranges)
    if r.shape != state.corr.shape:
        raise ShapeError(f"true_ranges must have shape {state.corr.shape}, found {r.shape}")
    if np.isinf(r).any() or (r < 0.0).any():
        raise ValueError("true_ranges must be finite and >= 0 (NaN allowed for missing)")
    # draws are skipped for terms whose parameter is zero (same seed, same result still holds)
    if params.noise == "gauss-markov":
        noise = state.corr.copy()
    elif params.noise == "uwb":
        w = rng.standard_normal(r.shape)
        tail = rng.random(r.shape) < params.uwb_tail_prob
        core = params.uwb_core_mean + params.uwb_core_std * w
        noise = state.corr + np.where(tail, params.uwb_tail_mean + params.uwb_tail_std * w, core)
    elif params.sigma == 0.0:
        noise = PINK_GAIN * state.corr if params.noise == "pink" else np.zeros(r.shape)
    elif params.noise == "white":
        noise = params.sigma * rng.standard_normal(r.shape)
    else:
        w = rng.standard_normal(r.shape)
        noise = PINK_GAIN * (state.corr + params.sigma * w / _PINK_WHITE_DIV)
    fresh = r * (1.0 + params.scale_bias) + params.bias + noise
    if params.outlier_prob > 0.0:
        outlier = (rng.random(r.shape) < params.outlier_prob) * rng.exponential(1.0, r.shape)
        fresh = fresh + params.outlier_magnitude * outlier
    with np.errstate(invalid="ignore"):
        outside = ~((r >= params.min_range) & (r <= params.max_range))
    if params.dropout_prob > 0.0:
        outside = outside | (rng.random(r.shape) < params.dropout_prob)
    fresh = np.where(outside, np.nan, fresh)
    if params.rate_hz is None:
        return fresh
    return np.where(range_due(state)[..., None], fresh, state.held)


def _pink_steps(corr: FloatArray, sigma: float, n_steps: float, w: FloatArray) -> FloatArray:
    """The pink IIR stepped ``n_steps`` (> 0, may be fractional) times at once.

    ``n`` steps of ``y <- a y + (1 - a) sigma w`` give ``a^n y`` plus a Gaussian innovation of
    variance ``(1 - a)^2 sigma^2 (1 - a^2n) / (1 - a^2)``; ``w`` is one standard-normal draw per
    entry, so the draw count does not depend on ``n``.
    """
    a = PINK_COEFF
    phi = a**n_steps
    gain = (1.0 - a) * sigma * math.sqrt((1.0 - phi * phi) / (1.0 - a * a))
    return np.asarray(phi * corr + gain * w, dtype=np.float64)


def range_advance(
    state: RangeSensorState,
    params: RangeSensorParams,
    dt: float,
    rng: np.random.Generator,
    *,
    reading: ArrayLike | None = None,
) -> RangeSensorState:
    """Advance the sensor clock and its correlated noise by ``dt``.

    Parameters
    ----------
    state
        State at the instant of the last :func:`range_measure`.
    params
        Sensor model.
    dt
        Time step, s (> 0).
    rng
        Source of the correlated-noise innovations.
    reading
        ``S + (K,)`` the reading :func:`range_measure` returned at this instant; where the
        sensor was due it becomes the held reading. None keeps the held readings.

    Returns
    -------
    RangeSensorState
        The new state (the input is not modified).

    Examples
    --------
    >>> p = RangeSensorParams(rate_hz=10.0)
    >>> st = init_range_state((1, 1), p, np.random.default_rng(0))
    >>> st = range_advance(st, p, 0.05, np.random.default_rng(1), reading=[[1.0]])
    >>> float(st.time_to_next[0]), st.held.tolist()
    (0.05, [[1.0]])
    """
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a finite number > 0 s, got {dt!r}")
    held = state.held
    if reading is not None:
        rd = as_float_array("reading", reading)
        if rd.shape != state.held.shape:
            raise ShapeError(f"reading must have shape {state.held.shape}, found {rd.shape}")
    if params.rate_hz is None:  # every sensor is due at every instant
        due = np.ones(state.time_to_next.shape, dtype=bool)
        if reading is not None:
            held = rd.copy()
    else:
        due = range_due(state)
        if reading is not None:
            held = np.where(due[..., None], rd, state.held)
    # white noise needs no state and the uwb link bias never moves: nothing to draw (the
    # stream of draws depends only on params)
    if params.noise in ("white", "uwb"):
        w = np.zeros(0)  # unused: white noise has no state to advance
    else:
        w = rng.standard_normal(state.corr.shape)
    if params.noise == "gauss-markov":
        phi = math.exp(-dt / params.tau)
        corr = phi * state.corr + params.sigma * math.sqrt(1.0 - phi * phi) * w
    elif params.noise == "pink" and params.pink_step_hz is not None:
        corr = _pink_steps(state.corr, params.sigma, params.pink_step_hz * dt, w)
    elif params.noise == "pink":
        stepped = PINK_COEFF * state.corr + (1.0 - PINK_COEFF) * params.sigma * w
        corr = np.where(due[..., None], stepped, state.corr)
    else:  # white (no state) or uwb (a constant bias per channel)
        corr = state.corr.copy()
    if params.rate_hz is None:
        ttn = np.zeros_like(state.time_to_next)
    else:
        ttn = np.where(due, state.time_to_next + 1.0 / params.rate_hz, state.time_to_next) - dt
    return _trusted_range_state(corr, held, ttn)


def _trusted_range_state(corr: FloatArray, held: FloatArray, ttn: FloatArray) -> RangeSensorState:
    """A :class:`RangeSensorState` from arrays :func:`range_advance` built from a valid state
    (float arrays of matching shapes, finite ``corr`` and ``time_to_next``), without the
    per-call validation of ``__post_init__``: the loop advances the sensors every tick."""
    state = object.__new__(RangeSensorState)
    object.__setattr__(state, "corr", np.asarray(corr, dtype=np.float64))
    object.__setattr__(state, "held", np.asarray(held, dtype=np.float64))
    object.__setattr__(state, "time_to_next", np.asarray(ttn, dtype=np.float64))
    return state


@dataclass(frozen=True)
class AltimeterParams:
    """Height sensor for AERIAL-G and MARITIME (stateless).

    Attributes
    ----------
    model
        ``"gaussian"`` (constant ``sigma``) or ``"tof"``: the flow deck's time-of-flight model
        ``sigma(z) = 0.0025 (1 + exp(2.92 (z - 2.5)))`` m from the Crazyflie firmware.
    sigma
        Noise std of the Gaussian model, m.
    bias
        Constant bias, m.
    max_range
        Heights above this read NaN, m.
    """

    model: str = "gaussian"
    sigma: float = 0.01
    bias: float = 0.0
    max_range: float = math.inf

    def __post_init__(self) -> None:
        if self.model not in ("gaussian", "tof"):
            raise ValueError(f"model must be 'gaussian' or 'tof', got {self.model!r}")
        _nonneg("sigma", self.sigma)
        if not math.isfinite(self.bias):
            raise ValueError(f"bias must be finite, got {self.bias!r}")
        if not self.max_range > 0.0:
            raise ValueError(f"max_range must be > 0 m, got {self.max_range!r}")


def altimeter_sigma(z: ArrayLike, params: AltimeterParams) -> FloatArray:
    """Noise std at height ``z`` (m) for the chosen model, m.

    Examples
    --------
    >>> float(altimeter_sigma(2.5, AltimeterParams(model="tof")))
    0.005
    """
    z = as_float_array("z", z)
    if params.model == "gaussian":
        return np.full(z.shape, params.sigma)
    return 0.0025 * (1.0 + np.exp(2.92 * (z - 2.5)))


def altimeter_measure(
    z_true: ArrayLike, params: AltimeterParams, rng: np.random.Generator
) -> FloatArray:
    """Height readings.

    Parameters
    ----------
    z_true
        ``S`` true heights above ground, m (finite).
    params
        Altimeter model.
    rng
        Source of the noise.

    Returns
    -------
    ndarray
        ``S`` readings, m; NaN above ``max_range``.

    Examples
    --------
    >>> altimeter_measure([1.0], AltimeterParams(sigma=0.0), np.random.default_rng(0)).tolist()
    [1.0]
    """
    z = as_float_array("z_true", z_true)
    check_finite("z_true", z)
    out = z + params.bias + altimeter_sigma(z, params) * rng.standard_normal(z.shape)
    return np.where(z > params.max_range, np.nan, out)
