"""The M/P basis estimator of the seed's Section 2, batched over agents.

Each agent keeps M (3 x 3, rows: unit displacements in its odometry frame) and P (3 x K, row k:
change of each of K range channels per metre moved along ``M_k``), plus a snapshot of the
ranges taken when the current measurement window opened. :func:`observe` is the data
accumulation of Section 2.1, :func:`predict` the exploitation of Section 2.3 (Eqs. 10-11),
and :func:`predict_covariance` its first-order error; :func:`forget_rows` empties chosen
agents so that they re-explore, :func:`forget_channels` chosen channels (a channel that changes
source). Exploration (Section 2.2) lives in
:mod:`ephemeral.estimator.explore`. :class:`BasisEstimator` holds one agent for interactive use.

All functions are pure: they return new states and never modify their arguments.
:func:`observe` and :func:`exploration_moves` run compiled (numba, optional) or as numpy
array expressions, with bit-identical results (``backend`` argument).
"""

from ephemeral.estimator.basis import BasisEstimator
from ephemeral.estimator.explore import exploration_moves, is_ready
from ephemeral.estimator.observe import forget_channels, forget_rows, observe
from ephemeral.estimator.predict import predict, predict_covariance
from ephemeral.estimator.state import (
    REPLACEMENT_RULES,
    SLOPE_RULES,
    EstimatorParams,
    EstimatorState,
    init_state,
)

__all__ = [
    "REPLACEMENT_RULES",
    "SLOPE_RULES",
    "BasisEstimator",
    "EstimatorParams",
    "EstimatorState",
    "exploration_moves",
    "forget_channels",
    "forget_rows",
    "init_state",
    "is_ready",
    "observe",
    "predict",
    "predict_covariance",
]
