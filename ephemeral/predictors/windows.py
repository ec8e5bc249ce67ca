"""Window regressions: the M/P windows, every recent one kept (the ``wls`` family).

All of them see exactly the windows of the seed's data accumulation (Sec. 2.1, Eqs. 1-5,
:func:`ephemeral.estimator.observe`): a window opens with a snapshot, closes once
``|u| > s_thr`` (a *move window*: displacement ``u``, range change ``dd = P_k |u|``, duration
``T``) or times out after ``t_thr`` (a *hover window*: ``u`` below ``s_thr``, ``dd`` the plain
difference of the two readings). What differs from the seed's three rows
(:mod:`ephemeral.predictors.mp`) is what they do with the windows.

``wls``
    Weighted least squares over the last ``n_windows`` move windows,
    ``dd_w = u_w . g + noise``, each window weighted by ``forgetting^age / var(dd_w)``
    (the authors' low-pass idea made explicit). Its covariance is the sandwich form, exact
    for the stated weights under independent windows (:func:`window_fit`).
``wls-drift``
    As ``wls`` with a drift column: ``dd_w = u_w . g + T_w c``, where ``c`` (m/s) is the
    range rate due to the neighbour's own motion; hover windows enter here, they measure
    ``c`` directly. Identifiable when the durations are not a linear function of the
    displacements (:attr:`WindowRegressionPredictor.drift_identifiability`).
``wls-unit``, ``wls-drift-unit``
    The same with the unit-norm constraint on ``g``
    (:func:`~ephemeral.estimator.unitnorm.unit_norm_gradient`): for a static point the range
    gradient with respect to the agent's position is the unit line of sight.
``wls-unit-curved``, ``wls-drift-unit-curved``
    A unit gradient and the measured range place the neighbour (``x = -r g``), so the
    change of a candidate can be predicted on the sphere, ``|r g + q| - r``, instead of on
    the tangent plane ``q . g`` (:func:`~ephemeral.estimator.unitnorm.gradient_change`): this
    removes the candidates' own curvature, the error floor of every prediction linear in
    ``q``.
``wls-transported``
    ``wls-drift-unit-curved`` with every window's gradient referred to the current position
    through the Hessian of a static point's range, ``(I - g g^T) / r`` (:func:`window_fit`):
    old windows were written elsewhere, where the line of sight pointed another way.

The arithmetic is in pure functions (:func:`push_windows`, :func:`window_fit`); the class
only holds state. Each name is registered in :data:`ephemeral.predictors.REGISTRY` with the
default :class:`WindowRegressionParams` (16 windows, forgetting 0.9).

Consecutive windows share one reading (the snapshot of a window is the last reading of the
previous one); the window regressions treat windows as independent, which understates the
covariance of difference rows slightly (the correlation is -1/2 between neighbours in a
chain of differences). The NEES of the open-loop evaluation measures what that costs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import as_float_array
from ephemeral.estimator._kernels import checked_candidates
from ephemeral.estimator.observe import observe
from ephemeral.estimator.state import EstimatorParams, EstimatorState, init_state
from ephemeral.estimator.unitnorm import gradient_change, unit_norm_gradient
from ephemeral.predictors.base import BoolArray, FloatArray
from ephemeral.predictors.registry import (
    REGISTRY,
    PredictorFactory,
    PredictorParams,
    PredictorSpec,
)

__all__ = [
    "WindowBuffer",
    "WindowFit",
    "WindowRegressionParams",
    "WindowRegressionPredictor",
    "init_buffer",
    "push_windows",
    "window_fit",
    "windows_closed",
    "wls_predictor",
]


@dataclass(frozen=True)
class WindowRegressionParams:
    """Parameters of the window regressions (``wls`` family).

    Attributes
    ----------
    n_windows : int
        Windows kept per agent, >= 3 (>= 4 with ``drift``).
    forgetting : float
        Weight factor per window of age, in (0, 1]: the newest window has weight 1, the one
        before ``forgetting``, and so on (dimensionless).
    drift : bool
        Add the drift column ``T`` (window duration, s) to the regression.
    unit_norm : bool
        Constrain each channel's gradient to unit norm (:func:`unit_norm_gradient`).
    use_hover : bool or None
        Also keep hover windows (timed out, ``|u| <= s_thr``). None: exactly when ``drift``
        (without a drift column a hover window carries almost no information on g).
    min_info : float
        Readiness: the smallest eigenvalue of the forgetting-weighted ``sum u u^T`` (with the
        drift column profiled out) must exceed ``min_info * s_thr^2`` (m^2), i.e. about that
        many full windows along every direction; > 0.
    transport : bool
        Refer every window's gradient to the current position with the Hessian of a static
        point's range (see :func:`window_fit`); needs ``unit_norm``.
    min_drift_identifiability : float
        With ``drift``: readiness also needs the share of the weighted duration energy not
        explained by the displacements (see :attr:`WindowFit.drift_identifiability`) above
        this value, in [0, 1).
    """

    n_windows: int = 16
    forgetting: float = 0.9
    drift: bool = False
    unit_norm: bool = False
    use_hover: bool | None = None
    transport: bool = False
    min_info: float = 0.05
    min_drift_identifiability: float = 0.02

    def __post_init__(self) -> None:
        if int(self.n_windows) != self.n_windows or self.n_windows < 3 + int(self.drift):
            raise ValueError(
                f"n_windows must be an integer >= {3 + int(self.drift)}, got {self.n_windows!r}"
            )
        if not 0.0 < self.forgetting <= 1.0:
            raise ValueError(f"forgetting must lie in (0, 1], got {self.forgetting!r}")
        if self.transport and not self.unit_norm:
            raise ValueError("transport needs unit-norm gradients (unit_norm=True)")
        if not (np.isfinite(self.min_info) and self.min_info > 0.0):
            raise ValueError(f"min_info must be a finite number > 0, got {self.min_info!r}")
        if not 0.0 <= self.min_drift_identifiability < 1.0:
            raise ValueError(
                "min_drift_identifiability must lie in [0, 1), got "
                f"{self.min_drift_identifiability!r}"
            )

    @property
    def keeps_hover(self) -> bool:
        """Whether hover windows are kept."""
        return self.drift if self.use_hover is None else self.use_hover


@dataclass(frozen=True)
class WindowBuffer:
    """The last windows of B agents, oldest first (empty slots at the front).

    Attributes
    ----------
    u : ndarray, shape (B, n, 3)
        Window displacement, m (odometry frame); 0 in empty slots.
    dd : ndarray, shape (B, n, K)
        Range change over the window, m; NaN where unknown or empty.
    dur : ndarray, shape (B, n)
        Window duration, s; 0 in empty slots.
    var : ndarray, shape (B, n, K)
        Variance of ``dd`` per unit range variance (dimensionless): 2 for a difference,
        ``s^2 / S_xx`` for a least-squares slope; NaN where ``dd`` is NaN.
    n_filled : ndarray of int, shape (B,)
        Number of filled slots.
    start : ndarray, shape (B, n, 3)
        Own position at the window's first reading, m (odometry frame of the holder).
    """

    u: FloatArray
    dd: FloatArray
    dur: FloatArray
    var: FloatArray
    n_filled: NDArray[np.int64]
    start: FloatArray


def init_buffer(n_agents: int, n_channels: int, n_windows: int) -> WindowBuffer:
    """Empty buffers.

    Examples
    --------
    >>> init_buffer(2, 3, 8).dd.shape
    (2, 8, 3)
    """
    b, k, n = int(n_agents), int(n_channels), int(n_windows)
    return WindowBuffer(
        u=np.zeros((b, n, 3)),
        dd=np.full((b, n, k), np.nan),
        dur=np.zeros((b, n)),
        var=np.full((b, n, k), np.nan),
        n_filled=np.zeros(b, dtype=np.int64),
        start=np.zeros((b, n, 3)),
    )


def push_windows(
    buf: WindowBuffer,
    mask: BoolArray,
    u: FloatArray,
    dd: FloatArray,
    dur: FloatArray,
    var: FloatArray,
    start: FloatArray | None = None,
) -> WindowBuffer:
    """Append one window to the agents in ``mask`` (the oldest drops out of a full buffer).

    Parameters
    ----------
    buf : WindowBuffer
    mask : ndarray of bool, shape (B,)
    u : ndarray, shape (B, 3)
        Displacement of the window, m.
    dd : ndarray, shape (B, K)
        Range change, m (NaN: unknown).
    dur : ndarray, shape (B,)
        Duration, s.
    var : ndarray, shape (B, K)
        Variance of ``dd`` per unit range variance.
    start : ndarray, shape (B, 3), optional
        Own position at the window's first reading, m (default 0).

    Returns
    -------
    WindowBuffer
        New buffer; agents outside ``mask`` are unchanged.
    """
    m3 = mask[:, None, None]

    def shift(old: FloatArray, new: FloatArray) -> FloatArray:
        rolled = np.concatenate([old[:, 1:], new[:, None]], axis=1)
        sel = m3 if old.ndim == 3 else mask[:, None]
        return np.asarray(np.where(sel, rolled, old), dtype=np.float64)

    n = buf.u.shape[1]
    return WindowBuffer(
        u=shift(buf.u, u),
        dd=shift(buf.dd, np.where(np.isfinite(var), dd, np.nan)),
        dur=shift(buf.dur, dur),
        var=shift(buf.var, np.where(np.isfinite(dd), var, np.nan)),
        n_filled=np.where(mask, np.minimum(buf.n_filled + 1, n), buf.n_filled),
        start=shift(buf.start, np.zeros_like(u) if start is None else start),
    )


def windows_closed(
    before: EstimatorState,
    after: EstimatorState,
    written: BoolArray,
    t: float,
    ranges: FloatArray,
    du: FloatArray,
) -> tuple[BoolArray, BoolArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The window that closed in one :func:`ephemeral.estimator.observe` call, per agent.

    Parameters
    ----------
    before, after : EstimatorState
        State before and after the call.
    written : ndarray of bool, shape (B,)
        Its second return value.
    t : float
        Time of the call, s.
    ranges : ndarray, shape (B, K)
        The readings of the call, m.
    du : ndarray, shape (B, 3)
        The displacement of the call, m.

    Returns
    -------
    (move, hover, u, dd, dur, var)
        ``move`` (B,): a move window closed (a row was written); ``hover`` (B,): a window
        timed out; ``u`` (B, 3) m, ``dd`` (B, K) m, ``dur`` (B,) s, ``var`` (B, K) per unit
        range variance, of that window (meaningless where neither).
    """
    B = after.n_agents
    had = np.isfinite(before.t0)
    hover = had & ~written & ~(after.t0 == before.t0)
    rows = np.arange(B)
    k = np.argmax(after.row_end == before.n_obs[:, None], axis=1)  # the row just written
    s = after.row_len[rows, k]
    u_move = after.M[rows, k] * s[:, None]
    dd_move = after.P[rows, k] * s[:, None]
    var_move = after.w_var[rows, k] * s[:, None] ** 2
    u_hover = before.u + du
    dd_hover = ranges - before.d0
    var_hover = np.where(np.isfinite(dd_hover), 2.0, np.nan)
    w = written[:, None]
    u = np.where(w, np.nan_to_num(u_move), u_hover)
    dd = np.where(w, dd_move, dd_hover)
    var = np.where(w, var_move, var_hover)
    dur = np.where(had, t - np.nan_to_num(before.t0), 0.0)
    return written.copy(), hover, u, dd, dur, var


@dataclass(frozen=True)
class WindowFit:
    """Result of :func:`window_fit` for B agents and K channels.

    Attributes
    ----------
    gradient : ndarray, shape (B, K, 3)
        Range change per metre moved along each odometry axis (dimensionless); NaN where
        not ready.
    cov : ndarray, shape (B, K, 3, 3)
        Covariance of ``gradient`` per unit range variance (1/m^2 times m^2: dimensionless
        per m^2 of range variance).
    drift : ndarray, shape (B, K)
        Range rate from the neighbour's motion, m/s (NaN without a drift column).
    drift_var : ndarray, shape (B, K)
        Its variance per unit range variance, 1/s^2.
    ready : ndarray of bool, shape (B, K)
    drift_identifiability : ndarray, shape (B, K)
        Share, in [0, 1], of the weighted ``sum T^2`` that the displacements do not explain
        (1 - R^2 of T regressed on u); 0 means the drift cannot be told from the gradient.
        NaN without a drift column.
    """

    gradient: FloatArray
    cov: FloatArray
    drift: FloatArray
    drift_var: FloatArray
    ready: BoolArray
    drift_identifiability: FloatArray


def _sym_inv(A: FloatArray, ok: BoolArray) -> FloatArray:
    eye = np.eye(A.shape[-1])
    safe = np.where(ok[..., None, None], A, eye)
    return np.asarray(np.linalg.inv(safe), dtype=np.float64)


def _solve(
    a: FloatArray,
    X: FloatArray,
    y: FloatArray,
    var: FloatArray,
    ready: BoolArray,
    params: WindowRegressionParams,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Weighted solve per (agent, channel): gradient, its covariance, drift and its variance.

    ``a`` (B, n, K) weights, ``X`` (B, n, K, p) design, ``y`` (B, n, K) range changes,
    ``var`` (B, n, K) variance factors (0 where unused), ``ready`` (B, K).
    """
    N = np.einsum("bnk,bnki,bnkj->bkij", a, X, X)
    rhs = np.einsum("bnk,bnki,bnk->bki", a, X, y)
    meat = np.einsum("bnk,bnki,bnkj->bkij", a**2 * var, X, X)
    Ninv = _sym_inv(N, ready)
    theta = np.einsum("bkij,bkj->bki", Ninv, rhs)
    cov = Ninv @ meat @ Ninv
    g = theta[..., :3]
    C = cov[..., :3, :3]
    drift = theta[..., 3] if params.drift else np.full(g.shape[:2], np.nan)
    drift_var = cov[..., 3, 3] if params.drift else np.full(g.shape[:2], np.nan)
    if params.unit_norm:
        if params.drift:
            ntt = np.where(ready, N[..., 3, 3], 1.0)
            H = (
                N[..., :3, :3]
                - np.einsum("bki,bkj->bkij", N[..., :3, 3], N[..., :3, 3]) / ntt[..., None, None]
            )
        else:
            H = N[..., :3, :3]
        g_c = unit_norm_gradient(np.where(ready[..., None], g, 1.0), H)
        if params.drift:
            drift = (rhs[..., 3] - np.einsum("bki,bki->bk", N[..., :3, 3], g_c)) / ntt
        g = g_c
        Cg = np.einsum("bkij,bkj->bki", C, g)
        gCg = np.einsum("bki,bki->bk", g, Cg)
        C = C - np.einsum("bki,bkj->bkij", Cg, Cg) / np.where(gCg > 0, gCg, 1.0)[..., None, None]
    return g, C, drift, drift_var


def window_fit(
    buf: WindowBuffer,
    params: WindowRegressionParams,
    s_thr: float,
    origin: FloatArray | None = None,
    ranges: FloatArray | None = None,
) -> WindowFit:
    """Weighted least squares of each channel's range changes on the window displacements.

    Model: ``dd_w = u_w . g (+ T_w c) + e_w`` with ``Var e_w = sigma^2 var_w``. Weights
    ``a_w = forgetting^age_w / var_w`` (age 0 for the newest window). Normal matrix
    ``N = sum a_w x_w x_w^T`` with ``x_w = (u_w[, T_w])``; estimate ``N^-1 sum a_w x_w dd_w``;
    covariance per unit sigma^2 (sandwich) ``N^-1 (sum a_w^2 var_w x_w x_w^T) N^-1``, which
    is ``N^-1`` without forgetting. With ``unit_norm`` the gradient is then moved onto the
    unit sphere by :func:`unit_norm_gradient` in the metric of the (drift-profiled) normal
    matrix, the drift re-fitted given the constrained gradient, and the gradient covariance
    projected on the sphere's tangent plane (``C - C g g^T C / g^T C g``).

    With ``transport`` the gradient is referred to the current position: a static point's
    range has Hessian ``(I - g g^T) / r`` with respect to the own position, so the gradient
    at a window's midpoint ``m_w`` is ``g + (I - g g^T)(m_w - p) / r`` to first order, and
    ``dd_w = u_w . g_w`` becomes ``dd_w - u_w . (m_w - p) / r = (u_w . g)(1 - c_w)`` with
    ``c_w = g . (m_w - p) / r``. Linear in ``g`` for fixed ``c_w``; three passes, ``c_w``
    from the previous pass (0 in the first). The covariance treats ``c_w`` as known.

    Parameters
    ----------
    buf : WindowBuffer
    params : WindowRegressionParams
    s_thr : float
        Movement threshold, m (scale of the readiness test).
    origin : ndarray, shape (B, 3), optional
        Current own position in the buffer's frame, m (needed with ``transport``).
    ranges : ndarray, shape (B, K), optional
        Current ranges, m (needed with ``transport``).

    Returns
    -------
    WindowFit

    Raises
    ------
    ValueError
        With ``transport`` but no ``origin`` or ``ranges``.
    """
    if params.transport and (origin is None or ranges is None):
        raise ValueError("transport needs the current position (origin) and ranges")
    n = buf.u.shape[1]
    age = np.arange(n)[::-1].astype(np.float64)
    filled = np.arange(n)[None, :] >= (n - buf.n_filled)[:, None]  # (B, n)
    lam = np.where(filled, params.forgetting**age, 0.0)  # (B, n)
    ok_w = np.isfinite(buf.dd) & np.isfinite(buf.var) & (buf.var > 0) & filled[..., None]
    if params.transport:
        assert ranges is not None
        ok_w &= np.isfinite(ranges)[:, None, :] & (ranges > 0)[:, None, :]
    a = np.where(ok_w, lam[..., None] / np.where(ok_w, buf.var, 1.0), 0.0)  # (B, n, K)
    cols = [buf.u[..., i] for i in range(3)] + ([buf.dur] if params.drift else [])
    X = np.stack(cols, axis=-1)  # (B, n, p)
    p = X.shape[-1]
    y = np.where(ok_w, buf.dd, 0.0)
    var = np.where(ok_w, buf.var, 0.0)
    # readiness on the geometry alone (forgetting weights, no noise weights)
    lam_k = np.where(ok_w, lam[..., None], 0.0)
    G = np.einsum("bnk,bni,bnj->bkij", lam_k, X, X)  # (B, K, p, p)
    Guu = G[..., :3, :3]
    ident = np.full(G.shape[:2], np.nan)
    if params.drift:
        gtt = G[..., 3, 3]
        gut = G[..., :3, 3]
        eig_uu = np.linalg.eigvalsh(Guu)[..., 0]
        uu_ok = eig_uu > 1e-12 * s_thr**2
        inv_uu = _sym_inv(Guu, uu_ok)
        explained = np.einsum("bki,bkij,bkj->bk", gut, inv_uu, gut)
        with np.errstate(invalid="ignore", divide="ignore"):
            ident = np.where(uu_ok & (gtt > 0), 1.0 - explained / gtt, 0.0)
        ident = np.clip(ident, 0.0, 1.0)
        prof = (
            Guu
            - np.einsum("bki,bkj->bkij", gut, gut) / np.where(gtt > 0, gtt, 1.0)[..., None, None]
        )
        geo = np.where((gtt > 0)[..., None, None], prof, Guu)
    else:
        geo = Guu
    eig_min = np.linalg.eigvalsh(geo)[..., 0]
    ready = eig_min > params.min_info * s_thr**2
    if params.drift:
        ready &= ident > params.min_drift_identifiability
    K = buf.dd.shape[2]
    Xk = np.broadcast_to(X[:, :, None, :], (*X.shape[:2], K, p))
    g, C, drift, drift_var = _solve(a, Xk, y, var, ready, params)
    if params.transport:
        assert origin is not None and ranges is not None
        mid = buf.start + 0.5 * buf.u - origin[:, None, :]  # (B, n, 3)
        r = np.where(np.isfinite(ranges) & (ranges > 0), ranges, 1.0)[:, None, :]  # (B, 1, K)
        shift = np.einsum("bni,bni->bn", buf.u, mid)[..., None] / r  # u . (m - p) / r
        y_t = np.where(ok_w, buf.dd - shift, 0.0)
        for _ in range(3):
            c = np.einsum("bki,bni->bnk", np.where(ready[..., None], g, 0.0), mid) / r
            Xt = Xk.copy()
            Xt[..., :3] = buf.u[:, :, None, :] * (1.0 - c)[..., None]
            g, C, drift, drift_var = _solve(a, Xt, y_t, var, ready, params)
    nan = np.nan
    return WindowFit(
        gradient=np.where(ready[..., None], g, nan),
        cov=np.where(ready[..., None, None], C, nan),
        drift=np.where(ready, drift, nan),
        drift_var=np.where(ready, drift_var, nan),
        ready=ready,
        drift_identifiability=ident if p == 4 else np.full(g.shape[:2], np.nan),
    )


class WindowRegressionPredictor:
    """The ``wls`` family behind the :class:`ephemeral.predictors.Predictor` protocol.

    Holds the seed's window state (to close windows exactly as the seed does) and a
    :class:`WindowBuffer`; the fit is :func:`window_fit`.

    Parameters
    ----------
    n_agents, n_channels : int
        B and K.
    est_params : EstimatorParams
        Window threshold ``s_thr``, timeout ``t_thr`` and the slope rule of the windows.
    params : WindowRegressionParams
    sigma_range : float
        Range noise std assumed by :meth:`predict_variance`, m, >= 0.
    curved : bool
        Predict ``|r g + q| - r`` with the last range reading ``r`` instead of ``q . g``
        (:func:`gradient_change`); needs ``params.unit_norm``.

    Attributes
    ----------
    variance_scale : float
        Factor on the model variance of :meth:`predict_variance` (1: the model's own; the
        registry sets the calibrated one, :data:`ephemeral.predictors.registry.VARIANCE_SCALE`; NaN:
        no variance reported).

    Examples
    --------
    >>> p = WindowRegressionPredictor(1, 1, EstimatorParams(t_thr=2.0), WindowRegressionParams())
    >>> p.observe(0.0, [[5.0]], np.zeros((1, 3)))
    >>> for i, e in enumerate(np.eye(3)):
    ...     p.observe(0.1 * (i + 1), [[5.0 - 0.4 * (i + 1)]], [0.4 * e])
    >>> bool(p.ready[0]), p.predict([[1.0, 1.0, 0.0]]).round(6).tolist()
    (True, [[[-2.0]]])
    """

    variance_scale: float = 1.0

    def __init__(
        self,
        n_agents: int,
        n_channels: int,
        est_params: EstimatorParams,
        params: WindowRegressionParams,
        sigma_range: float = 0.0,
        curved: bool = False,
    ) -> None:
        if not (np.isfinite(sigma_range) and sigma_range >= 0.0):
            raise ValueError(f"sigma_range must be a finite number >= 0 m, got {sigma_range!r}")
        if (curved or params.transport) and not params.unit_norm:
            raise ValueError("curved predictions need unit-norm gradients (params.unit_norm)")
        self.curved = curved
        self.est_params = est_params
        self.params = params
        self.sigma_range = float(sigma_range)
        self.state: EstimatorState = init_state(n_agents, n_channels)
        self.buffer = init_buffer(n_agents, n_channels, params.n_windows)
        self.last_ranges = np.full((n_agents, n_channels), np.nan)
        self.odo = np.zeros((n_agents, 3))
        self._fit: WindowFit | None = None

    @property
    def n_agents(self) -> int:
        """Batch size B."""
        return self.state.n_agents

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return self.state.n_channels

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> None:
        """Feed one reading; a closed window enters the buffer. Rejected input changes
        nothing (the validation is that of :func:`ephemeral.estimator.observe`)."""
        before = self.state
        after, written = observe(before, self.est_params, t, ranges, du)
        r = as_float_array("ranges", ranges)
        d = as_float_array("du", du)
        move, hover, u, dd, dur, var = windows_closed(before, after, written, float(t), r, d)
        take = move | (hover if self.params.keeps_hover else np.zeros_like(hover))
        odo = self.odo + d
        if np.any(take):
            self.buffer = push_windows(self.buffer, take, u, dd, dur, var, start=odo - u)
        if np.any(take) or self.params.transport:
            self._fit = None
        self.state = after
        self.last_ranges = r.copy()
        self.odo = odo

    @property
    def fit(self) -> WindowFit:
        """The current :class:`WindowFit` (cached until the next window)."""
        if self._fit is None:
            self._fit = window_fit(
                self.buffer, self.params, self.est_params.s_thr, self.odo, self.last_ranges
            )
        return self._fit

    @property
    def ready(self) -> BoolArray:
        """(B,) bool: every channel's fit is ready."""
        return np.asarray(np.all(self.fit.ready, axis=1), dtype=np.bool_)

    @property
    def drift_identifiability(self) -> FloatArray:
        """(B, K): see :attr:`WindowFit.drift_identifiability` (NaN without drift)."""
        return self.fit.drift_identifiability

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) predicted range changes (:func:`gradient_change`), m; NaN where not
        ready."""
        q = checked_candidates(self.state, candidates)
        r = self.last_ranges if self.curved else None
        return gradient_change(q, self.fit.gradient, self.fit.cov, self.sigma_range, r)[0]

    def predict_variance(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) first-order variance of :meth:`predict`, m^2."""
        q = checked_candidates(self.state, candidates)
        r = self.last_ranges if self.curved else None
        var = gradient_change(q, self.fit.gradient, self.fit.cov, self.sigma_range, r)[1]
        return self.variance_scale * var


def wls_predictor(
    name: str,
    n_agents: int,
    n_channels: int,
    est_params: EstimatorParams,
    sigma_range: float = 0.0,
    *,
    n_windows: int = 16,
    forgetting: float = 0.9,
) -> WindowRegressionPredictor:
    """The ``wls`` predictor ``name`` (see the module docstring) with ``n_windows`` windows
    and ``forgetting`` per window (:class:`WindowRegressionParams`).

    Raises
    ------
    ValueError
        A name outside the family, or invalid parameters.

    Examples
    --------
    >>> p = wls_predictor("wls-drift", 4, 2, EstimatorParams(), n_windows=8)
    >>> p.params.n_windows, p.params.drift
    (8, True)
    """
    if name not in _WLS:
        raise ValueError(f"name must be one of the wls family {_WLS}, got {name!r}")
    transported = name == "wls-transported"
    params = WindowRegressionParams(
        n_windows=n_windows,
        forgetting=forgetting,
        drift="drift" in name or transported,
        unit_norm="unit" in name or transported,
        transport=transported,
    )
    curved = name.endswith("-curved") or transported
    return WindowRegressionPredictor(n_agents, n_channels, est_params, params, sigma_range, curved)


_WLS = (
    "wls", "wls-unit", "wls-unit-curved", "wls-drift", "wls-drift-unit", "wls-drift-unit-curved",
    "wls-transported",
)  # fmt: skip


def _factory(name: str) -> PredictorFactory:
    def build(
        n_agents: int, n_channels: int, *, estimator: EstimatorParams, sigma_range: float,
        params: PredictorParams,
    ) -> WindowRegressionPredictor:  # fmt: skip
        return wls_predictor(name, n_agents, n_channels, estimator, sigma_range)

    return build


_SUMMARIES = {
    "wls": "weighted least squares over the last windows",
    "wls-unit": "wls with unit-norm gradients",
    "wls-unit-curved": "wls-unit, predicted on the sphere",
    "wls-drift": "wls with a drift column (the neighbour's own motion)",
    "wls-drift-unit": "wls-drift with unit-norm gradients",
    "wls-drift-unit-curved": "wls-drift-unit, predicted on the sphere",
    "wls-transported": "wls-drift-unit-curved, every window referred to the current position",
}
for _name in _WLS:
    REGISTRY.register(PredictorSpec(
        _name, _factory(_name), "mp", _SUMMARIES[_name], reads=("variance",),
        tags=frozenset({"compared", "slow"}) if _name == "wls-transported" else frozenset(),
    ))  # fmt: skip
