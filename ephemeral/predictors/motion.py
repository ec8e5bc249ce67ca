"""A predictor built for moving neighbours: each channel's neighbour filtered under a stated
motion law, by a bank of extended Kalman filters started in every direction.

The M/P family predicts the change of a range under an own displacement (seed Eq. 11) from
the readings along the own path; among moving neighbours part of every range change is the
neighbour's own motion, which the windows attribute to the own move. This predictor keeps,
per channel, the neighbour's offset ``y``, velocity ``v`` and home point ``c`` relative to
the agent (odometry frame, m, m/s, m) under the law of
:class:`ephemeral.motion_bound.NeighbourMotion` (velocity correlation time ``tau``,
stationary speed ``sigma_v`` per axis, pull ``omega`` to the home point): between readings
the state moves by the law's exact discrete step and the home point by minus the own
displacement; each reading is an extended-Kalman update with the range ``|y + c|``. It
carries the neighbour's velocity (hence each channel's range rate) from window to window,
forgetting it at the rate ``1 / tau`` of the law.

A range alone does not say in which direction the neighbour is, and one filter started in a
wrong direction does not recover (the readings of a short own path are nearly as well
explained by a neighbour elsewhere). So each channel starts, at its first reading, a bank of
``n_directions`` filters with the neighbour at that range along directions spread evenly on
the sphere (a Fibonacci lattice), each with the home point's std ``seed_std`` times the
range; every filter accumulates the log-likelihood of its innovations, and the channel
predicts with the most likely one. An agent is ready once every measured channel has been
filtered for ``ready_after`` s.

Registered as ``"motion-filter"`` in :data:`ephemeral.predictors.REGISTRY` with the default
:class:`MotionFilterParams` (the law fitted to the closed-loop flock's relative motion,
``papers/figures/curves/neighbour_motion_fit.json``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ephemeral.errors import as_float_array, check_finite, check_shape
from ephemeral.estimator.state import EstimatorParams, init_state
from ephemeral.motion_bound import NeighbourMotion, motion_change_crlb
from ephemeral.predictors.base import BoolArray, FloatArray
from ephemeral.predictors.registry import REGISTRY, PredictorParams, PredictorSpec

__all__ = ["MotionFilterParams", "MotionFilterPredictor", "sphere_directions"]

_RANGE_FLOOR = 0.01  # m: the filter's range noise std is never taken below this


def sphere_directions(n: int) -> FloatArray:
    """``n`` unit vectors spread evenly on the sphere (Fibonacci lattice), (n, 3).

    Examples
    --------
    >>> d = sphere_directions(32)
    >>> d.shape, bool(np.allclose(np.linalg.norm(d, axis=1), 1.0))
    ((32, 3), True)
    """
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    rho = np.sqrt(1.0 - z**2)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


@dataclass(frozen=True)
class MotionFilterParams:
    """Parameters of the motion filter.

    Attributes
    ----------
    tau : float
        Velocity correlation time of the neighbours' law, s, > 0.
    sigma_v : float
        Stationary velocity std per axis, m/s, >= 0.
    omega : float
        Pull towards the home point, rad/s, >= 0.
    n_directions : int
        Filters per channel, started along that many directions, >= 1.
    seed_std : float
        Std of each axis of a filter's starting home point, as a fraction of the first
        range, > 0.
    ready_after : float
        Time a channel is filtered before it counts as ready, s, >= 0.

    Raises
    ------
    ValueError
        A value outside its range.
    """

    tau: float = 0.5
    sigma_v: float = 0.2164
    omega: float = 0.85
    n_directions: int = 32
    seed_std: float = 0.45
    ready_after: float = 2.0

    def __post_init__(self) -> None:
        NeighbourMotion(tau=self.tau, sigma_v=self.sigma_v, omega=self.omega)  # validates
        if int(self.n_directions) != self.n_directions or self.n_directions < 1:
            raise ValueError(f"n_directions must be an integer >= 1, got {self.n_directions!r}")
        if not (np.isfinite(self.seed_std) and self.seed_std > 0.0):
            raise ValueError(f"seed_std must be finite and > 0, got {self.seed_std!r}")
        if not (np.isfinite(self.ready_after) and self.ready_after >= 0.0):
            raise ValueError(f"ready_after must be finite and >= 0 (s), got {self.ready_after!r}")

    @property
    def motion(self) -> NeighbourMotion:
        """The law (its home-point prior is replaced per filter at the start)."""
        return NeighbourMotion(tau=self.tau, sigma_v=self.sigma_v, omega=self.omega)


class MotionFilterPredictor:
    """Per-channel bank of filters of the neighbour under a motion law (module docstring).

    Parameters
    ----------
    n_agents, n_channels : int
    est_params : EstimatorParams
        Not read (the filter has no windows); kept for the registry's factory signature.
    params : MotionFilterParams
    sigma_range : float
        Range noise std, m, >= 0 (the filter uses at least 0.01 m).

    Examples
    --------
    >>> p = MotionFilterPredictor(1, 1, EstimatorParams(), MotionFilterParams(sigma_v=0.0))
    >>> x, pos = np.array([2.0, 1.0, -1.0]), np.zeros(3)
    >>> for i in range(300):
    ...     step = 0.02 * np.array([np.cos(i / 9), np.sin(i / 15), np.sin(i / 12)])
    ...     pos = pos + step
    ...     p.observe(0.02 * i, [[np.linalg.norm(x - pos)]], [step])
    >>> q = np.array([[0.3, 0.0, 0.0]])
    >>> exact = np.linalg.norm(x - pos - q) - np.linalg.norm(x - pos)
    >>> bool(p.ready[0]), bool(abs(p.predict(q)[0, 0, 0] - exact) < 1e-2)
    (True, True)
    """

    def __init__(
        self, n_agents: int, n_channels: int, est_params: EstimatorParams,
        params: MotionFilterParams, sigma_range: float = 0.0,
    ) -> None:  # fmt: skip
        if not (np.isfinite(sigma_range) and sigma_range >= 0.0):
            raise ValueError(f"sigma_range must be a finite number >= 0 m, got {sigma_range!r}")
        init_state(n_agents, n_channels)  # validates B and K
        B, K, M = int(n_agents), int(n_channels), int(params.n_directions)
        self.params, self.sigma_range = params, float(sigma_range)
        self.r2 = max(self.sigma_range, _RANGE_FLOOR) ** 2
        self.dirs = sphere_directions(M)
        self.s = np.zeros((B, K, M, 9))
        self.P = np.zeros((B, K, M, 9, 9))
        self.loglik = np.zeros((B, K, M))
        self.t_start = np.full((B, K), np.inf)
        self.t_last = -np.inf
        self._dt = float("nan")
        self._FQ: tuple[FloatArray, FloatArray] | None = None

    @property
    def n_agents(self) -> int:
        """Batch size B."""
        return int(self.s.shape[0])

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return int(self.s.shape[1])

    def _transition(self, dt: float) -> tuple[FloatArray, FloatArray]:
        if self._FQ is None or dt != self._dt:
            self._FQ, self._dt = self.params.motion.discrete(dt), dt
        return self._FQ

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> None:
        """Move every started filter by the law and ``-du``, update it with its reading,
        start the banks of channels read for the first time; rejected input changes nothing."""
        rr = as_float_array("ranges", ranges)
        dd = as_float_array("du", du)
        check_shape("ranges", rr, (self.n_agents, self.n_channels))
        check_shape("du", dd, (self.n_agents, 3))
        check_finite("du", dd)
        if not np.isfinite(t) or t < self.t_last:
            raise ValueError(f"t must be finite and not decrease, got {t!r} after {self.t_last}")
        if np.any(np.isinf(rr)) or np.any(rr < 0):
            raise ValueError("ranges must be finite and >= 0 (m) or NaN")
        dt = float(t) - self.t_last
        self.t_last = float(t)
        started = np.isfinite(self.t_start)
        if np.any(started) and np.isfinite(dt) and dt > 0.0:
            F, Q = self._transition(dt)
            self.s = self.s @ F.T
            self.P = F @ self.P @ F.T + Q
        self.s[..., 6:] -= dd[:, None, None, :]
        self._update(rr, started)
        self._start(rr, float(t), started)

    def _update(self, rr: FloatArray, started: BoolArray) -> None:
        """Extended-Kalman update of every filter of the started channels with a reading."""
        use = started & np.isfinite(rr)
        if not np.any(use):
            return
        x = self.s[..., :3] + self.s[..., 6:]
        d = np.maximum(np.linalg.norm(x, axis=-1), 1e-9)
        e = x / d[..., None]
        H = np.concatenate([e, np.zeros_like(e), e], axis=-1)
        PH = np.einsum("bkmij,bkmj->bkmi", self.P, H)
        S = np.einsum("bkmi,bkmi->bkm", H, PH) + self.r2
        innov = np.nan_to_num(rr)[..., None] - d
        u = use[..., None]
        self.loglik += np.where(u, -0.5 * (innov**2 / S + np.log(S)), 0.0)
        gain = PH / S[..., None]
        self.s = self.s + np.where(u[..., None], gain * innov[..., None], 0.0)
        upd = self.P - np.einsum("bkmi,bkmj->bkmij", gain, PH)
        P = np.where(u[..., None, None], upd, self.P)
        self.P = 0.5 * (P + np.swapaxes(P, -1, -2))

    def _start(self, rr: FloatArray, t: float, started: BoolArray) -> None:
        """Start the bank of every channel read now for the first time."""
        new = ~started & np.isfinite(rr)
        if not np.any(new):
            return
        r0 = np.nan_to_num(rr)[..., None, None]
        s0 = np.zeros_like(self.s)
        s0[..., 6:] = r0 * self.dirs[None, None]
        prior = self.params.motion.prior_covariance()
        P0 = np.broadcast_to(prior, self.P.shape).copy()
        P0[..., 6:, 6:] = (self.params.seed_std * r0[..., None]) ** 2 * np.eye(3)
        self.s = np.where(new[..., None, None], s0, self.s)
        self.P = np.where(new[..., None, None, None], P0, self.P)
        self.loglik = np.where(new[..., None], 0.0, self.loglik)
        self.t_start = np.where(new, t, self.t_start)

    def _best(self) -> tuple[FloatArray, FloatArray]:
        """State (B, K, 9) and covariance (B, K, 9, 9) of each channel's most likely filter."""
        idx = np.argmax(self.loglik, axis=-1)[..., None]
        s = np.take_along_axis(self.s, idx[..., None], axis=2)[:, :, 0]
        P = np.take_along_axis(self.P, idx[..., None, None], axis=2)[:, :, 0]
        return s, P

    @property
    def ready(self) -> BoolArray:
        """(B,) bool: every channel has been filtered for ``ready_after`` s."""
        ok = self.t_last - self.t_start >= self.params.ready_after
        return np.asarray(np.all(ok, axis=1), dtype=np.bool_)

    def _q(self, candidates: ArrayLike) -> FloatArray:
        q = as_float_array("candidates", candidates)
        check_shape("candidates", q, (None, 3))
        check_finite("candidates", q)
        return q

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) predicted changes ``|x - q| - |x|``, m, ``x = y + c`` of the most likely
        filter; NaN for agents that are not ready."""
        q = self._q(candidates)
        s, _ = self._best()
        x = s[..., :3] + s[..., 6:]
        after = np.linalg.norm(x[:, None, :, :] - q[None, :, None, :], axis=-1)
        out = after - np.linalg.norm(x, axis=-1)[:, None, :]
        return np.asarray(np.where(self.ready[:, None, None], out, np.nan))

    def predict_variance(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) first-order variance of :meth:`predict`, m^2 (the most likely filter's
        covariance mapped by the change's gradient); NaN where not ready."""
        q = self._q(candidates)
        s, P = self._best()
        x = s[..., :3] + s[..., 6:]
        x = np.where(np.linalg.norm(x, axis=-1, keepdims=True) > 0, x, 1.0)
        var = np.swapaxes(motion_change_crlb(P, x, q), 1, 2)
        return np.asarray(np.where(self.ready[:, None, None], var, np.nan))


def _motion_filter(
    n_agents: int, n_channels: int, *, estimator: EstimatorParams, sigma_range: float,
    params: PredictorParams,
) -> MotionFilterPredictor:  # fmt: skip
    return MotionFilterPredictor(
        n_agents, n_channels, estimator, MotionFilterParams(), sigma_range
    )


REGISTRY.register(PredictorSpec(
    "motion-filter", _motion_filter, "mp",
    "each neighbour filtered under the flock's motion law, seeded by the range field",
))  # fmt: skip
