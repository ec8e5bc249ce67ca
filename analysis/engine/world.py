"""The world the flock flies in: spawn grids, the target's path and the true ranges.

Everything here is ground truth in the world frame W (z up, m); the agents never see it
except through their sensors.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from analysis.engine.config import SimConfig

__all__ = [
    "channel_ranges",
    "heard_neighbours",
    "others_index",
    "spawn_grid",
    "spawn_positions",
    "target_at",
    "true_ranges",
    "yaw_rotation",
]


def spawn_grid(
    n: int, spacing: float, height: float, center: Sequence[float], layers: int = 1
) -> NDArray[np.float64]:
    """Spawn positions on a horizontal grid, world frame, m.

    ``ceil(sqrt(n))`` columns (5 columns for 15 drones as 5 x 3, 3 x 3 for 9, 3 + 2 for 5),
    filled row by row and centred on ``center`` at ``height``. With ``layers = L > 1``: L
    such grids of ``ceil(n / L)`` drones each (the top one holds the rest), ``spacing``
    apart in height, the lowest at ``height``.

    Returns
    -------
    ndarray, shape (n, 3)

    Examples
    --------
    >>> spawn_grid(4, 2.0, 1.0, (0.0, 0.0)).tolist()[0]
    [-1.0, -1.0, 1.0]
    >>> spawn_grid(8, 2.0, 1.0, (0.0, 0.0), layers=2)[:, 2].tolist()
    [1.0, 1.0, 1.0, 1.0, 3.0, 3.0, 3.0, 3.0]
    """
    if layers > 1:
        per = -(-n // layers)
        blocks = [spawn_grid(min(per, n - lo), spacing, height + spacing * i, center)
                  for i, lo in enumerate(range(0, n, per))]  # fmt: skip
        return np.concatenate(blocks, axis=0)
    cols = int(np.ceil(np.sqrt(n))) if n != 15 else 5
    idx = np.arange(n)
    gx = (idx % cols).astype(float)
    gy = (idx // cols).astype(float)
    gx -= gx.mean()
    gy -= gy.mean()
    return np.stack(
        [center[0] + spacing * gx, center[1] + spacing * gy, np.full(n, float(height))], axis=-1
    )


def spawn_positions(cfg: SimConfig) -> NDArray[np.float64]:
    """The config's spawn positions (explicit rows, else the grid), shape (N, 3), m."""
    if cfg.flock.spawn_positions:
        return np.asarray(cfg.flock.spawn_positions, dtype=float)
    f = cfg.flock
    return spawn_grid(f.n_drones, f.grid_spacing, f.spawn_height, f.spawn_center,
                      f.spawn_layers)


def others_index(n: int) -> NDArray[np.intp]:
    """For each agent i the indices of the other agents in increasing order, shape (n, n-1).

    Examples
    --------
    >>> others_index(3).tolist()
    [[1, 2], [0, 2], [0, 1]]
    """
    full = np.broadcast_to(np.arange(n), (n, n))
    keep = ~np.eye(n, dtype=bool)
    return full[keep].reshape(n, n - 1)


def target_at(cfg: SimConfig, t: float) -> NDArray[np.float64]:
    """Target position at time ``t`` (s after the switch), world frame, m."""
    target = np.asarray(cfg.flock.target, dtype=float)
    for row in cfg.flock.target_path:
        if t >= row[0]:
            target = np.asarray(row[1:], dtype=float)
    return target


def true_ranges(
    pos: NDArray[np.float64], target: NDArray[np.float64], others: NDArray[np.intp]
) -> NDArray[np.float64]:
    """True ranges ``(R, N, N)``: the N-1 other agents (increasing index), then the target.

    Parameters
    ----------
    pos : (R, N, 3) float
        Positions, m, world frame.
    target : (3,) float
        Target position, m.
    others : (N, N-1) int
        :func:`others_index`.
    """
    diff = pos[..., others, :] - pos[..., :, None, :]  # (R, N, N-1, 3)
    d = np.sqrt(np.einsum("...k,...k->...", diff, diff))
    l_t = np.linalg.norm(pos - target, axis=-1)[..., None]
    return np.concatenate([d, l_t], axis=-1)


def yaw_rotation(yaw: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotations about world z by ``yaw`` (rad), shape ``yaw.shape + (3, 3)``."""
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(yaw), np.ones_like(yaw)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


def heard_neighbours(
    pos: NDArray[np.float64], n_heard: int, max_range: float = np.inf
) -> NDArray[np.intp]:
    """The ``n_heard`` nearest other drones of each drone within ``max_range``, nearest first.

    What each drone's radio hears (ground truth: by true distance, so a drone's noisy reading
    never decides whether a link exists). A k-d tree per run (:class:`scipy.spatial.cKDTree`):
    O(N log N) per run, no N x N array.

    Parameters
    ----------
    pos : (R, N, 3) float
        Positions, m, world frame.
    n_heard : int
        Links per drone, 1 <= n_heard <= N - 1.
    max_range : float
        Sensing range, m (> 0; ``inf`` = unlimited); drones farther away are not heard.

    Returns
    -------
    (R, N, n_heard) int
        Drone indices in the run, nearest first (ties by the tree's order), -1 padded where
        fewer are in range.

    Examples
    --------
    >>> p = np.array([[[0.0, 0, 0], [1.0, 0, 0], [5.0, 0, 0]]])
    >>> heard_neighbours(p, 2, max_range=2.0).tolist()
    [[[1, -1], [0, -1], [-1, -1]]]
    """
    r, n, _ = pos.shape
    out = np.empty((r, n, n_heard), dtype=np.intp)
    for run in range(r):  # one tree per run; the batch of runs is small at large N
        _, idx = cKDTree(pos[run]).query(
            pos[run], k=n_heard + 1, distance_upper_bound=max_range
        )
        # the first hit is the drone itself (distance 0) unless two drones coincide
        idx = np.asarray(idx, dtype=np.intp)
        own = idx == np.arange(n)[:, None]
        drop = np.where(own.any(axis=1), np.argmax(own, axis=1), n_heard)
        keep = np.arange(n_heard + 1)[None, :] != drop[:, None]
        rows = idx[keep].reshape(n, n_heard)
        out[run] = np.where(rows < n, rows, -1)
    return out


def channel_ranges(
    pos: NDArray[np.float64], target: NDArray[np.float64], slots: NDArray[np.intp]
) -> NDArray[np.float64]:
    """True ranges ``(R, N, c + 1)`` of the neighbour channels ``slots``, then the target.

    Parameters
    ----------
    pos : (R, N, 3) float
        Positions, m, world frame.
    target : (3,) float
        Target position, m.
    slots : (R, N, c) int
        The drone each channel carries (-1 = none: NaN range).
    """
    safe = np.where(slots >= 0, slots, 0)
    other = pos[np.arange(pos.shape[0])[:, None, None], safe]  # (R, N, c, 3)
    diff = other - pos[..., :, None, :]
    d = np.sqrt(np.einsum("...k,...k->...", diff, diff))
    d = np.where(slots >= 0, d, np.nan)
    l_t = np.linalg.norm(pos - target, axis=-1)[..., None]
    return np.concatenate([d, l_t], axis=-1)
