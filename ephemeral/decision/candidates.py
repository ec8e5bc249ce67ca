"""Candidate displacements and the argmin selection of the seed's controller (Eqs. 26-30).

All arrays live in the agent's own odometry frame O (see :mod:`ephemeral`). Agents are on the
leading axis B, candidates on axis C, range channels on the last axis K in the order
neighbours, targets, obstacles (:class:`ChannelLayout`).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.choices import BACKENDS, Backend
from ephemeral.decision._selection import (
    check_veto,
    checked_altitude,
    dispatch,
    linear_change_checked,
    use_numba_for,
)
from ephemeral.decision.costs import CostModel
from ephemeral.errors import ShapeError, as_float_array, check_shape

__all__ = [
    "BACKENDS",
    "ChannelLayout",
    "Selection",
    "candidate_set",
    "linear_change",
    "oracle_change",
    "select",
    "select_linear",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

#: Implementations of :func:`select`; "auto" is numba when it is installed, else numpy.


def candidate_set(eps_q: float, n_q: int) -> FloatArray:
    """Candidate displacements Q of Eqs. 26-27.

    For ``n = 1 .. n_q``, the 26 directions of ``{-1, 0, 1}^3`` without the zero vector, in
    lexicographic order of (x, y, z) from (-1, -1, -1) to (1, 1, 1), normalised and scaled by
    ``eps_q * n``; the zero vector last (so that it wins ties, Eq. 28's tie rule).

    Parameters
    ----------
    eps_q : float
        Step between shells eps_Q, m (> 0).
    n_q : int
        Number of shells N_Q (>= 1).

    Returns
    -------
    ndarray, shape (26 n_q + 1, 3)
        Candidate displacements, m, odometry frame.

    Raises
    ------
    ValueError
        If ``eps_q <= 0`` or not finite, or ``n_q < 1``.

    Examples
    --------
    >>> q = candidate_set(0.07, 6)
    >>> q.shape
    (157, 3)
    >>> bool((q[-1] == 0).all())
    True
    """
    eps = float(eps_q)
    if not np.isfinite(eps) or eps <= 0.0:
        raise ValueError(f"eps_q must be a finite number > 0, got {eps_q}")
    if int(n_q) != n_q or n_q < 1:
        raise ValueError(f"n_q must be an integer >= 1, got {n_q}")
    dirs = np.array([v for v in product((-1, 0, 1), repeat=3) if any(v)], dtype=np.float64)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    shells = eps * np.arange(1, int(n_q) + 1, dtype=np.float64)
    q = (shells[:, None, None] * dirs[None, :, :]).reshape(-1, 3)
    return np.concatenate([q, np.zeros((1, 3))], axis=0)


@dataclass(frozen=True)
class ChannelLayout:
    """Order of the range channels on the last axis: neighbours, then targets, then obstacles.

    The neighbour channels, when every other agent of a flock of N has one (H = N - 1), are
    in flock-index order with the agent itself left out: channel c of agent i carries agent
    ``c + (c >= i)`` (:meth:`neighbour_index`). The shield's give-way rule relies on it
    (``ShieldParams.give_way``: agent i gives way to the agents of a lower flock index, its
    channels ``c < i``, :func:`ephemeral.shield.gives_way_to`); a flock whose channels change
    source (:func:`ephemeral.decision.assign_channels`) has no such order and flies without
    give-way.

    Attributes
    ----------
    n_neighbours : int
        Number of neighbour channels H (>= 0).
    n_targets : int
        Number of target channels (>= 0; the target terms are summed).
    n_obstacles : int
        Number of obstacle channels (>= 0).

    Examples
    --------
    >>> ChannelLayout(4).n_channels
    5
    """

    n_neighbours: int
    n_targets: int = 1
    n_obstacles: int = 0

    def __post_init__(self) -> None:
        for name in ("n_neighbours", "n_targets", "n_obstacles"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
            object.__setattr__(self, name, int(value))

    @property
    def n_channels(self) -> int:
        """Total number of channels K."""
        return self.n_neighbours + self.n_targets + self.n_obstacles

    def neighbour_index(self, index: ArrayLike) -> IntArray:
        """(B, H) flock index of the agent each neighbour channel carries, for agents of flock
        index ``index`` (B,), in the order above: ``c + (c >= i)``.

        Examples
        --------
        >>> ChannelLayout(2).neighbour_index([0, 1, 2]).tolist()
        [[1, 2], [0, 2], [0, 1]]
        """
        i = np.asarray(index, dtype=np.intp).reshape(-1, 1)
        c = np.arange(self.n_neighbours, dtype=np.intp)[None, :]
        return np.asarray(c + (c >= i), dtype=np.intp)


@dataclass(frozen=True)
class Selection:
    """Result of :func:`select`.

    Attributes
    ----------
    index : ndarray of int, shape (B,)
        Index of the chosen candidate.
    move : ndarray, shape (B, 3)
        The chosen candidate displacement, m, odometry frame.
    cost : ndarray, shape (B,)
        Its cost (``inf`` when every candidate was vetoed).
    predicted : ndarray, shape (B, K)
        Predicted ranges after the chosen move (Eqs. 29-30), m; NaN for unknown channels.
    """

    index: IntArray
    move: FloatArray
    cost: FloatArray
    predicted: FloatArray


def select(
    model: CostModel,
    layout: ChannelLayout,
    candidates: ArrayLike,
    d_change: ArrayLike,
    ranges: ArrayLike,
    neighbour_mask: ArrayLike,
    *,
    z: ArrayLike | None = None,
    veto_distance: float | None = None,
    backend: Backend = "auto",
) -> Selection:
    """Choose the candidate of least cost for every agent (Eqs. 28-30), fully vectorised.

    Predicted ranges are ``d_hat = ranges + d_change`` (Eqs. 29-30). A channel whose current
    range is NaN is unknown: it is not a neighbour, and a NaN target or obstacle range adds no
    cost. A NaN predicted change with a known range counts as zero change. Among equal
    minima the last candidate wins (so a tie with the zero candidate, placed last by
    :func:`candidate_set`, keeps the agent still).

    Parameters
    ----------
    model : CostModel
        Case study and weights.
    layout : ChannelLayout
        Channel order; ``K = layout.n_channels``, ``H = layout.n_neighbours``.
    candidates : array_like, shape (C, 3)
        Candidate displacements, m, odometry frame.
    d_change : array_like, shape (B, C, K)
        Predicted range change for each candidate (Eq. 11, or :func:`oracle_change`), m.
        NaN allowed; infinite values are rejected.
    ranges : array_like, shape (B, K)
        Current measured ranges, m; NaN = not measured.
    neighbour_mask : array_like of bool, shape (B, H)
        Neighbourhood H_i (e.g. :func:`ephemeral.decision.neighbourhood.metric_neighbourhood`).
    z : array_like, shape (B,), optional
        Altitude (depth for MARITIME), m; required for AERIAL-G and MARITIME. A candidate
        changes it by ``q_z`` (by ``-q_z`` for MARITIME).
    veto_distance : float, optional
        Safety layer (an extension, not in the seed): candidates whose predicted range to any
        neighbour is below this value (m) are excluded; when every candidate of an agent is
        vetoed, the one with the largest predicted minimum neighbour range is chosen (last
        among ties). None (default): no veto, seed-literal.
    backend : {"auto", "numba", "numpy"}
        ``"numpy"``: array expressions over (B, C, K) temporaries. ``"numba"``: one compiled
        pass (:mod:`ephemeral.decision._select_kernel`, compiled on first use), with the same
        floating-point operations in the same order, hence the same index, move and cost.
        ``"auto"`` (default): numba when it is installed, else numpy.

    Returns
    -------
    Selection

    Raises
    ------
    ShapeError
        If an array has the wrong shape.
    ValueError
        If values are infinite, ranges negative, ``z`` is missing where needed,
        ``veto_distance`` is negative or not finite, or ``backend`` is unknown.
    ImportError
        For ``backend="numba"`` when numba is not installed.

    Examples
    --------
    >>> from ephemeral.decision.costs import CostModel, CostWeights
    >>> q = candidate_set(0.1, 1)
    >>> layout = ChannelLayout(1, n_targets=0)
    >>> change = -q[None, :, :1]        # a neighbour far along +x: range change = -q_x
    >>> sel = select(CostModel(weights=CostWeights(w_tar=0.0)), layout, q, change,
    ...              [[10.0]], [[True]])
    >>> bool(sel.move[0, 0] > 0)       # far above d_eq: move towards it
    True
    """
    return _select(
        model, layout, candidates, d_change, None, ranges, neighbour_mask, z, veto_distance,
        backend,
    )


def linear_change(candidates: ArrayLike, gradient: ArrayLike) -> FloatArray:
    """Predicted range changes of a linear predictor (Eq. 11): ``q_c . g_k`` per agent.

    Computed as ``(q_c0 g_0k + q_c1 g_1k) + q_c2 g_2k``, the order used by
    :func:`select_linear` on both backends.

    Parameters
    ----------
    candidates : array_like, shape (C, 3)
        Candidate displacements, m, odometry frame.
    gradient : array_like, shape (B, 3, K)
        Range gradient of every channel (column k), e.g. ``M^-1 P`` of the estimator
        (``ephemeral.estimator.predict(state, numpy.eye(3))``), dimensionless.

    Returns
    -------
    ndarray, shape (B, C, K)
        Predicted changes, m (NaN where the gradient is NaN).

    Examples
    --------
    >>> g = [[[1.0], [0.0], [-1.0]]]
    >>> linear_change([[0.1, 0.0, 0.2]], g).round(12).tolist()
    [[[-0.1]]]
    """
    q = as_float_array("candidates", candidates)
    check_shape("candidates", q, (None, 3))
    g = as_float_array("gradient", gradient)
    check_shape("gradient", g, (None, 3, None))
    return linear_change_checked(q, g)


def select_linear(
    model: CostModel,
    layout: ChannelLayout,
    candidates: ArrayLike,
    gradient: ArrayLike,
    ranges: ArrayLike,
    neighbour_mask: ArrayLike,
    *,
    z: ArrayLike | None = None,
    veto_distance: float | None = None,
    backend: Backend = "auto",
) -> Selection:
    """:func:`select` for a linear predictor, without the (B, C, K) array of changes.

    The same as ``select(..., linear_change(candidates, gradient), ...)`` (same index, move,
    cost and predicted ranges on both backends); the numba backend computes each change
    where it is used, which saves writing and reading B C K numbers.

    Parameters
    ----------
    gradient : array_like, shape (B, 3, K)
        Range gradients (Eq. 11: ``M^-1 P``, see :func:`linear_change`). NaN allowed (an
        agent or channel that cannot predict: zero change, as in :func:`select`).

    Other parameters, returns and exceptions are those of :func:`select`.

    Examples
    --------
    >>> from ephemeral.decision.costs import CostModel, CostWeights
    >>> q = candidate_set(0.1, 1)
    >>> grad = [[[-1.0], [0.0], [0.0]]]  # a neighbour far along +x
    >>> sel = select_linear(CostModel(weights=CostWeights(w_tar=0.0)), ChannelLayout(1, 0), q,
    ...                     grad, [[10.0]], [[True]])
    >>> bool(sel.move[0, 0] > 0)
    True
    """
    return _select(
        model, layout, candidates, None, gradient, ranges, neighbour_mask, z, veto_distance,
        backend,
    )


def _select(
    model: CostModel,
    layout: ChannelLayout,
    candidates: ArrayLike,
    d_change: ArrayLike | None,
    gradient: ArrayLike | None,
    ranges: ArrayLike,
    neighbour_mask: ArrayLike,
    z: ArrayLike | None,
    veto_distance: float | None,
    backend: Backend,
) -> Selection:
    """Validation and dispatch shared by :func:`select` and :func:`select_linear`."""
    use_numba = use_numba_for(backend)
    q = as_float_array("candidates", candidates)
    check_shape("candidates", q, (None, 3))
    r = as_float_array("ranges", ranges)
    mask = np.asarray(neighbour_mask)
    k = layout.n_channels
    h = layout.n_neighbours
    check_shape("ranges", r, (None, k))
    b = r.shape[0]
    c = q.shape[0]
    change: FloatArray | None = None
    grad: FloatArray | None = None
    if gradient is None:
        assert d_change is not None  # one of the two is given by the public functions
        change = as_float_array("d_change", d_change)
        check_shape("d_change", change, (b, c, k))
    else:
        grad = as_float_array("gradient", gradient)
        check_shape("gradient", grad, (b, 3, k))
    check_shape("neighbour_mask", mask, (b, h))
    if mask.dtype != np.bool_:
        raise ValueError(f"neighbour_mask must be boolean, found dtype {mask.dtype}")
    if c == 0:
        raise ShapeError("candidates must hold at least one row, found shape (0, 3)")
    if not np.isfinite(q).all():
        raise ValueError("candidates must be finite")
    if np.isinf(r).any() or (r < 0.0).any():
        raise ValueError("ranges must be >= 0 and finite or NaN")
    zv = checked_altitude(model, z, b)
    check_veto(veto_distance)
    return Selection(
        *dispatch(model, layout, q, change, grad, r, mask, zv, veto_distance, use_numba)
    )


def oracle_change(p_self: ArrayLike, p_channels: ArrayLike, candidates: ArrayLike) -> FloatArray:
    """Exact range changes from true positions: the oracle predictor, same shape as Eq. 11.

    ``d_change[b, c, k] = ||r_bk - q_c|| - ||r_bk||`` with ``r_bk = p_channels[b, k] - p_self[b]``,
    computed without a (B, C, K, 3) temporary. Candidates are taken in the world frame (an
    agent whose odometry frame equals the world frame).

    Parameters
    ----------
    p_self : array_like, shape (B, 3)
        Agent positions, m, world frame.
    p_channels : array_like, shape (B, K, 3)
        Positions of each agent's channels (neighbours, targets, obstacles), m; NaN rows give
        NaN changes (unknown channels).
    candidates : array_like, shape (C, 3)
        Candidate displacements, m.

    Returns
    -------
    ndarray, shape (B, C, K)

    Raises
    ------
    ShapeError
        If an array has the wrong shape.

    Examples
    --------
    >>> ch = oracle_change([[0.0, 0, 0]], [[[2.0, 0, 0]]], [[1.0, 0, 0], [0.0, 0, 0]])
    >>> ch[0, :, 0].tolist()
    [-1.0, 0.0]
    """
    p = as_float_array("p_self", p_self)
    pc = as_float_array("p_channels", p_channels)
    q = as_float_array("candidates", candidates)
    check_shape("p_self", p, (None, 3))
    check_shape("p_channels", pc, (p.shape[0], None, 3))
    check_shape("candidates", q, (None, 3))
    rel = pc - p[:, None, :]  # (B, K, 3)
    r2 = np.einsum("bkj,bkj->bk", rel, rel)
    cross = np.einsum("bkj,cj->bck", rel, q)
    q2 = np.einsum("cj,cj->c", q, q)
    new2 = r2[:, None, :] - 2.0 * cross + q2[None, :, None]
    return np.asarray(
        np.sqrt(np.maximum(new2, 0.0)) - np.sqrt(r2)[:, None, :], dtype=np.float64
    )
