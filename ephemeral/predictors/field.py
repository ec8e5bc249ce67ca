"""Range-field regression: every recent reading against the own position, not only windows.

The seed keeps, per window, one range change over one displacement (Sec. 2.1, Eqs. 4-5) and
drops the level of the ranges; the Cramer-Rao bounds (:mod:`ephemeral.bounds`) show how much
that costs: the readings of a whole recent path determine the prediction several times
better than the readings inside three windows. This predictor regresses each channel's
readings ``r_i`` of the last ``n_readings`` steps on the own odometry position ``p_i``
relative to the current position ``p``, to second order in the displacement for a static
point, with an optional range rate for the neighbour's own motion:

    r_i = a + g . d_i + (|d_i|^2 - (g . d_i)^2) / (2 a) + c (t_i - t) + e_i,   d_i = p_i - p,

where ``a`` is the current range, ``g`` the unit range gradient (line of sight) and ``c``
the drift (m/s). The curvature term is fixed from the previous pass (three passes, the
first without it), ``g`` is then moved onto the unit sphere (:func:`unit_norm_gradient`),
and the change of a candidate ``q`` is predicted on the sphere, ``|a g + q| - a``
(:func:`gradient_change`). Readings are weighted by ``exp(-age / tau)``; the readings are
independent, so the sandwich covariance is exact for white range noise under the model.

Registered as ``"field"`` in :data:`ephemeral.predictors.REGISTRY` with the default
:class:`FieldParams`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ephemeral.errors import as_float_array, check_finite, check_shape
from ephemeral.estimator.state import EstimatorParams, init_state
from ephemeral.estimator.unitnorm import gradient_change, unit_norm_gradient
from ephemeral.predictors.base import BoolArray, FloatArray
from ephemeral.predictors.registry import REGISTRY, PredictorParams, PredictorSpec

__all__ = ["FieldFit", "FieldParams", "FieldPredictor", "field_fit", "misfit_variance"]


@dataclass(frozen=True)
class FieldParams:
    """Parameters of the range-field regression.

    Attributes
    ----------
    n_readings : int
        Readings kept per agent (the most recent), >= 8.
    tau : float
        Forgetting time constant, s, > 0: a reading ``age`` s old has weight
        ``exp(-age / tau)``.
    drift : bool
        Fit the range rate ``c`` of the neighbour's own motion.
    min_spread : float
        Readiness: the smallest standard deviation of the weighted own positions along any
        direction must exceed ``min_spread * s_thr`` (m); > 0.
    min_drift_identifiability : float
        With ``drift``: the share of the weighted time variance not explained by the
        positions must exceed this, in [0, 1).
    horizon : float
        Readings older than ``horizon * tau`` s are left out of the fit (their weight is
        below ``exp(-horizon)``), in units of ``tau``, > 0; ``inf`` keeps every stored one.
    misfit : bool
        :meth:`FieldPredictor.predict_variance` adds what the model leaves unexplained: the
        covariance of the excess residuals (:attr:`FieldFit.cov_misfit`) and the violation of
        the unit norm, ``(|g_free| - 1)^2`` per tangent axis (:attr:`FieldFit.norm_free`)
        where it exceeds three noise stds (:attr:`FieldFit.norm_std`); False: white range
        noise only.
    """

    n_readings: int = 600
    tau: float = 6.0
    drift: bool = True
    min_spread: float = 0.05
    min_drift_identifiability: float = 0.02
    horizon: float = 6.0
    misfit: bool = True

    def __post_init__(self) -> None:
        if not self.horizon > 0.0:
            raise ValueError(f"horizon must be > 0 (units of tau), got {self.horizon!r}")
        if int(self.n_readings) != self.n_readings or self.n_readings < 8:
            raise ValueError(f"n_readings must be an integer >= 8, got {self.n_readings!r}")
        if not (np.isfinite(self.tau) and self.tau > 0.0):
            raise ValueError(f"tau must be a finite number > 0 (s), got {self.tau!r}")
        if not (np.isfinite(self.min_spread) and self.min_spread > 0.0):
            raise ValueError(f"min_spread must be a finite number > 0, got {self.min_spread!r}")
        if not 0.0 <= self.min_drift_identifiability < 1.0:
            raise ValueError(
                "min_drift_identifiability must lie in [0, 1), got "
                f"{self.min_drift_identifiability!r}"
            )


@dataclass(frozen=True)
class FieldFit:
    """Result of :func:`field_fit` for B agents, K channels.

    Attributes
    ----------
    range_now : ndarray, shape (B, K)
        Fitted current range ``a``, m.
    gradient : ndarray, shape (B, K, 3)
        Unit range gradient ``g`` (odometry frame).
    cov : ndarray, shape (B, K, 3, 3)
        Covariance of ``g`` per unit range variance (tangent plane), 1/m^2 times m^2.
    drift : ndarray, shape (B, K)
        Range rate ``c``, m/s (NaN without drift).
    ready : ndarray of bool, shape (B, K)
    cov_misfit : ndarray, shape (B, K, 3, 3)
        Covariance of ``g`` from the residuals the model does not explain (a neighbour's own
        motion beyond a constant range rate, the lag of old readings), dimensionless, on the
        tangent plane: ``m^2 (sum w) H^-1`` with ``m^2`` the weighted residual variance in
        excess of the range noise's share (:func:`misfit_variance`) and ``H`` the metric of
        ``g``; systematic, so it does not shrink with the number of readings. Zeros without
        the ``sigma_range`` of :func:`field_fit`'s caller.
    norm_free : ndarray, shape (B, K)
        Norm of the gradient fitted without the unit-norm constraint (last pass); a static
        point's is 1 up to the noise, so its distance from 1 measures what the model misses.
    norm_std : ndarray, shape (B, K)
        Std of that norm per unit range noise std, ``sqrt(g^T C g)`` with ``C`` the
        unconstrained covariance (1/m): large where the readings hardly fix the range
        gradient along the line of sight, so that moving onto the sphere is no small step.
    """

    range_now: FloatArray
    gradient: FloatArray
    cov: FloatArray
    drift: FloatArray
    ready: BoolArray
    cov_misfit: FloatArray | None = None
    norm_free: FloatArray | None = None
    norm_std: FloatArray | None = None


def _inv(A: FloatArray, ok: BoolArray) -> FloatArray:
    return np.asarray(np.linalg.inv(np.where(ok[..., None, None], A, np.eye(A.shape[-1]))))


def misfit_variance(
    w: FloatArray, resid: FloatArray, n_params: int, sigma_range: float | None
) -> FloatArray:
    """The weighted residual variance the range noise does not explain, m^2, >= 0.

    ``sum w e^2 / sum w - sigma^2 (1 - p / n_eff) (1 + 3 sqrt(2 / n_eff))`` with
    ``n_eff = (sum w)^2 / sum w^2``: the weighted residual variance above what white noise
    leaves after fitting ``p`` parameters, beyond three standard deviations of that noise
    variance's own scatter (so that noise alone gives 0 nearly always), floored at 0; zeros
    when ``sigma_range`` is None (no misfit term).

    Parameters
    ----------
    w, resid : ndarray, shape (B, N, K)
        Weights (0: unused) and residuals, m.
    n_params : int
        Fitted parameters per channel, p.
    sigma_range : float or None
        Range noise std, m.

    Returns
    -------
    ndarray, shape (B, K)

    Examples
    --------
    >>> w = np.ones((1, 4, 1)); e = np.array([1.0, -1.0, 1.0, -1.0])[None, :, None]
    >>> float(misfit_variance(w, e, 2, 0.0)[0, 0])  # no noise: every residual is misfit
    1.0
    >>> round(float(misfit_variance(w, e, 2, 0.1)[0, 0]), 4)  # 1 - 0.01 (1/2) (1 + 3 / 2^0.5)
    0.9844
    """
    sw = np.sum(w, axis=1)
    if sigma_range is None:
        return np.zeros(sw.shape)
    sw_safe = np.maximum(sw, 1e-300)
    sw2 = np.sum(w**2, axis=1)
    n_eff = np.where(sw2 > 0, sw**2 / np.where(sw2 > 0, sw2, 1.0), 1.0)  # 1: no readings
    s2 = np.sum(w * resid**2, axis=1) / sw_safe
    noise = sigma_range**2 * np.clip(1.0 - n_params / n_eff, 0.0, 1.0)
    noise = noise * (1.0 + 3.0 * np.sqrt(2.0 / n_eff))
    return np.asarray(np.maximum(s2 - noise, 0.0), dtype=np.float64)


def _tangent(C: FloatArray, g: FloatArray) -> FloatArray:
    """``C`` projected on the tangent plane of the unit ``g`` (its component along ``g``
    removed in the metric of ``C``)."""
    Cg = np.einsum("bkij,bkj->bki", C, g)
    gCg = np.einsum("bki,bki->bk", g, Cg)
    out = C - np.einsum("bki,bkj->bkij", Cg, Cg) / np.where(gCg > 0, gCg, 1.0)[..., None, None]
    return np.asarray(out, dtype=np.float64)


def field_fit(
    d: FloatArray,
    age: FloatArray,
    r: FloatArray,
    valid: BoolArray,
    params: FieldParams,
    s_thr: float,
    sigma_range: float | None = None,
) -> FieldFit:
    """The regression of the module docstring, batched over agents and channels; pure.

    Parameters
    ----------
    d : ndarray, shape (B, N, 3)
        Own positions of the readings minus the current one, m.
    age : ndarray, shape (B, N)
        Age of each reading, s (>= 0).
    r : ndarray, shape (B, N, K)
        Readings, m (NaN: missing).
    valid : ndarray of bool, shape (B, N)
        Filled buffer slots.
    params : FieldParams
    s_thr : float
        Length scale of the readiness test, m.
    sigma_range : float, optional
        Range noise std, m: with it, :attr:`FieldFit.cov_misfit` holds the covariance of the
        residuals the model leaves unexplained (None: zeros).

    Returns
    -------
    FieldFit
    """
    ok = valid[..., None] & np.isfinite(r)  # (B, N, K)
    w = np.where(ok, np.exp(-age / params.tau)[..., None], 0.0)
    y0 = np.where(ok, r, 0.0)
    ones = np.ones(d.shape[:2])
    cols = [ones, d[..., 0], d[..., 1], d[..., 2]] + ([-age] if params.drift else [])
    X = np.stack(cols, axis=-1)  # (B, N, p)
    G = np.einsum("bnk,bni,bnj->bkij", w, X, X)  # (B, K, p, p)
    sw = np.maximum(G[..., 0, 0], 1e-300)
    mean = G[..., 0, 1:] / sw[..., None]
    scatter = G[..., 1:, 1:] / sw[..., None, None] - np.einsum("bki,bkj->bkij", mean, mean)
    spread = np.linalg.eigvalsh(scatter[..., :3, :3])[..., 0]
    ready = (G[..., 0, 0] > 0) & (spread > (params.min_spread * s_thr) ** 2)
    if params.drift:
        sxx = scatter[..., :3, :3]
        sxt = scatter[..., :3, 3]
        stt = scatter[..., 3, 3]
        inv = _inv(sxx, ready)
        with np.errstate(invalid="ignore", divide="ignore"):
            ident = 1.0 - np.einsum("bki,bkij,bkj->bk", sxt, inv, sxt) / stt
        ready &= np.nan_to_num(ident) > params.min_drift_identifiability
    Ginv = _inv(G, ready)
    meat = np.einsum("bnk,bni,bnj->bkij", w**2, X, X)
    theta = np.einsum("bkij,bkj->bki", Ginv, np.einsum("bnk,bni,bnk->bki", w, X, y0))
    g = np.where(ready[..., None], theta[..., 1:4], 1.0)
    a = np.where(ready, theta[..., 0], 1.0)
    H = G[..., 1:4, 1:4]  # metric of g (intercept and drift profiled out below)
    others = [0] + ([4] if params.drift else [])
    Hgo = G[..., 1:4, others]
    Hoo_inv = _inv(G[..., others, :][..., :, others], ready)
    H = H - Hgo @ Hoo_inv @ np.swapaxes(Hgo, -1, -2)
    for _ in range(3):
        g = unit_norm_gradient(g, H)
        a_safe = np.where(np.abs(a) > 1e-3, a, 1e-3)
        gd = np.einsum("bki,bni->bnk", g, d)
        curv = (np.sum(d**2, axis=-1)[..., None] - gd**2) / (2.0 * a_safe[:, None, :])
        y = np.where(ok, r - curv, 0.0)
        theta = np.einsum("bkij,bkj->bki", Ginv, np.einsum("bnk,bni,bnk->bki", w, X, y))
        a = np.where(ready, theta[..., 0], 1.0)
        g_free = theta[..., 1:4]
        g = np.where(ready[..., None], g_free, g)
    g = unit_norm_gradient(g, H)
    cov = Ginv @ meat @ Ginv
    norm_std = np.sqrt(np.maximum(np.einsum("bki,bkij,bkj->bk", g, cov[..., 1:4, 1:4], g), 0))
    C = _tangent(cov[..., 1:4, 1:4], g)
    resid = np.where(ok, y - np.einsum("bki,bni->bnk", theta, X), 0.0)
    m2 = misfit_variance(w, resid, X.shape[-1], sigma_range)
    C_mis = _tangent(m2[..., None, None] * G[..., 0, 0, None, None] * _inv(H, ready), g)
    drift = theta[..., 4] if params.drift else np.full(a.shape, np.nan)
    nan = np.nan
    return FieldFit(
        range_now=np.where(ready, a, nan),
        gradient=np.where(ready[..., None], g, nan),
        cov=np.where(ready[..., None, None], C, nan),
        drift=np.where(ready, drift, nan),
        ready=ready,
        cov_misfit=np.where(ready[..., None, None], C_mis, nan),
        norm_free=np.where(ready, np.linalg.norm(theta[..., 1:4], axis=-1), nan),
        norm_std=np.where(ready, norm_std, nan),
    )


class FieldPredictor:
    """``field``: :func:`field_fit` behind the :class:`ephemeral.predictors.Predictor`
    protocol; holds the last ``n_readings`` readings with their odometry positions.

    Parameters
    ----------
    n_agents, n_channels : int
    est_params : EstimatorParams
        Only ``s_thr`` is used (scale of the readiness test).
    params : FieldParams
    sigma_range : float
        Range noise std assumed by :meth:`predict_variance`, m, >= 0.

    Attributes
    ----------
    variance_scale : float
        Factor on the model variance of :meth:`predict_variance` (1: the model's own; the
        registry sets the calibrated one, :data:`ephemeral.predictors.registry.VARIANCE_SCALE`; NaN:
        no variance reported).

    Examples
    --------
    >>> p = FieldPredictor(1, 1, EstimatorParams(), FieldParams(drift=False))
    >>> x = np.array([3.0, 1.0, -1.0])
    >>> pos = np.zeros(3)
    >>> for i in range(60):
    ...     step = 0.02 * np.array([np.cos(i / 3), np.sin(i / 5), np.sin(i / 4)])
    ...     pos = pos + step
    ...     p.observe(0.02 * i, [[np.linalg.norm(x - pos)]], [step])
    >>> q = np.array([[0.3, 0.0, 0.0]])
    >>> exact = np.linalg.norm(x - pos - q) - np.linalg.norm(x - pos)
    >>> bool(p.ready[0]), bool(abs(p.predict(q)[0, 0, 0] - exact) < 1e-3)
    (True, True)
    """

    variance_scale: float = 1.0

    def __init__(
        self,
        n_agents: int,
        n_channels: int,
        est_params: EstimatorParams,
        params: FieldParams,
        sigma_range: float = 0.0,
    ) -> None:
        if not (np.isfinite(sigma_range) and sigma_range >= 0.0):
            raise ValueError(f"sigma_range must be a finite number >= 0 m, got {sigma_range!r}")
        init_state(n_agents, n_channels)  # validates B and K
        B, K, N = int(n_agents), int(n_channels), params.n_readings
        self.est_params, self.params, self.sigma_range = est_params, params, float(sigma_range)
        self.pos = np.zeros((B, N, 3))
        self.times = np.full(N, -np.inf)
        self.r = np.full((B, N, K), np.nan)
        self.valid = np.zeros((B, N), dtype=bool)
        self.odo = np.zeros((B, 3))
        self.t_last = -np.inf
        self._fit: FieldFit | None = None

    @property
    def n_agents(self) -> int:
        """Batch size B."""
        return int(self.r.shape[0])

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return int(self.r.shape[2])

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> None:
        """Store one reading at the current odometry position; rejected input changes
        nothing."""
        rr = as_float_array("ranges", ranges)
        dd = as_float_array("du", du)
        check_shape("ranges", rr, (self.n_agents, self.n_channels))
        check_shape("du", dd, (self.n_agents, 3))
        check_finite("du", dd)
        if not np.isfinite(t) or t < self.t_last:
            raise ValueError(f"t must be finite and not decrease, got {t!r} after {self.t_last}")
        if np.any(np.isinf(rr)) or np.any(rr < 0):
            raise ValueError("ranges must be finite and >= 0 (m) or NaN")
        self.odo = self.odo + dd
        self.pos = np.concatenate([self.pos[:, 1:], self.odo[:, None]], axis=1)
        self.r = np.concatenate([self.r[:, 1:], rr[:, None]], axis=1)
        self.valid = np.concatenate([self.valid[:, 1:], np.ones((self.n_agents, 1), bool)], 1)
        self.times = np.concatenate([self.times[1:], [float(t)]])
        self.t_last = float(t)
        self._fit = None

    @property
    def fit(self) -> FieldFit:
        """The current :class:`FieldFit` (cached until the next reading)."""
        if self._fit is None:
            with np.errstate(invalid="ignore"):  # empty slots before any reading: -inf - -inf
                age = np.where(np.isfinite(self.times), self.t_last - self.times, 0.0)
            # the slots are in time order: keep the recent ones inside the horizon
            old = ~(self.times >= self.t_last - self.params.horizon * self.params.tau)
            keep = slice(min(int(np.sum(old)), self.times.size - 8), None)
            d = self.pos[:, keep] - self.odo[:, None, :]
            self._fit = field_fit(
                d,
                np.broadcast_to(age[keep], self.valid[:, keep].shape),
                self.r[:, keep],
                self.valid[:, keep],
                self.params,
                self.est_params.s_thr,
                self.sigma_range if self.params.misfit else None,
            )
        return self._fit

    @property
    def ready(self) -> BoolArray:
        """(B,) bool: every channel's fit is ready."""
        return np.asarray(np.all(self.fit.ready, axis=1), dtype=np.bool_)

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) predicted changes ``|a g + q| - a``, m; NaN where not ready."""
        f = self.fit
        return gradient_change(
            self._q(candidates), f.gradient, f.cov, self.sigma_range, f.range_now
        )[0]

    def predict_variance(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) first-order variance of :meth:`predict`, m^2."""
        f = self.fit
        q = self._q(candidates)
        var = gradient_change(q, f.gradient, f.cov, self.sigma_range, f.range_now)[1]
        C_mis, norm_free, norm_std = f.cov_misfit, f.norm_free, f.norm_std
        if self.params.misfit and C_mis is not None and norm_free is not None \
                and norm_std is not None:
            g = f.gradient
            tangent = np.eye(3) - np.einsum("bki,bkj->bkij", g, g)
            off = (norm_free - 1.0) ** 2
            # the unit norm violated beyond three noise stds: the model misses something
            off = np.where(off > 9.0 * (self.sigma_range * norm_std) ** 2, off, 0.0)
            C = C_mis + off[..., None, None] * tangent
            var = var + _gradient_variance(q, g, C, f.range_now)
        return self.variance_scale * var

    def _q(self, candidates: ArrayLike) -> FloatArray:
        q = as_float_array("candidates", candidates)
        check_shape("candidates", q, (None, 3))
        check_finite("candidates", q)
        return q


def _gradient_variance(q: FloatArray, g: FloatArray, C: FloatArray, r: FloatArray) -> FloatArray:
    """(B, C, K) first-order variance of the curved change ``|r g + q| - r`` from the gradient
    covariance ``C`` (B, K, 3, 3) alone, m^2 (``a^T C a``, ``a = r v / |v|``, ``v = r g + q``)."""
    v = r[:, :, None, None] * g[:, :, None, :] + q[None, None, :, :]  # (B, K, C, 3)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = r[..., None, None] * v / np.linalg.norm(v, axis=-1, keepdims=True)
    return np.asarray(np.swapaxes(np.einsum("bkci,bkij,bkcj->bkc", a, C, a), 1, 2))


def _field(
    n_agents: int, n_channels: int, *, estimator: EstimatorParams, sigma_range: float,
    params: PredictorParams,
) -> FieldPredictor:  # fmt: skip
    own = FieldParams(
        n_readings=int(params.field_n_readings), tau=params.field_tau,
        min_spread=params.field_min_spread,
    )  # fmt: skip
    return FieldPredictor(n_agents, n_channels, estimator, own, sigma_range)


REGISTRY.register(PredictorSpec(
    "field", _field, "mp", "every recent reading against the own position (no windows)",
    reads=("field_tau", "field_n_readings", "field_min_spread", "variance"),
    tags=frozenset({"compared", "slow"}),
))  # fmt: skip
