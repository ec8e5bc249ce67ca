"""Range-only relative localisation per (agent, channel): EKF, UKF, filterpy banks.

See :mod:`analysis.baselines` for the family and its conventions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter
from numpy.typing import ArrayLike

from ephemeral.errors import as_float_array, check_shape
from ephemeral.predictors.base import FloatArray
from ephemeral.predictors.common import candidates_per_agent

# --------------------------------------------------------------------------------------
# Range-only relative localisation
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RangeFilterParams:
    """Parameters of the range-only relative-localisation filters.

    Attributes
    ----------
    sigma_range : float
        Range noise standard deviation assumed by the filter, m. > 0.
    q_rate : float
        Process-noise spectral density of the relative position (random walk of a "static"
        neighbour), m^2/s. >= 0.
    sigma_du : float
        Standard deviation of the own-displacement error per filter step and axis, m. >= 0.
    """

    sigma_range: float = 0.1
    q_rate: float = 1.0e-3
    sigma_du: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.sigma_range) and self.sigma_range > 0):
            raise ValueError(
                f"sigma_range must be a finite positive std in m, got {self.sigma_range}"
            )
        if not (np.isfinite(self.q_rate) and self.q_rate >= 0):
            raise ValueError(f"q_rate must be finite and >= 0 (m^2/s), got {self.q_rate}")
        if not (np.isfinite(self.sigma_du) and self.sigma_du >= 0):
            raise ValueError(f"sigma_du must be finite and >= 0 (m), got {self.sigma_du}")

    def process_noise(self, dt: float) -> float:
        """Per-axis process-noise variance of one step of length ``dt`` s, m^2."""
        return self.q_rate * dt + self.sigma_du**2


def ekf_predict(
    x: FloatArray, P: FloatArray, du: FloatArray, q: float
) -> tuple[FloatArray, FloatArray]:
    """Prediction step of the static-neighbour model, batched; pure.

    ``x <- x - du``, ``P <- P + q I``.

    Parameters
    ----------
    x : ndarray, shape (..., K, 3)
        Relative positions neighbour minus self, m (odometry frame).
    P : ndarray, shape (..., K, 3, 3)
        Covariances, m^2.
    du : ndarray, shape (..., 3)
        Own displacement of each agent, m.
    q : float
        Per-axis process-noise variance for this step, m^2.

    Examples
    --------
    >>> x0, P0 = np.array([[[2.0, 0, 0]]]), np.eye(3)[None, None]
    >>> x, P = ekf_predict(x0, P0, np.array([[0.5, 0, 0]]), 0.1)
    >>> x[0, 0].tolist(), float(P[0, 0, 0, 0])
    ([1.5, 0.0, 0.0], 1.1)
    """
    return x - du[..., None, :], P + q * np.eye(3)


def ekf_update(
    x: FloatArray, P: FloatArray, z: FloatArray, r: float | FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """EKF range update ``z = |x| + v``, ``v ~ N(0, r)``, Joseph form; batched and pure.

    Parameters
    ----------
    x : ndarray, shape (..., 3)
    P : ndarray, shape (..., 3, 3)
    z : ndarray, shape (...)
        Ranges, m; NaN leaves that filter unchanged.
    r : float or ndarray broadcastable to ``z``
        Range noise variance, m^2.

    Returns
    -------
    (x, P, innovation, S) : updated state and covariance, and the innovation ``z - |x|``
    (NaN where skipped) with its variance ``S`` (m^2), for NIS.

    Examples
    --------
    >>> x, P, y, S = ekf_update(np.array([[2.0, 0, 0]]), np.eye(3)[None], np.array([2.5]), 1.0)
    >>> x[0].tolist(), float(S[0])
    ([2.25, 0.0, 0.0], 2.0)
    """
    rng_hat = np.linalg.norm(x, axis=-1)
    H = x / np.maximum(rng_hat, 1e-12)[..., None]  # (..., 3)
    PH = np.einsum("...ij,...j->...i", P, H)
    S = np.einsum("...i,...i->...", H, PH) + r
    Kg = PH / S[..., None]
    y = z - rng_hat
    ok = np.isfinite(z)
    x_new = x + Kg * np.where(ok, y, 0.0)[..., None]
    I_KH = np.eye(3) - np.einsum("...i,...j->...ij", Kg, H)
    KKt = np.einsum("...i,...j->...ij", Kg, Kg)
    P_new = I_KH @ P @ np.swapaxes(I_KH, -1, -2) + np.asarray(r)[..., None, None] * KKt
    P_new = np.where(ok[..., None, None], P_new, P)
    return x_new, P_new, np.where(ok, y, np.nan), S


def range_only_predict(x: ArrayLike, U: ArrayLike) -> FloatArray:
    """Range changes implied by relative positions: ``|x - q| - |x|``.

    Parameters
    ----------
    x : array_like, shape (B, K, 3)
        Relative positions neighbour minus self, m (odometry frame).
    U : array_like, shape (C, 3) or (B, C, 3)
        Candidate own displacements, m.

    Returns
    -------
    ndarray, shape (B, C, K)

    Examples
    --------
    >>> range_only_predict(np.array([[[2.0, 0, 0]]]), np.array([[1.0, 0, 0]]))[0, 0, 0]
    np.float64(-1.0)
    """
    x = as_float_array("x", x)
    check_shape("x", x, (None, None, 3))
    Ub = candidates_per_agent(U, x.shape[0])
    after = np.linalg.norm(x[:, None, :, :] - Ub[:, :, None, :], axis=-1)
    return np.asarray(after - np.linalg.norm(x, axis=-1)[:, None, :], dtype=np.float64)


def trilaterate(positions: ArrayLike, ranges: ArrayLike) -> FloatArray:
    """Linear least-squares position of static points from ranges at several own positions.

    Subtracting the first equation ``|y - p_0|^2 = r_0^2`` from ``|y - p_j|^2 = r_j^2`` gives
    ``2 (p_j - p_0) . y = |p_j|^2 - |p_0|^2 - r_j^2 + r_0^2``, linear in ``y``. Used to
    initialise the range-only filters without ground truth.

    Parameters
    ----------
    positions : array_like, shape (B, J, 3)
        Own odometry positions, m (J >= 4, not coplanar).
    ranges : array_like, shape (B, J, K)
        Ranges at those positions, m (finite).

    Returns
    -------
    ndarray, shape (B, K, 3)
        Points in the odometry frame, m (NaN where the geometry is degenerate).

    Examples
    --------
    >>> pos = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]])
    >>> y = np.array([[1.0, 2.0, 2.0]])
    >>> r = np.linalg.norm(pos - y, axis=-1)[..., None]
    >>> trilaterate(pos, r).round(9).tolist()
    [[[1.0, 2.0, 2.0]]]
    """
    p = as_float_array("positions", positions)
    r = as_float_array("ranges", ranges)
    check_shape("positions", p, (None, None, 3))
    check_shape("ranges", r, (p.shape[0], p.shape[1], None))
    A = 2.0 * (p[:, 1:] - p[:, :1])  # (B, J-1, 3)
    sq = np.sum(p**2, axis=-1)
    rhs = (sq[:, 1:] - sq[:, :1])[..., None] - r[:, 1:] ** 2 + r[:, :1] ** 2  # (B, J-1, K)
    AtA = np.swapaxes(A, 1, 2) @ A
    Atb = np.swapaxes(A, 1, 2) @ rhs  # (B, 3, K)
    cond = np.linalg.cond(AtA)
    good = np.isfinite(cond) & (cond < 1e8)
    AtA_safe = np.where(good[:, None, None], AtA, np.eye(3))
    y = np.swapaxes(np.linalg.solve(AtA_safe, Atb), 1, 2)
    return np.where(good[:, None, None], y, np.nan)


@dataclass
class RangeEKF:
    """Vectorised range-only EKF over B agents x K channels (same model as filterpy's).

    Attributes
    ----------
    x : ndarray, shape (B, K, 3)
        Relative positions neighbour minus self, m (odometry frame).
    P : ndarray, shape (B, K, 3, 3)
        Covariances, m^2.
    params : RangeFilterParams
    sigma_agent : ndarray, shape (B,), optional
        Per-agent range noise std (m) overriding ``params.sigma_range``.

    Examples
    --------
    >>> f = RangeEKF(np.array([[[2.0, 0.0, 0.0]]]), 0.01 * np.eye(3)[None, None])
    >>> f.step(np.zeros((1, 3)), np.array([[2.0]]), dt=0.02)
    >>> f.predict(np.array([[0.5, 0.0, 0.0]])).shape
    (1, 1, 1)
    """

    x: FloatArray
    P: FloatArray
    params: RangeFilterParams = field(default_factory=RangeFilterParams)
    sigma_agent: FloatArray | None = None

    def __post_init__(self) -> None:
        self.x = as_float_array("x", self.x).copy()
        check_shape("x", self.x, (None, None, 3))
        self.P = np.broadcast_to(as_float_array("P", self.P), (*self.x.shape, 3)).copy()
        if self.sigma_agent is None:
            self._r: FloatArray | float = self.params.sigma_range**2
        else:
            sig = as_float_array("sigma_agent", self.sigma_agent)
            check_shape("sigma_agent", sig, (self.x.shape[0],))
            if np.any(~np.isfinite(sig) | (sig <= 0)):
                raise ValueError("sigma_agent must be finite and > 0 (m)")
            self._r = (sig**2)[:, None]

    def step(self, du: ArrayLike, ranges: ArrayLike, dt: float) -> None:
        """Predict with own displacement ``du`` (B, 3), then update with ``ranges`` (B, K)."""
        du = as_float_array("du", du)
        ranges = as_float_array("ranges", ranges)
        check_shape("du", du, (self.x.shape[0], 3))
        check_shape("ranges", ranges, self.x.shape[:2])
        x, P = ekf_predict(self.x, self.P, du, self.params.process_noise(dt))
        self.x, self.P, _, _ = ekf_update(x, P, ranges, self._r)

    def predict(self, U: ArrayLike) -> FloatArray:
        """(B, C, K) predicted range changes for candidates ``U`` (:func:`range_only_predict`)."""
        return range_only_predict(self.x, U)


def _hx(x: FloatArray) -> FloatArray:
    return np.array([np.linalg.norm(x)])


def _hx_col(x: FloatArray) -> FloatArray:
    return np.array([[np.linalg.norm(x)]])


def _hjac(x: FloatArray) -> FloatArray:
    v = np.ravel(x)
    return (v / max(float(np.linalg.norm(v)), 1e-12)).reshape(1, 3)


def _fx(x: FloatArray, dt: float, du: FloatArray) -> FloatArray:
    return x - du


class FilterpyRangeBank:
    """B x K filterpy filters (EKF or UKF) for range-only relative localisation.

    A Python loop over the filters: a baseline for small experiments and tests only, never
    for the simulation hot path (use :class:`RangeEKF` there).

    Parameters
    ----------
    x0 : array_like, shape (B, K, 3)
        Initial relative positions neighbour minus self, m (odometry frame).
    P0 : array_like, shape (3, 3) or (B, K, 3, 3)
        Initial covariances, m^2.
    params : RangeFilterParams
    kind : {"ekf", "ukf"}
    dt : float
        Nominal step, s (UKF bookkeeping; the process noise uses the ``dt`` given to step).

    Examples
    --------
    >>> bank = FilterpyRangeBank(np.array([[[2.0, 0, 0]]]), 0.01 * np.eye(3), kind="ukf")
    >>> bank.step(np.zeros((1, 3)), np.array([[2.0]]), dt=0.02)
    >>> bank.x.shape
    (1, 1, 3)
    """

    def __init__(
        self,
        x0: ArrayLike,
        P0: ArrayLike,
        params: RangeFilterParams | None = None,
        kind: Literal["ekf", "ukf"] = "ekf",
        dt: float = 0.02,
    ) -> None:
        x0 = as_float_array("x0", x0)
        check_shape("x0", x0, (None, None, 3))
        P0 = np.broadcast_to(as_float_array("P0", P0), (*x0.shape, 3))
        if kind not in ("ekf", "ukf"):
            raise ValueError(f"kind must be 'ekf' or 'ukf', got {kind!r}")
        self.params = params if params is not None else RangeFilterParams()
        self.kind = kind
        self.shape = x0.shape[:2]
        r = self.params.sigma_range**2
        self.filters: list[ExtendedKalmanFilter | UnscentedKalmanFilter] = []
        for b, k in np.ndindex(*self.shape):
            if kind == "ekf":
                f: ExtendedKalmanFilter | UnscentedKalmanFilter = ExtendedKalmanFilter(3, 1)
                f.F = np.eye(3)
                f.B = -np.eye(3)
                f.x = x0[b, k].reshape(3, 1).copy()
            else:
                pts = MerweScaledSigmaPoints(3, alpha=0.5, beta=2.0, kappa=0.0)
                f = UnscentedKalmanFilter(3, 1, dt, hx=_hx, fx=_fx, points=pts)
                f.x = x0[b, k].copy()
            f.P = P0[b, k].copy()
            f.R = np.array([[r]])
            self.filters.append(f)

    def step(self, du: ArrayLike, ranges: ArrayLike, dt: float) -> None:
        """Predict with own displacement ``du`` (B, 3), then update with ``ranges`` (B, K)."""
        du = as_float_array("du", du)
        ranges = as_float_array("ranges", ranges)
        check_shape("du", du, (self.shape[0], 3))
        check_shape("ranges", ranges, self.shape)
        q = self.params.process_noise(dt) * np.eye(3)
        for (b, k), f in zip(np.ndindex(*self.shape), self.filters, strict=True):
            f.Q = q
            z = ranges[b, k]
            if isinstance(f, ExtendedKalmanFilter):
                f.predict(u=du[b].reshape(3, 1))
                if np.isfinite(z):
                    f.update(np.array([[z]]), _hjac, _hx_col)
            else:
                f.predict(dt=dt, du=du[b])
                if np.isfinite(z):
                    f.update(np.array([z]))

    @property
    def x(self) -> FloatArray:
        """(B, K, 3) current relative-position estimates, m."""
        return np.array([np.ravel(f.x) for f in self.filters]).reshape(*self.shape, 3)

    @property
    def P(self) -> FloatArray:
        """(B, K, 3, 3) current covariances, m^2."""
        return np.array([f.P for f in self.filters]).reshape(*self.shape, 3, 3)

    def predict(self, U: ArrayLike) -> FloatArray:
        """(B, C, K) predicted range changes for candidates ``U``."""
        return range_only_predict(self.x, U)

