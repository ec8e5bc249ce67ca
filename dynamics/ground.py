"""The ground: a horizontal plane no drone passes through.

A drone whose true height reaches the ground plane (world z <= ``z_ground``, z up) has
crashed: from then on it stays where it touched down, at rest and level, and stays in the
log. This is a pure function applied after each :func:`dynamics.rollout.rollout` call,
with the sub-step positions of its record giving the crash time to one physics sub-step:

    quad, llc, rec = rollout(quad, llc, None, vel_sp, n_steps, dt, params, llc_params)
    ground, quad = apply_ground(ground, quad, rec.pos_W, t_start=t, dt=dt)

The plane is the same world plane in every case. In MARITIME's frame (depth below the
surface at ``surface_z``, :mod:`ephemeral.decision.costs`) it is the depth ``surface_z`` below
the surface: the vehicles are still quadrotors over a floor at z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dynamics.quadrotor import QuadState
from ephemeral.errors import ShapeError

__all__ = ["GroundState", "apply_ground", "first_below", "init_ground"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GroundState:
    """Which drones have crashed into the ground, when and where (leading shape ``S``).

    Attributes
    ----------
    crashed : ndarray of bool, shape S
        True from the crash on.
    t_crash : ndarray, shape S
        Time of the crash, s (the simulation's clock); NaN while not crashed.
    pos_crash_W : ndarray, shape S + (3,)
        Touch-down point in the world frame, m (z = ``z_ground``); NaN while not crashed.
    z_ground : float
        Height of the ground plane in the world frame, m (z up). Default 0.

    Raises
    ------
    ShapeError
        If the fields do not share the leading shape ``S``.
    ValueError
        If ``z_ground`` is not finite.
    """

    crashed: NDArray[np.bool_]
    t_crash: FloatArray
    pos_crash_W: FloatArray
    z_ground: float = 0.0

    def __post_init__(self) -> None:
        crashed = np.asarray(self.crashed, dtype=bool)
        t_crash = np.asarray(self.t_crash, dtype=float)
        pos = np.asarray(self.pos_crash_W, dtype=float)
        if t_crash.shape != crashed.shape or pos.shape != (*crashed.shape, 3):
            raise ShapeError(
                f"t_crash must have shape {crashed.shape} and pos_crash_W "
                f"{(*crashed.shape, 3)} (crashed's shape), found {t_crash.shape} and {pos.shape}"
            )
        if not math.isfinite(self.z_ground):
            raise ValueError(f"z_ground must be a finite height in m, got {self.z_ground!r}")
        object.__setattr__(self, "crashed", crashed)
        object.__setattr__(self, "t_crash", t_crash)
        object.__setattr__(self, "pos_crash_W", pos)
        object.__setattr__(self, "z_ground", float(self.z_ground))

    @property
    def n_crashed(self) -> int:
        """Number of crashed drones over the whole batch."""
        return int(np.count_nonzero(self.crashed))


def init_ground(shape: tuple[int, ...], z_ground: float = 0.0) -> GroundState:
    """No drone crashed yet, for a batch of leading shape ``shape`` (e.g. ``(runs, drones)``).

    Examples
    --------
    >>> init_ground((2, 5)).n_crashed
    0
    """
    shape = tuple(int(s) for s in shape)
    return GroundState(
        np.zeros(shape, dtype=bool),
        np.full(shape, np.nan),
        np.full((*shape, 3), np.nan),
        z_ground,
    )


def first_below(z: ArrayLike, z_ground: float = 0.0) -> tuple[NDArray[np.bool_], NDArray[np.intp]]:
    """Whether and at which index along axis 0 a height series first reaches the ground.

    Parameters
    ----------
    z : array_like, shape (T,) + S
        Heights over T samples, m, world frame.
    z_ground : float
        Ground height, m.

    Returns
    -------
    hit : ndarray of bool, shape S
        True where some sample has ``z <= z_ground``.
    index : ndarray of int, shape S
        Index of the first such sample (0 where ``hit`` is False).

    Examples
    --------
    >>> hit, idx = first_below([[1.0, 0.5], [0.2, -0.1], [-0.3, 0.4]])
    >>> hit.tolist(), idx.tolist()
    ([True, True], [2, 1])
    """
    arr = np.asarray(z, dtype=float)
    if arr.ndim < 1 or arr.shape[0] == 0:
        raise ShapeError(f"z must have at least one sample on axis 0, found shape {arr.shape}")
    below = arr <= z_ground
    hit = np.asarray(below.any(axis=0), dtype=bool)
    index = np.asarray(np.where(hit, np.argmax(below, axis=0), 0), dtype=np.intp)
    return hit, index


def apply_ground(
    ground: GroundState,
    quad: QuadState,
    pos_path_W: ArrayLike,
    *,
    t_start: float,
    dt: float,
) -> tuple[GroundState, QuadState]:
    """Crash the drones that reached the ground; hold every crashed drone where it touched down.

    Parameters
    ----------
    ground : GroundState
        Crashes so far, leading shape ``S``.
    quad : QuadState
        Vehicle state at the end of the step (after :func:`dynamics.rollout.rollout`), ``S``.
    pos_path_W : array_like, shape (n_steps,) + S + (3,)
        World positions after each physics sub-step of that step (``RolloutRecord.pos_W``), m;
        its last entry is ``quad.pos``.
    t_start : float
        Simulation time at the start of the step, s.
    dt : float
        Physics sub-step, s (> 0).

    Returns
    -------
    ground : GroundState
        With the new crashes: time ``t_start + (k + 1) dt`` of the first sub-step ``k`` at or
        below the plane, touch-down point at that sub-step's x, y and ``z = z_ground``.
    quad : QuadState
        ``quad`` with every crashed drone (old and new) at its touch-down point, zero velocity,
        level (zero roll, pitch and rates; yaw kept) and zero thrust. Other drones unchanged.
        The inputs are not modified.

    Raises
    ------
    ShapeError
        If the shapes do not match ``S``.
    ValueError
        If ``dt <= 0`` or ``t_start`` is not finite.

    Examples
    --------
    >>> from dynamics.params import CrazyflieParams
    >>> from dynamics.quadrotor import hover_state
    >>> q = hover_state(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, -0.2]]), CrazyflieParams())
    >>> path = np.stack([q.pos + [0.0, 0.0, 0.5], q.pos])  # two sub-steps, drone 1 sinks
    >>> g, q2 = apply_ground(init_ground((2,)), q, path, t_start=3.0, dt=0.002)
    >>> g.crashed.tolist(), float(g.t_crash[1]), q2.pos[1].tolist()
    ([False, True], 3.004, [1.0, 0.0, 0.0])
    """
    if not dt > 0.0:
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    if not math.isfinite(t_start):
        raise ValueError(f"t_start must be a finite time in s, got {t_start!r}")
    shape = quad.shape
    if ground.crashed.shape != shape:
        raise ShapeError(
            f"ground must have the quad's leading shape {shape}, found {ground.crashed.shape}"
        )
    path = np.asarray(pos_path_W, dtype=float)
    if path.ndim != len(shape) + 2 or path.shape[1:] != (*shape, 3) or path.shape[0] < 1:
        raise ShapeError(
            f"pos_path_W must have shape (n_steps,) + {(*shape, 3)}, found {path.shape}"
        )
    if path[..., 2].min() > ground.z_ground and not ground.crashed.any():
        return ground, quad  # nothing touched the ground: the usual case, kept cheap
    hit, k = first_below(path[..., 2], ground.z_ground)
    new = hit & ~ground.crashed
    crashed = ground.crashed | new
    t_crash = np.where(new, t_start + (k + 1) * dt, ground.t_crash)
    touch = np.take_along_axis(path, k[None, ..., None].repeat(3, axis=-1), axis=0)[0]
    touch[..., 2] = ground.z_ground
    pos_crash = np.where(new[..., None], touch, ground.pos_crash_W)
    out_ground = GroundState(crashed, t_crash, pos_crash, ground.z_ground)
    if not crashed.any():
        return out_ground, quad
    c3 = crashed[..., None]
    rpy = quad.rpy.copy()
    rpy[..., :2] = np.where(c3[..., :1], 0.0, rpy[..., :2])
    out_quad = QuadState(
        pos=np.where(c3, pos_crash, quad.pos),
        vel=np.where(c3, 0.0, quad.vel),
        rpy=rpy,
        rpy_rate=np.where(c3, 0.0, quad.rpy_rate),
        thrust=np.where(crashed, 0.0, quad.thrust),
    )
    return out_ground, out_quad
