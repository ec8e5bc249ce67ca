"""Candidate displacements and the argmin selection of the seed's controller (Eqs. 26-30).

All arrays live in the agent's own odometry frame O (see :mod:`ephemeral`). Agents are on the
leading axis B, candidates on axis C, range channels on the last axis K in the order
neighbours, targets, obstacles (:class:`ChannelLayout`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import product

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.choices import BACKENDS, Backend, check_choice
from ephemeral.decision import _select_kernel
from ephemeral.decision.costs import (
    CostModel,
    _sum_channels,
    aerial_target,
    calm,
    cohesion,
    elevation,
    ground_target,
    obstacle,
    separation,
)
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


def _last_argmin(values: FloatArray) -> IntArray:
    """Index of the last minimum along axis 1 (the seed's tie rule)."""
    n = values.shape[1]
    return np.asarray(n - 1 - np.argmin(values[:, ::-1], axis=1), dtype=np.intp)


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
    qb = q[None, :, :, None]
    gb = g[:, None, :, :]
    with np.errstate(invalid="ignore"):  # 0 * inf: NaN, rejected by select as infinite input
        out = (qb[:, :, 0] * gb[:, :, 0] + qb[:, :, 1] * gb[:, :, 1]) + qb[:, :, 2] * gb[:, :, 2]
    return np.asarray(out, dtype=np.float64)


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


def _use_numba(backend: Backend) -> bool:
    check_choice("backend", backend, Backend)
    if backend == "numba" and not _select_kernel.NUMBA_AVAILABLE:
        raise ImportError("backend='numba' needs numba, which is not installed")
    return backend == "numba" or (backend == "auto" and _select_kernel.NUMBA_AVAILABLE)


def _checked_altitude(model: CostModel, z: ArrayLike | None, b: int) -> FloatArray | None:
    if not model.needs_altitude:
        return None
    if z is None:
        raise ValueError(f"case {model.case} needs the altitude z of every agent")
    zv = as_float_array("z", z)
    check_shape("z", zv, (b,))
    if not np.isfinite(zv).all():
        raise ValueError("z must be finite")
    return zv


def _check_veto(veto_distance: float | None) -> None:
    if veto_distance is not None and (not np.isfinite(veto_distance) or veto_distance < 0.0):
        raise ValueError(f"veto_distance must be a finite number >= 0, got {veto_distance}")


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
    use_numba = _use_numba(backend)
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
    zv = _checked_altitude(model, z, b)
    _check_veto(veto_distance)
    return _dispatch(model, layout, q, change, grad, r, mask, zv, veto_distance, use_numba)


def _dispatch(
    model: CostModel,
    layout: ChannelLayout,
    q: FloatArray,
    change: FloatArray | None,
    grad: FloatArray | None,
    r: FloatArray,
    mask: BoolArray,
    zv: FloatArray | None,
    veto_distance: float | None,
    use_numba: bool,
) -> Selection:
    """The selection from checked arrays (``change`` or ``grad`` given), by either backend."""
    rows = np.arange(r.shape[0])
    if use_numba:
        index, cost = _select_numba(model, layout, q, change, grad, r, mask, zv, veto_distance)
        if change is not None:
            picked = change[rows, index]
        else:
            assert grad is not None
            qi = q[index][:, :, None]  # (B, 3, 1), same order as linear_change
            picked = (qi[:, 0] * grad[:, 0] + qi[:, 1] * grad[:, 1]) + qi[:, 2] * grad[:, 2]
    else:
        if change is None:
            assert grad is not None
            change = linear_change(q, grad)
        index, cost = _select_numpy(model, layout, q, change, r, mask, zv, veto_distance)
        picked = change[rows, index]
    picked = np.where(np.isnan(picked), 0.0, picked)
    return Selection(
        index=index,
        move=q[index].copy(),
        cost=cost,
        predicted=np.asarray(r + picked, dtype=np.float64),
    )


_INF_CHANGE = "d_change must be finite or NaN, found infinite entries"
_EMPTY_CHANGE = np.zeros((0, 0, 0))
_EMPTY_GRADIENT = np.zeros((0, 3, 0))


def _select_numpy(
    model: CostModel,
    layout: ChannelLayout,
    q: FloatArray,
    change: FloatArray,
    r: FloatArray,
    mask: BoolArray,
    zv: FloatArray | None,
    veto_distance: float | None,
) -> tuple[IntArray, FloatArray]:
    """Index and cost (B,) of :func:`select` from (B, C, K) array expressions.

    The order of operations is the one of :func:`ephemeral.decision._select_kernel.select_py`.
    """
    finite_change = bool(np.isfinite(change).all())
    if not finite_change and np.isinf(change).any():
        raise ValueError(_INF_CHANGE)
    k = layout.n_channels
    h = layout.n_neighbours
    n_t = layout.n_targets
    w = model.weights
    known = np.isfinite(r)
    if not finite_change:
        change = np.where(np.isnan(change), 0.0, change)

    def d_hat(lo: int, hi: int) -> FloatArray:
        # predicted ranges of channels lo:hi, (B, C, hi - lo), contiguous (Eqs. 29-30)
        return np.asarray(r[:, None, lo:hi] + change[:, :, lo:hi], dtype=np.float64)

    d_nb = d_hat(0, h)
    nb_mask = (mask & known[:, :h])[:, None, :]
    cost = cohesion(d_nb, nb_mask, w) + separation(d_nb, nb_mask, w)
    z_hat: FloatArray | None = None
    if zv is not None:
        z_hat = zv[:, None] + model.z_sign * q[None, :, 2]
        cost += elevation(z_hat, w)
    if n_t:
        l_hat = d_hat(h, h + n_t)
        t_known = known[:, None, h : h + n_t]
        l_safe = np.where(t_known, l_hat, 0.0)
        if z_hat is not None:
            target = ground_target(l_safe, z_hat[:, :, None], w)
        else:
            target = aerial_target(l_safe, w)
        cost += _sum_channels(np.where(t_known, target, 0.0))
    if model.use_calm:
        cost += calm(q, w)[None, :]
    if model.use_obstacles and layout.n_obstacles:
        d_ob = d_hat(h + n_t, k)
        cost += obstacle(d_ob, w, mask=np.broadcast_to(known[:, None, h + n_t :], d_ob.shape))

    rows = np.arange(r.shape[0])
    if veto_distance is None:
        index = _last_argmin(cost)
    else:
        nearest = np.where(nb_mask, d_nb, np.inf).min(axis=-1, initial=np.inf)
        vetoed = nearest < veto_distance
        index = _last_argmin(np.where(vetoed, np.inf, cost))
        all_vetoed = vetoed.all(axis=1)
        if all_vetoed.any():
            fallback = _last_argmin(-nearest)
            index = np.where(all_vetoed, fallback, index)
        cost = np.where(vetoed, np.inf, cost)
    return index, np.asarray(cost[rows, index], dtype=np.float64)


@lru_cache(maxsize=64)
def _kernel_params(model: CostModel, has_z: bool, veto_distance: float | None) -> FloatArray:
    """The kernel's parameter vector (order ``_select_kernel.PARAM_INDEX``); read-only."""
    w = model.weights
    x0, floor_value, floor_slope = w.floor_constants
    values = {
        "w_coh": w.w_coh, "w_sep": w.w_sep, "w_tar": w.w_tar, "w_elev": w.w_elev,
        "w_obs": w.w_obs, "sep_offset": w.sep_offset, "r_obs": w.r_obs, "r_drone": w.r_drone,
        "zeta_elev": w.zeta_elev, "x0": x0, "floor_value": floor_value,
        "floor_slope": floor_slope, "ramp": float(w.separation_floor == "ramp"),
        "z_sign": model.z_sign, "has_z": float(has_z),
        "ground": float(model.needs_altitude), "use_obs": float(model.use_obstacles),
        "veto": 0.0 if veto_distance is None else float(veto_distance),
        "has_veto": float(veto_distance is not None),
    }  # fmt: skip
    wp = np.empty(len(_select_kernel.PARAM_INDEX))
    for name, i in _select_kernel.PARAM_INDEX.items():
        wp[i] = values[name]
    wp.flags.writeable = False
    return wp


def _select_numba(
    model: CostModel,
    layout: ChannelLayout,
    q: FloatArray,
    change: FloatArray | None,
    grad: FloatArray | None,
    r: FloatArray,
    mask: BoolArray,
    zv: FloatArray | None,
    veto_distance: float | None,
) -> tuple[IntArray, FloatArray]:
    """Index and cost (B,) of :func:`select` from the compiled kernel."""
    w = model.weights
    wp = _kernel_params(model, zv is not None, veto_distance)
    b = r.shape[0]
    calm_c = calm(q, w) if model.use_calm else np.zeros(q.shape[0])
    index = np.empty(b, dtype=np.intp)
    cost = np.empty(b)
    status = _select_kernel.get_kernel()(
        np.ascontiguousarray(q),
        _EMPTY_CHANGE if change is None else np.ascontiguousarray(change),
        _EMPTY_GRADIENT if grad is None else np.ascontiguousarray(grad),
        grad is not None,
        np.ascontiguousarray(r),
        np.ascontiguousarray(mask),
        np.ascontiguousarray(np.zeros(b) if zv is None else zv),
        np.ascontiguousarray(calm_c, dtype=np.float64),
        layout.n_neighbours,
        layout.n_targets,
        wp,
        index,
        cost,
    )
    if status != 0:
        raise ValueError(_INF_CHANGE)
    return index, cost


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
