"""IMU and flow-deck fusion: Kalman corrections of the strapdown dead reckoning.

Between flow updates the strapdown integration of :func:`dynamics.dead_reckoning.dead_reckon`
runs unchanged. At each update (every ``T = 1 / FlowDeckParams.rate_hz`` seconds on a clock
common to all agents) two small Kalman filters per agent correct it, with the noise of
each reading from the deck model (:func:`dynamics.flowdeck.flow_velocity_std`, at the measured
distance, so the weight of the flow falls as the drone climbs):

* horizontal, per body axis, state ``[velocity error, accelerometer bias]``, measured by the
  flow velocity ``v_B``::

      F = [[1, -T], [0, 1]],  Q = [[q_a T + q_b T^3/3, -q_b T^2/2], [-q_b T^2/2, q_b T]]

  ``q_a = N_a^2`` (accelerometer white noise) and ``q_b = (g N_g)^2 + K_a^2``: the gyro's
  white noise tilts the attitude estimate by a random walk, and gravity leaks into the
  horizontal acceleration as a random-walk bias of density ``g N_g`` (seed Eq. 3 is
  otherwise integrated as in dead reckoning); the estimated bias is the body-frame
  ``accel_bias`` of the dead reckoning, which absorbs that leak;
* vertical, state ``[height, vertical velocity, z accelerometer bias]``, measured by the
  ranger's height ``d_meas R22`` (``R22`` from the estimated attitude).

The displacement accumulator keeps integrating the corrected velocity (seed Eq. 3:
``u = int v dt``); position corrections do not enter it, so ranger noise never jumps the
displacement. Yaw is not observable from the deck: the odometry frame keeps its yaw drift.

:func:`horizontal_steady_state` is the filter's steady state at a fixed height (the
discrete algebraic Riccati equation) and :func:`window_error_std` the std of the
displacement error accumulated over a window of length ``T_w`` at that steady state: the
law the closed loop's rows depend on (``papers/gps_free_notes.md``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dynamics.dead_reckoning import DeadReckoningState, dead_reckon
from dynamics.flowdeck import FlowDeckParams, flow_velocity_std, tof_sigma
from dynamics.imu import ImuParams
from ephemeral.errors import ShapeError, as_float_array

__all__ = [
    "FlowFusionState",
    "FusionNoise",
    "deck_fusion_noise",
    "flow_schedule",
    "fuse_flow",
    "horizontal_steady_state",
    "init_flow_fusion",
    "samples_per_update",
    "window_error_std",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FusionNoise:
    """Noise the fusion filters assume (per axis), and their initial uncertainty.

    Attributes
    ----------
    accel_noise_density
        Accelerometer white noise N_a, m/s^2/sqrt(Hz).
    gyro_noise_density
        Gyro white noise N_g, rad/s/sqrt(Hz) (the flow's rotation compensation, and through
        ``g`` the tilt leak).
    bias_density
        Random-walk density of the horizontal acceleration bias, m/s^3/sqrt(Hz)
        (``sqrt((g N_g)^2 + K_a^2)`` from :meth:`from_imu`).
    vertical_bias_density
        Random-walk density of the vertical accelerometer bias, m/s^3/sqrt(Hz).
    p0_velocity
        Initial velocity std, m/s.
    p0_bias
        Initial accelerometer-bias std, m/s^2.
    """

    accel_noise_density: float
    gyro_noise_density: float
    bias_density: float
    vertical_bias_density: float
    p0_velocity: float = 0.01
    p0_bias: float = 0.01

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{f.name} must be a finite number >= 0, got {v!r}")

    @classmethod
    def from_imu(cls, imu: ImuParams, g: float = 9.81, *, vertical_floor: float = 1e-3) -> (
        FusionNoise
    ):
        """The noise of an IMU model: ``q_b = (g N_g)^2 + K_a^2``.

        ``vertical_floor`` (m/s^3/sqrt(Hz)) keeps the vertical bias state alive when the
        model has no bias random walk (a tuning choice, not a sensor figure).

        Examples
        --------
        >>> round(FusionNoise.from_imu(ImuParams()).bias_density, 6)  # 9.81 * 2.4e-4
        0.002354
        """
        b = math.hypot(g * imu.gyro_noise_density, imu.accel_bias_rw)
        return cls(
            accel_noise_density=imu.accel_noise_density,
            gyro_noise_density=imu.gyro_noise_density,
            bias_density=b,
            vertical_bias_density=math.hypot(imu.accel_bias_rw, vertical_floor),
        )


@dataclass(frozen=True)
class FlowFusionState:
    """Filter state of a batch of agents (leading shape ``S``) beside the dead reckoning.

    Attributes
    ----------
    P_h
        ``S + (2, 2)`` covariance of ``[velocity error (m/s), accel bias (m/s^2)]``, shared
        by the two body axes (they see the same noise).
    P_z
        ``S + (3, 3)`` covariance of ``[height (m), vertical velocity (m/s), z bias (m/s^2)]``.
    h_ref
        ``S`` height of frame O's origin above the floor, m; NaN until the first ranger
        reading.
    clock
        IMU samples integrated so far (common to all agents): the flow updates fall after
        every ``samples_per_update``-th sample.
    """

    P_h: FloatArray
    P_z: FloatArray
    h_ref: FloatArray
    clock: int = 0

    def __post_init__(self) -> None:
        ph = as_float_array("P_h", self.P_h)
        pz = as_float_array("P_z", self.P_z)
        hr = as_float_array("h_ref", self.h_ref)
        if ph.shape != (*hr.shape, 2, 2) or pz.shape != (*hr.shape, 3, 3):
            raise ShapeError(f"P_h and P_z must have shapes {(*hr.shape, 2, 2)} and "
                             f"{(*hr.shape, 3, 3)}, found {ph.shape}, {pz.shape}")  # fmt: skip
        if int(self.clock) < 0:
            raise ValueError(f"clock must be >= 0 samples, got {self.clock}")
        object.__setattr__(self, "P_h", ph)
        object.__setattr__(self, "P_z", pz)
        object.__setattr__(self, "h_ref", hr)
        object.__setattr__(self, "clock", int(self.clock))


def deck_fusion_noise(imu: ImuParams, deck: FlowDeckParams, g: float = 9.81) -> FusionNoise:
    """The filters' noise for an IMU and a deck: :meth:`FusionNoise.from_imu` with the
    horizontal bias density multiplied by ``deck.fusion_bias_factor``.

    Examples
    --------
    >>> base = FusionNoise.from_imu(ImuParams())
    >>> n = deck_fusion_noise(ImuParams(), FlowDeckParams(fusion_bias_factor=10.0))
    >>> bool(np.isclose(n.bias_density, 10.0 * base.bias_density))
    True
    """
    base = FusionNoise.from_imu(imu, g)
    if deck.fusion_bias_factor == 1.0:
        return base
    return dataclasses.replace(base, bias_density=base.bias_density * deck.fusion_bias_factor)


def init_flow_fusion(
    shape: tuple[int, ...], noise: FusionNoise, clock: int = 0
) -> FlowFusionState:
    """Filters of batch shape ``S`` at the start of the dead reckoning (velocity known).

    Examples
    --------
    >>> st = init_flow_fusion((3,), FusionNoise.from_imu(ImuParams()))
    >>> st.P_h.shape, bool(np.isnan(st.h_ref).all())
    ((3, 2, 2), True)
    """
    s = tuple(int(n) for n in shape)
    ph = np.zeros((*s, 2, 2))
    ph[..., 0, 0] = noise.p0_velocity**2
    ph[..., 1, 1] = noise.p0_bias**2
    pz = np.zeros((*s, 3, 3))
    pz[..., 1, 1] = noise.p0_velocity**2
    pz[..., 2, 2] = noise.p0_bias**2
    return FlowFusionState(ph, pz, np.full(s, np.nan), clock)


def samples_per_update(dt: float, deck: FlowDeckParams) -> int:
    """IMU samples per flow update, ``round(T / dt)`` (>= 1).

    Raises
    ------
    ValueError
        If the flow period is not a whole number of IMU samples (to 1e-6).
    """
    ratio = deck.period / float(dt)
    per = round(ratio)
    if per < 1 or abs(ratio - per) > 1e-6 * ratio:
        raise ValueError(
            f"the flow period {deck.period} s must be a whole number of IMU samples of {dt} s"
        )
    return int(per)


def flow_schedule(clock: int, n_samples: int, per: int) -> NDArray[np.intp]:
    """Indices (in a block of ``n_samples``) of the samples after which an update falls.

    Updates fall after global samples ``j`` with ``(j + 1) % per == 0``.

    Examples
    --------
    >>> flow_schedule(3, 12, 5).tolist()
    [1, 6, 11]
    """
    k = np.arange(int(n_samples))
    return np.flatnonzero((clock + k + 1) % int(per) == 0).astype(np.intp)


def _horizontal_model(T: float, noise: FusionNoise) -> tuple[FloatArray, FloatArray]:
    qa, qb = noise.accel_noise_density**2, noise.bias_density**2
    F = np.array([[1.0, -T], [0.0, 1.0]])
    Q = np.array([[qa * T + qb * T**3 / 3.0, -qb * T**2 / 2.0], [-qb * T**2 / 2.0, qb * T]])
    return F, Q


def _vertical_model(T: float, noise: FusionNoise) -> tuple[FloatArray, FloatArray]:
    qa, qb = noise.accel_noise_density**2, noise.vertical_bias_density**2
    F = np.array([[1.0, T, -(T**2) / 2.0], [0.0, 1.0, -T], [0.0, 0.0, 1.0]])
    Q = qa * np.array([[T**3 / 3.0, T**2 / 2.0, 0.0], [T**2 / 2.0, T, 0.0], [0.0, 0.0, 0.0]])
    Q = Q + qb * np.array(
        [[T**5 / 20.0, T**4 / 8.0, -(T**3) / 6.0], [T**4 / 8.0, T**3 / 3.0, -(T**2) / 2.0],
         [-(T**3) / 6.0, -(T**2) / 2.0, T]]
    )  # fmt: skip
    return F, Q


def _predict(P: FloatArray, F: FloatArray, Q: FloatArray) -> FloatArray:
    out: FloatArray = F @ P @ F.T + Q
    return out


def _scalar_update(P: FloatArray, r: FloatArray, valid: NDArray[np.bool_]) -> tuple[
    FloatArray, FloatArray
]:
    """Gain ``S + (n,)`` (zero where not valid) and posterior of a first-state measurement."""
    s = P[..., 0, 0] + np.where(valid, r, 1.0)
    K = np.where(valid[..., None], P[..., :, 0] / s[..., None], 0.0)
    P_new = P - K[..., :, None] * K[..., None, :] * s[..., None, None]
    P_new = 0.5 * (P_new + np.swapaxes(P_new, -1, -2))
    return K, P_new


def fuse_flow(
    dr: DeadReckoningState,
    fs: FlowFusionState,
    imu_meas: tuple[ArrayLike, ArrayLike],
    dt: float,
    flow_vel_B: ArrayLike,
    tof_distance: ArrayLike,
    deck: FlowDeckParams,
    noise: FusionNoise,
    *,
    g: float = 9.81,
    backend: str = "auto",
) -> tuple[DeadReckoningState, FlowFusionState]:
    """Integrate a block of IMU samples with the flow deck's updates inside it.

    Parameters
    ----------
    dr, fs
        Dead reckoning and filter states, leading shape ``S``.
    imu_meas : (accel_meas, gyro_meas)
        ``(n,) + S + (3,)`` IMU samples each: specific force (m/s^2) and rate (rad/s), body
        frame (as :func:`dynamics.dead_reckoning.dead_reckon`).
    dt
        IMU sample interval, s; the flow period must be a whole number of samples.
    flow_vel_B
        ``(m,) + S + (2,)`` body-frame velocity of each update in the block
        (:func:`dynamics.flowdeck.flow_velocity`), m/s, NaN where invalid; ``m`` is the
        length of :func:`flow_schedule` for this block.
    tof_distance
        ``(m,) + S`` ranger distances, m, NaN where invalid.
    deck, noise
        Deck model (for each reading's noise) and the filters' process noise.
    g
        Gravity, m/s^2.
    backend
        Backend of the strapdown integration.

    Returns
    -------
    dr, fs
        The corrected dead reckoning (``disp`` grown by the block) and the filter state with
        its clock advanced by ``n``.

    Raises
    ------
    ShapeError
        If the update arrays do not have one row per scheduled update.

    Examples
    --------
    >>> from dynamics.dead_reckoning import init_dead_reckoning
    >>> dr = init_dead_reckoning(np.zeros((1, 3)), np.zeros((1, 3)))
    >>> noise = FusionNoise.from_imu(ImuParams())
    >>> fs = init_flow_fusion((1,), noise)
    >>> acc, gyr = np.tile([0.0, 0.0, 9.81], (10, 1, 1)), np.zeros((10, 1, 3))
    >>> dr, fs = fuse_flow(dr, fs, (acc, gyr), 0.002, np.zeros((2, 1, 2)), np.ones((2, 1)),
    ...                    FlowDeckParams(), noise)
    >>> fs.clock, bool(np.allclose(fs.h_ref, 1.0))
    (10, True)
    """
    accel_meas, gyro_meas = imu_meas
    acc = as_float_array("accel_meas", accel_meas)
    gyr = as_float_array("gyro_meas", gyro_meas)
    n = acc.shape[0] if acc.ndim else 0
    per = samples_per_update(dt, deck)
    sched = flow_schedule(fs.clock, n, per)
    fv = as_float_array("flow_vel_B", flow_vel_B)
    td = as_float_array("tof_distance", tof_distance)
    m = len(sched)
    if fv.shape != (m, *dr.shape, 2) or td.shape != (m, *dr.shape):
        raise ShapeError(f"flow_vel_B and tof_distance must have shapes {(m, *dr.shape, 2)} "
                         f"and {(m, *dr.shape)} for the {m} updates of this block, found "
                         f"{fv.shape}, {td.shape}")  # fmt: skip
    T = deck.period
    Fh, Qh = _horizontal_model(T, noise)
    Fz, Qz = _vertical_model(T, noise)
    P_h, P_z, h_ref = fs.P_h, fs.P_z, fs.h_ref
    start = 0
    for j, k in enumerate(sched):
        if k + 1 > start:
            dr = dead_reckon(dr, acc[start : k + 1], gyr[start : k + 1], dt, g=g, backend=backend)
        start = int(k) + 1
        R, v, p, ba = dr.R_OB, dr.v_O.copy(), dr.p_O.copy(), dr.accel_bias.copy()
        # horizontal: flow velocity in B against the estimate's body components
        vb = np.einsum("...ri,...r->...i", R[..., :, :2], v)
        e = fv[j] - vb
        d = td[j]
        ok = np.isfinite(e[..., 0]) & np.isfinite(e[..., 1]) & np.isfinite(d)
        d_safe = np.where(np.isfinite(d), np.maximum(d, deck.d_min), 1.0)
        r = flow_velocity_std(
            d_safe, deck, speed=np.linalg.norm(vb, axis=-1),
            gyro_noise_density=noise.gyro_noise_density,
        ) ** 2  # fmt: skip
        P_h = _predict(P_h, Fh, Qh)
        K, P_h = _scalar_update(P_h, r, ok)
        e0 = np.where(ok[..., None], e, 0.0)
        v = v + K[..., 0, None] * np.einsum("...ri,...i->...r", R[..., :, :2], e0)
        ba[..., :2] = ba[..., :2] + K[..., 1, None] * e0
        # vertical: the ranger's height
        r22 = R[..., 2, 2]
        h_meas = d_safe * r22
        has_d = np.isfinite(d)
        first = has_d & np.isnan(h_ref)
        h_ref = np.where(first, h_meas - p[..., 2], h_ref)
        P_z = _predict(P_z, Fz, Qz)
        rz = (tof_sigma(d_safe, deck) * r22) ** 2
        P_z[..., 0, 0] = np.where(first, rz, P_z[..., 0, 0])
        upd = has_d & ~first
        Kz, P_z = _scalar_update(P_z, rz, upd)
        ez = np.where(upd, h_meas - (np.where(np.isnan(h_ref), 0.0, h_ref) + p[..., 2]), 0.0)
        p[..., 2] = p[..., 2] + Kz[..., 0] * ez
        v[..., 2] = v[..., 2] + Kz[..., 1] * ez
        ba[..., 2] = ba[..., 2] + Kz[..., 2] * ez
        dr = dataclasses.replace(dr, v_O=v, p_O=p, accel_bias=ba)
    if n > start:
        dr = dead_reckon(dr, acc[start:], gyr[start:], dt, g=g, backend=backend)
    return dr, FlowFusionState(P_h, P_z, h_ref, fs.clock + n)


def horizontal_steady_state(
    d: float, deck: FlowDeckParams, noise: FusionNoise, *, speed: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    """Steady state of the horizontal filter at a fixed distance ``d`` (m) to the floor.

    The prior covariance solves the discrete algebraic Riccati equation of the predict /
    update cycle (``scipy.linalg.solve_discrete_are``); the posterior and gain follow.

    Returns
    -------
    P_post, K
        ``(2, 2)`` covariance after an update and ``(2,)`` gain.

    Examples
    --------
    >>> P, K = horizontal_steady_state(1.0, FlowDeckParams(), FusionNoise.from_imu(ImuParams()))
    >>> bool(0.0 < K[0] < 1.0)
    True
    """
    from scipy.linalg import solve_discrete_are

    F, Q = _horizontal_model(deck.period, noise)
    r = float(flow_velocity_std(d, deck, speed=speed,
                                gyro_noise_density=noise.gyro_noise_density)) ** 2  # fmt: skip
    prior = solve_discrete_are(F.T, np.array([[1.0], [0.0]]), Q, np.array([[r]]))
    K = prior[:, 0] / (prior[0, 0] + r)
    post: FloatArray = prior - np.outer(K, K) * (prior[0, 0] + r)
    return 0.5 * (post + post.T), K


def window_error_std(
    d: float, deck: FlowDeckParams, noise: FusionNoise, window: float, *, speed: float = 0.0
) -> float:
    """Std of the displacement error accumulated over ``window`` seconds, per axis, m.

    At the filter's steady state for distance ``d``: the state ``[u, velocity error, bias
    error]`` starts at ``[0, stationary errors]`` and is propagated through ``window / T``
    update periods with the steady-state gain (``u`` integrates the velocity error, the
    update corrects velocity and bias only). The 0.5 s and 4 s windows of the estimator
    (``estimator.t_thr``) are the cases of interest.

    Examples
    --------
    >>> s1 = window_error_std(1.0, FlowDeckParams(), FusionNoise.from_imu(ImuParams()), 1.0)
    >>> s4 = window_error_std(1.0, FlowDeckParams(), FusionNoise.from_imu(ImuParams()), 4.0)
    >>> bool(s4 > s1 > 0.0)
    True
    """
    if not window > 0:
        raise ValueError(f"window must be > 0 s, got {window!r}")
    T = deck.period
    P_ss, K = horizontal_steady_state(d, deck, noise, speed=speed)
    r = float(flow_velocity_std(d, deck, speed=speed,
                                gyro_noise_density=noise.gyro_noise_density)) ** 2  # fmt: skip
    qa, qb = noise.accel_noise_density**2, noise.bias_density**2
    F = np.array([[1.0, T, -(T**2) / 2.0], [0.0, 1.0, -T], [0.0, 0.0, 1.0]])
    Q = qa * np.array([[T**3 / 3.0, T**2 / 2.0, 0.0], [T**2 / 2.0, T, 0.0], [0.0, 0.0, 0.0]])
    Q = Q + qb * np.array(
        [[T**5 / 20.0, T**4 / 8.0, -(T**3) / 6.0], [T**4 / 8.0, T**3 / 3.0, -(T**2) / 2.0],
         [-(T**3) / 6.0, -(T**2) / 2.0, T]]
    )  # fmt: skip
    A = np.eye(3)
    A[1:, 1] -= K  # x+ = x - K (v_err + noise): the update on the velocity and bias errors
    Kn = np.array([0.0, -K[0], -K[1]])
    P = np.zeros((3, 3))
    P[1:, 1:] = P_ss
    for _ in range(round(window / T)):
        P = F @ P @ F.T + Q
        P = A @ P @ A.T + r * np.outer(Kn, Kn)
    return float(math.sqrt(P[0, 0]))
