"""Parameters of the Crazyflie 2.1 model and of its low-level controller (LLC).

Values and their sources are those collected in ``shared/reference.md`` section 2.
Everything is SI: metres, seconds, kilograms, newtons, radians.

Named vehicle sets (:data:`VEHICLE_PRESETS`, :meth:`CrazyflieParams.preset`), each after the
fit its coefficients come from:

* ``"cf21"`` (:data:`CF21`, the default): Bitcraze's take-off mass and thrust of a Crazyflie
  2.1, the 2.1+ propeller (P250) attitude fit on every axis, a 0.03 s thrust lag, no thrust
  mapping. The closed loop's shield, its proofs and the committed figures are stated for it.
* ``"p250"`` (:data:`P250`) and ``"l250"`` (:data:`L250`): the ``cf2x_P250`` and
  ``cf2x_L250`` fits of crazyflow 0.4 (``crazyflow/dynamics/so_rpy/params.toml``) on every
  axis, with the mass those fits were made with, their thrust mapping and per-motor limits,
  and no thrust lag (their so_rpy model has none): the drone a crazyflow user simulates.

``papers/dynamics_notes.md`` Section 1 says why the default is ``"cf21"`` and what changes with
the fitted sets.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final

__all__ = [
    "CF21",
    "L250",
    "P250",
    "VEHICLE_NAMES",
    "VEHICLE_PRESETS",
    "CrazyflieParams",
    "LLCParams",
]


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
    along body z with a first-order lag towards ``cmd_f_coef`` times the saturated command (at
    once when ``thrust_tau`` is 0); translational dynamics ``v' = (T/m) z_B - g e_z - drag v``
    in the world frame W (z up).

    The defaults are the ``"cf21"`` set (:data:`CF21`); :meth:`preset` gives the others
    (:data:`VEHICLE_NAMES`).

    Attributes
    ----------
    mass
        Take-off mass, kg. Default 0.027 kg (Bitcraze data sheet; the firmware assumes 0.029 kg,
        the authors' simulator 0.031 kg, crazyflow's P250 fit 0.0318 kg).
    r_drone
        Radius of the circumscribed sphere including propellers, m (about 0.07 m).
    gravity
        Gravitational acceleration, m/s^2.
    att_a, att_b, att_c
        Coefficients (roll, pitch, yaw) of the second-order attitude response: ``a`` in 1/s^2,
        ``b`` in 1/s, ``c`` in 1/s^2. Default: the fitted 2.1+ propeller (P250) set of
        crazyflow 0.4 (``so_rpy/params.toml``, ``cf2x_P250``): roll and pitch a = -319.14,
        b = -20.85, c = 263.30 (natural frequency 17.9 rad/s, damping 0.58, DC gain 0.83), yaw
        a = -284.28, b = -38.43, c = 502.58 (16.9 rad/s, damping 1.14, DC gain 1.77).
    thrust_min, thrust_max
        Saturation limits of the collective thrust command, N. Default 0 and 0.57 N (57.9 g,
        thrust-to-weight about 2); crazyflow's fits: 4 x 0.0128 and 4 x 0.12 N.
    thrust_tau
        Time constant of the first-order thrust lag, s, >= 0 (0.02-0.09 s depending on the
        propeller; default 0.03 s, unverified). 0: no lag, the thrust follows its command
        within the step (crazyflow's so_rpy).
    drag
        Linear drag coefficient, 1/s (acceleration per unit velocity). Default 0 (no drag).
    cmd_f_coef
        Thrust mapping, dimensionless, > 0: the thrust the saturated command settles at is
        ``cmd_f_coef`` times the command (crazyflow's so_rpy fits: 0.983 for P250, 1.023 for
        L250). Default 1.0: thrust equals command.

    Raises
    ------
    ValueError
        A value outside its range, an unstable attitude axis, or limits that cannot hover
        (``cmd_f_coef thrust_max <= m g``).

    Examples
    --------
    >>> p = CrazyflieParams.preset("p250")
    >>> round(p.hover_thrust, 4), round(p.max_thrust / p.hover_thrust, 3)
    (0.312, 1.512)
    >>> CrazyflieParams.preset("cf21") == CrazyflieParams()
    True
    """

    mass: float = 0.027
    r_drone: float = 0.07
    gravity: float = 9.81
    att_a: tuple[float, float, float] = (-319.14, -319.14, -284.28)
    att_b: tuple[float, float, float] = (-20.85, -20.85, -38.43)
    att_c: tuple[float, float, float] = (263.30, 263.30, 502.58)
    thrust_min: float = 0.0
    thrust_max: float = 0.57
    thrust_tau: float = 0.03
    drag: float = 0.0
    cmd_f_coef: float = 1.0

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
        _check_positive("cmd_f_coef", self.cmd_f_coef)
        if self.thrust_max <= self.thrust_min:
            raise ValueError(
                f"thrust_max must exceed thrust_min, got {self.thrust_max} <= {self.thrust_min}"
            )
        if self.max_thrust <= self.hover_thrust:
            raise ValueError(
                f"the largest thrust cmd_f_coef x thrust_max ({self.max_thrust:.4f} N) must "
                f"exceed the hover thrust ({self.hover_thrust:.4f} N)"
            )
        _check_nonneg("thrust_tau", self.thrust_tau)
        _check_nonneg("drag", self.drag)

    @classmethod
    def preset(cls, name: str) -> CrazyflieParams:
        """The named vehicle set ``name`` (one of :data:`VEHICLE_NAMES`).

        Raises
        ------
        ValueError
            For an unknown name; the message lists the known ones.

        Examples
        --------
        >>> CrazyflieParams.preset("l250").mass
        0.0328
        """
        try:
            return VEHICLE_PRESETS[name]
        except (KeyError, TypeError):
            raise ValueError(
                f"unknown vehicle preset {name!r}; known: {', '.join(VEHICLE_NAMES)}"
            ) from None

    @property
    def hover_thrust(self) -> float:
        """Collective thrust that balances gravity, N."""
        return self.mass * self.gravity

    @property
    def max_thrust(self) -> float:
        """Largest collective thrust, ``cmd_f_coef thrust_max``, N."""
        return self.cmd_f_coef * self.thrust_max

    @property
    def hover_command(self) -> float:
        """Thrust command that holds hover, ``m g / cmd_f_coef``, N."""
        return self.hover_thrust / self.cmd_f_coef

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
        the desired one (the firmware's attitude loop achieves this on the real vehicle), and
        the thrust command by ``cmd_f_coef`` so that the thrust is the one wanted (as the
        firmware's per-vehicle thrust base does); with ``cmd_f_coef`` 1 the latter is exact.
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


#: The default vehicle (``"cf21"``): a Crazyflie 2.1 with Bitcraze's take-off mass (0.027 kg)
#: and maximum thrust (0.57 N), the P250 attitude fit of crazyflow 0.4 on roll, pitch and yaw,
#: a 0.03 s thrust lag (unverified), thrust equal to command. The closed loop's figures, the
#: shield's stop lengths (:data:`ephemeral.presets.CLOSED_LOOP_SHIELD`) and their proofs are
#: stated for it.
CF21: Final = CrazyflieParams()

#: crazyflow 0.4's ``cf2x_P250`` so_rpy fit (``crazyflow/dynamics/so_rpy/params.toml``):
#: mass 0.0318 kg, roll/pitch (-319.14, -20.85, 263.30), yaw (-284.28, -38.43, 502.58),
#: thrust = 0.98275823 x command, command limits 4 x 0.012817578393224994 and 4 x 0.12 N, no
#: thrust lag. Radius and gravity as the default (the fit has none; its gravity is 9.81).
P250: Final = CrazyflieParams(
    mass=0.0318,
    att_a=(-319.14, -319.14, -284.28),
    att_b=(-20.85, -20.85, -38.43),
    att_c=(263.30, 263.30, 502.58),
    thrust_min=4 * 0.012817578393224994,
    thrust_max=4 * 0.12,
    thrust_tau=0.0,
    cmd_f_coef=0.98275823,
)

#: crazyflow 0.4's ``cf2x_L250`` so_rpy fit (legacy propellers; the same file), at the file's
#: precision: mass 0.0328 kg, roll/pitch (-485.862, -33.177, 448.018), yaw (-333.244,
#: -39.536, 306.317), thrust = 1.0232246 x command, the P250 set's command limits, no thrust
#: lag. (An older legacy fit, -245.67 / -17.32 / 196.18 on roll and pitch, is not this one.)
L250: Final = CrazyflieParams(
    mass=0.0328,
    att_a=(-485.8620950386863, -485.8620950386863, -333.2438787006866),
    att_b=(-33.17729279340664, -33.17729279340664, -39.535506757052424),
    att_c=(448.0183990789311, 448.0183990789311, 306.31685518928396),
    thrust_min=4 * 0.012817578393224994,
    thrust_max=4 * 0.12,
    thrust_tau=0.0,
    cmd_f_coef=1.023224599403443,
)

#: The named vehicle sets, by the name a scenario gives as ``vehicle.preset``.
VEHICLE_PRESETS: Final[Mapping[str, CrazyflieParams]] = MappingProxyType(
    {"cf21": CF21, "p250": P250, "l250": L250}
)
#: Their names, in order.
VEHICLE_NAMES: Final = tuple(VEHICLE_PRESETS)
