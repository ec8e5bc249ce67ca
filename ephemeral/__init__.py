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

from ephemeral.errors import NotReadyError, ShapeError

__all__ = ["NotReadyError", "ShapeError"]
__version__ = "0.1.0"
