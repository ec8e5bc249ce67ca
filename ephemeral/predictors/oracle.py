"""Exact range changes from the true geometry: the decision's best case (``"oracle"``).

Not realisable on a drone (it needs every position); it isolates the decision from estimator
error. The closed loop tells it the geometry before each prediction
(:meth:`OraclePredictor.set_geometry`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ephemeral.decision.candidates import oracle_change
from ephemeral.errors import as_float_array, check_shape
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors.base import BoolArray, FloatArray
from ephemeral.predictors.registry import REGISTRY, PredictorParams, PredictorSpec

__all__ = ["OraclePredictor"]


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


def _oracle(
    n_agents: int, n_channels: int, *, estimator: EstimatorParams, sigma_range: float,
    params: PredictorParams,
) -> OraclePredictor:  # fmt: skip
    return OraclePredictor(n_agents, n_channels)


REGISTRY.register(PredictorSpec(
    "oracle", _oracle, "reference", "exact range changes from the true geometry",
    tags=frozenset({"compared"}),
))  # fmt: skip
