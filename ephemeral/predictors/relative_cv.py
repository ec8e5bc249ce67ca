"""Range-only relative localisation of moving neighbours: constant-velocity EKF and UKF.

One filter per (agent, channel) on the state ``s = (x, v)``: ``x`` the channel's position
relative to the agent (m, the agent's odometry frame), ``v`` the channel's own velocity (m/s,
same frame). Between two readings ``dt`` apart the agent moved by its own odometry ``du``:

    x' = x + v dt - du,        v' = v + w,        w ~ white acceleration, density q_acc,

or, with a finite velocity correlation time ``vel_tau``, the integrated Ornstein-Uhlenbeck
velocity ``v' = exp(-dt / vel_tau) v + w`` (a neighbour's speed stays bounded, stationary
variance ``q_acc vel_tau / 2`` per axis, instead of growing without limit). Channels that are
known to be fixed (the target beacon, ``static_channels``) are static points, ``x' = x - du``
with no velocity: given a velocity random walk, a fixed target is no longer observable from
the agent's small moves and its filter drifts off.

A reading is ``z = |x| + n``, ``n ~ N(0, sigma_range^2)``. This is the relative-position /
relative-velocity model that range-only swarm localisation flies, here without communication:
the neighbour's motion is estimated, not told. With ``shared`` odometry (the usual UWB-swarm
assumption, a channel the seed's method does not need) each neighbour's own displacement
``du_n`` is known instead, and the model is ``x' = x + du_n - du`` with ``v`` unused.

Range-only filters have no prior bearing. They are started from the agent's own M/P basis
(seed Sec. 2): once the agent's exploration has made M a basis, ``g_j = (M^-1 P)_{., j}`` is the
estimated gradient of range j with respect to the agent's position, ``-x / |x|``; the filter
starts at ``x = -d g / |g|`` with a wide tangential uncertainty. A channel whose normalised
innovation squared stays high is restarted the same way; single readings beyond a gate are
skipped (outliers).

The batched filters are pure functions over ``(..., 6)`` states; :class:`RelativeCVPredictor`
holds them for B agents x K channels behind the :class:`ephemeral.predictors.Predictor`
protocol. Both agree with filterpy's ``ExtendedKalmanFilter`` and ``UnscentedKalmanFilter``
on the same model (the toolkit's tests of this module).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
from numpy.typing import ArrayLike

from ephemeral.choices import check_choice, choices
from ephemeral.errors import as_float_array, check_finite, check_shape
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors.base import BoolArray, FloatArray
from ephemeral.predictors.common import range_change
from ephemeral.predictors.mp import MPPredictor
from ephemeral.predictors.registry import (
    REGISTRY,
    PredictorFactory,
    PredictorParams,
    PredictorSpec,
)

__all__ = [
    "KINDS",
    "CVFilterParams",
    "FilterKind",
    "RelativeCVPredictor",
    "cv_ekf_update",
    "cv_predict",
    "cv_transition",
    "cv_ukf_update",
    "start_from_gradient",
]

#: The relative constant-velocity filter's update: extended or unscented.
FilterKind = Literal["ekf", "ukf"]
KINDS: Final = choices(FilterKind)
_EPS: Final = 1e-9


@dataclass(frozen=True)
class CVFilterParams:
    """Parameters of the constant-velocity range-only filters.

    Attributes
    ----------
    sigma_range : float
        Range noise std assumed, m, > 0.
    q_acc : float
        Spectral density of the neighbour's white acceleration, m^2/s^3, >= 0.
    sigma_du : float
        Std of the own-displacement error per step and axis, m, >= 0.
    init_bearing_std : float
        Tangential std at the start, as an angle, rad, > 0 (the M/P gradient's direction error).
    init_vel_std : float
        Velocity std at the start, m/s, > 0.
    gate : float
        A reading whose normalised innovation squared exceeds this is skipped, > 0 (9: 3 sigma).
    nis_window : int
        Readings averaged for the restart test, >= 1.
    nis_restart : float
        Restart a channel when its mean NIS over ``nis_window`` readings exceeds this, > 0.
    ready_std : float
        A channel is ready when its position std (sqrt of the largest eigenvalue) is below
        this, m, > 0.
    vel_tau : float
        Correlation time of the neighbour's velocity, s, > 0; ``inf`` (the default) is the
        constant-velocity (Wiener) model.
    """

    sigma_range: float = 0.1
    q_acc: float = 0.5
    sigma_du: float = 0.0
    init_bearing_std: float = 0.5
    init_vel_std: float = 0.3
    gate: float = 16.0
    nis_window: int = 17
    nis_restart: float = 4.0
    ready_std: float = 1.0
    vel_tau: float = np.inf

    def __post_init__(self) -> None:
        if not self.vel_tau > 0:
            raise ValueError(f"vel_tau must be > 0 s (inf: constant velocity), "
                             f"got {self.vel_tau!r}")
        for name in ("sigma_range", "init_bearing_std", "init_vel_std", "gate", "nis_restart",
                     "ready_std"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        for name in ("q_acc", "sigma_du"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        if isinstance(self.nis_window, bool) or int(self.nis_window) != self.nis_window or (
            self.nis_window < 1
        ):
            raise ValueError(f"nis_window must be an integer >= 1, got {self.nis_window!r}")


def cv_transition(
    dt: float, q_acc: float, sigma_du: float, vel_tau: float = np.inf
) -> tuple[FloatArray, FloatArray]:
    """Transition matrix F (6, 6) and process noise Q (6, 6) of one step of ``dt`` s.

    With ``vel_tau = inf``, ``Q`` is the white-acceleration (continuous Wiener) form
    ``q_acc [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]]``. With a finite ``vel_tau`` (s) the
    velocity is an Ornstein-Uhlenbeck process ``dv = -v / tau dt + sqrt(q_acc) dW``; with
    ``a = exp(-dt / tau)`` and ``s2 = q_acc tau / 2`` (its stationary variance, m^2/s^2),
    ``F = [[I, tau (1 - a) I], [0, a I]]`` and, exactly,
    ``Q_vv = s2 (1 - a^2)``, ``Q_xv = s2 tau (1 - a)^2``,
    ``Q_xx = s2 tau^2 (2 dt / tau - 3 + 4 a - a^2)``, which tend to the Wiener form as
    ``tau -> inf``. ``sigma_du^2`` is added on the position in both.

    Examples
    --------
    >>> F, Q = cv_transition(0.5, 1.0, 0.0)
    >>> float(F[0, 3]), round(float(Q[0, 0]), 6), float(Q[3, 3])
    (0.5, 0.041667, 0.5)
    >>> F, Q = cv_transition(0.5, 1.0, 0.0, vel_tau=1e6)
    >>> round(float(F[0, 3]), 6), round(float(Q[0, 0]), 6), round(float(Q[3, 3]), 6)
    (0.5, 0.041667, 0.5)
    """
    eye = np.eye(3)
    if np.isinf(vel_tau):
        f_xv, f_vv = dt, 1.0
        q_xx, q_xv, q_vv = dt**3 / 3, dt**2 / 2, dt
    else:
        e = dt / vel_tau
        half = vel_tau / 2.0  # s2 / q_acc
        f_xv, f_vv = -vel_tau * np.expm1(-e), np.exp(-e)
        q_vv = -half * np.expm1(-2.0 * e)
        q_xv = half * vel_tau * np.expm1(-e) ** 2
        # 2e - 3 + 4a - a^2 cancels for small e: its series there
        poly = (2.0 * e + 4.0 * np.expm1(-e) - np.expm1(-2.0 * e) if e > 1e-2
                else e**3 * (2.0 / 3.0 - e / 2.0 + 7.0 * e**2 / 30.0 - e**3 / 12.0))
        q_xx = half * vel_tau**2 * poly
    F = np.block([[eye, f_xv * eye], [np.zeros((3, 3)), f_vv * eye]])
    Q = q_acc * np.block([[q_xx * eye, q_xv * eye], [q_xv * eye, q_vv * eye]])
    Q[:3, :3] += sigma_du**2 * eye
    return F, Q


def cv_predict(
    s: FloatArray, P: FloatArray, du: FloatArray, F: FloatArray, Q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Prediction step, batched and pure: ``s <- F s - (du, 0)``, ``P <- F P F^T + Q``.

    Parameters
    ----------
    s : (..., K, 6) float
        States (x in m, v in m/s).
    P : (..., K, 6, 6) float
        Covariances.
    du : (..., 3) float
        Own displacement of each agent since the last step, m.
    F, Q : (6, 6) or (K, 6, 6) float
        From :func:`cv_transition`, shared by every channel or one per channel.
    """
    s_new = np.einsum("...ij,...j->...i", F, s)
    s_new[..., :3] -= du[..., None, :]
    return s_new, F @ P @ np.swapaxes(F, -1, -2) + Q


def _gated(
    z: FloatArray, y: FloatArray, S: FloatArray, gate: float
) -> tuple[BoolArray, FloatArray]:
    nis = np.where(np.isfinite(z), y**2 / S, np.nan)
    return np.isfinite(z) & (nis <= gate), nis


def cv_ekf_update(
    s: FloatArray, P: FloatArray, z: FloatArray, r: float, gate: float = np.inf
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """EKF range update ``z = |x| + n`` (Joseph form) with an NIS gate; batched and pure.

    Parameters
    ----------
    s : (..., 6) float
    P : (..., 6, 6) float
    z : (...) float
        Ranges, m; NaN (missing) or a reading beyond the gate leaves that filter unchanged.
    r : float
        Range noise variance, m^2.
    gate : float
        NIS above which the reading is skipped.

    Returns
    -------
    s, P, nis
        Updated state and covariance; the normalised innovation squared (NaN where missing),
        computed before gating.

    Examples
    --------
    >>> s = np.array([[2.0, 0, 0, 0, 0, 0]])
    >>> s1, P1, nis = cv_ekf_update(s, np.eye(6)[None], np.array([2.5]), 1.0)
    >>> s1[0, :3].tolist(), float(nis[0])
    ([2.25, 0.0, 0.0], 0.125)
    """
    rng_hat = np.linalg.norm(s[..., :3], axis=-1)
    H = np.zeros(s.shape)
    H[..., :3] = s[..., :3] / np.maximum(rng_hat, _EPS)[..., None]
    PH = np.einsum("...ij,...j->...i", P, H)
    S = np.einsum("...i,...i->...", H, PH) + r
    y = z - rng_hat
    ok, nis = _gated(z, y, S, gate)
    K = PH / S[..., None]
    s_new = s + K * np.where(ok, y, 0.0)[..., None]
    I_KH = np.eye(6) - np.einsum("...i,...j->...ij", K, H)
    P_new = I_KH @ P @ np.swapaxes(I_KH, -1, -2) + r * np.einsum("...i,...j->...ij", K, K)
    return s_new, np.where(ok[..., None, None], P_new, P), nis


def _sigma_weights(n: int, alpha: float, beta: float, kappa: float) -> tuple[
    float, FloatArray, FloatArray
]:
    """Merwe's scaled sigma-point weights: lambda, mean weights, covariance weights (2n+1)."""
    lam = alpha**2 * (n + kappa) - n
    wm = np.full(2 * n + 1, 1.0 / (2 * (n + lam)))
    wc = wm.copy()
    wm[0] = lam / (n + lam)
    wc[0] = lam / (n + lam) + (1 - alpha**2 + beta)
    return lam, wm, wc


_ALPHA, _BETA, _KAPPA = 0.5, 2.0, 0.0


def _psd(P: FloatArray) -> FloatArray:
    """``P`` symmetrised and, where rounding made it indefinite, its eigenvalues floored."""
    n = P.shape[-1]
    sym = 0.5 * (P + np.swapaxes(P, -1, -2)) + 1e-12 * np.eye(n)
    try:
        np.linalg.cholesky(sym)
        return sym
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(sym)
        out: FloatArray = np.einsum("...ij,...j,...kj->...ik", V, np.maximum(w, 1e-12), V)
        return out


def cv_ukf_update(
    s: FloatArray, P: FloatArray, z: FloatArray, r: float, gate: float = np.inf
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Unscented range update (Merwe scaled sigma points, alpha 0.5, beta 2, kappa 0).

    Same arguments and returns as :func:`cv_ekf_update`. The prediction step is linear, so
    :func:`cv_predict` serves both filters exactly.
    """
    n = s.shape[-1]
    lam, wm, wc = _sigma_weights(n, _ALPHA, _BETA, _KAPPA)
    L = np.linalg.cholesky((n + lam) * _psd(P))  # (..., n, n), columns are the offsets
    offsets = np.swapaxes(L, -1, -2)  # rows
    sig = np.concatenate(
        [s[..., None, :], s[..., None, :] + offsets, s[..., None, :] - offsets], axis=-2
    )  # (..., 2n+1, n)
    zs = np.linalg.norm(sig[..., :3], axis=-1)  # (..., 2n+1)
    z_hat = np.einsum("k,...k->...", wm, zs)
    dz = zs - z_hat[..., None]
    ds = sig - s[..., None, :]
    S = np.einsum("k,...k->...", wc, dz**2) + r
    Pxz = np.einsum("k,...ki,...k->...i", wc, ds, dz)
    y = z - z_hat
    ok, nis = _gated(z, y, S, gate)
    K = Pxz / S[..., None]
    s_new = s + K * np.where(ok, y, 0.0)[..., None]
    P_new = P - S[..., None, None] * np.einsum("...i,...j->...ij", K, K)
    return s_new, np.where(ok[..., None, None], P_new, P), nis


def start_from_gradient(
    d: FloatArray, g: FloatArray, params: CVFilterParams
) -> tuple[FloatArray, FloatArray]:
    """Initial states and covariances from ranges and estimated range gradients.

    Parameters
    ----------
    d : (...) float
        Current ranges, m.
    g : (..., 3) float
        Estimated gradient of each range with respect to the agent's own position (the M/P
        basis transform of the unit moves), dimensionless; its direction is ``-x / |x|``.
    params : CVFilterParams

    Returns
    -------
    s : (..., 6) float
        ``x = -d g / |g|``, ``v = 0``.
    P : (..., 6, 6) float
        ``sigma_range^2`` along the line of sight, ``(d init_bearing_std)^2`` across it,
        ``init_vel_std^2`` on each velocity axis.

    Examples
    --------
    >>> s, P = start_from_gradient(np.array([2.0]), np.array([[-0.9, 0.0, 0.0]]), CVFilterParams())
    >>> (s[0, :3] + 0.0).tolist()  # + 0.0: the zeros print without a sign
    [2.0, 0.0, 0.0]
    """
    norm = np.linalg.norm(g, axis=-1)
    u = -g / np.maximum(norm, _EPS)[..., None]
    x = d[..., None] * u
    eye = np.eye(3)
    radial = np.einsum("...i,...j->...ij", u, u)
    tang = d**2 * params.init_bearing_std**2
    Pxx = params.sigma_range**2 * radial + tang[..., None, None] * (eye - radial)
    P = np.zeros((*d.shape, 6, 6))
    P[..., :3, :3] = Pxx
    P[..., 3:, 3:] = params.init_vel_std**2 * eye
    s = np.concatenate([x, np.zeros_like(x)], axis=-1)
    return s, P


class RelativeCVPredictor:
    """Range-only constant-velocity filters for B agents x K channels (Predictor protocol).

    Parameters
    ----------
    n_agents, n_channels : int
        B and K (neighbours, then the target).
    estimator : EstimatorParams
        Parameters of the internal M/P basis that starts the filters (the agent's own).
    params : CVFilterParams
    kind : {"ekf", "ukf"}
        Linearised or unscented range update.
    shared : bool
        Neighbours share their own odometry displacement (set with :meth:`share_odometry`
        before each :meth:`observe`); the velocity states are then unused.
    static_channels : int
        The last ``static_channels`` channels measure fixed points (the target beacon): their
        velocity is zero and carries no process noise, >= 0.
    """

    def __init__(
        self,
        n_agents: int,
        n_channels: int,
        estimator: EstimatorParams,
        params: CVFilterParams,
        kind: FilterKind = "ekf",
        shared: bool = False,
        static_channels: int = 0,
    ) -> None:
        check_choice("kind", kind, FilterKind)
        if not 0 <= int(static_channels) <= n_channels:
            raise ValueError(
                f"static_channels must be in [0, n_channels={n_channels}], got {static_channels}"
            )
        self.params, self.kind, self.shared = params, kind, bool(shared)
        self._mp = MPPredictor(n_agents, n_channels, estimator)
        b, k = self._mp.n_agents, self._mp.n_channels
        self.static = np.arange(k) >= k - int(static_channels)  # (K,) fixed points
        self.s = np.full((b, k, 6), np.nan)
        self.P = np.zeros((b, k, 6, 6))
        self.active = np.zeros((b, k), dtype=np.bool_)
        self._nis = np.zeros((b, k, params.nis_window))
        self._n_nis = np.zeros((b, k), dtype=np.int64)
        self.n_restarts = np.zeros((b, k), dtype=np.int64)  # drops by the NIS test
        self._t_last = np.nan
        self._du_channels: FloatArray | None = None

    @property
    def n_agents(self) -> int:
        """Batch size B."""
        return self._mp.n_agents

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return self._mp.n_channels

    def share_odometry(self, du_channels: ArrayLike) -> None:
        """Each channel's own displacement since the last reading, (B, K, 3) m (shared mode).

        Static channels (the target) pass zeros.
        """
        d = as_float_array("du_channels", du_channels)
        check_shape("du_channels", d, (self.n_agents, self.n_channels, 3))
        check_finite("du_channels", d)
        self._du_channels = d

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> None:
        """Predict every active filter with ``du``, update it with ``ranges``, start or
        restart channels from the M/P basis; rejected input changes nothing."""
        t_f = float(t)
        if not np.isfinite(t_f) or t_f < self._t_last:
            raise ValueError(f"t must be finite and not decrease, got {t}")
        if self.shared and self._du_channels is None:
            raise ValueError("shared odometry: call share_odometry before observe")
        self._mp.observe(t_f, ranges, du)  # validates ranges and du
        r = as_float_array("ranges", ranges)
        d = as_float_array("du", du)
        dt = 0.0 if not np.isfinite(self._t_last) else t_f - self._t_last
        self._t_last = t_f
        p = self.params
        if self.shared:
            assert self._du_channels is not None
            rel = self._du_channels - d[:, None, :]
            s = self.s.copy()
            s[..., :3] += rel
            F, Q = cv_transition(0.0, 0.0, p.sigma_du)
            P = self.P + Q
            self._du_channels = None
        else:
            F, Q = self._transitions(dt)
            s, P = cv_predict(self.s, self.P, d, F, Q)
        update = cv_ekf_update if self.kind == "ekf" else cv_ukf_update
        z = np.where(self.active, r, np.nan)
        s_u, P_u, nis = update(np.nan_to_num(s), np.where(self.active[..., None, None], P,
                                                           np.eye(6)), z, p.sigma_range**2,
                               p.gate)
        self.s = np.where(self.active[..., None], s_u, np.nan)
        self.P = np.where(self.active[..., None, None], P_u, self.P)
        self._track_nis(nis)
        self._start(r)

    def _transitions(self, dt: float) -> tuple[FloatArray, FloatArray]:
        """(K, 6, 6) transitions and process noises: the moving model, or for static
        channels ``x' = x - du`` with the velocity held at zero."""
        p = self.params
        F, Q = cv_transition(dt, p.q_acc, p.sigma_du, p.vel_tau)
        F_fix, Q_fix = np.eye(6), np.zeros((6, 6))
        F_fix[3:, 3:] = 0.0
        Q_fix[:3, :3] = p.sigma_du**2 * np.eye(3)
        pick = self.static[:, None, None]
        return np.where(pick, F_fix, F), np.where(pick, Q_fix, Q)

    def _track_nis(self, nis: FloatArray) -> None:
        """Rolling mean NIS per channel; channels far above it are dropped for a restart."""
        w = self.params.nis_window
        seen = np.isfinite(nis) & self.active
        slot = self._n_nis % w
        b, k = np.nonzero(seen)
        self._nis[b, k, slot[b, k]] = nis[b, k]
        self._n_nis = np.where(seen, self._n_nis + 1, self._n_nis)
        full = self._n_nis >= w
        mean = self._nis.mean(axis=-1)
        drop = self.active & full & (mean > self.params.nis_restart)
        self.active &= ~drop
        self.n_restarts += drop
        self._n_nis = np.where(drop, 0, self._n_nis)

    def _start(self, r: FloatArray) -> None:
        """Start inactive channels of agents whose M/P basis is ready, from its gradient."""
        todo = ~self.active & self._mp.ready[:, None] & np.isfinite(r)
        if not todo.any():
            return
        grad = self._mp.predict(np.eye(3))  # (B, 3, K): row i = change per metre along e_i
        g = np.swapaxes(grad, 1, 2)  # (B, K, 3)
        ok = todo & np.isfinite(g).all(axis=-1) & (np.linalg.norm(np.nan_to_num(g), axis=-1) > 0.1)
        if not ok.any():
            return
        s0, P0 = start_from_gradient(np.where(ok, r, 1.0), np.nan_to_num(g), self.params)
        P0[:, self.static, 3:, 3:] = 0.0  # fixed points have no velocity
        self.s = np.where(ok[..., None], s0, self.s)
        self.P = np.where(ok[..., None, None], P0, self.P)
        self.active |= ok
        self._n_nis = np.where(ok, 0, self._n_nis)

    def channel_ready(self) -> BoolArray:
        """(B, K) bool: active with a position std below ``ready_std``."""
        eig = np.linalg.eigvalsh(np.where(self.active[..., None, None], self.P[..., :3, :3],
                                          np.eye(3)))
        return self.active & (np.sqrt(np.maximum(eig[..., -1], 0.0)) < self.params.ready_std)

    @property
    def ready(self) -> BoolArray:
        """(B,) bool: every channel is ready."""
        return np.asarray(np.all(self.channel_ready(), axis=1))

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) range changes ``|x - q| - |x|``, m; NaN for channels not started."""
        x = np.where(self.active[..., None], self.s[..., :3], np.nan)
        return range_change(x, candidates)

    def positions(self) -> FloatArray:
        """(B, K, 3) estimated relative positions, m (NaN where not started)."""
        return np.where(self.active[..., None], self.s[..., :3], np.nan)


def _factory(kind: FilterKind, shared: bool) -> PredictorFactory:
    def build(
        n_agents: int, n_channels: int, *, estimator: EstimatorParams, sigma_range: float,
        params: PredictorParams,
    ) -> RelativeCVPredictor:  # fmt: skip
        if shared:  # the neighbours' motion is told: no velocity model
            cv = CVFilterParams(
                sigma_range=sigma_range, sigma_du=params.shared_sigma_du,
                ready_std=params.filter_ready_std,
            )  # fmt: skip
            fixed = 0
        else:
            cv = CVFilterParams(
                sigma_range=sigma_range, q_acc=params.q_acc, ready_std=params.filter_ready_std,
                vel_tau=params.vel_tau,
            )  # fmt: skip
            fixed = 1 if params.static_target else 0  # the target: the last channel
        return RelativeCVPredictor(
            n_agents, n_channels, estimator, cv, kind=kind, shared=shared, static_channels=fixed
        )

    return build


_MOVING = ("q_acc", "filter_ready_std", "vel_tau", "static_target")
REGISTRY.register(PredictorSpec(
    "ekf", _factory("ekf", False), "baseline",
    "constant-velocity range-only EKF per neighbour, started from the M/P basis",
    reads=_MOVING, tags=frozenset({"compared"}),
))  # fmt: skip
REGISTRY.register(PredictorSpec(
    "ukf", _factory("ukf", False), "baseline", "the same filter with the unscented update",
    reads=_MOVING, tags=frozenset({"compared"}),
))  # fmt: skip
REGISTRY.register(PredictorSpec(
    "ekf-shared", _factory("ekf", True), "baseline",
    "the EKF told each neighbour's own displacement (needs communication)",
    reads=("shared_sigma_du", "filter_ready_std"), tags=frozenset({"compared"}),
))  # fmt: skip
