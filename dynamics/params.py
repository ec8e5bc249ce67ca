"""Parameters of the Crazyflie 2.1 model and of its low-level controller (LLC).

Values and their sources are those collected in ``shared/reference.md`` section 2.
Everything is SI: metres, seconds, kilograms, newtons, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["CrazyflieParams", "LLCParams"]


def _check_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")


def _check_positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _check_nonneg(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class CrazyflieParams:
    """Point-mass-plus-attitude ("so_rpy") model of a Crazyflie 2.1.

    Per attitude axis ``r'' = a r + b r' + c r_cmd`` (roll, pitch, yaw); collective thrust ``T``
    along body z with a first-order lag towards the saturated command; translational dynamics
    ``v' = (T/m) z_B - g e_z - drag v`` in the world frame W (z up).

    Attributes
    ----------
    mass
        Take-off mass, kg. Default 0.027 kg (Bitcraze data sheet; the firmware assumes 0.029 kg,
        the authors' simulator 0.031 kg).
    r_drone
        Radius of the circumscribed sphere including propellers, m (about 0.07 m).
    gravity
        Gravitational acceleration, m/s^2.
    att_a, att_b, att_c
        Coefficients (roll, pitch, yaw) of the second-order attitude response: ``a`` in 1/s^2,
        ``b`` in 1/s, ``c`` in 1/s^2. Roll and pitch: the fitted 2.1+ propeller (P250) set
        a = -319.14, b = -20.85, c = 263.30 (natural frequency 17.9 rad/s, damping 0.58, DC gain
        0.83). Yaw: no fitted figures are at hand; the default (a = -100, b = -20, c = 100,
        natural frequency 10 rad/s, damping 1.0) is an unverified placeholder.
    thrust_min, thrust_max
        Saturation limits of the collective thrust, N. Maximum about 0.57 N (57.9 g,
        thrust-to-weight about 2).
    thrust_tau
        Time constant of the first-order thrust lag, s (0.02-0.09 s depending on the propeller;
        default 0.03 s, unverified).
    drag
        Linear drag coefficient, 1/s (acceleration per unit velocity). Default 0 (no drag).
    """

    mass: float = 0.027
    r_drone: float = 0.07
    gravity: float = 9.81
    att_a: tuple[float, float, float] = (-319.14, -319.14, -100.0)
    att_b: tuple[float, float, float] = (-20.85, -20.85, -20.0)
    att_c: tuple[float, float, float] = (263.30, 263.30, 100.0)
    thrust_min: float = 0.0
    thrust_max: float = 0.57
    thrust_tau: float = 0.03
    drag: float = 0.0

    def __post_init__(self) -> None:
        _check_positive("mass", self.mass)
        _check_positive("r_drone", self.r_drone)
        _check_positive("gravity", self.gravity)
        for name in ("att_a", "att_b", "att_c"):
            value = getattr(self, name)
            if len(value) != 3:
                raise ValueError(f"{name} must hold 3 values (roll, pitch, yaw), got {value!r}")
            for v in value:
                _check_finite(name, v)
        for axis in range(3):
            if not (self.att_a[axis] < 0.0 and self.att_b[axis] < 0.0 and self.att_c[axis] > 0.0):
                raise ValueError(
                    "attitude response must be stable with positive input gain: expected "
                    f"a < 0, b < 0, c > 0 on axis {axis}, got a={self.att_a[axis]}, "
                    f"b={self.att_b[axis]}, c={self.att_c[axis]}"
                )
        _check_nonneg("thrust_min", self.thrust_min)
        _check_positive("thrust_max", self.thrust_max)
        if self.thrust_max <= self.thrust_min:
            raise ValueError(
                f"thrust_max must exceed thrust_min, got {self.thrust_max} <= {self.thrust_min}"
            )
        if self.thrust_max <= self.hover_thrust:
            raise ValueError(
                f"thrust_max ({self.thrust_max} N) must exceed the hover thrust "
                f"({self.hover_thrust:.4f} N)"
            )
        _check_positive("thrust_tau", self.thrust_tau)
        _check_nonneg("drag", self.drag)

    @property
    def hover_thrust(self) -> float:
        """Collective thrust that balances gravity, N."""
        return self.mass * self.gravity

    @property
    def att_dc_gain(self) -> tuple[float, float, float]:
        """Steady-state attitude per unit command, ``-c / a`` per axis (dimensionless)."""
        return tuple(-c / a for a, c in zip(self.att_a, self.att_c, strict=True))  # type: ignore[return-value]


@dataclass(frozen=True)
class LLCParams:
    """Gains and limits of the cascaded low-level controller (Crazyflie-firmware-like).

    Position P -> velocity PI -> (roll, pitch) command and collective thrust command.

    Attributes
    ----------
    kp_pos
        Position P gain, 1/s (firmware: 2.0 on x, y and z).
    vel_max
        Cap on each component of the velocity set-point, m/s (firmware: 1 m/s).
    kp_vel
        Horizontal velocity P gain, rad of tilt per m/s (firmware: 25 deg per m/s).
    ki_vel
        Horizontal velocity I gain, rad of tilt per m (firmware: 1 deg per m).
    tilt_max
        Cap on the commanded roll and pitch, rad (firmware: 20 deg).
    kp_vz
        Vertical velocity P gain, m/s^2 per m/s. Default 7.5: the firmware's vz PID (Kp 25,
        thrust scale 1000 PWM, 65535 PWM ~ 0.57 N) divided by 0.029 kg; derived, unverified.
    ki_vz
        Vertical velocity I gain, m/s^2 per m (firmware Ki 15, converted likewise: 4.5).
    int_limit_xy
        Anti-windup clamp on the horizontal velocity-error integral, m.
    int_limit_z
        Anti-windup clamp on the vertical velocity-error integral, m.
    compensate_dc_gain
        Divide the attitude command by the model's DC gain so that the steady attitude equals
        the desired one (the firmware's attitude loop achieves this on the real vehicle).
    """

    kp_pos: float = 2.0
    vel_max: float = 1.0
    kp_vel: float = math.radians(25.0)
    ki_vel: float = math.radians(1.0)
    tilt_max: float = math.radians(20.0)
    kp_vz: float = 7.5
    ki_vz: float = 4.5
    int_limit_xy: float = 5.0
    int_limit_z: float = 5.0
    compensate_dc_gain: bool = True

    def __post_init__(self) -> None:
        for name in ("kp_pos", "vel_max", "kp_vel", "kp_vz", "int_limit_xy", "int_limit_z"):
            _check_positive(name, getattr(self, name))
        for name in ("ki_vel", "ki_vz"):
            _check_nonneg(name, getattr(self, name))
        if not (math.isfinite(self.tilt_max) and 0.0 < self.tilt_max < math.pi / 2):
            raise ValueError(f"tilt_max must lie in (0, pi/2) rad, got {self.tilt_max!r}")
