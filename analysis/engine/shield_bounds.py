"""The shield's bounds against the drone a config flies: re-derived, or the config refused.

The shield's stop lengths (assumption A2g of ``papers/formal_notes.md`` Section 5) are paths
of one vehicle under one LLC at one tick. :data:`ephemeral.presets.CLOSED_LOOP_SHIELD` holds
those of the default vehicle (``"cf21"``), the default LLC and the 17 Hz tick (29 steps of
2 ms); :data:`ephemeral.presets.VEHICLE_SHIELDS` those of the other named vehicle sets.
:class:`analysis.engine.config.SimConfig` checks the shield of a config whose vehicle is not
the default (:func:`check_shield_bounds`): every bound must be at least the one derived for
the config's own drone, LLC and timing (:func:`derive_bounds`), or the config is refused with
the derived figures in the message. The same check applies to the default vehicle at a tick
other than the reference (``timing.range_hz`` or ``timing.physics_hz`` changed): the shipped
bounds are the 17 Hz tick's, and a slower tick (``timing.range_hz = 10``) needs longer ones.
On the default vehicle at the reference tick the bounds are the user's to choose (the shield
studies fly deliberately short ones); the function itself also checks a default vehicle
under another LLC when called.

Derivation (the same as the shipped numbers'): the graded rule's ``L_0, L_1 .. L_n`` are
:func:`dynamics.control_design.graded_stop_lengths` of ``(0, *caps)``, the escape's R and g
:func:`dynamics.control_design.escape_bounds`, with the config's reset, tick and physics step,
rounded up to 0.01 m (R and g to 0.001). The binary rule needs ``speed_limit`` at least the
linear speed bound ``max_axis velocity_peak_gain x kp_pos (max_step + speed_limit tick)`` and
``braking_distance`` at least ``speed_limit x max_axis braking_per_speed``
(``papers/formal_notes.md`` Section 5, the ``capped`` variant); a binary rule without
``max_step``, or with ``brake_on_stop`` (a nonlinear bound), has no derivation here and is
refused on another drone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

from dynamics.control_design import (
    braking_per_speed,
    escape_bounds,
    graded_stop_lengths,
    velocity_peak_gain,
)
from dynamics.params import CF21, VEHICLE_PRESETS, CrazyflieParams, LLCParams
from ephemeral import ShieldParams, presets

__all__ = [
    "REFERENCE_DT",
    "REFERENCE_SUBSTEPS",
    "DerivedBounds",
    "ShieldBoundsError",
    "check_shield_bounds",
    "derive_bounds",
    "shipped_shield",
]

#: Physics step (s) and steps per tick of the reference the shipped bounds were derived at.
REFERENCE_DT = 0.002
REFERENCE_SUBSTEPS = 29


class ShieldBoundsError(ValueError):
    """The shield's bounds are shorter than those derived for the config's drone."""


@dataclass(frozen=True)
class DerivedBounds:
    """The graded shield's bounds for one drone, LLC and tick, rounded up.

    Attributes
    ----------
    stop_lengths : tuple of float
        ``L_1 .. L_n``, m (0.01 m steps).
    rest_length : float
        ``L_0``, m (0.01 m steps).
    escape_rest, escape_gain : float or None
        R (m) and g (m per m), 0.001 steps; None without an escape wait.
    """

    stop_lengths: tuple[float, ...]
    rest_length: float
    escape_rest: float | None
    escape_gain: float | None

    def overrides(self) -> dict[str, object]:
        """These bounds as ``shield.*`` config overrides."""
        out: dict[str, object] = {
            "shield.stop_lengths": list(self.stop_lengths),
            "shield.rest_length": self.rest_length,
        }
        if self.escape_rest is not None:
            out["shield.escape_rest"] = self.escape_rest
            out["shield.escape_gain"] = self.escape_gain
        return out


def _round_up(value: float, step: float) -> float:
    """``value`` rounded up to a multiple of ``step``, as a short decimal."""
    digits = round(-math.log10(step))
    return round(math.ceil(round(value / step, 9)) * step, digits)


@lru_cache(maxsize=16)
def derive_bounds(
    vehicle: CrazyflieParams, llc: LLCParams, caps: tuple[float, ...], memory: int,
    reset_on_stop: bool, escape_wait: int | None, tick: float, dt: float,
) -> DerivedBounds:  # fmt: skip
    """The graded shield's bounds for ``vehicle`` and ``llc`` (see the module docstring).

    Parameters
    ----------
    vehicle, llc
        The drone and its controller.
    caps : tuple of float
        ``s_1 < ... < s_n``, m.
    memory : int
        Ticks.
    reset_on_stop : bool
        The stop zeroes the horizontal velocity integrators.
    escape_wait : int or None
        W, ticks; None: no escape.
    tick, dt : float
        Decision tick and physics step, s.

    Returns
    -------
    DerivedBounds
        Cached per arguments; a few seconds on first call.

    Examples
    --------
    >>> from ephemeral.presets import CLOSED_LOOP_SHIELD as s
    >>> b = derive_bounds(CF21, LLCParams(), s.caps, s.memory, True, 40, 0.058, 0.002)
    >>> b.stop_lengths, b.rest_length, b.escape_rest, b.escape_gain
    ((0.12, 0.17, 0.23, 0.3, 0.38), 0.09, 0.028, 0.887)
    """
    ell = graded_stop_lengths((0.0, *caps), memory, vehicle, llc, tick=tick, dt=dt,
                              reset_on_stop=reset_on_stop)  # fmt: skip
    rest, gain = None, None
    if escape_wait is not None:
        r, g = escape_bounds(caps[-1], escape_wait, vehicle, llc, tick=tick, dt=dt,
                             reset_on_stop=reset_on_stop)  # fmt: skip
        rest, gain = _round_up(r, 0.001), _round_up(g, 0.001)
    return DerivedBounds(
        stop_lengths=tuple(_round_up(float(x), 0.01) for x in ell[1:]),
        rest_length=_round_up(float(ell[0]), 0.01),
        escape_rest=rest,
        escape_gain=gain,
    )


def shipped_shield(vehicle: CrazyflieParams) -> ShieldParams | None:
    """The closed-loop shield derived for ``vehicle`` if it is a named set, else None
    (:data:`ephemeral.presets.VEHICLE_SHIELDS`)."""
    for name, params in VEHICLE_PRESETS.items():
        if params == vehicle:
            return presets.VEHICLE_SHIELDS.get(name)
    return None


def _same_rule(shield: ShieldParams, shipped: ShieldParams) -> bool:
    names = ("caps", "memory", "reset_on_stop", "brake_on_stop", "infer", "give_way",
             "escape_wait")  # fmt: skip
    return all(getattr(shield, n) == getattr(shipped, n) for n in names)


def _at_least(got: float | None, want: float | None) -> bool:
    return want is None or (got is not None and got >= want)


def check_shield_bounds(
    shield: ShieldParams, vehicle: CrazyflieParams, llc: LLCParams, substeps: int, dt: float
) -> None:
    """Refuse a shield whose bounds are shorter than those of the drone it runs on.

    Parameters
    ----------
    shield
        The shield as the config builds it (its ``tick`` is ``substeps dt``).
    vehicle, llc
        The config's drone and controller.
    substeps : int
        Physics steps per tick.
    dt : float
        Physics step, s.

    Raises
    ------
    ShieldBoundsError
        A bound below the one derived for this drone (the message gives the derived ones as
        ``shield.*`` keys), or a rule with no derivation on a drone other than the reference.

    Examples
    --------
    >>> from ephemeral.presets import CLOSED_LOOP_SHIELD
    >>> check_shield_bounds(CLOSED_LOOP_SHIELD, CF21, LLCParams(), 29, 0.002)  # the reference
    """
    if (vehicle == CF21 and llc == LLCParams() and substeps == REFERENCE_SUBSTEPS
            and math.isclose(dt, REFERENCE_DT, rel_tol=1e-12)):  # fmt: skip
        return
    what = "this drone" if vehicle != CF21 else (
        f"this LLC and a tick of {substeps} x {dt:g} s (the shipped bounds are the "
        f"{REFERENCE_SUBSTEPS} x {REFERENCE_DT:g} s tick's, timing.range_hz = 17)")
    if shield.caps is None:
        _check_binary(shield, vehicle, llc, dt, what)
        return
    shipped = shipped_shield(vehicle)
    if (shipped is not None and llc == LLCParams() and substeps == REFERENCE_SUBSTEPS
            and math.isclose(dt, REFERENCE_DT, rel_tol=1e-12) and _same_rule(shield, shipped)):
        want = DerivedBounds(tuple(shipped.stop_lengths or ()), float(shipped.rest_length or 0.0),
                             shipped.escape_rest, shipped.escape_gain)  # fmt: skip
    else:
        want = derive_bounds(vehicle, llc, tuple(shield.caps), shield.memory,
                             shield.reset_on_stop, shield.escape_wait, shield.tick, dt)  # fmt: skip
    got = tuple(shield.stop_lengths or ())
    ok = (
        len(got) == len(want.stop_lengths)
        and all(g >= w for g, w in zip(got, want.stop_lengths, strict=True))
        and (not shield.infer or _at_least(shield.rest_length, want.rest_length))
        and _at_least(shield.escape_rest, want.escape_rest)
        and _at_least(shield.escape_gain, want.escape_gain)
    )
    if not ok:
        sets = " ".join(f"--set {k}={v}" for k, v in want.overrides().items())
        raise ShieldBoundsError(
            f"shield: the stop bounds (stop_lengths {got}, rest_length {shield.rest_length}, "
            f"escape_rest {shield.escape_rest}, escape_gain {shield.escape_gain}) are shorter "
            f"than those derived for {what} (stop_lengths {want.stop_lengths}, rest_length "
            f"{want.rest_length}, escape_rest {want.escape_rest}, escape_gain "
            f"{want.escape_gain}); the separation guarantee would rest on another drone's or "
            f"tick's stops. Use the derived ones ({sets}), or set shield.enabled = false"
        )


def _check_binary(
    shield: ShieldParams, vehicle: CrazyflieParams, llc: LLCParams, dt: float, what: str
) -> None:
    """The binary rule's speed and braking bounds against their linear derivation."""
    if shield.max_step is None or shield.brake_on_stop:
        raise ShieldBoundsError(
            f"shield: the binary rule without max_step or with brake_on_stop has no derived "
            f"bound for {what} (its speed limit or braking distance would rest on another "
            "drone's); use the graded rule, whose bounds are derived per drone, or set "
            "shield.enabled = false"
        )
    gain = max(velocity_peak_gain(vehicle, llc, a) for a in ("x", "z"))
    speed = gain * llc.kp_pos * (shield.max_step + shield.speed_limit * shield.tick)
    per_speed = max(braking_per_speed(vehicle, llc, a, tick=shield.tick, dt=dt) for a in "xz")
    braking = shield.speed_limit * per_speed
    if shield.speed_limit < speed or shield.braking_distance < braking:
        raise ShieldBoundsError(
            f"shield: speed_limit {shield.speed_limit} m/s and braking_distance "
            f"{shield.braking_distance} m are below the linear bounds for {what} "
            f"({speed:.4f} m/s; {braking:.4f} m at that speed limit); raise them or set "
            "shield.enabled = false"
        )
