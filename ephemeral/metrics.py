"""Flock-quality metrics of the seed's Section 3.5 (Eqs. 22-25), on ground-truth positions,
and the flocking field's metrics of order and connectivity (:func:`order`,
:func:`algebraic_connectivity`; not in the seed).

Positions are ``(..., N, 3)`` in the world frame, m, with optional leading axes (runs, time);
velocities likewise, m/s.
"""

from __future__ import annotations

from typing import Final, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csr_matrix, diags
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ephemeral.choices import check_choice, choices
from ephemeral.decision.neighbourhood import Neighbourhood
from ephemeral.errors import ShapeError, as_float_array

__all__ = [
    "DENSE_BELOW",
    "RADIUS_FORMS",
    "RadiusForm",
    "algebraic_connectivity",
    "centroid",
    "centroid_target_error",
    "dist_threshold",
    "flock_radius",
    "fragment_radii",
    "fragments",
    "laplacian",
    "min_distance",
    "neighbourhood_graph",
    "order",
    "radius_threshold",
]

FloatArray = NDArray[np.float64]

#: The form of radius_thr (Eq. 25): the seed's printed one or the cube root.
RadiusForm = Literal["seed", "cube-root"]
RADIUS_FORMS: Final = choices(RadiusForm)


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


def radius_threshold(
    r_drone: float, n: int, factor: float, form: RadiusForm = "seed"
) -> float:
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
    check_choice("form", form, RadiusForm)
    if not np.isfinite(r_drone) or r_drone <= 0.0:
        raise ValueError(f"r_drone must be a finite number > 0, got {r_drone}")
    if not np.isfinite(factor) or factor <= 0.0:
        raise ValueError(f"factor must be a finite number > 0, got {factor}")
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    exponent = -1.0 / 3.0 if form == "seed" else 1.0 / 3.0
    return float(factor * r_drone * float(n) ** exponent)


def neighbourhood_graph(
    p: ArrayLike,
    rule: Neighbourhood = "global",
    *,
    r_h: float = np.inf,
    k: int = 1,
    channels: int | None = None,
    max_range: float = np.inf,
) -> csr_matrix:
    """Who is in whose neighbourhood H_i, from true positions: a sparse directed graph.

    Drone i hears the ``channels`` nearest others within ``max_range`` (all others in range
    when None); its neighbourhood is all heard drones (``"global"``), those closer than
    ``r_h`` (``"metric"``, Eq. 14) or the ``k`` nearest heard (``"topological"``). Computed by
    a k-d tree (:class:`scipy.spatial.cKDTree`), never as an N x N array.

    Parameters
    ----------
    p : array_like, shape (N, 3)
        Positions, m, N >= 1.
    rule : {"global", "metric", "topological"}
    r_h : float
        Metric radius, m (> 0).
    k : int
        Topological size (>= 1).
    channels : int or None
        Links per drone (>= 1); None: unlimited.
    max_range : float
        Sensing range, m (> 0; inf = unlimited).

    Returns
    -------
    scipy.sparse.csr_matrix, shape (N, N)
        Entry (i, j) is 1 when j is in H_i.

    Raises
    ------
    ValueError
        An unknown rule or a parameter out of range.

    Examples
    --------
    >>> g = neighbourhood_graph([[0.0, 0, 0], [1.0, 0, 0], [5.0, 0, 0]], "metric", r_h=2.0)
    >>> g.toarray().astype(int).tolist()
    [[0, 1, 0], [1, 0, 0], [0, 0, 0]]
    """
    arr = _positions(p, 1)
    if arr.ndim != 2:
        raise ShapeError(f"p must have shape (N, 3), found {arr.shape}")
    check_choice("rule", rule, Neighbourhood)
    if not (r_h > 0 and max_range > 0 and k >= 1 and (channels is None or channels >= 1)):
        raise ValueError(
            f"need r_h > 0, max_range > 0, k >= 1 and channels >= 1, got r_h={r_h}, "
            f"max_range={max_range}, k={k}, channels={channels}"
        )
    n = arr.shape[0]
    heard = n - 1 if channels is None else min(channels, n - 1)
    if rule == "topological":
        heard = min(heard, k)
    if rule == "metric":
        max_range = min(max_range, r_h)
    if heard < 1:
        return csr_matrix((n, n))
    dist, idx = cKDTree(arr).query(arr, k=heard + 1, distance_upper_bound=max_range)
    dist, idx = np.atleast_2d(dist)[:, 1:], np.atleast_2d(idx)[:, 1:]
    keep = idx < n
    if rule == "metric":
        keep &= dist < r_h  # strict, as Eq. 14
    rows = np.broadcast_to(np.arange(n)[:, None], idx.shape)[keep]
    return csr_matrix((np.ones(rows.size), (rows, idx[keep])), shape=(n, n))


def fragments(graph: csr_matrix) -> tuple[int, NDArray[np.int32]]:
    """Fragments of a flock: connected components of its neighbourhood graph.

    Two drones are in one fragment when a chain of neighbourhood links joins them, in either
    direction (weak connectivity: a link carries the cost coupling both ways through the
    flock's motion).

    Parameters
    ----------
    graph : scipy.sparse matrix, shape (N, N)
        :func:`neighbourhood_graph`.

    Returns
    -------
    n_fragments : int
    labels : ndarray of int, shape (N,)
        Fragment of each drone, 0 .. n_fragments - 1.

    Examples
    --------
    >>> g = neighbourhood_graph([[0.0, 0, 0], [1.0, 0, 0], [5.0, 0, 0]], "metric", r_h=2.0)
    >>> fragments(g)[0]
    2
    """
    n, labels = connected_components(graph, directed=True, connection="weak")
    return int(n), np.asarray(labels, dtype=np.int32)


def fragment_radii(p: ArrayLike, labels: ArrayLike) -> FloatArray:
    """Radius of each fragment (Eq. 24 applied to its drones alone), m.

    Parameters
    ----------
    p : array_like, shape (N, 3)
        Positions, m.
    labels : array_like of int, shape (N,)
        Fragment of each drone (:func:`fragments`), 0 .. F - 1.

    Returns
    -------
    ndarray, shape (F,)

    Examples
    --------
    >>> fragment_radii([[0.0, 0, 0], [2.0, 0, 0], [9.0, 0, 0]], [0, 0, 1]).tolist()
    [1.0, 0.0]
    """
    arr = _positions(p, 1)
    lab = np.asarray(labels)
    if lab.shape != arr.shape[:1]:
        raise ShapeError(f"labels must have shape ({arr.shape[0]},), found {lab.shape}")
    f = int(lab.max()) + 1
    count = np.bincount(lab, minlength=f).astype(float)
    sums = np.stack([np.bincount(lab, arr[:, a], minlength=f) for a in range(3)], -1)
    mean = np.asarray(sums, dtype=np.float64) / count[:, None]
    dist = np.linalg.norm(arr - mean[lab], axis=-1)
    out = np.zeros(f)
    np.maximum.at(out, lab, dist)
    return out


def order(v: ArrayLike, *, min_speed: float = 1e-3) -> FloatArray:
    """Order of a flock: the mean cosine between the velocities of two distinct drones.

    ``phi = 1 / (N (N - 1)) sum_{i != j} v_i . v_j / (|v_i| |v_j|)`` over the drones moving
    faster than ``min_speed`` (N of them), the order metric of the flocking literature (e.g.
    Vasarhelyi et al. 2018, SwarmLab); not in the seed. 1: all fly the same way; about 0:
    no common heading; -1 / (N - 1): as opposed as N directions can be. Computed in O(N)
    from ``|sum_i u_i|^2 = N + sum_{i != j} u_i . u_j`` for the unit vectors u_i.

    Parameters
    ----------
    v : array_like, shape (..., N, 3)
        Velocities, m/s, world frame.
    min_speed : float
        Drones slower than this (m/s, >= 0) have no heading and are left out.

    Returns
    -------
    ndarray, shape (...)
        In [-1, 1]; NaN where fewer than two drones move.

    Raises
    ------
    ShapeError
        If the last axis is not 3.
    ValueError
        If ``min_speed`` is negative or not finite.

    Examples
    --------
    >>> float(order([[1.0, 0, 0], [2.0, 0, 0], [0.0, 3, 0]]))  # cosines 1, 0, 0
    0.3333333333333333
    """
    arr = _positions(v, 1)
    if not np.isfinite(min_speed) or min_speed < 0.0:
        raise ValueError(f"min_speed must be a finite number >= 0 m/s, got {min_speed}")
    speed = np.linalg.norm(arr, axis=-1)
    moving = speed > min_speed
    unit = np.where(moving[..., None], arr / np.where(moving, speed, 1.0)[..., None], 0.0)
    n = np.count_nonzero(moving, axis=-1).astype(np.float64)
    total = unit.sum(axis=-2)
    pairs = np.einsum("...j,...j->...", total, total) - n
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(n >= 2, pairs / (n * (n - 1.0)), np.nan)
    return np.asarray(out, dtype=np.float64)


def laplacian(graph: csr_matrix) -> csr_matrix:
    """Graph Laplacian ``L = D - A`` of the undirected form of a neighbourhood graph.

    ``A_ij = 1`` when j is in H_i or i in H_j (either drone senses the other), the same
    symmetrisation as :func:`fragments`' weak connectivity; ``D`` its degree matrix.

    Parameters
    ----------
    graph : scipy.sparse matrix, shape (N, N)
        :func:`neighbourhood_graph` (any non-zero entry is a link; the diagonal is ignored).

    Returns
    -------
    scipy.sparse.csr_matrix, shape (N, N)

    Examples
    --------
    >>> g = neighbourhood_graph([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]], "metric", r_h=1.5)
    >>> laplacian(g).toarray().astype(int).tolist()
    [[1, -1, 0], [-1, 2, -1], [0, -1, 1]]
    """
    a = csr_matrix(graph, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ShapeError(f"graph must be square (N, N), found {a.shape}")
    a = ((a != 0) + (a.T != 0)).astype(np.float64).tocsr()
    a.setdiag(0.0)
    a.eliminate_zeros()
    degree = np.asarray(a.sum(axis=1)).ravel()
    return csr_matrix(diags(degree) - a)


#: Flock size from which :func:`algebraic_connectivity` uses the sparse eigensolver.
DENSE_BELOW: Final = 500


def algebraic_connectivity(graph: csr_matrix) -> float:
    """Algebraic connectivity (Fiedler value) lambda_2 of a neighbourhood graph.

    The second smallest eigenvalue of :func:`laplacian` (Fiedler 1973): 0 exactly when the
    undirected graph has two or more components (returned without an eigensolve), and
    larger the better connected the flock (for a fixed N). Below :data:`DENSE_BELOW` drones
    from all eigenvalues of the dense Laplacian (:func:`numpy.linalg.eigvalsh`); from there on
    from the two eigenvalues nearest a small negative shift of the sparse one
    (:func:`scipy.sparse.linalg.eigsh`, shift-invert mode, so a factorisation of the sparse
    ``L - sigma I`` and never an N x N array).

    Parameters
    ----------
    graph : scipy.sparse matrix, shape (N, N)
        :func:`neighbourhood_graph`.

    Returns
    -------
    float
        lambda_2 >= 0 (links per drone); 0 for N < 2.

    Examples
    --------
    >>> g = neighbourhood_graph([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]], "metric", r_h=1.5)
    >>> round(algebraic_connectivity(g), 12)  # the path of 3: 2 - 2 cos(pi / 3)
    1.0
    """
    lap = laplacian(graph)
    n = lap.shape[0]
    if n < 2 or fragments(lap)[0] > 1:
        return 0.0
    if n < DENSE_BELOW:
        return float(max(np.linalg.eigvalsh(lap.toarray())[1], 0.0))
    from scipy.sparse.linalg import eigsh

    vals = eigsh(lap.tocsc(), k=2, sigma=-1e-2, which="LM", return_eigenvectors=False,
                 tol=1e-10)  # fmt: skip
    return float(max(np.sort(vals)[1], 0.0))
