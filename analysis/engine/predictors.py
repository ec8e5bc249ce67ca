"""The closed loop's predictor (``search.predictor``), and the predictor only the experiments use.

The simulation (:func:`analysis.engine.loop.simulate`) asks a predictor once per SPC tick for all
B agents of all runs: it feeds the readings with ``Predictor.observe`` and, for agents that
are ready, takes the predicted range changes of every candidate from ``Predictor.predict``
instead of the seed's M/P basis (Sec. 2.1, Eqs. 4-11). Channels are the simulation's: the
first K-1 are neighbours, the last is the target. :func:`closed_loop_predictor` builds the one
the config names from :data:`ephemeral.predictors.REGISTRY`.

This module registers one more entry there when :mod:`analysis` is imported:

``"ekf-static"``
    One range-only EKF per (agent, channel) on the relative position ``x = p_channel - p_self``
    in the agent's odometry frame (static-point model plus a random walk; the target is a
    static point too), the earlier baseline of the closed-loop comparison. The maths is that
    of :func:`analysis.baselines.ekf_predict` and :func:`analysis.baselines.ekf_update`,
    batched over all B x K filters (the filterpy bank loops in Python and is far too slow
    here). A filter has no prior: each agent keeps a rolling buffer of ``n_buffer`` own
    odometry positions (one every ``s_thr / 2`` of motion) with the ranges read there, and a
    channel is started by linear trilateration (:func:`analysis.baselines.trilaterate`) once
    the buffered positions span 3-D space and the trilaterated point agrees with the current
    reading. A channel whose innovation is grossly inconsistent (NIS above ``nis_reset``) is
    dropped and started again from the buffer.

All state holders are thin: the arithmetic is in the module's pure functions.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from analysis.baselines import RangeFilterParams, ekf_predict, ekf_update, trilaterate
from ephemeral._deprecated import moved
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors import REGISTRY, Predictor, PredictorParams, PredictorSpec
from ephemeral.predictors.common import check_reading, range_change

if TYPE_CHECKING:
    from analysis.engine.config import SimConfig

__all__ = [
    "SIGMA_FLOOR",
    "EKFBankParams",
    "EKFPredictor",
    "buffer_push",
    "closed_loop_predictor",
    "ekf_bank_step",
    "start_channels",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: Range noise std the closed loop's predictors assume at the least, m: the filters need a
#: positive range variance even for noiseless ranges.
SIGMA_FLOOR = 0.01


# --------------------------------------------------------------------------------------
# Range-only EKF bank
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EKFBankParams:
    """Parameters of the batched range-only EKF predictor.

    Attributes
    ----------
    filter : RangeFilterParams
        Range noise std (m), process noise spectral density ``q_rate`` (m^2/s: neighbours move,
        so it is larger than for a static scene) and displacement error (m).
    sample_spacing : float
        Own motion between two buffered samples, m. > 0.
    n_buffer : int
        Buffered samples used by the trilateration, >= 4.
    min_spread : float
        Smallest standard deviation of the buffered positions along any axis, m, for the
        trilateration to be trusted (rejects coplanar and collinear buffers). > 0.
    init_std : float
        Initial standard deviation of a started channel per axis, m. > 0.
    gate : float
        A trilaterated point is accepted only if its distance differs from the current
        reading by less than ``gate``, m. > 0.
    nis_reset : float
        Normalised innovation squared above which a channel is dropped and restarted. > 0.
    """

    filter: RangeFilterParams = field(default_factory=lambda: RangeFilterParams(q_rate=0.02))
    sample_spacing: float = 0.175
    n_buffer: int = 8
    min_spread: float = 0.02
    init_std: float = 0.5
    gate: float = 1.0
    nis_reset: float = 50.0

    def __post_init__(self) -> None:
        for name in ("sample_spacing", "min_spread", "init_std", "gate", "nis_reset"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if self.n_buffer < 4:
            raise ValueError(f"n_buffer must be >= 4 (trilateration in 3-D), got {self.n_buffer}")


def ekf_bank_step(
    x: FloatArray,
    P: FloatArray,
    active: BoolArray,
    du: FloatArray,
    ranges: FloatArray,
    q: float,
    r: float,
    nis_reset: float,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Predict with ``du`` and update with ``ranges`` every active filter; pure.

    Parameters
    ----------
    x : ndarray, shape (B, K, 3)
        Relative positions, m (NaN where inactive).
    P : ndarray, shape (B, K, 3, 3)
        Covariances, m^2.
    active : ndarray, shape (B, K), bool
        Started filters.
    du : ndarray, shape (B, 3)
        Own displacement since the last step, m (odometry frame).
    ranges : ndarray, shape (B, K)
        Ranges, m; NaN skips that filter's update (its prediction still runs).
    q, r : float
        Process-noise variance per axis for this step (m^2) and range-noise variance (m^2).
    nis_reset : float
        Filters whose normalised innovation squared exceeds it become inactive.

    Returns
    -------
    (x, P, active) : new arrays; inactive filters keep their input values.

    Examples
    --------
    >>> x0, P0 = np.array([[[2.0, 0.0, 0.0]]]), 0.01 * np.eye(3)[None, None]
    >>> on = np.ones((1, 1), bool)
    >>> x, P, on = ekf_bank_step(x0, P0, on, np.array([[0.5, 0, 0]]), np.array([[1.5]]),
    ...                          0.0, 1e-4, 50.0)
    >>> x[0, 0].round(6).tolist(), bool(on[0, 0])
    ([1.5, 0.0, 0.0], True)
    """
    xp, Pp = ekf_predict(x, P, du, q)
    z = np.where(active, ranges, np.nan)
    xu, Pu, y, S = ekf_update(xp, Pp, z, r)
    nis = np.where(np.isfinite(y), y**2 / S, 0.0)
    keep = active & ~(nis > nis_reset)
    return (
        np.where(keep[..., None], xu, np.nan),
        np.where(keep[..., None, None], Pu, P),
        keep,
    )


def buffer_push(
    buf_pos: FloatArray,
    buf_rng: FloatArray,
    n_buf: NDArray[np.int64],
    odo: FloatArray,
    ranges: FloatArray,
    take: BoolArray,
) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """Append (odometry position, ranges) to the rolling buffers of the agents in ``take``.

    Parameters
    ----------
    buf_pos : ndarray, shape (B, J, 3)
        Buffered own positions, m (odometry frame), oldest first.
    buf_rng : ndarray, shape (B, J, K)
        Ranges read there, m.
    n_buf : ndarray, shape (B,), int
        Number of valid samples (<= J); the valid ones are the last ``n_buf``.
    odo : ndarray, shape (B, 3)
        Current own position, m.
    ranges : ndarray, shape (B, K)
        Current ranges, m.
    take : ndarray, shape (B,), bool
        Agents that store a sample now.

    Returns
    -------
    (buf_pos, buf_rng, n_buf) : new arrays (the oldest sample drops out of a full buffer).

    Examples
    --------
    >>> bp, br, nb = np.zeros((1, 4, 3)), np.zeros((1, 4, 1)), np.zeros(1, dtype=np.int64)
    >>> bp, br, nb = buffer_push(bp, br, nb, np.ones((1, 3)), np.ones((1, 1)), np.array([True]))
    >>> bp[0, -1].tolist(), int(nb[0])
    ([1.0, 1.0, 1.0], 1)
    """
    pos_new = np.concatenate([buf_pos[:, 1:], odo[:, None, :]], axis=1)
    rng_new = np.concatenate([buf_rng[:, 1:], ranges[:, None, :]], axis=1)
    return (
        np.where(take[:, None, None], pos_new, buf_pos),
        np.where(take[:, None, None], rng_new, buf_rng),
        np.where(take, np.minimum(n_buf + 1, buf_pos.shape[1]), n_buf),
    )


def start_channels(
    buf_pos: FloatArray,
    buf_rng: FloatArray,
    full: BoolArray,
    odo: FloatArray,
    ranges: FloatArray,
    params: EKFBankParams,
) -> tuple[FloatArray, BoolArray]:
    """Trilaterate every channel from the buffers and say which results can start a filter.

    Parameters
    ----------
    buf_pos, buf_rng : ndarray, shapes (B, J, 3) and (B, J, K)
        Rolling buffers (see :func:`buffer_push`).
    full : ndarray, shape (B,), bool
        Agents whose buffer holds J samples.
    odo : ndarray, shape (B, 3)
        Current own position, m (odometry frame).
    ranges : ndarray, shape (B, K)
        Current ranges, m.
    params : EKFBankParams
        ``min_spread`` and ``gate``.

    Returns
    -------
    x0 : ndarray, shape (B, K, 3)
        Relative positions (trilaterated point minus ``odo``), m; NaN where not usable.
    ok : ndarray, shape (B, K), bool
        The agent's buffer spans 3-D space (every principal std >= ``min_spread``), the
        buffered ranges are finite and the trilaterated distance is within ``gate`` of the
        current reading; ``x0`` is then rescaled to the current reading (the bearing is
        what a short baseline determines poorly, the distance is measured directly).
    """
    centred = buf_pos - buf_pos.mean(axis=1, keepdims=True)
    scatter = np.einsum("bji,bjk->bik", centred, centred) / buf_pos.shape[1]
    spread_ok = full & (np.linalg.eigvalsh(scatter)[:, 0] >= params.min_spread**2)
    safe_rng = np.where(np.isfinite(buf_rng), buf_rng, 0.0)
    y = trilaterate(buf_pos, safe_rng)
    x_tri = y - odo[:, None, :]
    dist = np.linalg.norm(x_tri, axis=-1)
    agree = np.abs(dist - ranges) < params.gate
    ok = spread_ok[:, None] & np.all(np.isfinite(buf_rng), axis=1) & agree
    ok &= np.all(np.isfinite(x_tri), axis=-1) & (dist > 0)
    # the bearing is what a short baseline gets wrong; the current reading fixes the distance
    x0 = x_tri * (ranges / np.where(ok, dist, 1.0))[..., None]
    return np.where(ok[..., None], x0, np.nan), ok


class EKFPredictor:
    """State holder of B x K range-only EKFs, started by trilateration (see module doc).

    Parameters
    ----------
    n_agents, n_channels : int
        B and K.
    params : EKFBankParams

    Examples
    --------
    >>> p = EKFPredictor(1, 1, EKFBankParams())
    >>> p.observe(0.0, [[2.0]], np.zeros((1, 3)))
    >>> p.ready.tolist(), np.isnan(p.predict(np.zeros((2, 3)))).all()
    ([False], np.True_)
    """

    def __init__(self, n_agents: int, n_channels: int, params: EKFBankParams) -> None:
        if n_agents < 1 or n_channels < 1:
            raise ValueError(f"n_agents and n_channels must be >= 1, got {n_agents}, {n_channels}")
        B, K, J = n_agents, n_channels, params.n_buffer
        self.params = params
        self.x = np.full((B, K, 3), np.nan)
        self.P = np.broadcast_to(params.init_std**2 * np.eye(3), (B, K, 3, 3)).copy()
        self.active = np.zeros((B, K), dtype=bool)
        self.odo = np.zeros((B, 3))
        self.buf_pos = np.zeros((B, J, 3))
        self.buf_rng = np.full((B, J, K), np.nan)
        self.n_buf = np.zeros(B, dtype=np.int64)
        self.t_last = np.nan

    @property
    def n_agents(self) -> int:
        """Batch size B."""
        return int(self.x.shape[0])

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return int(self.x.shape[1])

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> None:
        """Advance every filter by ``du`` and update it with ``ranges``; start new channels.

        Raises
        ------
        ShapeError
            ``ranges`` not (B, K) or ``du`` not (B, 3).
        ValueError
            Non-finite ``du`` or ``t``, or ``t`` before the previous call. State unchanged.
        """
        B, K = self.active.shape
        t_f, r, d = check_reading(B, K, t, ranges, du)
        if t_f < self.t_last:
            raise ValueError(f"t must not decrease: got {t_f} s after {self.t_last} s")
        p = self.params
        dt = 0.0 if np.isnan(self.t_last) else t_f - self.t_last
        sigma = max(p.filter.sigma_range, SIGMA_FLOOR)
        x, P, active = ekf_bank_step(
            self.x, self.P, self.active, d, r, p.filter.process_noise(dt), sigma**2, p.nis_reset
        )
        odo = self.odo + d
        last = self.buf_pos[np.arange(B), -1]
        take = (self.n_buf == 0) | (np.linalg.norm(odo - last, axis=1) >= p.sample_spacing)
        buf_pos, buf_rng, n_buf = buffer_push(self.buf_pos, self.buf_rng, self.n_buf, odo, r, take)
        full = n_buf == p.n_buffer
        if np.any(full[:, None] & ~active):
            x0, ok = start_channels(buf_pos, buf_rng, full, odo, r, p)
            start = ok & ~active
            x = np.where(start[..., None], x0, x)
            P = np.where(start[..., None, None], p.init_std**2 * np.eye(3), P)
            active = active | start
        self.x, self.P, self.active, self.odo = x, P, active, odo
        self.buf_pos, self.buf_rng, self.n_buf, self.t_last = buf_pos, buf_rng, n_buf, t_f

    @property
    def ready(self) -> BoolArray:
        """(B,) bool: every channel has a running filter."""
        return np.asarray(np.all(self.active, axis=1))

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) range changes ``|x - q| - |x|``, m; NaN for channels not yet started."""
        return range_change(self.x, candidates)


def _ekf_static(
    n_agents: int, n_channels: int, *, estimator: EstimatorParams, sigma_range: float,
    params: PredictorParams,
) -> EKFPredictor:  # fmt: skip
    """The static-point EKF bank: samples every ``s_thr / 2`` of motion, the range noise
    floored at :data:`SIGMA_FLOOR`, random-walk density ``static_q_rate`` (it stands for the
    neighbours' own motion, which the static-point model ignores: 0.02 m^2/s is a walk of
    0.14 m in one second)."""
    if not (np.isfinite(sigma_range) and sigma_range >= 0):
        raise ValueError(f"sigma_range must be a finite std >= 0 m, got {sigma_range}")
    filt = RangeFilterParams(
        sigma_range=max(sigma_range, SIGMA_FLOOR), q_rate=params.static_q_rate
    )
    bank = EKFBankParams(filter=filt, sample_spacing=estimator.s_thr / 2.0)
    return EKFPredictor(n_agents, n_channels, bank)


REGISTRY.register(PredictorSpec(
    "ekf-static", _ekf_static, "baseline",
    "static-point range-only EKF per channel, started by trilateration",
    reads=("static_q_rate",), tags=frozenset({"compared"}),
))  # fmt: skip


def closed_loop_predictor(cfg: SimConfig, n_agents: int, n_channels: int) -> Predictor | None:
    """The external predictor named by ``cfg.search.predictor``: None for the agent's own
    basis (``"estimator"``), else the registry's entry with the config's estimator, its range
    noise (floored at :data:`SIGMA_FLOOR`) and its ``[predictor]`` section.

    Raises
    ------
    ValueError
        For a name that is not in :data:`ephemeral.predictors.REGISTRY`.

    Examples
    --------
    >>> from analysis.engine.config import SimConfig
    >>> closed_loop_predictor(SimConfig(), 4, 3) is None
    True
    """
    name = cfg.search.predictor
    if name not in REGISTRY:
        raise ValueError(f"search.predictor must be one of {', '.join(REGISTRY)}, got {name!r}")
    if REGISTRY[name].own_basis:
        return None
    return REGISTRY.build(
        name, n_agents, n_channels, estimator=cfg.estimator_params(),
        sigma_range=max(cfg.range.noise_scale, SIGMA_FLOOR), params=cfg.predictor,
    )  # fmt: skip


# --------------------------------------------------------------------------------------
# The former names of this module, for one release
# --------------------------------------------------------------------------------------

_OLD_NAMES = {"rls": "rls", "ekf": "ekf-static"}  # the former make_predictor's names


def _make_predictor_v1(
    name: str, n_agents: int, n_channels: int, *, s_thr: float, sigma_range: float,
    t_thr: float = 1.5, q_rate: float = 0.02, forgetting: float = 0.8,
) -> Predictor:  # fmt: skip
    """The former ``make_predictor``: ``"rls"`` or ``"ekf"`` (now ``"ekf-static"``)."""
    if name not in _OLD_NAMES:
        raise ValueError(f"predictor name must be one of {tuple(_OLD_NAMES)}, got {name!r}")
    return REGISTRY.build(
        _OLD_NAMES[name], n_agents, n_channels, estimator=EstimatorParams(s_thr=s_thr, t_thr=t_thr),
        sigma_range=sigma_range,
        params=PredictorParams(static_q_rate=q_rate, rls_forgetting=forgetting),
    )  # fmt: skip


def _factories_v1() -> dict[str, Any]:
    """The former ``PREDICTORS``: name -> ``(config, B, K) -> Predictor or None``, a copy of
    :data:`ephemeral.predictors.REGISTRY` (changing it changes nothing the loop builds)."""

    def factory(name: str) -> Any:
        def build(cfg: SimConfig, n_agents: int, n_channels: int) -> Predictor | None:
            named = replace(cfg, search=replace(cfg.search, predictor=name))
            return closed_loop_predictor(named, n_agents, n_channels)

        return build

    return {name: factory(name) for name in REGISTRY}


_PREDICTOR_NAMES_V1 = tuple(_OLD_NAMES)
_moved = moved(
    __name__,
    {
        "ExternalPredictor": "ephemeral.predictors.base:Predictor",
        "OraclePredictor": "ephemeral.predictors.oracle:OraclePredictor",
        "RLSBatchPredictor": "ephemeral.predictors.rls:RLSBatchPredictor",
        "make_predictor": f"{__name__}:_make_predictor_v1",
        "PREDICTOR_NAMES": f"{__name__}:_PREDICTOR_NAMES_V1",
    },
)


def __getattr__(name: str) -> Any:
    """The former names, with a :class:`DeprecationWarning` (``PREDICTORS``: a copy of the
    registry's closed-loop builds)."""
    if name == "PREDICTORS":
        warnings.warn(
            f"{__name__}.PREDICTORS moved to ephemeral.predictors.REGISTRY; build with "
            "closed_loop_predictor or REGISTRY.build (and REGISTRY.wrapped to wrap one)",
            DeprecationWarning,
            stacklevel=2,
        )
        return _factories_v1()
    return _moved(name)
