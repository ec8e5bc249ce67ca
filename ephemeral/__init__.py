"""The seed's method: the M/P basis estimator, cost terms, candidate search and metrics.

Conventions used throughout the toolkit
---------------------------------------
Frames
    *World* frame W: right-handed, z up, metres. Used only by the simulator and by the
    flock-quality metrics (which assume ground truth, seed Section 3.5).
    *Odometry* frame O of agent i: the frame in which agent i integrates its own motion.
    It is fixed to the agent's start pose and drifts from W with heading error. The
    estimator, the candidate set and the set-points all live in O; the estimator never
    sees W. With ground-truth odometry O == W.
    *Body* frame B: attached to the airframe, z along the collective thrust.
Angles
    Roll, pitch, yaw (Z-Y-X intrinsic: R_WB = Rz(yaw) Ry(pitch) Rx(roll)), radians.
Shapes
    Agents on the leading axis: ``(N, ...)`` or, with Monte Carlo runs, ``(R, N, ...)``.
    Range channels (other agents, then target(s), then obstacles) on the last axis: K.
Missing data
    A range that was not measured is NaN; NaN is valid input, never an error.

This package imports neither :mod:`dynamics` nor :mod:`analysis`.
"""

from ephemeral import presets
from ephemeral.agent import (
    AgentDecision,
    AgentObservation,
    AgentPolicy,
    AgentState,
    agent_step,
    init_agent_state,
)
from ephemeral.decision.candidates import (
    ChannelLayout,
    Selection,
    candidate_set,
    oracle_change,
    select,
)
from ephemeral.decision.costs import (
    CostModel,
    CostWeights,
    aerial_target,
    calm,
    cohesion,
    elevation,
    equilibrium_distance,
    ground_target,
    obstacle,
    separation,
    total_cost,
)
from ephemeral.decision.neighbourhood import metric_neighbourhood, topological_neighbourhood
from ephemeral.errors import NotReadyError, ShapeError
from ephemeral.estimator import (
    BasisEstimator,
    EstimatorParams,
    EstimatorState,
    forget_rows,
    init_state,
    observe,
    predict,
    predict_covariance,
)
from ephemeral.estimator.explore import exploration_moves, is_ready
from ephemeral.metrics import (
    centroid,
    centroid_target_error,
    dist_threshold,
    flock_radius,
    min_distance,
    radius_threshold,
)
from ephemeral.predictors import (
    CovariancePredictor,
    MPPredictor,
    OraclePredictor,
    Prediction,
    Predictor,
)

__all__ = [
    "AgentDecision",
    "AgentObservation",
    "AgentPolicy",
    "AgentState",
    "BasisEstimator",
    "ChannelLayout",
    "CostModel",
    "CostWeights",
    "CovariancePredictor",
    "EstimatorParams",
    "EstimatorState",
    "MPPredictor",
    "NotReadyError",
    "OraclePredictor",
    "Prediction",
    "Predictor",
    "Selection",
    "ShapeError",
    "aerial_target",
    "agent_step",
    "calm",
    "candidate_set",
    "centroid",
    "centroid_target_error",
    "cohesion",
    "dist_threshold",
    "elevation",
    "equilibrium_distance",
    "exploration_moves",
    "flock_radius",
    "forget_rows",
    "ground_target",
    "init_agent_state",
    "init_state",
    "is_ready",
    "metric_neighbourhood",
    "min_distance",
    "observe",
    "obstacle",
    "oracle_change",
    "predict",
    "predict_covariance",
    "presets",
    "radius_threshold",
    "select",
    "separation",
    "topological_neighbourhood",
    "total_cost",
]
__version__ = "0.1.0"
