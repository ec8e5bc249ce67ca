"""One protocol for every range-change predictor, and the seed's M/P estimator behind it.

A *predictor* answers, for B agents at once, the question the decision needs (seed Eq. 11):
for a candidate own displacement ``q`` (odometry frame, m), by how much does each of the K
ranges change? It is fed one reading per control tick and says, per agent, whether its
predictions can be used yet.

:class:`Predictor` is that protocol (``observe``, ``ready``, ``predict``); it is implemented
here by :class:`MPPredictor` (the seed's M/P basis, Sec. 2) and :class:`OraclePredictor`
(exact geometry, for reference), and in :mod:`analysis.engine.predictors` by the RLS and EKF
baselines. :class:`Prediction` is what a predictor hands to :func:`ephemeral.agent.agent_step`.

Examples
--------
>>> import numpy as np
>>> from ephemeral.estimator import EstimatorParams
>>> mp = MPPredictor(1, 1, EstimatorParams())
>>> mp.observe(0.0, [[5.0]], np.zeros((1, 3)))
>>> for i, e in enumerate(np.eye(3)):
...     mp.observe(0.1 * (i + 1), [[5.0 - 0.4 * (i + 1)]], [0.4 * e])
>>> bool(mp.ready[0]), mp.predict([[1.0, 1.0, 0.0]]).round(6).tolist()
(True, [[[-2.0]]])
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.decision.candidates import oracle_change
from ephemeral.errors import ShapeError, as_float_array, check_shape
from ephemeral.estimator import EstimatorParams, EstimatorState, init_state, observe, predict
from ephemeral.estimator.predict import predict_covariance

__all__ = [
    "CovariancePredictor",
    "MPPredictor",
    "OraclePredictor",
    "Prediction",
    "Predictor",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@runtime_checkable
class Predictor(Protocol):
    """Range-change predictor for B agents and K channels (batched, stateful).

    Channels are ordered as the agent's :class:`ephemeral.decision.candidates.ChannelLayout`
    (neighbours, then targets, then obstacles). Implementations must leave their state
    unchanged when ``observe`` rejects its input.
    """

    @property
    def n_agents(self) -> int:
        """Batch size B."""

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> None:
        """Feed time ``t`` (s), ranges (B, K) in m (NaN = missing), own displacement (B, 3) m
        since the previous call (odometry frame)."""

    @property
    def ready(self) -> BoolArray:
        """(B,) bool: the agent's predictions are usable for every channel it measures."""

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) range changes, m, for candidates (C, 3) m; NaN where unknown."""


@runtime_checkable
class CovariancePredictor(Predictor, Protocol):
    """A :class:`Predictor` that also states the variance of its predictions."""

    def predict_variance(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) variance of each predicted change, m^2; NaN where unknown."""


@dataclass(frozen=True)
class Prediction:
    """Predicted range changes handed to the decision (:func:`ephemeral.agent.agent_step`).

    Attributes
    ----------
    changes : ndarray, shape (B, C, K)
        Predicted change of each range for each candidate, m (rows of the candidate set).
    ready : ndarray of bool, shape (B,)
        Agents whose ``changes`` may be used; the others fall back to their own M/P basis
        (when it is ready) or explore.
    """

    changes: FloatArray
    ready: BoolArray

    def __post_init__(self) -> None:
        if self.changes.ndim != 3:
            raise ShapeError(f"changes must have shape (B, C, K), found {self.changes.shape}")
        if self.ready.shape != self.changes.shape[:1]:
            raise ShapeError(
                f"ready must have shape ({self.changes.shape[0]},), found {self.ready.shape}"
            )
        if self.ready.dtype != np.bool_:
            raise ValueError(f"ready must be boolean, found dtype {self.ready.dtype}")

    @classmethod
    def from_predictor(cls, predictor: Predictor, candidates: ArrayLike) -> Prediction:
        """The predictor's current predictions for ``candidates`` (C, 3), m."""
        return cls(
            changes=np.asarray(predictor.predict(candidates), dtype=np.float64),
            ready=np.asarray(predictor.ready, dtype=np.bool_),
        )


class MPPredictor:
    """The seed's M/P estimator (Sec. 2, Eqs. 4-11) behind the :class:`Predictor` protocol.

    A thin holder of an :class:`~ephemeral.estimator.EstimatorState`; the arithmetic is in
    :func:`ephemeral.estimator.observe` and :func:`ephemeral.estimator.predict`.

    Parameters
    ----------
    n_agents, n_channels : int
        B and K.
    params : EstimatorParams
        Estimator parameters (window threshold, timeout, replacement and slope rules).
    sigma_range : float
        Range noise std, m, used only by :meth:`predict_variance`; >= 0.
    """

    def __init__(
        self, n_agents: int, n_channels: int, params: EstimatorParams, sigma_range: float = 0.0
    ) -> None:
        if not (np.isfinite(sigma_range) and sigma_range >= 0.0):
            raise ValueError(f"sigma_range must be a finite number >= 0 m, got {sigma_range!r}")
        self.params = params
        self.sigma_range = float(sigma_range)
        self.state: EstimatorState = init_state(n_agents, n_channels)

    @property
    def n_agents(self) -> int:
        """Batch size B."""
        return self.state.n_agents

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return self.state.n_channels

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> None:
        """Feed one reading (:func:`ephemeral.estimator.observe`); rejected input changes
        nothing."""
        self.state, _ = observe(self.state, self.params, t, ranges, du)

    @property
    def ready(self) -> BoolArray:
        """(B,) bool: M is an accepted basis."""
        return np.asarray(self.state.ready, dtype=np.bool_)

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) predicted changes (Eq. 11), m; NaN where not ready."""
        return predict(self.state, candidates)

    def predict_variance(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) first-order variance of the predictions, m^2
        (:func:`ephemeral.estimator.predict.predict_covariance`)."""
        return predict_covariance(self.state, candidates, self.sigma_range)


class OraclePredictor:
    """Exact range changes from the true geometry: the decision's best case.

    Not realisable on a drone (it needs every position); it isolates the decision from
    estimator error. :meth:`set_geometry` must be called before :meth:`predict`.

    Parameters
    ----------
    n_agents, n_channels : int
        B and K.
    """

    def __init__(self, n_agents: int, n_channels: int) -> None:
        self._b, self._k = int(n_agents), int(n_channels)
        self._p_self: FloatArray | None = None
        self._p_channels: FloatArray | None = None

    @property
    def n_agents(self) -> int:
        """Batch size B."""
        return self._b

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return self._k

    def set_geometry(self, p_self: ArrayLike, p_channels: ArrayLike) -> None:
        """Positions of the agents (B, 3) and of what each channel measures (B, K, 3), m,
        in any common frame."""
        ps = as_float_array("p_self", p_self)
        pc = as_float_array("p_channels", p_channels)
        check_shape("p_self", ps, (self._b, 3))
        check_shape("p_channels", pc, (self._b, self._k, 3))
        self._p_self, self._p_channels = ps, pc

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> None:
        """Readings are not needed: the oracle knows the geometry."""

    @property
    def ready(self) -> BoolArray:
        """(B,) bool: True once the geometry is known."""
        return np.full(self._b, self._p_self is not None)

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) exact range changes, m (:func:`~ephemeral.decision.oracle_change`)."""
        if self._p_self is None or self._p_channels is None:
            q = as_float_array("candidates", candidates)
            return np.full((self._b, q.shape[0], self._k), np.nan)
        return oracle_change(self._p_self, self._p_channels, candidates)
