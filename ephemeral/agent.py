"""One control tick of the seed's ROS node for B agents at once (Sections 2 and 4.1).

Feed the estimator the new ranges and own displacement (Section 2.1), then per agent either
the estimator's exploration move (Section 2.2, estimator not ready) or the candidate chosen by
:func:`ephemeral.decision.candidates.select` (Eqs. 26-30). The result is a displacement set-point in
the agent's own odometry frame.

Exploration moves with zero or one filled row are random and drawn afresh on every call
(:func:`ephemeral.estimator.explore.exploration_moves`); a caller that ticks faster than an
exploration move takes should hold the exploration set-point until ``written`` is True or the
estimator's window times out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.decision.candidates import ChannelLayout, select, select_linear
from ephemeral.decision.costs import CostModel
from ephemeral.errors import ShapeError, as_float_array, check_shape
from ephemeral.estimator import (
    EstimatorParams,
    EstimatorState,
    exploration_moves,
    observe,
    predict,
)

__all__ = ["EXPLORE_SIGNS", "AgentDecision", "agent_step", "explore_away"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

EXPLORE_SIGNS: Final = ("random", "cost")
_RIDGE: Final = 1e-12  # regularisation of the normal equations in explore_away (1/m^2 scale)
_UNIT_MOVES: Final = np.eye(3)


@dataclass(frozen=True)
class AgentDecision:
    """What :func:`agent_step` decided for each of B agents.

    Attributes
    ----------
    setpoint : ndarray, shape (B, 3)
        Displacement set-point, m, odometry frame.
    explored : ndarray of bool, shape (B,)
        True where the set-point is an exploration move.
    index : ndarray of int, shape (B,)
        Index of the chosen candidate; -1 where exploring.
    ready : ndarray of bool, shape (B,)
        Whether the estimator's basis is ready after this tick's observation.
    written : ndarray of bool, shape (B,)
        Whether this tick's observation wrote a row of M/P.
    cost : ndarray, shape (B,)
        Cost of the chosen candidate; NaN where exploring.
    """

    setpoint: FloatArray
    explored: BoolArray
    index: NDArray[np.intp]
    ready: BoolArray
    written: BoolArray
    cost: FloatArray


def explore_away(
    state: EstimatorState,
    ranges: FloatArray,
    neighbour_mask: BoolArray,
    moves: FloatArray,
    min_window: float,
) -> FloatArray:
    """Flip exploration moves that are estimated to approach the nearest neighbour.

    For each agent the range gradient ``g`` of its nearest neighbour (by current range) is
    estimated as the minimum-norm least-squares solution (regularised normal equations) of
    ``M_r . g = P_r`` over the filled rows, plus the open window (``u / |u|``,
    ``(d - d0) / |u|``) when ``|u| >= min_window``.
    A move ``e`` with ``e . g < 0`` is replaced by ``-e``. Without information along ``e``
    (the usual case: Eqs. 7-8 make ``e`` orthogonal to the filled rows, so only the open
    window or a non-orthogonal row can tell), the sign is kept.

    Parameters
    ----------
    state : EstimatorState
        Estimators after this tick's observation.
    ranges : ndarray, shape (B, K)
        Current ranges, m; the first H channels are the neighbours.
    neighbour_mask : ndarray of bool, shape (B, H)
        Neighbourhood.
    moves : ndarray, shape (B, 3)
        Exploration moves (NaN rows are left alone).
    min_window : float
        Minimum window length ``|u|`` (m) for the open window to count.

    Returns
    -------
    ndarray, shape (B, 3)
    """
    h = neighbour_mask.shape[1]
    if h == 0:
        return moves
    # only agents with a move need the (SVD-based) least-squares gradient
    rows = np.flatnonzero(np.isfinite(moves).all(axis=1))
    if rows.size == 0:
        return moves
    out = np.array(moves, dtype=np.float64, copy=True)
    out[rows] = _explore_away_rows(state, ranges, neighbour_mask, moves, min_window, rows)
    return out


def _explore_away_rows(
    state: EstimatorState,
    ranges: FloatArray,
    neighbour_mask: BoolArray,
    moves: FloatArray,
    min_window: float,
    rows: NDArray[np.intp],
) -> FloatArray:
    """:func:`explore_away` for the agents ``rows`` only; returns their moves (n, 3)."""
    h = neighbour_mask.shape[1]
    ranges = ranges[rows]
    neighbour_mask = neighbour_mask[rows]
    moves = moves[rows]
    nb_ranges = np.where(neighbour_mask & np.isfinite(ranges[:, :h]), ranges[:, :h], np.inf)
    n = rows.size
    local = np.arange(n)
    nearest = np.argmin(nb_ranges, axis=1)
    has_nb = np.isfinite(nb_ranges[local, nearest])
    p_rows = state.P[rows, :, nearest]  # (n, 3)
    use_row = state.filled[rows] & np.isfinite(p_rows)
    a_rows = np.where(use_row[:, :, None], state.M[rows], 0.0)
    b_rows = np.where(use_row, p_rows, 0.0)
    u = state.u[rows]
    u_len = np.linalg.norm(u, axis=1)
    d_change = ranges[local, nearest] - state.d0[rows, nearest]
    use_win = (u_len >= min_window) & np.isfinite(d_change)
    safe_len = np.where(use_win, u_len, 1.0)
    a_win = np.where(use_win[:, None], u / safe_len[:, None], 0.0)
    b_win = np.where(use_win, d_change / safe_len, 0.0)
    a_all = np.concatenate([a_rows, a_win[:, None, :]], axis=1)  # (n, 4, 3)
    b_all = np.concatenate([b_rows, b_win[:, None]], axis=1)  # (n, 4)
    # minimum-norm least squares by regularised normal equations: the null space of a_all (the
    # directions no row or window covers) gets exactly zero gradient, as with the
    # pseudo-inverse, at a fraction of the cost of a batched SVD
    ata = np.einsum("bji,bjk->bik", a_all, a_all) + _RIDGE * np.eye(3)
    atb = np.einsum("bji,bj->bi", a_all, b_all)
    g = np.linalg.solve(ata, atb[..., None])[..., 0]
    slope = np.einsum("bj,bj->b", np.nan_to_num(moves), g)
    scale = np.linalg.norm(np.nan_to_num(moves), axis=1) + 1.0
    flip = has_nb & (slope < -1e-9 * scale)
    return np.asarray(np.where(flip[:, None], -moves, moves), dtype=np.float64)


def agent_step(
    est_state: EstimatorState,
    est_params: EstimatorParams,
    t: ArrayLike,
    ranges: ArrayLike,
    du: ArrayLike,
    rng: np.random.Generator,
    model: CostModel,
    layout: ChannelLayout,
    candidates: ArrayLike,
    neighbour_mask: ArrayLike,
    *,
    z: ArrayLike | None = None,
    explore_sign: str = "random",
    veto_distance: float | None = None,
    predictor: str | ArrayLike = "estimator",
    predictor_ready: ArrayLike | None = None,
    backend: str = "auto",
) -> tuple[EstimatorState, AgentDecision]:
    """One control tick for B agents: observe, then explore or select (Sections 2, 4.1).

    Parameters
    ----------
    est_state : EstimatorState
        Estimators of the B agents (K channels, ordered as ``layout``).
    est_params : EstimatorParams
        Estimator parameters.
    t : float or array_like, shape (B,)
        Time of the readings, s.
    ranges : array_like, shape (B, K)
        Current ranges, m; NaN = not measured.
    du : array_like, shape (B, 3)
        Own displacement since the previous tick, m, odometry frame.
    rng : numpy.random.Generator
        Source of the exploration directions.
    model : CostModel
        Case study and weights.
    layout : ChannelLayout
        Channel order; ``layout.n_channels`` must equal K.
    candidates : array_like, shape (C, 3)
        Candidate displacements (:func:`ephemeral.decision.candidates.candidate_set`), m.
    neighbour_mask : array_like of bool, shape (B, H)
        Neighbourhood (:mod:`ephemeral.decision.neighbourhood`).
    z : array_like, shape (B,), optional
        Altitude (depth for MARITIME), m; required by AERIAL-G and MARITIME.
    explore_sign : {"random", "cost"}
        ``"random"`` (default, seed-literal): the exploration move as the estimator returns
        it. ``"cost"``: flip it when it is estimated to approach the nearest neighbour, using
        only current ranges and the rows already known (:func:`explore_away`, with the open
        window counted once it is longer than ``s_thr / 4``).
    veto_distance : float, optional
        Passed to :func:`ephemeral.decision.candidates.select` (safety layer, an extension).
    predictor : "estimator" or array_like, shape (B, C, K)
        ``"estimator"`` (default): predicted changes from :func:`ephemeral.estimator.predict`
        (Eq. 11 is linear in the candidate, so the three unit moves are predicted and
        :func:`ephemeral.decision.candidates.select_linear` forms the rest); agents whose
        basis is not ready explore. An array: precomputed changes (e.g.
        :func:`ephemeral.decision.candidates.oracle_change`); every agent then exploits (unless
        ``predictor_ready`` says otherwise), while the estimator is still fed so that its state
        can be compared.
    predictor_ready : array_like of bool, shape (B,), optional
        Only with a predictor array: False marks agents whose external predictor is not ready
        yet (e.g. an RLS or EKF baseline that needs excitation); they explore with the
        estimator's exploration moves, exactly as agents whose estimator is not ready. None
        (default): every agent exploits.
    backend : {"auto", "numba", "numpy"}
        Passed to the selection (:func:`ephemeral.decision.candidates.select`).

    Returns
    -------
    new_state : EstimatorState
    decision : AgentDecision

    Raises
    ------
    ShapeError
        If an array has the wrong shape.
    ValueError
        For an unknown ``explore_sign`` or ``predictor`` string, mismatched channels, a
        ``predictor_ready`` that is not boolean or comes without a predictor array; and as
        raised by :func:`ephemeral.estimator.observe` and
        :func:`ephemeral.decision.candidates.select`. Nothing is consumed from ``rng`` on rejection.

    Examples
    --------
    >>> import numpy as np
    >>> from ephemeral.decision.candidates import ChannelLayout, candidate_set
    >>> from ephemeral.decision.costs import CostModel
    >>> from ephemeral.estimator import EstimatorParams, init_state
    >>> state = init_state(2, 2)
    >>> ranges = np.array([[3.0, 5.0], [3.0, 4.0]])
    >>> state, dec = agent_step(state, EstimatorParams(), 0.0, ranges, np.zeros((2, 3)),
    ...                         np.random.default_rng(1), CostModel(), ChannelLayout(1),
    ...                         candidate_set(0.07, 6), np.ones((2, 1), bool))
    >>> dec.explored.tolist(), dec.index.tolist()
    ([True, True], [-1, -1])
    """
    if explore_sign not in EXPLORE_SIGNS:
        raise ValueError(f"explore_sign must be one of {EXPLORE_SIGNS}, got {explore_sign!r}")
    k = layout.n_channels
    if est_state.n_channels != k:
        raise ValueError(
            f"estimator has {est_state.n_channels} channels but layout expects {k}"
        )
    b = est_state.n_agents
    q = as_float_array("candidates", candidates)
    check_shape("candidates", q, (None, 3))
    r = as_float_array("ranges", ranges)
    check_shape("ranges", r, (b, k))
    mask = np.asarray(neighbour_mask)
    check_shape("neighbour_mask", mask, (b, layout.n_neighbours))
    if mask.dtype != np.bool_:
        raise ValueError(f"neighbour_mask must be boolean, found dtype {mask.dtype}")
    external: FloatArray | None = None
    if isinstance(predictor, str):
        if predictor != "estimator":
            raise ValueError(f"predictor must be 'estimator' or an array, got {predictor!r}")
    else:
        external = as_float_array("predictor", predictor)
        if external.shape != (b, q.shape[0], k):
            raise ShapeError(
                f"predictor must have shape ({b}, {q.shape[0]}, {k}), found {external.shape}"
            )

    ext_ready: BoolArray | None = None
    if predictor_ready is not None:
        if external is None:
            raise ValueError("predictor_ready needs a predictor array")
        ext_ready = np.asarray(predictor_ready)
        if ext_ready.shape != (b,):
            raise ShapeError(f"predictor_ready must have shape ({b},), found {ext_ready.shape}")
        if ext_ready.dtype != np.bool_:
            raise ValueError(f"predictor_ready must be boolean, found dtype {ext_ready.dtype}")

    new_state, written = observe(est_state, est_params, t, r, du)
    ready = np.asarray(new_state.ready, dtype=np.bool_)
    # select validates the rest (z, values) before anything random is drawn
    if external is None:
        # Eq. 11 is linear in the candidate: predict the three unit moves (the rows of
        # M^-1 P, NaN where not ready) and let the selection form q . g itself
        gradient = predict(new_state, _UNIT_MOVES)
        sel = select_linear(model, layout, q, gradient, r, mask, z=z,
                            veto_distance=veto_distance, backend=backend)
        explored = ~ready
    else:
        sel = select(model, layout, q, external, r, mask, z=z, veto_distance=veto_distance,
                     backend=backend)
        explored = np.zeros(b, dtype=np.bool_) if ext_ready is None else ~ext_ready
    if explored.any():
        moves = exploration_moves(new_state, est_params, rng)
        if explore_sign == "cost":
            moves = explore_away(new_state, r, mask, moves, est_params.s_thr / 4.0)
        setpoint = np.where(explored[:, None], moves, sel.move)
    else:
        setpoint = sel.move
    decision = AgentDecision(
        setpoint=np.asarray(setpoint, dtype=np.float64),
        explored=explored,
        index=np.where(explored, -1, sel.index).astype(np.intp),
        ready=ready,
        written=np.asarray(written, dtype=np.bool_),
        cost=np.where(explored, np.nan, sel.cost),
    )
    return new_state, decision
