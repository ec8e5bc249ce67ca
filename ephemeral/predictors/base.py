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

    Notes
    -----
    The contract: these are every rule the conformance suite
    (:func:`ephemeral.testing.check_predictor`, :class:`ephemeral.testing.PredictorConformance`)
    checks; a predictor that keeps them passes it. The names are the suite's property names.

    ``rejects_bad_input``: ``observe(t, ranges, du)`` raises ``ValueError`` (or a subclass
    such as :class:`ephemeral.errors.ShapeError`) for each of these, with any valid history
    before it (``ephemeral.testing.predictor_checks.BAD_INPUTS``):

    - ``ranges_shape``: ``ranges`` not of shape (B, K) (the suite feeds (B, K + 1));
    - ``du_shape``: ``du`` not of shape (B, 3) (the suite feeds (B, 2));
    - ``t_nan``: ``t`` is NaN;
    - ``t_backwards``: ``t`` earlier than the previous accepted call's ``t``;
    - ``du_nan``, ``du_inf``: an entry of ``du`` is NaN or infinite;
    - ``range_negative``, ``range_inf``: an entry of ``ranges`` is negative or infinite.

    Any other exception type fails the rule. After the rejected call the predictor must
    behave exactly as a twin that never saw it: the same ``ready`` and bit-identical
    ``predict`` output, then and after one more valid reading (no hidden counter, clock or
    buffer may move). A failing run of the suite lists every rule broken, not the first.

    ``accepts_missing_ranges``: a NaN entry of ``ranges`` means "not measured" and never
    raises, at any reading.

    ``ready`` has shape (B,); ``predict(candidates)`` with candidates (C, 3) returns
    (B, C, K). With those, on exact readings of static points after three exact moves of at
    least ``min_move`` m (default 0.36 m, above the predictor's own movement threshold) along
    a well-conditioned basis:

    - ``linear_exactness``: on channels linear in position, ``r(p) = c + G p``, every agent is
      ready and predicts ``U G^T`` for candidates ``U`` (seed Eqs. 4-11), within
      ``1e-12 cond(M) (1 + max c) (1 + max |U|) / min_move`` m;
    - ``rotation_invariance``: rotating points and moves by R gives, for ``R U``, the
      predictions of ``U`` in the unrotated scene (within ``1e-11 cond(M)`` m);
    - ``channel_permutation``: permuting the channels permutes the predictions alike
      (within ``1e-12 cond(M) (1 + max range)`` m);
    - ``covariance_consistency`` (a :class:`CovariancePredictor` only, with a seeded
      generator): on two linear channels with Gaussian range noise the mean NEES of
      ``predict_variance`` lies in its two-sided 95 % chi-square band, and the variances
      are finite and > 0.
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
