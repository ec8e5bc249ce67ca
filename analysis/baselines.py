"""Baseline predictors of range changes, compared with the seed's M/P estimator.

Every predictor answers the same question as :func:`ephemeral.estimator.predict`: for
candidate displacements ``U`` (C, 3) of each agent (odometry frame, metres), what change of
each of the K ranges (metres) follows? The answer has shape (B, C, K) and is NaN where the
predictor does not know yet.

Two families are provided.

Recursive least squares (:class:`RLSPredictor`)
    The natural generalisation of the seed's M/P idea (Sec. 2.1, Eqs. 4-11): every window of
    own motion (displacement ``u``, longer than ``s_thr``) with its range change ``dd`` is a
    regression sample ``dd = u @ W`` for a per-agent 3 x K gradient matrix ``W`` (metres of
    range per metre moved). Instead of keeping exactly three rows, all recent windows are
    used, weighted by an exponential forgetting factor (default 0.8 per window, so an
    effective memory of (1 + 0.8) / (1 - 0.8) = 9 windows for the noise and about 5 windows
    for the bias).

Range-only relative localisation (:class:`RangeEKF`, :class:`FilterpyRangeBank`)
    One filter per (agent, channel) whose state is the relative position of the neighbour,
    ``x = p_neighbour - p_self`` (odometry frame of the agent, metres). Static-neighbour model
    with process noise: own displacement ``du`` moves the state by ``-du``; a range reading is
    ``|x| + noise``. The predicted change for a candidate ``q`` is ``|x - q| - |x|`` (the agent
    moves by ``q``, so the relative position becomes ``x - q``).

The filterpy versions (``filterpy.kalman.ExtendedKalmanFilter`` and
``UnscentedKalmanFilter``) are object-per-filter: :class:`FilterpyRangeBank` loops over the
B x K filters in Python. That is acceptable for a baseline used in small open-loop and
consistency experiments, and it is kept out of any simulation hot path; the vectorised
:class:`RangeEKF` implements the same equations (Joseph-form update, as filterpy) batched
over all filters and is tested to agree with filterpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import as_float_array, check_finite, check_shape

__all__ = [
    "FilterpyRangeBank",
    "RLSParams",
    "RLSPredictor",
    "RLSState",
    "RangeEKF",
    "RangeFilterParams",
    "candidates_per_agent",
    "ekf_predict",
    "ekf_update",
    "range_only_predict",
    "rls_init",
    "rls_is_ready",
    "rls_observe",
    "rls_predict",
    "rls_update",
    "trilaterate",
]

FloatArray = NDArray[np.float64]


def candidates_per_agent(U: ArrayLike, n_agents: int) -> FloatArray:
    """Broadcast candidates to one set per agent.

    Parameters
    ----------
    U : array_like, shape (C, 3) or (B, C, 3)
        Candidate displacements (odometry frame, m), shared or per agent.
    n_agents : int
        B.

    Returns
    -------
    ndarray, shape (B, C, 3)

    Raises
    ------
    ShapeError
        If ``U`` has neither shape.

    Examples
    --------
    >>> candidates_per_agent(np.zeros((5, 3)), 2).shape
    (2, 5, 3)
    """
    U = as_float_array("U", U)
    if U.ndim == 2:
        check_shape("U", U, (None, 3))
        return np.broadcast_to(U, (n_agents, *U.shape))
    check_shape("U", U, (n_agents, None, 3))
    return U


# --------------------------------------------------------------------------------------
# Recursive least squares with exponential forgetting
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RLSParams:
    """Parameters of the RLS gradient estimator.

    Attributes
    ----------
    s_thr : float
        Movement threshold that closes a window, m (as the seed's Sec. 2.1 step 3). > 0.
    t_thr : float
        Window timeout, s (step 3b). > 0.
    forgetting : float
        Exponential forgetting factor per window, dimensionless, in (0, 1]. Default 0.8.
    prior_var : float
        Initial variance of each gradient entry, (m/m)^2. > 0. Large means uninformative.
    min_windows : float
        A channel is ready when the smallest eigenvalue of its information matrix (the
        forgetting-weighted sum of ``u u^T`` over windows, m^2) exceeds
        ``min_windows * s_thr^2``, i.e. about that many full windows along every direction. > 0.
    """

    s_thr: float = 0.35
    t_thr: float = 0.5
    forgetting: float = 0.8
    prior_var: float = 1.0e4
    min_windows: float = 0.5

    def __post_init__(self) -> None:
        if not (np.isfinite(self.s_thr) and self.s_thr > 0):
            raise ValueError(f"s_thr must be a finite positive length in m, got {self.s_thr}")
        if not (np.isfinite(self.t_thr) and self.t_thr > 0):
            raise ValueError(f"t_thr must be a finite positive time in s, got {self.t_thr}")
        if not (0.0 < self.forgetting <= 1.0):
            raise ValueError(f"forgetting must be in (0, 1], got {self.forgetting}")
        if not (np.isfinite(self.prior_var) and self.prior_var > 0):
            raise ValueError(f"prior_var must be finite and > 0, got {self.prior_var}")
        if not (np.isfinite(self.min_windows) and self.min_windows > 0):
            raise ValueError(f"min_windows must be finite and > 0, got {self.min_windows}")


@dataclass(frozen=True)
class RLSState:
    """State of B RLS estimators with K channels (all arrays batched over agents).

    Attributes
    ----------
    W : ndarray, shape (B, 3, K)
        Gradient estimate: range change per metre moved along each odometry axis.
    cov : ndarray, shape (B, K, 3, 3)
        Covariance factor of ``W[:, :, k]`` (the RLS "P" matrix, in units of prior_var).
    info : ndarray, shape (B, K, 3, 3)
        Forgetting-weighted information ``sum lambda^age u u^T``, m^2 (readiness test).
    t0 : ndarray, shape (B,)
        Snapshot time, s; NaN = no snapshot.
    d0 : ndarray, shape (B, K)
        Snapshot ranges, m.
    u : ndarray, shape (B, 3)
        Displacement since the snapshot, m (odometry frame).
    """

    W: FloatArray
    cov: FloatArray
    info: FloatArray
    t0: FloatArray
    d0: FloatArray
    u: FloatArray

    @property
    def n_agents(self) -> int:
        """B."""
        return int(self.W.shape[0])

    @property
    def n_channels(self) -> int:
        """K."""
        return int(self.W.shape[2])


def rls_init(n_agents: int, n_channels: int, params: RLSParams) -> RLSState:
    """Empty RLS state: zero gradient, prior covariance, no snapshot.

    Examples
    --------
    >>> s = rls_init(2, 3, RLSParams())
    >>> s.W.shape, s.cov.shape
    ((2, 3, 3), (2, 3, 3, 3))
    """
    if n_agents < 1 or n_channels < 1:
        raise ValueError(f"n_agents and n_channels must be >= 1, got {n_agents}, {n_channels}")
    B, K = n_agents, n_channels
    eye = np.broadcast_to(np.eye(3), (B, K, 3, 3))
    return RLSState(
        W=np.zeros((B, 3, K)),
        cov=params.prior_var * eye.copy(),
        info=np.zeros((B, K, 3, 3)),
        t0=np.full(B, np.nan),
        d0=np.full((B, K), np.nan),
        u=np.zeros((B, 3)),
    )


def rls_update(
    W: FloatArray,
    cov: FloatArray,
    info: FloatArray,
    u: FloatArray,
    dd: FloatArray,
    forgetting: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """One exponentially weighted RLS step per (agent, channel); pure.

    Minimises ``sum_n lambda^(N-n) (dd_n - u_n . w)^2`` recursively:
    ``g = C u / (lambda + u^T C u)``, ``w += g (dd - u . w)``, ``C = (C - g u^T C) / lambda``.

    Parameters
    ----------
    W : ndarray, shape (B, 3, K)
    cov, info : ndarray, shape (B, K, 3, 3)
    u : ndarray, shape (B, 3)
        Window displacement, m (odometry frame).
    dd : ndarray, shape (B, K)
        Range change over the window, m. NaN entries (and whole rows) are not updated.
    forgetting : float
        lambda in (0, 1].

    Returns
    -------
    (W, cov, info) : new arrays of the same shapes.

    Examples
    --------
    >>> s = rls_init(1, 1, RLSParams())
    >>> u, dd = np.array([[0.4, 0.0, 0.0]]), np.array([[0.2]])
    >>> W, cov, info = rls_update(s.W, s.cov, s.info, u, dd, 0.8)
    >>> round(float(W[0, 0, 0]), 3)
    0.5
    """
    ok = np.isfinite(dd) & np.all(np.isfinite(u), axis=1)[:, None]  # (B, K)
    Cu = np.einsum("bkij,bj->bki", cov, u)  # (B, K, 3)
    denom = forgetting + np.einsum("bi,bki->bk", u, Cu)
    g = Cu / denom[..., None]
    pred = np.einsum("bi,bik->bk", u, W)
    innov = np.where(ok, np.nan_to_num(dd) - pred, 0.0)
    W_new = W + np.where(ok[:, None, :], np.swapaxes(g, 1, 2) * innov[:, None, :], 0.0)
    cov_new = (cov - np.einsum("bki,bkj->bkij", g, Cu)) / forgetting
    cov_new = 0.5 * (cov_new + np.swapaxes(cov_new, -1, -2))
    info_new = forgetting * info + np.einsum("bi,bj->bij", u, u)[:, None]
    mask4 = ok[..., None, None]
    return W_new, np.where(mask4, cov_new, cov), np.where(mask4, info_new, info)


def rls_observe(
    state: RLSState, params: RLSParams, t: float | ArrayLike, ranges: ArrayLike, du: ArrayLike
) -> tuple[RLSState, NDArray[np.bool_]]:
    """Feed one reading; windows are closed exactly as in the seed's Sec. 2.1 steps 1-3.

    Parameters
    ----------
    state : RLSState
    params : RLSParams
    t : float or array_like, shape (B,)
        Time, s.
    ranges : array_like, shape (B, K)
        Ranges, m; NaN = not measured.
    du : array_like, shape (B, 3)
        Own displacement since the previous call, m (odometry frame).

    Returns
    -------
    (state, written) : the new state and, shape (B,), whether a window closed.

    Raises
    ------
    ShapeError
        On wrong shapes. ``ValueError`` for non-finite ``t`` or ``du``.

    Examples
    --------
    >>> p = RLSParams(s_thr=0.3)
    >>> s = rls_init(1, 1, p)
    >>> s, w = rls_observe(s, p, 0.0, [[2.0]], np.zeros((1, 3)))
    >>> s, w = rls_observe(s, p, 0.1, [[1.6]], [[0.4, 0.0, 0.0]])
    >>> bool(w[0])
    True
    """
    B, K = state.n_agents, state.n_channels
    ranges = as_float_array("ranges", ranges)
    du = as_float_array("du", du)
    t_arr = np.broadcast_to(as_float_array("t", t), (B,))
    check_shape("ranges", ranges, (B, K))
    check_shape("du", du, (B, 3))
    check_finite("du", du)
    check_finite("t", t_arr)
    has_snap = np.isfinite(state.t0)
    u = np.where(has_snap[:, None], state.u + du, 0.0)
    s = np.linalg.norm(u, axis=1)
    written = has_snap & (s > params.s_thr)
    timeout = has_snap & ~written & (t_arr - state.t0 > params.t_thr)
    dd = np.where(written[:, None], ranges - state.d0, np.nan)
    W, cov, info = rls_update(state.W, state.cov, state.info, u, dd, params.forgetting)
    resnap = ~has_snap | written | timeout
    new = replace(
        state,
        W=W,
        cov=cov,
        info=info,
        t0=np.where(resnap, t_arr, state.t0),
        d0=np.where(resnap[:, None], ranges, state.d0),
        u=np.where(resnap[:, None], 0.0, u),
    )
    return new, written


def rls_is_ready(state: RLSState, params: RLSParams) -> NDArray[np.bool_]:
    """(B, K) bool: the information matrix has all eigenvalues > ``min_windows s_thr^2``."""
    eig_min = np.linalg.eigvalsh(state.info)[..., 0]
    return eig_min > params.min_windows * params.s_thr**2


def rls_predict(state: RLSState, params: RLSParams, U: ArrayLike) -> FloatArray:
    """Predicted range changes ``U @ W`` (B, C, K), NaN for channels that are not ready.

    Examples
    --------
    >>> s = rls_init(1, 2, RLSParams())
    >>> rls_predict(s, RLSParams(), np.zeros((4, 3))).shape
    (1, 4, 2)
    """
    Ub = candidates_per_agent(U, state.n_agents)
    # (C, 3) @ (B, 3, K) broadcasts to (B, C, K) as one BLAS call per agent
    out = np.matmul(Ub, state.W)
    ready = rls_is_ready(state, params)
    return np.where(ready[:, None, :], out, np.nan)


class RLSPredictor:
    """Stateful wrapper around the RLS functions for B agents (holds an :class:`RLSState`).

    Examples
    --------
    >>> p = RLSPredictor(n_agents=1, n_channels=1)
    >>> _ = p.observe(0.0, [[2.0]], [[0.0, 0.0, 0.0]])
    >>> bool(p.ready.any())
    False
    """

    def __init__(self, n_agents: int, n_channels: int, params: RLSParams | None = None) -> None:
        self.params = params if params is not None else RLSParams()
        self.state = rls_init(n_agents, n_channels, self.params)

    def observe(self, t: float | ArrayLike, ranges: ArrayLike, du: ArrayLike) -> NDArray[np.bool_]:
        """Feed a reading (see :func:`rls_observe`); returns ``written`` (B,)."""
        self.state, written = rls_observe(self.state, self.params, t, ranges, du)
        return written

    @property
    def ready(self) -> NDArray[np.bool_]:
        """(B, K) bool readiness per channel."""
        return rls_is_ready(self.state, self.params)

    def predict(self, U: ArrayLike) -> FloatArray:
        """(B, C, K) predicted range changes for candidates ``U`` (C, 3) or (B, C, 3)."""
        return rls_predict(self.state, self.params, U)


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

