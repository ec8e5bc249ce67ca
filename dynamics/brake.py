"""The braking stop on the nonlinear model: path flown after a velocity set-point of zero.

With ``ShieldParams.brake_on_stop`` a drone the shield stops gets a velocity set-point of zero
(:func:`dynamics.rollout.rollout` with ``brake``) instead of a zero displacement for the
position loop. The shield's stop length for a speed bound v is then
``v (tick + delay) + braking(v)`` (assumption A2 of ``papers/shield_design.md`` Section 1),
with ``braking(v)`` measured by :func:`brake_paths` (no linear bound is used: the velocity
loop saturates at ``tilt_max`` for velocity errors above ``tilt_max / kp_vel``, 0.8 m/s with
the default gains).

Measured (``python -m analysis stop-paths --part brake``): the braking stop is not shorter
than the position-hold stop from the same state. Below 0.8 m/s of error the velocity loop is linear,
its decay (``1 / (g kp_vel)``, 0.23 s) and the attitude lag set the braking path, and the
position-hold stop, which re-aims at the tick's position, commands a velocity back and so
brakes slightly harder.

All functions are batched over a leading axis of drones (directions).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dynamics.llc import LLCState, init_llc_state
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import QuadState, hover_state
from dynamics.rollout import rollout
from ephemeral.errors import ShapeError, as_float_array, check_finite

__all__ = ["brake_paths", "directions26", "steady_flight"]

FloatArray = NDArray[np.float64]


def directions26() -> FloatArray:
    """The 26 unit directions of the cube's faces, edges and corners, (26, 3).

    Examples
    --------
    >>> d = directions26()
    >>> d.shape, bool(np.allclose(np.linalg.norm(d, axis=1), 1.0))
    ((26, 3), True)
    """
    dirs = np.array([d for d in np.ndindex(3, 3, 3) if d != (1, 1, 1)], dtype=np.float64) - 1.0
    return np.asarray(dirs / np.linalg.norm(dirs, axis=1, keepdims=True), dtype=np.float64)


def _check_velocities(vel_W: ArrayLike) -> FloatArray:
    v = as_float_array("vel_W", vel_W)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ShapeError(f"vel_W must have shape (D, 3), found {v.shape}")
    check_finite("vel_W", v)
    return v


def steady_flight(
    vel_W: ArrayLike, params: CrazyflieParams, llc_params: LLCParams, *,
    seconds: float = 4.0, dt: float = 0.002,
) -> tuple[QuadState, LLCState]:  # fmt: skip
    """Drones in steady flight at ``vel_W``: from hover at the origin, the velocity set-point
    ``vel_W`` held for ``seconds`` (the velocity integrators charge to the drag trim).

    Parameters
    ----------
    vel_W : (D, 3) array_like
        Velocity in W, m/s.
    params, llc_params
        Vehicle and controller parameters.
    seconds, dt : float
        Duration and physics step, s.

    Returns
    -------
    quad, llc
        Leading shape (D,).

    Raises
    ------
    ShapeError
        ``vel_W`` not of shape (D, 3).
    ValueError
        ``vel_W`` not finite.
    """
    v = _check_velocities(vel_W)
    q = hover_state(np.zeros_like(v), params)
    llc = init_llc_state(q)
    q, llc, _ = rollout(q, llc, None, v, max(1, round(seconds / dt)), dt, params, llc_params)
    return q, llc


def brake_paths(
    vel_W: ArrayLike, params: CrazyflieParams | None = None,
    llc_params: LLCParams | None = None, *, go_W: ArrayLike | None = None,
    tick_steps: int = 29, seconds: float = 20.0, dt: float = 0.002, steady: bool = True,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """Path of drones from flight at ``vel_W`` braking to rest, nonlinear model.

    From :func:`steady_flight` at ``vel_W`` (or, with ``steady`` False, from level hover
    attitude moving at ``vel_W`` with zero integrators: the start of the linear model's
    :func:`dynamics.control_design.braking_per_speed`), optionally one tick (``tick_steps``
    sub-steps) with the position set-point ``position + go_W`` (the shield's last go), then
    the velocity set-point zero (``rollout(..., brake=...)``) until ``seconds`` s after the go
    tick. The path is the sum of the sub-step displacements' lengths from the start of the go
    tick (or of the brake when ``go_W`` is None).

    Parameters
    ----------
    vel_W : (D, 3) array_like
        Steady velocity in W before the stop, m/s.
    params, llc_params
        Vehicle and controller parameters (defaults when None).
    go_W : (D, 3) array_like or None
        Displacement set-point of the last go tick, m, W; None: brake at once.
    tick_steps : int
        Sub-steps per tick (29 at 500 Hz: the 0.058 s tick).
    seconds, dt : float
        Braking horizon and physics step, s.
    steady : bool
        Start from steady flight (True) or from the level state with zero integrators.

    Returns
    -------
    path : (D,) float
        m.
    final_speed : (D,) float
        Speed at the end, m/s (near 0 when ``seconds`` is long enough).

    Raises
    ------
    ShapeError
        ``vel_W`` or ``go_W`` not of shape (D, 3).
    ValueError
        A non-finite input.

    Examples
    --------
    >>> path, speed = brake_paths(np.array([[0.5, 0.0, 0.0]]), seconds=5.0)
    >>> bool(0.05 < path[0] < 0.5), bool(speed[0] < 1e-3)
    (True, True)
    """
    p = params or CrazyflieParams()
    lp = llc_params or LLCParams()
    v = _check_velocities(vel_W)
    if steady:
        q, llc = steady_flight(v, p, lp, dt=dt)
    else:
        q = dataclasses.replace(hover_state(np.zeros_like(v), p), vel=v.copy())
        llc = init_llc_state(q)
    path = np.zeros(v.shape[0])
    start = q.pos
    if go_W is not None:
        go = as_float_array("go_W", go_W)
        if go.shape != v.shape:
            raise ShapeError(f"go_W must have shape {v.shape}, found {go.shape}")
        check_finite("go_W", go)
        q, llc, rec = rollout(q, llc, q.pos + go, None, tick_steps, dt, p, lp)
        path += _path(start, rec.pos_W)
        start = q.pos
    brake = np.ones(v.shape[0], dtype=np.bool_)
    n = max(1, round(seconds / dt))
    q, llc, rec = rollout(q, llc, None, np.zeros_like(v), n, dt, p, lp, brake=brake)
    path += _path(start, rec.pos_W)
    return path, np.asarray(np.linalg.norm(q.vel, axis=-1), dtype=np.float64)


def _path(start: FloatArray, pos: FloatArray) -> FloatArray:
    """Length of the polyline ``start`` (D, 3), ``pos`` (n, D, 3), m."""
    full = np.concatenate([start[None], pos])
    return np.asarray(np.linalg.norm(np.diff(full, axis=0), axis=-1).sum(axis=0), np.float64)
