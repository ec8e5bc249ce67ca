"""Outlier-robust and span-aware window regressions of the M/P family.

Real ultra-wideband readings have a narrow core and a heavy positive tail (non-line-of-sight
readings, ``papers/realdata_notes.md``); one such reading at a window's end moves a
least-squares gradient by the whole excess divided by the window's length. And a real
flight's own moves (a take-off, then level flight) rarely span three dimensions, so a
regression that waits for a full-rank normal matrix may never become ready. The variants
here address both; each sees exactly the windows of :class:`~ephemeral.predictors.windows.
WindowRegressionPredictor` (the seed's windows, Sec. 2.1).

``wls-tukey``, ``wls-unit-curved-tukey``
    ``wls`` / ``wls-unit-curved`` with Tukey's biweight by iteratively reweighted least
    squares (:func:`robust_window_fit`): each window's residual ``dd_w - u_w . g`` is
    standardised by ``s sqrt(var_w)`` and weighted by ``(1 - (z / c)^2)^2`` for ``|z| < c``,
    else 0, ``c = 4.685`` (95 % efficiency at the Gaussian). The scale ``s`` is the larger
    of the assumed range noise std and the residuals' own robust scale (1.4826 times their
    median absolute value), per agent and channel, so a gradient that fits no window well
    (a moving neighbour) is not left with no windows at all.
``wls-span``, ``wls-span-tukey``
    Predict within the span of the windows it has (:func:`span_fit`): the gradient is solved
    in the eigen-directions of the normal matrix whose information exceeds
    ``min_info * s_thr^2`` (the readiness threshold of the full regression, per direction);
    a candidate is predicted from its component in that span, and only when its component
    outside is at most ``span_tol`` of its length (NaN otherwise: unknown). Ready as soon as
    every channel has one such direction.
``mp-lsq-median``, ``wls-median``, ``wls-unit-curved-median``
    ``mp-lsq`` / ``wls`` / ``wls-unit-curved`` fed, per channel, the median of its last
    ``window`` readings instead of the latest (:class:`MedianFilteredPredictor`). The
    windows' range changes are slopes over many readings, so a tail reading is already
    averaged in and reweighting whole windows finds little to reject; the median removes it
    before it enters. Its lag (about half the window's span) is common to both ends of a
    window and cancels in the range change while the agent's speed is steady.

Pure functions do the arithmetic; the classes hold state (thin subclasses of
:class:`~ephemeral.predictors.windows.WindowRegressionPredictor`, and a wrapper).

Examples
--------
>>> from ephemeral.estimator import EstimatorParams
>>> p = make_robust_predictor("wls-span", 1, 1, EstimatorParams(t_thr=2.0))
>>> p.observe(0.0, [[5.0]], np.zeros((1, 3)))
>>> for i in range(3):  # three moves along x: the span is one direction
...     p.observe(0.1 * (i + 1), [[5.0 - 0.4 * (i + 1)]], [[0.4, 0.0, 0.0]])
>>> bool(p.ready[0]), p.predict([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]).round(6).tolist()
(True, [[[-1.0], [nan]]])
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import ShapeError, as_float_array
from ephemeral.estimator._kernels import checked_candidates
from ephemeral.estimator.state import EstimatorParams
from ephemeral.estimator.unitnorm import gradient_change
from ephemeral.predictors.base import CovariancePredictor
from ephemeral.predictors.registry import make_predictor
from ephemeral.predictors.windows import (
    WindowBuffer,
    WindowFit,
    WindowRegressionParams,
    WindowRegressionPredictor,
    window_fit,
    wls_predictor,
)

__all__ = [
    "ROBUST_PREDICTOR_NAMES",
    "MedianFilteredPredictor",
    "RobustParams",
    "RobustWindowPredictor",
    "SpanFit",
    "make_robust_predictor",
    "push_reading",
    "robust_window_fit",
    "span_fit",
    "tukey_weights",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Names accepted by :func:`make_robust_predictor`.
ROBUST_PREDICTOR_NAMES = (
    "wls-tukey",
    "wls-unit-curved-tukey",
    "wls-span",
    "wls-span-tukey",
    "mp-lsq-median",
    "wls-median",
    "wls-unit-curved-median",
)


@dataclass(frozen=True)
class RobustParams:
    """Reweighting and span rules of the robust window regressions.

    Attributes
    ----------
    tukey : bool
        Reweight windows by Tukey's biweight.
    c : float
        Biweight cut-off in robust standard deviations (dimensionless), > 0.
    iterations : int
        Reweighting passes, >= 1.
    span : bool
        Predict within the span of the windows (:func:`span_fit`) instead of waiting for
        a full-rank fit.
    span_tol : float
        Largest share of a candidate's length outside the span that is still predicted,
        in [0, 1).
    """

    tukey: bool = True
    c: float = 4.685
    iterations: int = 4
    span: bool = False
    span_tol: float = 0.3

    def __post_init__(self) -> None:
        if not (np.isfinite(self.c) and self.c > 0.0):
            raise ValueError(f"c must be a finite number > 0, got {self.c!r}")
        if int(self.iterations) != self.iterations or self.iterations < 1:
            raise ValueError(f"iterations must be an integer >= 1, got {self.iterations!r}")
        if not 0.0 <= self.span_tol < 1.0:
            raise ValueError(f"span_tol must lie in [0, 1), got {self.span_tol!r}")


def tukey_weights(z: ArrayLike, c: float) -> FloatArray:
    """Tukey's biweight ``(1 - (z / c)^2)^2`` for ``|z| < c``, else 0 (NaN gives 0).

    Examples
    --------
    >>> tukey_weights([0.0, 2.0, 5.0], 4.0).tolist()
    [1.0, 0.5625, 0.0]
    """
    za = np.asarray(z, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        w = np.where(np.abs(za) < c, (1.0 - (za / c) ** 2) ** 2, 0.0)
    return np.asarray(np.nan_to_num(w), dtype=np.float64)


def _standardised(buf: WindowBuffer, g: FloatArray, sigma: float) -> FloatArray:
    """Residuals of every window and channel divided by their robust scale (B, n, K)."""
    pred = np.einsum("bni,bki->bnk", buf.u, np.nan_to_num(g))
    with np.errstate(invalid="ignore"):
        z = (buf.dd - pred) / np.sqrt(buf.var)
    with warnings.catch_warnings():  # a channel without windows has no median: NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        mad = 1.4826 * np.nanmedian(np.where(np.isfinite(z), np.abs(z), np.nan), axis=1)
    scale = np.maximum(np.where(np.isfinite(mad), mad, 0.0), max(sigma, 1e-3))
    return np.asarray(z / scale[:, None, :], dtype=np.float64)


def _reweighted(buf: WindowBuffer, w: FloatArray) -> WindowBuffer:
    """The buffer with each window's variance divided by its weight (weight 0: dropped)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        var = np.where(w > 1e-6, buf.var / w, np.nan)
    return replace(buf, var=var, dd=np.where(np.isfinite(var), buf.dd, np.nan))


def robust_window_fit(
    buf: WindowBuffer,
    params: WindowRegressionParams,
    robust: RobustParams,
    s_thr: float,
    sigma: float,
    origin: FloatArray | None = None,
    ranges: FloatArray | None = None,
) -> WindowFit:
    """:func:`~ephemeral.predictors.windows.window_fit` reweighted by Tukey's biweight.

    Parameters
    ----------
    buf, params, s_thr, origin, ranges
        As for :func:`~ephemeral.predictors.windows.window_fit`.
    robust : RobustParams
    sigma : float
        Assumed range noise std, m: the floor of the residuals' scale.

    Returns
    -------
    WindowFit
        Of the last pass; windows of weight zero count neither in the fit nor in the
        readiness test. Where the first, unweighted fit is not ready, it is returned as is.
    """
    fit = window_fit(buf, params, s_thr, origin, ranges)
    if not robust.tukey:
        return fit
    for _ in range(robust.iterations):
        w = tukey_weights(_standardised(buf, fit.gradient, sigma), robust.c)
        new = window_fit(_reweighted(buf, w), params, s_thr, origin, ranges)
        keep = fit.ready & ~new.ready  # too few windows left: keep the previous pass
        if np.any(keep):
            k3, k4 = keep[..., None], keep[..., None, None]
            new = WindowFit(
                gradient=np.where(k3, fit.gradient, new.gradient),
                cov=np.where(k4, fit.cov, new.cov),
                drift=np.where(keep, fit.drift, new.drift),
                drift_var=np.where(keep, fit.drift_var, new.drift_var),
                ready=new.ready | keep,
                drift_identifiability=new.drift_identifiability,
            )
        fit = new
    return fit


@dataclass(frozen=True)
class SpanFit:
    """Result of :func:`span_fit` for B agents and K channels.

    Attributes
    ----------
    gradient : ndarray, shape (B, K, 3)
        Gradient within the span (zero along unseen directions), dimensionless.
    cov : ndarray, shape (B, K, 3, 3)
        Its covariance per unit range variance (pseudo-inverse of the weighted normal
        matrix on the span).
    projector : ndarray, shape (B, K, 3, 3)
        Orthogonal projector onto the span.
    ready : ndarray of bool, shape (B, K)
        At least one direction is informed.
    """

    gradient: FloatArray
    cov: FloatArray
    projector: FloatArray
    ready: BoolArray


def span_fit(
    buf: WindowBuffer,
    params: WindowRegressionParams,
    s_thr: float,
    weights: FloatArray | None = None,
) -> SpanFit:
    """Weighted least squares of the window range changes on the displacements, solved in the
    span of the informed directions.

    ``N = sum a_w u_w u_w^T`` with ``a_w = forgetting^age / var_w`` (times ``weights``), and
    its eigen-directions whose information (forgetting weights alone, as in the readiness test
    of :func:`~ephemeral.predictors.windows.window_fit`) exceeds ``min_info * s_thr^2``;
    ``g = N^+ sum a_w u_w dd_w`` restricted to them. Drift columns and unit norms are not
    used (they need the full space).

    Parameters
    ----------
    buf : WindowBuffer
    params : WindowRegressionParams
    s_thr : float
        Movement threshold, m.
    weights : ndarray, shape (B, n, K), optional
        Extra weights per window and channel (default 1).
    """
    n = buf.u.shape[1]
    age = np.arange(n)[::-1].astype(np.float64)
    filled = np.arange(n)[None, :] >= (n - buf.n_filled)[:, None]
    lam = np.where(filled, params.forgetting**age, 0.0)
    ok = np.isfinite(buf.dd) & np.isfinite(buf.var) & (buf.var > 0) & filled[..., None]
    w = np.ones(buf.dd.shape) if weights is None else weights
    ok &= w > 1e-6
    a = np.where(ok, lam[..., None] * w / np.where(ok, buf.var, 1.0), 0.0)  # (B, n, K)
    geo_w = np.where(ok, lam[..., None], 0.0)
    G = np.einsum("bnk,bni,bnj->bkij", geo_w, buf.u, buf.u)
    evals, V = np.linalg.eigh(G)  # (B, K, 3), (B, K, 3, 3)
    informed = evals > params.min_info * s_thr**2  # (B, K, 3)
    Vk = V * informed[..., None, :]
    projector = np.einsum("bkim,bkjm->bkij", Vk, Vk)
    N = np.einsum("bnk,bni,bnj->bkij", a, buf.u, buf.u)
    rhs = np.einsum("bnk,bni,bnk->bki", a, buf.u, np.where(ok, buf.dd, 0.0))
    # N restricted to the span, inverted there: (P N P + (I - P))^-1 P
    eye = np.eye(3)
    restricted = projector @ N @ projector + (eye - projector)
    inv = np.linalg.inv(restricted) @ projector
    g = np.einsum("bkij,bkj->bki", inv, rhs)
    ready = np.asarray(informed.any(axis=-1), dtype=np.bool_)
    nan = np.nan
    return SpanFit(
        gradient=np.where(ready[..., None], g, nan),
        cov=np.where(ready[..., None, None], inv, nan),
        projector=projector,
        ready=ready,
    )


class RobustWindowPredictor(WindowRegressionPredictor):
    """The robust and span-aware window regressions (see the module docstring).

    Parameters
    ----------
    n_agents, n_channels : int
        B and K.
    est_params : EstimatorParams
    params : WindowRegressionParams
    robust : RobustParams
    sigma_range : float
        Range noise std assumed by :meth:`predict_variance` and as the floor of the
        residuals' scale, m, >= 0.
    curved : bool
        As in :class:`~ephemeral.predictors.windows.WindowRegressionPredictor` (not with
        ``robust.span``).
    """

    def __init__(
        self,
        n_agents: int,
        n_channels: int,
        est_params: EstimatorParams,
        params: WindowRegressionParams,
        robust: RobustParams,
        sigma_range: float = 0.0,
        curved: bool = False,
    ) -> None:
        if robust.span and (curved or params.unit_norm or params.drift):
            raise ValueError("span predictions are linear: no curved, unit_norm or drift")
        super().__init__(n_agents, n_channels, est_params, params, sigma_range, curved)
        self.robust = robust
        self._span: SpanFit | None = None

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> None:
        """Feed one reading (as the window regressions); rejected input changes nothing."""
        n_before = self.buffer.n_filled.copy()
        super().observe(t, ranges, du)
        if self._fit is None or np.any(self.buffer.n_filled != n_before):
            self._span = None

    @property
    def fit(self) -> WindowFit:
        """The reweighted :class:`~ephemeral.predictors.windows.WindowFit` (cached)."""
        if self._fit is None:
            self._fit = robust_window_fit(
                self.buffer, self.params, self.robust, self.est_params.s_thr,
                self.sigma_range, self.odo, self.last_ranges,
            )  # fmt: skip
            self._span = None
        return self._fit

    @property
    def span(self) -> SpanFit:
        """The :class:`SpanFit`, with the Tukey weights of the full fit's residuals where
        that fit is ready (cached until the next window)."""
        if self._span is None:
            weights = None
            if self.robust.tukey:
                base = span_fit(self.buffer, self.params, self.est_params.s_thr)
                for _ in range(self.robust.iterations):
                    z = _standardised(self.buffer, base.gradient, self.sigma_range)
                    weights = tukey_weights(z, self.robust.c)
                    new = span_fit(self.buffer, self.params, self.est_params.s_thr, weights)
                    base = new
            self._span = span_fit(self.buffer, self.params, self.est_params.s_thr, weights)
        return self._span

    @property
    def ready(self) -> BoolArray:
        """(B,) bool: every channel's fit is ready (span variants: has an informed
        direction)."""
        if self.robust.span:
            return np.asarray(np.all(self.span.ready, axis=1), dtype=np.bool_)
        return super().ready

    def _span_predict(self, candidates: ArrayLike) -> tuple[FloatArray, FloatArray]:
        q = checked_candidates(self.state, candidates)
        sp = self.span
        ch, var = gradient_change(q, sp.gradient, sp.cov, self.sigma_range)
        qb = q if q.ndim == 3 else np.broadcast_to(q, (sp.gradient.shape[0], *q.shape))
        inside = np.einsum("bkij,bcj->bcki", sp.projector, qb)  # (B, C, K, 3)
        out = np.linalg.norm(qb[:, :, None, :] - inside, axis=-1)
        far = out > self.robust.span_tol * np.linalg.norm(qb, axis=-1)[..., None] + 1e-12
        return np.where(far, np.nan, ch), np.where(far, np.nan, var)

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) predicted range changes, m; NaN where not ready (span variants: also
        for candidates mostly outside the span)."""
        if self.robust.span:
            return self._span_predict(candidates)[0]
        return super().predict(candidates)

    def predict_variance(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) first-order variance of :meth:`predict`, m^2."""
        if self.robust.span:
            return self._span_predict(candidates)[1]
        return super().predict_variance(candidates)


def push_reading(history: FloatArray, ranges: FloatArray, new: BoolArray) -> FloatArray:
    """Shift ``ranges`` into the per-channel history where ``new`` (newest last).

    Parameters
    ----------
    history : ndarray, shape (B, K, W)
        The last W readings of every channel, m (NaN: none yet).
    ranges : ndarray, shape (B, K)
        The readings, m.
    new : ndarray of bool, shape (B, K)
        Which of them enter.

    Returns
    -------
    ndarray, shape (B, K, W)
        A new history (the input is not changed).

    Examples
    --------
    >>> h = np.full((1, 2, 3), np.nan)
    >>> push_reading(h, np.array([[1.0, 2.0]]), np.array([[True, False]]))[0].tolist()
    [[nan, nan, 1.0], [nan, nan, nan]]
    """
    shifted = np.concatenate([history[..., 1:], ranges[..., None]], axis=-1)
    return np.asarray(np.where(new[..., None], shifted, history), dtype=np.float64)


class MedianFilteredPredictor:
    """Any predictor fed the median of each channel's last ``window`` readings.

    Parameters
    ----------
    inner : CovariancePredictor
        The predictor that sees the filtered readings (its ``n_agents`` and ``n_channels``
        are this one's).
    window : int
        Readings per median, >= 1 (1: the raw readings).
    distinct : bool
        Count a reading as new only when its value differs from the channel's previous one
        (default True): a sensor slower than the ticks hands the same reading to several
        ticks, which must not fill the window with copies. False: every finite reading
        enters.

    Notes
    -----
    A channel whose reading is missing (NaN) passes NaN on (the inner predictor's missing
    reading); its history is kept. ``observe`` rejects a reading of the wrong shape
    (:class:`~ephemeral.errors.ShapeError`), an infinite or negative one (``ValueError``)
    before the median could hide it, and whatever the inner predictor rejects: a rejected
    call changes neither.

    Examples
    --------
    >>> from ephemeral.predictors.windows import wls_predictor
    >>> p = MedianFilteredPredictor(wls_predictor("wls", 1, 1, EstimatorParams()), window=3)
    >>> for t, r in enumerate([5.0, 5.0, 9.0, 5.2]):
    ...     p.observe(0.1 * t, [[r]], np.zeros((1, 3)))
    >>> p.filtered.tolist()  # the median of 5.0, 9.0, 5.2 (the repeated 5.0 counts once)
    [[5.2]]
    """

    def __init__(self, inner: CovariancePredictor, window: int = 5, distinct: bool = True) -> None:
        if int(window) != window or window < 1:
            raise ValueError(f"window must be an integer >= 1 (readings), got {window!r}")
        self.inner = inner
        self.window = int(window)
        self.distinct = bool(distinct)
        shape = (inner.n_agents, inner.n_channels)
        self.history = np.full((*shape, self.window), np.nan)
        self.last_raw = np.full(shape, np.nan)
        self.filtered = np.full(shape, np.nan)

    @property
    def n_agents(self) -> int:
        """Batch size B."""
        return int(self.inner.n_agents)

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return int(self.inner.n_channels)

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> None:
        """Feed one reading per channel (B, K) m and the own displacement (B, 3) m."""
        r = as_float_array("ranges", ranges)
        shape = (self.n_agents, self.n_channels)
        if r.shape != shape:
            raise ShapeError(f"ranges must have shape {shape}, found {r.shape}")
        if np.any(np.isinf(r)):
            raise ValueError("ranges must be finite or NaN (missing), found inf")
        if np.any(r < 0):
            raise ValueError("ranges must be >= 0 (m) or NaN, found negative entries")
        finite = np.isfinite(r)
        new = finite & (r != self.last_raw) if self.distinct else finite
        history = push_reading(self.history, r, new)
        with warnings.catch_warnings():  # a channel with no reading yet has no median
            warnings.simplefilter("ignore", RuntimeWarning)
            med = np.nanmedian(history, axis=-1)
        filtered = np.where(finite, med, np.nan)
        self.inner.observe(t, filtered, du)  # raises before any state of this one changes
        self.history = history
        self.last_raw = np.where(finite, r, self.last_raw)
        self.filtered = filtered

    @property
    def ready(self) -> BoolArray:
        """(B,) bool: the inner predictor's."""
        return np.asarray(self.inner.ready, dtype=np.bool_)

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) range changes, m (the inner predictor's)."""
        return np.asarray(self.inner.predict(candidates), dtype=np.float64)

    def predict_variance(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) the inner predictor's variance, m^2 (it assumes the raw readings'
        noise: an upper bound for the median's core)."""
        return np.asarray(self.inner.predict_variance(candidates), dtype=np.float64)


def make_robust_predictor(
    name: str,
    n_agents: int,
    n_channels: int,
    est_params: EstimatorParams,
    sigma_range: float = 0.0,
    *,
    n_windows: int = 16,
    forgetting: float = 0.9,
    median_window: int = 5,
) -> RobustWindowPredictor | MedianFilteredPredictor:
    """Build a predictor of :data:`ROBUST_PREDICTOR_NAMES`.

    ``median_window`` is the readings per median of the ``-median`` names
    (:class:`MedianFilteredPredictor`); ``n_windows`` and ``forgetting`` are those of the
    window regressions (:class:`~ephemeral.predictors.windows.WindowRegressionParams`).

    Raises
    ------
    ValueError
        For an unknown name.

    Examples
    --------
    >>> make_robust_predictor("wls-tukey", 3, 2, EstimatorParams()).ready.shape
    (3,)
    """
    if name not in ROBUST_PREDICTOR_NAMES:
        raise ValueError(
            f"robust predictor name must be one of {ROBUST_PREDICTOR_NAMES}, got {name!r}"
        )
    if name.endswith("-median"):
        base = name.removesuffix("-median")
        inner: CovariancePredictor
        if base.startswith("wls"):
            inner = wls_predictor(
                base, n_agents, n_channels, est_params, sigma_range, n_windows=n_windows,
                forgetting=forgetting,
            )  # fmt: skip
        else:
            built = make_predictor(base, n_agents, n_channels, est_params, sigma_range)
            assert isinstance(built, CovariancePredictor)
            inner = built
        return MedianFilteredPredictor(inner, median_window)
    curved = name == "wls-unit-curved-tukey"
    params = WindowRegressionParams(n_windows=n_windows, forgetting=forgetting, unit_norm=curved)
    robust = RobustParams(tukey=name.endswith("tukey"), span=name.startswith("wls-span"))
    return RobustWindowPredictor(
        n_agents, n_channels, est_params, params, robust, sigma_range, curved
    )
