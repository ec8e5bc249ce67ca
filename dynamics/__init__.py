"""The physical world: Crazyflie 2.1 point-mass-plus-attitude model, low-level controller,
sensors (range, IMU, altimeter), dead reckoning and its analytic error model.

Frames and angle conventions are those documented in :mod:`ephemeral`.
"""

__all__: list[str] = []
