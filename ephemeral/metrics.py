"""Flock-quality metrics of the seed's Section 3.5 (Eqs. 22-25), on ground-truth positions.

Positions are ``(..., N, 3)`` in the world frame, m, with optional leading axes (runs, time).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from ephemeral.errors import ShapeError, as_float_array

__all__ = [
    "RADIUS_FORMS",
    "centroid",
    "centroid_target_error",
    "dist_threshold",
    "flock_radius",
    "min_distance",
    "radius_threshold",
]

FloatArray = NDArray[np.float64]

RADIUS_FORMS = ("seed", "cube-root")


def _positions(p: ArrayLike, min_agents: int) -> FloatArray:
    arr = as_float_array("p", p)
    if arr.ndim < 2 or arr.shape[-1] != 3 or arr.shape[-2] < min_agents:
        raise ShapeError(
            f"p must have shape (..., N, 3) with N >= {min_agents}, found {arr.shape}"
        )
    return arr


def min_distance(p: ArrayLike) -> FloatArray:
    """Minimum pairwise distance dist(D), Eq. 22.

    Parameters
    ----------
    p : array_like, shape (..., N, 3)
        Positions, m, N >= 2.

    Returns
    -------
    ndarray, shape (...)
        m.

    Raises
    ------
    ShapeError
        If the last axis is not 3 or N < 2.

    Examples
    --------
    >>> float(min_distance([[0.0, 0, 0], [3.0, 0, 0], [0.0, 1, 0]]))
    1.0
    """
    arr = _positions(p, 2)
    n = arr.shape[-2]
    if n > _TREE_ABOVE:
        return _min_distance_tree(arr)
    # one slice per agent against the agents after it: contiguous slices, no (..., N(N-1)/2, 3)
    # temporary; the squared distances are the same numbers as pair by pair
    best = np.full(arr.shape[:-2], np.inf)
    for i in range(n - 1):
        diff = arr[..., i + 1 :, :] - arr[..., i : i + 1, :]
        best = np.minimum(best, np.einsum("...j,...j->...", diff, diff).min(axis=-1))
    return np.asarray(np.sqrt(best))


#: Flock size above which :func:`min_distance` finds the closest pairs with a k-d tree.
_TREE_ABOVE = 128


def _min_distance_tree(arr: FloatArray) -> FloatArray:
    """:func:`min_distance` of large flocks: each drone's nearest other by a k-d tree
    (:class:`scipy.spatial.cKDTree`, O(N log N) per configuration), the distance of that pair
    then computed as in the pairwise loop (the same squared sum), so both give the same
    minimum unless two pairs tie to the last bit."""
    flat = arr.reshape(-1, *arr.shape[-2:])
    best = np.empty(flat.shape[0])
    for i, pts in enumerate(flat):
        _, idx = cKDTree(pts).query(pts, k=2)
        diff = pts[idx[:, 1]] - pts
        best[i] = np.einsum("...j,...j->...", diff, diff).min()
    return np.asarray(np.sqrt(best.reshape(arr.shape[:-2])))


def centroid(p: ArrayLike) -> FloatArray:
    """Centroid of the flock, ``sum_j p_j / |D|`` (inside Eq. 24).

    Parameters
    ----------
    p : array_like, shape (..., N, 3)
        Positions, m, N >= 1.

    Returns
    -------
    ndarray, shape (..., 3)

    Examples
    --------
    >>> centroid([[0.0, 0, 0], [2.0, 0, 0]]).tolist()
    [1.0, 0.0, 0.0]
    """
    return np.asarray(_positions(p, 1).mean(axis=-2))


def flock_radius(p: ArrayLike) -> FloatArray:
    """Flock radius, Eq. 24: the largest distance of a drone from the centroid.

    Parameters
    ----------
    p : array_like, shape (..., N, 3)
        Positions, m, N >= 1.

    Returns
    -------
    ndarray, shape (...)
        m.

    Examples
    --------
    >>> float(flock_radius([[0.0, 0, 0], [2.0, 0, 0]]))
    1.0
    """
    arr = _positions(p, 1)
    return np.asarray(np.linalg.norm(arr - arr.mean(axis=-2, keepdims=True), axis=-1).max(-1))


def centroid_target_error(p: ArrayLike, p_tar: ArrayLike) -> FloatArray:
    """Distance between the flock's centroid and the target, m.

    Parameters
    ----------
    p : array_like, shape (..., N, 3)
        Positions, m.
    p_tar : array_like, shape broadcastable to (..., 3)
        Target position, m.

    Returns
    -------
    ndarray, shape (...)

    Examples
    --------
    >>> float(centroid_target_error([[0.0, 0, 0], [2.0, 0, 0]], [1.0, 0, 3.0]))
    3.0
    """
    target = as_float_array("p_tar", p_tar)
    if target.ndim < 1 or target.shape[-1] != 3:
        raise ShapeError(f"p_tar must have shape (..., 3), found {target.shape}")
    return np.asarray(np.linalg.norm(centroid(p) - target, axis=-1))


def dist_threshold(r_drone: float, r_safety: float) -> float:
    """Collision threshold of Eq. 23: ``dist_thr = 2 r_drone + r_safety`` (m).

    Raises
    ------
    ValueError
        If either argument is negative or not finite.

    Examples
    --------
    >>> round(dist_threshold(0.07, 0.14), 3)
    0.28
    """
    for name, value in (("r_drone", r_drone), ("r_safety", r_safety)):
        if not np.isfinite(value) or value < 0.0:
            raise ValueError(f"{name} must be a finite number >= 0, got {value}")
    return 2.0 * float(r_drone) + float(r_safety)


def radius_threshold(r_drone: float, n: int, factor: float, form: str = "seed") -> float:
    """Compactness threshold radius_thr of Eq. 25.

    ``form="seed"``: as printed in the seed, ``F r_drone |D|^(-1/3)``; it shrinks as the
    flock grows. ``form="cube-root"``: ``F r_drone |D|^(1/3)``, which grows like the radius of
    a packed flock (volume proportional to |D|), so one F fits all flock sizes. The analysis
    uses the cube-root form; see ``papers/decision_findings.md`` for the numbers.

    Parameters
    ----------
    r_drone : float
        Drone radius, m (> 0).
    n : int
        Flock size |D| (>= 1).
    factor : float
        The factor F (> 0).
    form : {"seed", "cube-root"}

    Raises
    ------
    ValueError
        For a non-positive argument or an unknown form.

    Examples
    --------
    >>> round(radius_threshold(0.07, 8, 100.0, form="seed"), 6)
    3.5
    >>> round(radius_threshold(0.07, 8, 100.0, form="cube-root"), 6)
    14.0
    """
    if form not in RADIUS_FORMS:
        raise ValueError(f"form must be one of {RADIUS_FORMS}, got {form!r}")
    if not np.isfinite(r_drone) or r_drone <= 0.0:
        raise ValueError(f"r_drone must be a finite number > 0, got {r_drone}")
    if not np.isfinite(factor) or factor <= 0.0:
        raise ValueError(f"factor must be a finite number > 0, got {factor}")
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    exponent = -1.0 / 3.0 if form == "seed" else 1.0 / 3.0
    return float(factor * r_drone * float(n) ** exponent)
