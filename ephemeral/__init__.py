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

The top level is the agent's tier: the agent (:func:`agent_step`, its state, observation and
decision), its policy and the shipped presets, the shield's parameters, the channel layout,
the predictors (their protocols, :data:`~ephemeral.predictors.REGISTRY` and
:func:`~ephemeral.predictors.make_predictor`) and the errors a caller catches. Everything
else lives in its namespace: the cost terms, candidates and neighbourhoods in
:mod:`ephemeral.decision`, the estimator's functions in :mod:`ephemeral.estimator`, the
shield's rules and state in :mod:`ephemeral.shield`, the flock metrics in
:mod:`ephemeral.metrics`. The names that the top level exported before resolve
for one release, with a :class:`DeprecationWarning` that names their home.
"""

from ephemeral import presets
from ephemeral._deprecated import moved
from ephemeral.agent import (
    AgentDecision,
    AgentObservation,
    AgentPolicy,
    AgentState,
    ShieldParams,
    agent_step,
    init_agent_state,
)
from ephemeral.decision.candidates import ChannelLayout
from ephemeral.errors import NotReadyError, ShapeError
from ephemeral.predictors import (
    REGISTRY,
    CovariancePredictor,
    MPPredictor,
    OraclePredictor,
    Prediction,
    Predictor,
    make_predictor,
)

__all__ = [
    "REGISTRY",
    "AgentDecision",
    "AgentObservation",
    "AgentPolicy",
    "AgentState",
    "ChannelLayout",
    "CovariancePredictor",
    "MPPredictor",
    "NotReadyError",
    "OraclePredictor",
    "Prediction",
    "Predictor",
    "ShapeError",
    "ShieldParams",
    "agent_step",
    "init_agent_state",
    "make_predictor",
    "presets",
]

__version__ = "0.2.0"

#: The former top-level names (the second tier) and their homes.
__getattr__ = moved(
    __name__,
    {
        "Selection": "ephemeral.decision.candidates:Selection",
        "candidate_set": "ephemeral.decision.candidates:candidate_set",
        "oracle_change": "ephemeral.decision.candidates:oracle_change",
        "select": "ephemeral.decision.candidates:select",
        "CostModel": "ephemeral.decision.costs:CostModel",
        "CostWeights": "ephemeral.decision.costs:CostWeights",
        "aerial_target": "ephemeral.decision.costs:aerial_target",
        "calm": "ephemeral.decision.costs:calm",
        "cohesion": "ephemeral.decision.costs:cohesion",
        "elevation": "ephemeral.decision.costs:elevation",
        "equilibrium_distance": "ephemeral.decision.costs:equilibrium_distance",
        "ground_target": "ephemeral.decision.costs:ground_target",
        "obstacle": "ephemeral.decision.costs:obstacle",
        "separation": "ephemeral.decision.costs:separation",
        "total_cost": "ephemeral.decision.costs:total_cost",
        "metric_neighbourhood": "ephemeral.decision.neighbourhood:metric_neighbourhood",
        "topological_neighbourhood": "ephemeral.decision.neighbourhood:topological_neighbourhood",
        "BasisEstimator": "ephemeral.estimator:BasisEstimator",
        "EstimatorParams": "ephemeral.estimator:EstimatorParams",
        "EstimatorState": "ephemeral.estimator:EstimatorState",
        "forget_rows": "ephemeral.estimator:forget_rows",
        "init_state": "ephemeral.estimator:init_state",
        "observe": "ephemeral.estimator:observe",
        "predict": "ephemeral.estimator:predict",
        "predict_covariance": "ephemeral.estimator:predict_covariance",
        "exploration_moves": "ephemeral.estimator.explore:exploration_moves",
        "is_ready": "ephemeral.estimator.explore:is_ready",
        "centroid": "ephemeral.metrics:centroid",
        "centroid_target_error": "ephemeral.metrics:centroid_target_error",
        "dist_threshold": "ephemeral.metrics:dist_threshold",
        "flock_radius": "ephemeral.metrics:flock_radius",
        "min_distance": "ephemeral.metrics:min_distance",
        "radius_threshold": "ephemeral.metrics:radius_threshold",
    },
)
