"""Recursive least squares over all recent windows: the M/P idea with every window kept (``"rls"``).

The natural generalisation of the seed's M/P idea (Sec. 2.1, Eqs. 4-11): every window of own
motion (displacement ``u``, longer than ``s_thr``) with its range change ``dd`` is a
regression sample ``dd = u @ W`` for a per-agent 3 x K gradient matrix ``W`` (metres of range
per metre moved). Instead of keeping exactly three rows, all recent windows are used, weighted
by an exponential forgetting factor (default 0.8 per window, so an effective memory of
(1 + 0.8) / (1 - 0.8) = 9 windows for the noise and about 5 windows for the bias).

The pure functions (:func:`rls_init`, :func:`rls_observe`, :func:`rls_update`,
:func:`rls_predict`) hold the arithmetic; :class:`RLSPredictor` holds the state with a
readiness per channel, :class:`RLSBatchPredictor` the same behind the
:class:`~ephemeral.predictors.Predictor` protocol (an agent is ready when every channel is).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import as_float_array, check_finite, check_shape
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors.base import BoolArray, FloatArray
from ephemeral.predictors.common import candidates_per_agent, check_reading
from ephemeral.predictors.registry import REGISTRY, PredictorParams, PredictorSpec

__all__ = [
    "RLSBatchPredictor",
    "RLSParams",
    "RLSPredictor",
    "RLSState",
    "rls_init",
    "rls_is_ready",
    "rls_observe",
    "rls_predict",
    "rls_update",
]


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


class RLSBatchPredictor:
    """:class:`RLSPredictor` behind the :class:`~ephemeral.predictors.Predictor` protocol.

    Parameters
    ----------
    n_agents, n_channels : int
        B and K.
    params : RLSParams
        Window threshold ``s_thr`` (m), timeout ``t_thr`` (s), forgetting factor, readiness.

    Examples
    --------
    >>> p = RLSBatchPredictor(2, 3, RLSParams())
    >>> p.observe(0.0, np.full((2, 3), 2.0), np.zeros((2, 3)))
    >>> p.ready.tolist(), p.predict(np.zeros((4, 3))).shape
    ([False, False], (2, 4, 3))
    """

    def __init__(self, n_agents: int, n_channels: int, params: RLSParams) -> None:
        self._inner = RLSPredictor(n_agents, n_channels, params)

    @property
    def n_agents(self) -> int:
        """Batch size B."""
        return int(self._inner.state.n_agents)

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return int(self._inner.state.n_channels)

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> None:
        """Feed one reading (see :func:`rls_observe`)."""
        state = self._inner.state
        t_f, r, d = check_reading(state.n_agents, state.n_channels, t, ranges, du)
        self._inner.observe(t_f, r, d)

    @property
    def ready(self) -> BoolArray:
        """(B,) bool: every channel's information matrix is full rank (enough windows)."""
        return np.asarray(np.all(self._inner.ready, axis=1))

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) range changes ``q @ W``, m; NaN for channels that are not ready."""
        return self._inner.predict(candidates)


def _rls(
    n_agents: int, n_channels: int, *, estimator: EstimatorParams, sigma_range: float,
    params: PredictorParams,
) -> RLSBatchPredictor:  # fmt: skip
    """Ready at a quarter of a window of information along every direction: with forgetting
    0.8 per window the default half window makes readiness flicker on and off."""
    rls = RLSParams(
        s_thr=estimator.s_thr, t_thr=estimator.t_thr, min_windows=0.25,
        forgetting=params.rls_forgetting,
    )  # fmt: skip
    return RLSBatchPredictor(n_agents, n_channels, rls)


REGISTRY.register(PredictorSpec(
    "rls", _rls, "baseline", "recursive least squares over all recent windows",
    reads=("rls_forgetting",), tags=frozenset({"compared"}),
))  # fmt: skip
