"""The predictor's role: one protocol for every range-change predictor, and what it hands on.

A *predictor* answers, for B agents at once, the question the decision needs (seed Eq. 11):
for a candidate own displacement ``q`` (odometry frame, m), by how much does each of the K
ranges change? It is fed one reading per control tick and says, per agent, whether its
predictions can be used yet.

:class:`Predictor` is that protocol (``observe``, ``ready``, ``predict``),
:class:`CovariancePredictor` the one that also states its variance, and :class:`Prediction`
what a predictor hands to :func:`ephemeral.agent.agent_step`. The implementations are the
modules beside this one, one per family, each registered by name in
:data:`ephemeral.predictors.REGISTRY`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import ShapeError

__all__ = ["BoolArray", "CovariancePredictor", "FloatArray", "Prediction", "Predictor"]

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
