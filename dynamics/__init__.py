"""The physical world: Crazyflie 2.1 point-mass-plus-attitude model, low-level controller,
sensors (range, IMU, altimeter), dead reckoning and its analytic error model.

Frames and angle conventions are those documented in :mod:`ephemeral`.
"""

from dynamics.control_design import (
    ClosedLoopReport,
    closed_loop_report,
    closed_loop_statespace,
    hover_statespace,
)
from dynamics.dead_reckoning import (
    DeadReckoningState,
    calibrate_biases,
    dead_reckon,
    init_dead_reckoning,
    read_displacement,
)
from dynamics.error_model import (
    displacement_error_bias,
    displacement_error_std,
    inertial_velocity_error_std,
)
from dynamics.ground import GroundState, apply_ground, first_below, init_ground
from dynamics.imu import ImuParams, ImuState, imu_advance, imu_init, imu_measure
from dynamics.llc import LLCOutput, LLCState, init_llc_state, llc_command
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import (
    QuadState,
    StepOutput,
    body_rates,
    hover_state,
    linearise_hover,
    quad_step,
    rotation_matrix,
)
from dynamics.rollout import NUMBA_AVAILABLE, RolloutRecord, rollout
from dynamics.sensors import (
    AltimeterParams,
    RangeSensorParams,
    RangeSensorState,
    altimeter_measure,
    altimeter_sigma,
    init_range_state,
    range_advance,
    range_due,
    range_measure,
)
from ephemeral import __version__

__all__ = [
    "NUMBA_AVAILABLE",
    "AltimeterParams",
    "ClosedLoopReport",
    "CrazyflieParams",
    "DeadReckoningState",
    "GroundState",
    "ImuParams",
    "ImuState",
    "LLCOutput",
    "LLCParams",
    "LLCState",
    "QuadState",
    "RangeSensorParams",
    "RangeSensorState",
    "RolloutRecord",
    "StepOutput",
    "__version__",
    "altimeter_measure",
    "altimeter_sigma",
    "apply_ground",
    "body_rates",
    "calibrate_biases",
    "closed_loop_report",
    "closed_loop_statespace",
    "dead_reckon",
    "displacement_error_bias",
    "displacement_error_std",
    "first_below",
    "hover_state",
    "hover_statespace",
    "imu_advance",
    "imu_init",
    "imu_measure",
    "inertial_velocity_error_std",
    "init_dead_reckoning",
    "init_ground",
    "init_llc_state",
    "init_range_state",
    "linearise_hover",
    "llc_command",
    "quad_step",
    "range_advance",
    "range_due",
    "range_measure",
    "read_displacement",
    "rollout",
    "rotation_matrix",
]
