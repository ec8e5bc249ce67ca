"""Exploration moves: which sign a move takes and how long it is held (seed Sec. 2.2).

The seed draws an exploration move and applies it "as control action". In a loop that ticks
faster than a move takes, the move has to be held until the estimator writes a row (or its
window restarts): :func:`hold_exploration`. The sign of a held move can be turned away from the
nearest neighbour from the rows already known (:func:`explore_away`), once when the move
starts and, with the ``"cost-once"`` rule, once more when the open window first tells
(:func:`sign_checks`). The ``"compare"`` rule (the authors' code) instead weighs both signs of
the move on the separation and target cost of a short step, predicted with the last basis the
agent accepted, at every tick (:func:`compare_signs`).
"""

from __future__ import annotations

from typing import Final, Literal

import numpy as np
from numpy.typing import NDArray

from ephemeral.choices import choices
from ephemeral.decision.costs import CostWeights, aerial_target, separation
from ephemeral.estimator import EstimatorState

__all__ = [
    "EXPLORE_SIGNS",
    "ExploreSign",
    "compare_signs",
    "explore_away",
    "hold_exploration",
    "sign_checks",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Exploration sign rule (:class:`ephemeral.agent.AgentPolicy`, ``explore_sign``).
ExploreSign = Literal["random", "cost", "cost-once", "compare"]
EXPLORE_SIGNS: Final = choices(ExploreSign)
_RIDGE: Final = 1e-12  # regularisation of the normal equations in explore_away (1/m^2 scale)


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


def compare_signs(
    moves: FloatArray,
    gradient: FloatArray,
    ranges: FloatArray,
    neighbour_mask: BoolArray,
    weights: CostWeights,
    step: float,
) -> FloatArray:
    """Keep or flip each exploration move by the cost of a short step either way.

    For the unit direction ``e`` of a move, the ranges after a step of ``+step e`` and
    ``-step e`` are predicted with the stored gradient (``d + s e . W``); each side is scored
    by the separation term (Eq. 17) over the neighbourhood plus the aerial target term
    (Eq. 18) of the first target channel. The move is kept where ``+`` is strictly cheaper
    and turned round otherwise (a tie turns it, as in the authors' code). Agents without a
    stored gradient (all NaN) keep their move.

    Parameters
    ----------
    moves : (B, 3) float
        Exploration moves, m, odometry frame; NaN rows are left alone.
    gradient : (B, 3, K) float
        Range change per metre along each axis from the last accepted basis (``M^-1 P``),
        m/m; NaN where the agent never had (or has lost) one; NaN entries count as 0.
    ranges : (B, K) float
        Ranges the cost is evaluated from, m (neighbours first, then the target).
    neighbour_mask : (B, H) bool
        Neighbourhoods (H neighbour channels; channel H is the target).
    weights : CostWeights
        ``w_sep``, ``w_tar`` and the separation offset and floor.
    step : float
        Length of the trial step, m, > 0.

    Returns
    -------
    (B, 3) float

    Examples
    --------
    >>> w = CostWeights(w_sep=0.0, w_tar=1.0)
    >>> g = np.zeros((1, 3, 2)); g[0, 0, 1] = 1.0      # target range grows along +x
    >>> out = compare_signs(np.array([[0.4, 0.0, 0.0]]), g, np.array([[2.0, 3.0]]),
    ...                     np.array([[True]]), w, 0.14)
    >>> float(out[0, 0])
    -0.4
    """
    h = neighbour_mask.shape[1]
    has = np.isfinite(gradient).any(axis=(1, 2)) & np.isfinite(moves).all(axis=1)
    if not has.any():
        return moves
    mv = np.nan_to_num(moves)
    length = np.linalg.norm(mv, axis=1, keepdims=True)
    e = mv / np.where(length > 0.0, length, 1.0)
    delta = step * np.einsum("bi,bik->bk", e, np.nan_to_num(gradient))
    costs = []
    for sign in (1.0, -1.0):
        d = ranges + sign * delta
        nb = np.where(np.isfinite(d[:, :h]), d[:, :h], np.inf)
        cost = separation(nb, neighbour_mask & np.isfinite(d[:, :h]), weights)
        costs.append(cost + aerial_target(d[:, h], weights))
    keep = costs[0] < costs[1]
    return np.asarray(np.where((has & ~keep)[:, None], -moves, moves), dtype=np.float64)


def sign_checks(
    mode: str,
    new_held: BoolArray,
    explored: BoolArray,
    window: FloatArray,
    min_window: float,
    sign_open: BoolArray,
) -> tuple[BoolArray, BoolArray]:
    """Which agents' held exploration moves get their sign (re)decided this tick.

    Parameters
    ----------
    mode : {"cost", "cost-once"}
        The policy's ``explore_sign``.
    new_held : (B,) bool
        The agent took a new exploration move this tick (its sign is always decided).
    explored : (B,) bool
        The agent explores this tick.
    window : (B,) float
        Length of the open window ``|u|``, m.
    min_window : float
        Window length from which :func:`explore_away` uses the open window, m.
    sign_open : (B,) bool
        ``"cost-once"`` only: the open window has not yet been used for this move.

    Returns
    -------
    need, sign_open : (B,) bool each
        ``"cost"``: every tick with a long enough window re-decides. ``"cost-once"``: the
        window is used once per move, on the first tick it is long enough; ``sign_open`` is
        the updated flag.

    Examples
    --------
    >>> yes, no = np.array([True]), np.array([False])
    >>> need, still_open = sign_checks("cost-once", no, yes, np.array([0.2]), 0.1, yes)
    >>> bool(need[0]), bool(still_open[0])
    (True, False)
    """
    long_enough = explored & (window >= min_window)
    if mode == "cost-once":
        sign_open = new_held | sign_open
        long_enough &= sign_open
        sign_open = sign_open & ~long_enough
    return new_held | long_enough, sign_open


def hold_exploration(
    setpoint: FloatArray,
    explored: BoolArray,
    held: FloatArray,
    t0_before: FloatArray,
    t0_after: FloatArray,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Keep an exploration move until the estimator's window restarts (row written or timeout).

    Parameters
    ----------
    setpoint : (B, 3) float
        This tick's set-points (fresh exploration moves where ``explored``), m, odometry frame.
    explored : (B,) bool
        Agents that explore this tick.
    held : (B, 3) float
        Moves held so far, m; NaN rows hold nothing.
    t0_before, t0_after : (B,) float
        Window start (s) before and after this tick's observation; a change (or NaN before
        the first snapshot) means the window restarted.

    Returns
    -------
    setpoint : (B, 3) float
        The set-points to apply, m.
    held : (B, 3) float
        The new held moves (NaN where not exploring), m.
    new_held : (B,) bool
        Agents that took a new move this tick.

    Examples
    --------
    >>> sp, held, new = hold_exploration(np.ones((1, 3)), np.array([True]),
    ...                                  np.full((1, 3), np.nan), np.array([0.0]), np.array([0.0]))
    >>> held.tolist(), new.tolist()
    ([[1.0, 1.0, 1.0]], [True])
    """
    new_window = ~(t0_before == t0_after)  # NaN before the first snapshot counts as new
    take = explored & (np.isnan(held[:, 0]) | new_window)
    held = np.where(take[:, None], setpoint, held)
    held = np.where(explored[:, None], held, np.nan)
    return np.where(explored[:, None], held, setpoint), held, take
