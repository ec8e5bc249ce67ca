"""Point fit: each channel's neighbour located relative to the own odometry track from its ranges.

The seed predicts a range change from three windows' range changes (Sec. 2.1, Eqs. 4-11);
on a real flight the own moves rarely span three dimensions and that basis is rarely
complete. This predictor uses the ranges' *levels* instead: for a static neighbour at
``x`` (relative to the agent's current odometry position, m) a reading taken at the own
position ``d_i`` (relative to the current one) is

    r_i = |x - d_i| + e_i,

three unknowns per channel whatever the shape of the track. They are found by a robust,
forgetting Levenberg-Marquardt fit, batched over agents x channels:

* weights ``exp(-age / tau)`` (memory by time) times the robust loss's iteratively
  reweighted factor: Huber (default) or Cauchy, at scale ``k * sigma``, with ``sigma`` the
  assumed range noise std (for ``range.noise = "uwb"`` the fitted core's std, so the tail's
  readings are down-weighted);
* started from the algebraic solution ``r_i^2 - |e_i|^2 = |x'|^2 - 2 x' . e_i`` (``e_i`` the
  positions about their weighted mean ``m``, ``x' = x - m``), solved within the span of the
  track; the offset off that span follows from the intercept ``|x'|^2``;
* two *modes*: that start and its mirror image through the track's plane of least spread.
  A track that lies in a plane (a take-off, then level flight) leaves the side of the plane
  unknown: both images give the same ranges. The modes are weighted by their likelihood
  ratio (``exp(-cost)``, the robust cost in units of the noise variance), so a track that
  does resolve the side picks it, and one that does not predicts their average.

The change of a candidate move ``q`` is ``|x - q| - |x|`` per mode, mixed by the mode
weights (Eq. 11's role: the decision's predicted range changes). Its variance is that of
the mixture: each mode's first-order variance from the sandwich covariance of ``x``
(``sigma_eff^2 H^-1 (J' W^2 J) H^-1``, exact for white noise under the model,
``sigma_eff`` the larger of the assumed std and the fit's own robust residual std) plus
the spread between the modes.

Readiness of a channel: at least ``min_readings`` effective readings, a track spanning at
least a plane (along a line the neighbour's azimuth about it is unknown and the fit's
information matrix is singular: never ready), a well-conditioned information matrix and a
worst-case std of the predicted change per metre of move below ``ready_std``, the worst
case taken over the directions the track spans (``span = "flown"``: moves off a planar
track are predicted as the modes' average, with the spread in the variance) or over every
direction (``span = "all"``). The fit never uses the neighbour's true position: only the
ranges and the agent's own displacements.

A reading bit-identical to the channel's previous tick's is taken as the sensor holding its
last value, not a new measurement (``skip_repeats``), so a rate-limited sensor's held
readings do not pile up at positions they were not taken at.

Registered as ``"point-fit"`` in :data:`ephemeral.predictors.REGISTRY` with the default
:class:`PointFitParams`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ephemeral.errors import as_float_array, check_finite, check_shape
from ephemeral.estimator.state import EstimatorParams, init_state
from ephemeral.predictors.base import BoolArray, FloatArray
from ephemeral.predictors.common import range_change
from ephemeral.predictors.registry import REGISTRY, PredictorParams, PredictorSpec

__all__ = [
    "PointFit",
    "PointFitParams",
    "PointFitPredictor",
    "fit_points",
    "initial_points",
    "mixture_change",
    "robust_weight",
]

Loss = Literal["huber", "cauchy", "l2"]
Span = Literal["flown", "all"]
_LOSSES = ("huber", "cauchy", "l2")
_SPANS = ("flown", "all")


@dataclass(frozen=True)
class PointFitParams:
    """Parameters of the point fit.

    Attributes
    ----------
    n_readings : int
        Readings kept per agent (the most recent ticks), >= 4.
    tau : float
        Forgetting time constant, s, > 0: a reading ``age`` s old has weight
        ``exp(-age / tau)``.
    loss : {"huber", "cauchy", "l2"}
        Robust loss of the residuals.
    loss_k : float
        The loss's scale in units of the noise std, > 0 (Huber 1.345, Cauchy 2.385: 95 %
        efficiency under Gaussian noise).
    min_scale : float
        Floor of the noise std the loss and the variance use, m, > 0 (exact ranges).
    n_iter : int
        Largest number of Levenberg-Marquardt iterations, >= 1 (fewer once no step moves a
        position by more than 1e-12 m).
    spread_tol : float
        A direction counts as flown when the weighted std of the own positions along it
        exceeds this, m, > 0.
    ready_std : float
        Readiness: worst-case std of the predicted change per metre of move, m/m, > 0.
    min_readings : int
        Readiness: number of readings of the channel in memory, >= 4.
    max_cond : float
        Readiness: largest condition number of the information matrix, > 1.
    span : {"flown", "all"}
        Directions over which ``ready_std`` is checked (module docstring).
    skip_repeats : bool
        Drop a reading equal to the channel's previous tick's (a held reading).
    """

    n_readings: int = 400
    tau: float = 10.0
    loss: Loss = "huber"
    loss_k: float = 1.345
    min_scale: float = 0.001
    n_iter: int = 30
    spread_tol: float = 0.05
    ready_std: float = 0.25
    min_readings: int = 4
    max_cond: float = 1e8
    span: Span = "flown"
    skip_repeats: bool = True

    def __post_init__(self) -> None:
        if int(self.n_readings) != self.n_readings or self.n_readings < 4:
            raise ValueError(f"n_readings must be an integer >= 4, got {self.n_readings!r}")
        if int(self.n_iter) != self.n_iter or self.n_iter < 1:
            raise ValueError(f"n_iter must be an integer >= 1, got {self.n_iter!r}")
        for name in ("tau", "loss_k", "min_scale", "spread_tol", "ready_std"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if int(self.min_readings) != self.min_readings or self.min_readings < 4:
            raise ValueError(f"min_readings must be an integer >= 4, got {self.min_readings!r}")
        if not self.max_cond > 1:
            raise ValueError(f"max_cond must be > 1, got {self.max_cond!r}")
        if self.loss not in _LOSSES:
            raise ValueError(f"loss must be one of {_LOSSES}, got {self.loss!r}")
        if self.span not in _SPANS:
            raise ValueError(f"span must be one of {_SPANS}, got {self.span!r}")


@dataclass(frozen=True)
class PointFit:
    """Result of :func:`fit_points` for B agents, K channels and M = 2 modes.

    Attributes
    ----------
    position : ndarray, shape (B, K, 2, 3)
        Fitted neighbour position per mode, relative to the agent's current odometry
        position, m (odometry frame).
    cov : ndarray, shape (B, K, 2, 3, 3)
        Covariance of ``position``, m^2 (scaled by ``sigma_eff^2``).
    weight : ndarray, shape (B, K, 2)
        Mode weights (sum 1).
    sigma_eff : ndarray, shape (B, K)
        Range noise std behind ``cov``, m.
    flown : ndarray, shape (B, K, 3, 3)
        Projector onto the directions the track spans (odometry frame).
    n_eff : ndarray, shape (B, K)
        Effective number of readings (Kish, ``(sum w)^2 / sum w^2``).
    worst_std : ndarray, shape (B, K)
        Worst-case std of the predicted change per metre of move over the readiness
        directions, m/m.
    ready : ndarray of bool, shape (B, K)
    """

    position: FloatArray
    cov: FloatArray
    weight: FloatArray
    sigma_eff: FloatArray
    flown: FloatArray
    n_eff: FloatArray
    worst_std: FloatArray
    ready: BoolArray


def robust_weight(z: FloatArray, loss: Loss, k: float) -> tuple[FloatArray, FloatArray]:
    """IRLS weight ``psi(z) / z`` and loss ``rho(z)`` of standardised residuals ``z``.

    ``rho`` is ``z^2 / 2`` near zero for every loss (the Gaussian negative log-likelihood
    in units of the variance): Huber ``k |z| - k^2 / 2`` beyond ``k``, Cauchy
    ``k^2 / 2 log(1 + (z / k)^2)``.

    Examples
    --------
    >>> w, rho = robust_weight(np.array([0.5, 4.0]), "huber", 1.0)
    >>> w.tolist(), rho.tolist()
    ([1.0, 0.25], [0.125, 3.5])
    """
    a = np.abs(z)
    if loss == "huber":
        w = np.where(a <= k, 1.0, k / np.maximum(a, 1e-300))
        rho = np.where(a <= k, 0.5 * z**2, k * a - 0.5 * k * k)
    elif loss == "cauchy":
        w = 1.0 / (1.0 + (z / k) ** 2)
        rho = 0.5 * k * k * np.log1p((z / k) ** 2)
    else:
        w, rho = np.ones_like(z), 0.5 * z**2
    return np.asarray(w), np.asarray(rho)


def _track_frame(d: FloatArray, W: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Weighted mean (B, K, 3), eigenvalues (B, K, 3) ascending and eigenvectors (B, K, 3, 3)
    (columns) of the own positions ``d`` (B, K, N, 3) under weights ``W`` (B, K, N)."""
    sw = np.maximum(W.sum(axis=-1), 1e-300)
    m = (W[..., None, :] @ d)[..., 0, :] / sw[..., None]
    e = d - m[:, :, None]
    S = (np.swapaxes(e, -1, -2) * W[..., None, :]) @ e / sw[..., None, None]
    evals, evecs = np.linalg.eigh(S)
    return m, np.maximum(evals, 0.0), evecs


def initial_points(
    d: FloatArray, r: FloatArray, W: FloatArray, spread_tol: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The algebraic start of the fit and its mirror (module docstring).

    Parameters
    ----------
    d : ndarray, shape (B, K, N, 3)
        Own positions of each channel's readings relative to the current one, m.
    r : ndarray, shape (B, K, N)
        Readings, m (any value where ``W`` is 0).
    W : ndarray, shape (B, K, N)
        Weights (0: no reading).
    spread_tol : float
        Directions with a weighted position std below this (m) are not flown.

    Returns
    -------
    (start, flown, normal) : ndarrays (B, K, 2, 3), (B, K, 3, 3), (B, K, 3)
        The two starting positions (relative to the current position, m), the projector
        onto the flown directions and the direction of least spread.

    Examples
    --------
    >>> d = np.array([[[[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]]])
    >>> x = np.array([2.0, 1.0, 3.0])
    >>> r = np.linalg.norm(x - d, axis=-1)
    >>> start, _, _ = initial_points(d, r, np.ones((1, 1, 4)), 0.05)
    >>> np.allclose(start[0, 0, 0], x)
    True
    """
    m, evals, evecs = _track_frame(d, W)
    sw = np.maximum(W.sum(axis=-1), 1e-300)
    e = d - m[:, :, None]  # (B, K, N, 3)
    y = r**2 - np.sum(e**2, axis=-1)
    b0 = np.sum(W * y, axis=-1) / sw  # |x'|^2
    g = ((W * y)[..., None, :] @ e)[..., 0, :] / sw[..., None]  # = S (-2 x')
    flown_dir = evals > spread_tol**2  # (B, K, 3)
    coef = np.einsum("bkij,bki->bkj", evecs, g)
    coef = np.where(flown_dir, coef / np.where(flown_dir, evals, 1.0), 0.0)
    x_span = -0.5 * np.einsum("bkij,bkj->bki", evecs, coef)
    normal = evecs[..., :, 0]
    off = np.sqrt(np.maximum(b0 - np.sum(x_span**2, axis=-1), 0.0))
    x_off = np.where(flown_dir[..., :1], 0.0, off[..., None] * normal)
    start = m + x_span + x_off
    height = np.einsum("bki,bki->bk", start - m, normal)
    mirror = start - 2.0 * height[..., None] * normal
    flown = np.einsum("bkij,bkj,bklj->bkil", evecs, flown_dir.astype(np.float64), evecs)
    return np.stack([start, mirror], axis=2), flown, normal


def _residuals(x: FloatArray, d: FloatArray, r: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Residuals ``r - |x - d|`` (B, K, M, N) and unit vectors ``(x - d) / |x - d|``
    (B, K, M, N, 3) for positions ``x`` (B, K, M, 3), ``d`` (B, K, N, 3)."""
    diff = x[..., None, :] - d[:, :, None]
    dist = np.sqrt(np.sum(diff**2, axis=-1))
    u = diff / np.maximum(dist, 1e-12)[..., None]
    return r[:, :, None] - dist, u


def _lm(
    x: FloatArray, d: FloatArray, r: FloatArray, W: FloatArray, scale: FloatArray,
    params: PointFitParams,
) -> tuple[FloatArray, FloatArray, FloatArray]:  # fmt: skip
    """Levenberg-Marquardt on the robust cost; returns the positions (B, K, M, 3), the
    robust weights (B, K, M, N) and the cost (B, K, M) at the end."""
    Wm = W[:, :, None]
    s = scale[:, :, None, None]

    def cost_of(xx: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        res, u = _residuals(xx, d, r)
        wr, rho = robust_weight(res / s, params.loss, params.loss_k)
        return np.sum(Wm * rho, axis=-1), res, u, wr

    cost, res, u, wr = cost_of(x)
    lam = np.full(cost.shape, 1e-3)
    eye = np.eye(3)
    for _ in range(params.n_iter):
        Wt = Wm * wr
        uw = np.swapaxes(u, -1, -2) * Wt[..., None, :]  # (B, K, M, 3, N)
        H = uw @ u
        grad = (uw @ res[..., None])[..., 0]
        # isotropic damping (Levenberg's): the steps, hence the fit, turn with the frame
        level = np.trace(H, axis1=-2, axis2=-1) / 3.0
        A = H + (lam * np.maximum(level, 1e-12) + 1e-12)[..., None, None] * eye
        step = np.linalg.solve(A, grad[..., None])[..., 0]
        x_new = x + step
        c_new, res_new, u_new, wr_new = cost_of(x_new)
        ok = c_new <= cost
        x = np.where(ok[..., None], x_new, x)
        cost = np.where(ok, c_new, cost)
        res = np.where(ok[..., None], res_new, res)
        u = np.where(ok[..., None, None], u_new, u)
        wr = np.where(ok[..., None], wr_new, wr)
        lam = np.where(ok, lam / 5.0, lam * 4.0)
        if np.all(np.abs(step) < 1e-12):
            break
    return x, wr, cost


def _compact(
    d: FloatArray, age: FloatArray, r: FloatArray, valid: BoolArray, tau: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Each channel's readings gathered to the front: positions (B, K, n, 3), readings and
    forgetting weights (B, K, n), ``n`` the most readings any channel has (weight 0 past a
    channel's own)."""
    ok = (valid[..., None] & np.isfinite(r)).transpose(0, 2, 1)  # (B, K, N)
    n = max(int(ok.sum(axis=-1).max(initial=0)), 1)
    idx = np.argsort(~ok, axis=-1, kind="stable")[..., :n]
    keep = np.take_along_axis(ok, idx, axis=-1)
    rk = np.take_along_axis(r.transpose(0, 2, 1), idx, axis=-1)
    w = np.take_along_axis(np.broadcast_to(np.exp(-age / tau)[:, None], ok.shape), idx, axis=-1)
    dk = np.take_along_axis(d[:, None], idx[..., None], axis=2)
    return dk, np.where(keep, rk, 0.0), np.where(keep, w, 0.0)


def fit_points(
    d: FloatArray,
    age: FloatArray,
    r: FloatArray,
    valid: BoolArray,
    params: PointFitParams,
    sigma: float | FloatArray,
) -> PointFit:
    """The fit of the module docstring, batched over agents and channels; pure.

    Parameters
    ----------
    d : ndarray, shape (B, N, 3)
        Own odometry positions of the readings minus the current one, m.
    age : ndarray, shape (B, N)
        Age of each reading, s (>= 0).
    r : ndarray, shape (B, N, K)
        Readings, m (NaN: missing).
    valid : ndarray of bool, shape (B, N)
        Filled buffer slots.
    params : PointFitParams
    sigma : float or ndarray, shape (B,)
        Assumed range noise std (per agent), m (floored at ``params.min_scale``).

    Returns
    -------
    PointFit
    """
    d, rk, W = _compact(d, age, r, valid, params.tau)
    scale0 = np.broadcast_to(np.maximum(sigma, params.min_scale), (d.shape[0],))[:, None]
    start, flown, _ = initial_points(d, rk, W, params.spread_tol)
    scale = np.broadcast_to(scale0, W.shape[:2])
    x, wr, cost = _lm(start, d, rk, W, scale, params)
    res, u = _residuals(x, d, rk)
    Wt = W[:, :, None] * wr
    uw = np.swapaxes(u, -1, -2) * Wt[..., None, :]
    H, meat = uw @ u, (uw * Wt[..., None, :]) @ u
    sw, sw2 = W.sum(axis=-1), (W**2).sum(axis=-1)
    n_eff = np.where(sw2 > 0, sw**2 / np.maximum(sw2, 1e-300), 0.0)
    # mode weights: likelihood ratio of the two modes; one 25 nats less likely is dropped
    logit = np.clip(cost[..., 1] - cost[..., 0], -50.0, 50.0)
    w0 = np.where(np.abs(logit) > 25.0, logit > 0, 1.0 / (1.0 + np.exp(-logit)))
    weight = np.stack([w0, 1.0 - w0], axis=-1)
    best = np.einsum("bkm,bkmn->bkn", weight, Wt)
    dof = np.maximum(n_eff - 3.0, 1.0)
    msq = np.sum(best * np.einsum("bkm,bkmn->bkn", weight, res**2), axis=-1)
    sigma_hat = np.sqrt(msq / np.maximum(best.sum(axis=-1), 1e-300) * n_eff / dof)
    sigma_eff = np.maximum(scale0, np.nan_to_num(sigma_hat))
    evals = np.linalg.eigvalsh(H)
    well = (evals[..., 0] > evals[..., -1] / params.max_cond) & (evals[..., -1] > 0)
    Hinv = np.linalg.inv(np.where(well[..., None, None], H, np.eye(3)))
    cov = sigma_eff[:, :, None, None, None] ** 2 * (Hinv @ meat @ Hinv)
    worst = _worst_std(x, cov, weight, flown, params.span)
    planar = np.linalg.matrix_rank(flown, tol=0.5) >= 2
    ready = (np.sum(W > 0, axis=-1) >= params.min_readings) & planar & np.all(well, axis=-1)
    ready &= worst < params.ready_std
    return PointFit(position=x, cov=cov, weight=weight, sigma_eff=sigma_eff, flown=flown,
                    n_eff=n_eff, worst_std=worst, ready=ready)  # fmt: skip


def _worst_std(
    x: FloatArray, cov: FloatArray, weight: FloatArray, flown: FloatArray, span: Span
) -> FloatArray:
    """Largest std, per metre of a small move, of the mixture's predicted change over the
    flown directions (``span = "flown"``) or all (B, K)."""
    dist = np.maximum(np.linalg.norm(x, axis=-1), 1e-12)
    g = x / dist[..., None]  # the change of a small move q is -g . q
    T = np.eye(3) - np.einsum("...i,...j->...ij", g, g)
    Cg = T @ cov @ T / dist[..., None, None] ** 2
    g_bar = np.einsum("bkm,bkmi->bki", weight, g)
    dg = g - g_bar[:, :, None]
    Mx = np.einsum("bkm,bkmij->bkij", weight, Cg + np.einsum("...i,...j->...ij", dg, dg))
    if span == "flown":
        Mx = flown @ Mx @ flown
    return np.asarray(np.sqrt(np.maximum(np.linalg.eigvalsh(Mx)[..., -1], 0.0)))


def mixture_change(fit: PointFit, candidates: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Predicted change ``|x - q| - |x|`` (B, C, K), m, and its variance (B, C, K), m^2,
    mixed over the two modes; NaN where the channel is not ready.

    Examples
    --------
    >>> x = np.array([[[[3.0, 0.0, 0.0], [3.0, 0.0, 0.0]]]])
    >>> fit = PointFit(x, np.zeros((1, 1, 2, 3, 3)), np.full((1, 1, 2), 0.5), np.ones((1, 1)),
    ...                np.eye(3)[None, None], np.full((1, 1), 9.0), np.zeros((1, 1)),
    ...                np.ones((1, 1), bool))
    >>> mixture_change(fit, np.array([[1.0, 0.0, 0.0]]))[0].tolist()
    [[[-1.0]]]
    """
    q = candidates
    mean = np.zeros((fit.ready.shape[0], q.shape[0], fit.ready.shape[1]))
    second = np.zeros_like(mean)
    var = np.zeros_like(mean)
    for mode in range(fit.position.shape[2]):
        xm = fit.position[:, :, mode]
        ch = range_change(xm, q)  # (B, C, K)
        after = xm[:, None] - q[None, :, None]  # (B, C, K, 3)
        v = after / np.maximum(np.linalg.norm(after, axis=-1), 1e-12)[..., None]
        v -= (xm / np.maximum(np.linalg.norm(xm, axis=-1), 1e-12)[..., None])[:, None]
        vm = np.einsum("bcki,bkij,bckj->bck", v, fit.cov[:, :, mode], v)
        w = fit.weight[:, None, :, mode]
        mean += w * ch
        second += w * ch**2
        var += w * vm
    var += np.maximum(second - mean**2, 0.0)
    nan = ~fit.ready[:, None, :]
    return np.where(nan, np.nan, mean), np.where(nan, np.nan, var)


class PointFitPredictor:
    """``point-fit``: :func:`fit_points` behind the :class:`ephemeral.predictors.Predictor`
    protocol; holds the last ``n_readings`` readings with their odometry positions.

    Parameters
    ----------
    n_agents, n_channels : int
    params : PointFitParams
    sigma_range : float or array_like, shape (B,)
        Assumed range noise std (one for all agents or one per agent), m, >= 0: the robust
        loss's scale and the variance's floor.

    Examples
    --------
    >>> p = PointFitPredictor(1, 1, PointFitParams())
    >>> x = np.array([3.0, 1.0, -1.0])
    >>> pos = np.zeros(3)
    >>> for i, step in enumerate([np.zeros(3), *(0.4 * np.eye(3))]):
    ...     pos = pos + step
    ...     p.observe(0.1 * i, [[np.linalg.norm(x - pos)]], [step])
    >>> q = np.array([[0.3, 0.0, 0.0]])
    >>> exact = np.linalg.norm(x - pos - q) - np.linalg.norm(x - pos)
    >>> bool(p.ready[0]), bool(abs(p.predict(q)[0, 0, 0] - exact) < 1e-9)
    (True, True)
    """

    def __init__(
        self, n_agents: int, n_channels: int, params: PointFitParams | None = None,
        sigma_range: float | ArrayLike = 0.0,
    ) -> None:  # fmt: skip
        sig = as_float_array("sigma_range", sigma_range)
        if (
            sig.ndim > 1
            or sig.size not in (1, int(n_agents))
            or not np.all(np.isfinite(sig) & (sig >= 0))
        ):
            raise ValueError(
                "sigma_range must be finite numbers >= 0 m, one or one per agent, "
                f"got {sigma_range!r}"
            )
        init_state(n_agents, n_channels)  # validates B and K
        self.params = params or PointFitParams()
        B, K, N = int(n_agents), int(n_channels), self.params.n_readings
        self.sigma_range: float | FloatArray = float(sig) if sig.ndim == 0 else sig.copy()
        self.pos = np.zeros((B, N, 3))
        self.times = np.full(N, -np.inf)
        self.r = np.full((B, N, K), np.nan)
        self.valid = np.zeros((B, N), dtype=bool)
        self.odo = np.zeros((B, 3))
        self.previous = np.full((B, K), np.nan)
        self.t_last = -np.inf
        self._fit: PointFit | None = None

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
        nothing.

        Raises
        ------
        ShapeError
            ``ranges`` not (B, K) or ``du`` not (B, 3).
        ValueError
            Non-finite ``du``, ``t`` NaN or earlier than the previous ``t``, a negative or
            infinite range.
        """
        rr = as_float_array("ranges", ranges)
        dd = as_float_array("du", du)
        check_shape("ranges", rr, (self.n_agents, self.n_channels))
        check_shape("du", dd, (self.n_agents, 3))
        check_finite("du", dd)
        if not np.isfinite(t) or t < self.t_last:
            raise ValueError(f"t must be finite and not decrease, got {t!r} after {self.t_last}")
        if np.any(np.isinf(rr)) or np.any(rr < 0):
            raise ValueError("ranges must be finite and >= 0 (m) or NaN")
        stored = np.where(rr == self.previous, np.nan, rr) if self.params.skip_repeats else rr
        self.previous = rr.copy()
        self.odo = self.odo + dd
        self.pos = np.concatenate([self.pos[:, 1:], self.odo[:, None]], axis=1)
        self.r = np.concatenate([self.r[:, 1:], stored[:, None]], axis=1)
        self.valid = np.concatenate([self.valid[:, 1:], np.ones((self.n_agents, 1), bool)], 1)
        self.times = np.concatenate([self.times[1:], [float(t)]])
        self.t_last = float(t)
        self._fit = None

    @property
    def fit(self) -> PointFit:
        """The current :class:`PointFit` (cached until the next reading)."""
        if self._fit is None:
            filled = np.isfinite(self.times)
            age = np.zeros(self.times.shape)
            age[filled] = self.t_last - self.times[filled]
            d = self.pos - self.odo[:, None, :]
            self._fit = fit_points(d, np.broadcast_to(age, self.valid.shape), self.r,
                                   self.valid, self.params, self.sigma_range)  # fmt: skip
        return self._fit

    @property
    def ready(self) -> BoolArray:
        """(B,) bool: every channel's fit is ready."""
        return np.asarray(np.all(self.fit.ready, axis=1), dtype=np.bool_)

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) predicted changes, m, for candidates (C, 3) m; NaN where not ready."""
        return mixture_change(self.fit, self._q(candidates))[0]

    def predict_variance(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) variance of :meth:`predict` (mixture of the modes), m^2."""
        return mixture_change(self.fit, self._q(candidates))[1]

    def _q(self, candidates: ArrayLike) -> FloatArray:
        q = as_float_array("candidates", candidates)
        check_shape("candidates", q, (None, 3))
        check_finite("candidates", q)
        return q


def _point_fit(
    n_agents: int, n_channels: int, *, estimator: EstimatorParams, sigma_range: float,
    params: PredictorParams,
) -> PointFitPredictor:  # fmt: skip
    return PointFitPredictor(n_agents, n_channels, PointFitParams(), sigma_range)


REGISTRY.register(PredictorSpec(
    "point-fit", _point_fit, "mp",
    "each neighbour located from its range levels along the own track (robust, two mirror modes)",
))  # fmt: skip
