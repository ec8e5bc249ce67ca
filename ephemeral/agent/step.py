"""One control tick of B agents: update -> predict -> choose (seed Secs. 2 and 4.1).

:func:`agent_step` is the whole method as it flies: the closed-loop simulation calls it once
per range reading and adds nothing to the decision. Its stages are pure functions of this
module:

1. :func:`schedule_reset` (cyclic schedule only) forgets the rows of the agent whose slice
   starts; :func:`filter_ranges` (with ``range_filter``) low-passes the readings that the
   cost, the neighbourhood and the sign rules see;
2. update: :func:`ephemeral.estimator.observe` feeds the readings to the M/P estimator
   (Sec. 2.1);
3. predict: the M/P basis transform (Eqs. 10-11) or an external
   :class:`~ephemeral.predictors.Prediction` (oracle, RLS, EKF, ...), blended by
   :func:`blend_prediction`;
4. choose: the least-cost candidate (Eqs. 26-30), or for agents without a usable prediction
   an exploration move (Sec. 2.2), held and signed by :func:`explore_step`; the schedule then
   stills the agents outside their slice, and the shield (``policy.shield``,
   :func:`ephemeral.shield.shield_tick`) stops the agents a neighbour may reach.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Final

import numpy as np
from numpy.typing import NDArray

from ephemeral.agent.policy import AgentPolicy
from ephemeral.agent.sign import compare_signs, explore_away, hold_exploration, sign_checks
from ephemeral.agent.state import AgentDecision, AgentObservation, AgentState
from ephemeral.decision._fastpath import select_linear_checked
from ephemeral.decision.candidates import Selection, select
from ephemeral.decision.neighbourhood import metric_neighbourhood, topological_neighbourhood
from ephemeral.errors import ShapeError
from ephemeral.estimator import EstimatorState, exploration_moves, forget_rows, observe, predict
from ephemeral.estimator._fastpath import predict_checked
from ephemeral.predictors import Prediction
from ephemeral.shield.links import check_links
from ephemeral.shield.tick import check_shield_state, shield_tick

__all__ = [
    "EXPLORE_FLOOR_MARGIN",
    "active_agents",
    "agent_step",
    "blend_prediction",
    "explore_step",
    "filter_ranges",
    "floor_guard",
    "neighbour_mask",
    "schedule_reset",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
_UNIT_MOVES: Final = np.eye(3)


def neighbour_mask(policy: AgentPolicy, ranges: FloatArray) -> BoolArray:
    """H_i of every agent from its measured neighbour ranges (Eq. 14 or k nearest).

    Parameters
    ----------
    policy : AgentPolicy
        ``neighbourhood``, ``r_h`` (m) and ``k``.
    ranges : (B, K) float
        Measured ranges, m; the first ``policy.layout.n_neighbours`` are the neighbours.

    Returns
    -------
    (B, H) bool
        Membership; a missing (NaN) range is never a member.
    """
    nb = ranges[:, : policy.layout.n_neighbours]
    if policy.neighbourhood == "metric":
        return metric_neighbourhood(nb, policy.r_h)
    if policy.neighbourhood == "topological":
        return topological_neighbourhood(nb, min(policy.k, nb.shape[-1]))
    return np.isfinite(nb)


def _slices(policy: AgentPolicy, state: AgentState, t: FloatArray) -> tuple[
    NDArray[np.int64], NDArray[np.int64]
]:
    """Slice number now and at the previous observation (-1 before the first), per agent."""
    now = np.floor_divide(t, policy.slice_time).astype(np.int64)
    t_last = state.estimator.t_last
    before = np.where(
        np.isfinite(t_last), np.floor_divide(np.nan_to_num(t_last), policy.slice_time), -1
    ).astype(np.int64)
    return now, before


@lru_cache(maxsize=16)
def _all_true(n: int) -> BoolArray:
    """A read-only all-True mask of ``n`` agents (shared: the simultaneous schedule's)."""
    out = np.ones(n, dtype=np.bool_)
    out.flags.writeable = False
    return out


def active_agents(policy: AgentPolicy, state: AgentState, t: FloatArray) -> BoolArray:
    """(B,) bool: agents that act at ``t`` (s): all, or the slice owner under ``"cyclic"``."""
    if policy.schedule != "cyclic":
        return _all_true(state.n_agents)
    now, _ = _slices(policy, state, t)
    return np.asarray(state.index == now % state.flock_size)


def schedule_reset(policy: AgentPolicy, state: AgentState, t: FloatArray) -> AgentState:
    """Cyclic schedule: the agent whose slice starts at ``t`` forgets its rows and held move.

    It re-identifies its basis while the others hold still (the authors' time-sliced mode).
    Returns ``state`` itself under the simultaneous schedule or when no slice starts.
    """
    if policy.schedule != "cyclic":
        return state
    now, before = _slices(policy, state, t)
    starts = (now != before) & (state.index == now % state.flock_size)
    if not starts.any():
        return state
    return AgentState(
        estimator=forget_rows(state.estimator, starts),
        held=np.where(starts[:, None], np.nan, state.held),
        sign_open=state.sign_open,
        index=state.index,
        flock_size=state.flock_size,
        filtered=state.filtered,
        gradient=np.where(starts[:, None, None], np.nan, state.gradient),
        shield=state.shield,
    )


def filter_ranges(policy: AgentPolicy, filtered: FloatArray, ranges: FloatArray) -> FloatArray:
    """One step of the range pre-filter: ``f <- (1 - a) f + a r`` per channel, (B, K) m.

    ``a`` is ``policy.range_filter``. A reading that is missing (NaN) or at or below
    ``policy.range_floor`` is rejected: the channel keeps its filtered value. A channel's first
    accepted reading starts its filter. Returns ``ranges`` itself when no filter is in use.

    Examples
    --------
    >>> from ephemeral.decision import ChannelLayout
    >>> p = AgentPolicy(layout=ChannelLayout(1), range_filter=0.5, range_floor=0.25)
    >>> f = filter_ranges(p, np.array([[np.nan, 2.0]]), np.array([[3.0, 4.0]]))
    >>> f.tolist()
    [[3.0, 3.0]]
    >>> filter_ranges(p, f, np.array([[0.1, 2.0]])).tolist()   # 0.1 m is rejected
    [[3.0, 2.5]]
    """
    a = policy.range_filter
    if a is None:
        return ranges
    accept = np.isfinite(ranges) & (ranges > policy.range_floor)
    stepped = np.where(np.isnan(filtered), ranges, filtered * (1.0 - a) + ranges * a)
    return np.asarray(np.where(accept, stepped, filtered), dtype=np.float64)


def blend_prediction(
    prediction: Prediction, est_before: EstimatorState, candidates: FloatArray
) -> tuple[FloatArray, BoolArray]:
    """Changes (B, C, K) to select on, and which agents may exploit them (B,).

    Where the external predictor is ready its changes are used; elsewhere the M/P basis as it
    stood before this tick's reading (the state the external prediction competes with); an
    agent with neither explores.
    """
    if prediction.ready.all():
        return prediction.changes, prediction.ready
    mp = predict(est_before, candidates)
    changes = np.where(prediction.ready[:, None, None], prediction.changes, mp)
    return changes, prediction.ready | np.asarray(est_before.ready, dtype=np.bool_)


def explore_step(
    policy: AgentPolicy,
    state: AgentState,
    new_est: EstimatorState,
    obs: AgentObservation,
    mask: BoolArray,
    explored: BoolArray,
    selected: FloatArray,
    rng: np.random.Generator,
    ranges: FloatArray | None = None,
    gradient: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Set-points of the exploring agents: drawn, held and signed (Sec. 2.2).

    Parameters
    ----------
    policy, state
        The policy and the state before this tick.
    new_est : EstimatorState
        The estimators after this tick's observation.
    obs : AgentObservation
        This tick's readings.
    mask : (B, H) bool
        Neighbourhoods.
    explored : (B,) bool
        Agents without a usable prediction.
    selected : (B, 3) float
        The selected candidates, m (used where not exploring).
    rng : numpy.random.Generator
        Source of the exploration directions: one (B, 3) standard-normal draw when any agent
        explores, none otherwise.
    ranges : (B, K) float, optional
        Ranges the sign rules use, m (the filtered ranges under ``range_filter``); default
        ``obs.ranges``.
    gradient : (B, 3, K) float, optional
        ``"compare"`` only: the stored gradient of the last accepted basis
        (:attr:`AgentState.gradient`), m/m.

    Returns
    -------
    setpoint : (B, 3) float
        m, odometry frame.
    held, sign_open
        The new hold and sign bookkeeping. Under ``"compare"`` the held move keeps the sign
        it was drawn with; only the set-point is turned.
    """
    held, sign_open = state.held, state.sign_open
    r_sign = obs.ranges if ranges is None else ranges
    setpoint = selected
    if explored.any():
        moves = exploration_moves(new_est, policy.estimator, rng)
        if policy.hold == "none" and policy.explore_sign == "cost":
            moves = explore_away(new_est, r_sign, mask, moves, policy.min_window)
        setpoint = np.where(explored[:, None], moves, selected)
    if policy.hold == "none":
        if policy.explore_sign == "compare" and explored.any() and gradient is not None:
            turned = compare_signs(
                setpoint, gradient, r_sign, mask, policy.cost.weights, policy.sign_step
            )
            setpoint = np.where(explored[:, None], turned, setpoint)
        return setpoint, held, sign_open
    t0_before = state.estimator.t0
    setpoint, held, new_held = hold_exploration(
        setpoint, explored, held, t0_before, new_est.t0
    )
    if policy.explore_sign == "compare":
        if explored.any() and gradient is not None:
            turned = compare_signs(
                np.where(explored[:, None], held, np.nan), gradient, r_sign, mask,
                policy.cost.weights, policy.sign_step,
            )  # fmt: skip
            setpoint = np.where(explored[:, None], turned, setpoint)
        return setpoint, held, sign_open
    if policy.explore_sign != "random" and explored.any():
        window = np.linalg.norm(new_est.u, axis=1)
        need, sign_open = sign_checks(
            policy.explore_sign, new_held, explored, window, policy.min_window, sign_open
        )
        if need.any():
            cand = np.where(need[:, None], held, np.nan)
            flipped = explore_away(new_est, r_sign, mask, cand, policy.min_window)
            held = np.where(need[:, None], flipped, held)
            setpoint = np.where(explored[:, None], held, setpoint)
    return setpoint, held, sign_open


#: With the floor term on, exploration moves keep an agent's predicted height at least this
#: far above the floor offset ``z_floor``, m (our choice: it covers the overshoot of a
#: held exploration move, about 0.4 m in the 200-drone flights of papers/large_flocks_notes.md).
EXPLORE_FLOOR_MARGIN: Final = 1.0


def floor_guard(
    setpoint: FloatArray, held: FloatArray, explored: BoolArray, z: FloatArray, z_guard: float
) -> tuple[FloatArray, FloatArray]:
    """Exploration that respects the floor: an exploring agent whose move would take its
    height below ``z_guard`` climbs instead (the move's vertical component made positive,
    in the set-point and in the held move, so the rest of the exploration climbs too).

    Exploration draws its moves at random and reads no cost, so without this an agent near
    the ground explores into it. The move's length and horizontal part are kept: the
    estimator's basis (Eqs. 9-11) needs independent moves, not downward ones.

    Parameters
    ----------
    setpoint, held : ndarray, shape (B, 3)
        Set-points and held exploration moves, m, odometry frame (z up).
    explored : ndarray of bool, shape (B,)
    z : ndarray, shape (B,)
        The agents' altitudes, m.
    z_guard : float
        Lowest predicted height an exploration move may lead to, m.

    Returns
    -------
    setpoint, held : ndarray, shape (B, 3)

    Examples
    --------
    >>> sp, h = floor_guard(np.array([[0.1, 0, -0.3]]), np.array([[0.1, 0, -0.3]]),
    ...                     np.array([True]), np.array([1.2]), 1.5)
    >>> sp.tolist(), h.tolist()
    ([[0.1, 0.0, 0.3]], [[0.1, 0.0, 0.3]])
    """
    low = explored & (z + setpoint[:, 2] < z_guard)
    if not low.any():
        return setpoint, held
    sp, hd = setpoint.copy(), held.copy()
    sp[low, 2] = np.abs(sp[low, 2])
    hd[low, 2] = np.abs(hd[low, 2])
    return sp, hd


def _check(state: AgentState, obs: AgentObservation, policy: AgentPolicy) -> None:
    k = policy.layout.n_channels
    if state.n_channels != k:
        raise ValueError(f"agent state has {state.n_channels} channels but layout expects {k}")
    b = state.n_agents
    if obs.ranges.shape != (b, k):
        raise ShapeError(f"ranges must have shape ({b}, {k}), found {obs.ranges.shape}")
    if obs.du.shape != (b, 3) or obs.t.shape != (b,):
        raise ShapeError(f"observation must hold {b} agents, found du {obs.du.shape}")
    if policy.cost.uses_altitude and obs.z is None:
        raise ValueError(f"case {policy.cost.case} needs the altitude z in the observation"
                         + ("" if policy.cost.needs_altitude else " (the floor term is on)"))
    if obs.links is not None and policy.shield is not None:  # the shield's: checked before
        # anything is drawn, so a rejected call draws nothing
        check_links(obs.links, (b, policy.layout.n_neighbours), state.index, state.flock_size,
                    state.shield.links)  # fmt: skip
    check_shield_state(
        policy.shield, state.shield, b, k, policy.layout.n_neighbours, state.flock_size,
        linked=obs.links is not None,
    )  # fmt: skip


def _check_prediction(prediction: Prediction, b: int, c: int, k: int) -> None:
    if prediction.changes.shape != (b, c, k):
        raise ShapeError(
            f"prediction.changes must have shape ({b}, {c}, {k}), "
            f"found {prediction.changes.shape}"
        )


def agent_step(
    state: AgentState,
    obs: AgentObservation,
    policy: AgentPolicy,
    rng: np.random.Generator,
    prediction: Prediction | None = None,
) -> tuple[AgentDecision, AgentState]:
    """One control tick for B agents: update -> predict -> choose (Secs. 2, 4.1).

    Parameters
    ----------
    state : AgentState
        The agents before this tick (:func:`ephemeral.agent.init_agent_state`).
    obs : AgentObservation
        This tick's ranges, own displacement and (AERIAL-G, MARITIME) altitude.
    policy : AgentPolicy
        Every rule of the decision.
    rng : numpy.random.Generator
        Source of the exploration directions: one (B, 3) standard-normal draw when any agent
        explores; nothing when none does or when the call is rejected.
    prediction : Prediction, optional
        Range changes of ``policy.candidates`` from an external predictor
        (:mod:`ephemeral.predictors`). None (default): the M/P basis predicts (Eq. 11 is linear
        in the candidate, so the three unit moves are predicted and the selection forms the
        rest), and agents whose basis is not ready explore. Given: agents where it is ready
        use it, the others the M/P basis (before this tick's reading) or explore.

    Returns
    -------
    decision : AgentDecision
        Set-points (m, odometry frame) and what produced them.
    new_state : AgentState

    Raises
    ------
    ShapeError
        Arrays of the wrong shape.
    ValueError
        Channels that do not match the layout, a missing altitude, or input rejected by
        :func:`ephemeral.estimator.observe` or :func:`ephemeral.decision.select`.

    Examples
    --------
    >>> import numpy as np
    >>> from ephemeral.agent import AgentObservation, AgentPolicy, init_agent_state
    >>> from ephemeral.decision import ChannelLayout
    >>> policy = AgentPolicy(layout=ChannelLayout(1))
    >>> obs = AgentObservation.build(0.0, [[3.0, 5.0], [3.0, 4.0]], np.zeros((2, 3)))
    >>> dec, state = agent_step(init_agent_state(2, 2), obs, policy, np.random.default_rng(1))
    >>> dec.explored.tolist(), dec.index.tolist()
    ([True, True], [-1, -1])
    """
    _check(state, obs, policy)
    q = policy.candidates
    if prediction is not None:
        _check_prediction(prediction, state.n_agents, q.shape[0], policy.layout.n_channels)
    state = schedule_reset(policy, state, obs.t)
    filtered = filter_ranges(policy, state.filtered, obs.ranges)
    ranges = obs.ranges if policy.range_filter is None else filtered
    mask = neighbour_mask(policy, ranges)
    # update (the rows always use the raw readings)
    new_est, written = observe(state.estimator, policy.estimator, obs.t, obs.ranges, obs.du)
    ready = np.asarray(new_est.ready, dtype=np.bool_)
    stored = state.gradient
    # predict and select (select validates z and values before anything random is drawn)
    sel: Selection
    if prediction is None:
        gradient = predict_checked(new_est, _UNIT_MOVES)  # a constant, finite (3, 3)
        # the readings were checked by observe, the rest is built here: no second check
        sel = select_linear_checked(
            policy.cost, policy.layout, q, gradient, ranges, mask, obs.z, policy.veto_distance,
            policy.backend,
        )
        explored = ~ready
    else:
        changes, usable = blend_prediction(prediction, state.estimator, q)
        sel = select(
            policy.cost, policy.layout, q, changes, ranges, mask, z=obs.z,
            veto_distance=policy.veto_distance, backend=policy.backend,
        )
        explored = ~usable
    if policy.explore_sign == "compare":
        gradient = predict(new_est, _UNIT_MOVES) if prediction is not None else gradient
        lost = written & ~ready  # a row was written that left no usable basis
        stored = np.where(
            ready[:, None, None], gradient, np.where(lost[:, None, None], np.nan, stored)
        )
    # choose
    setpoint, held, sign_open = explore_step(
        policy, state, new_est, obs, mask, explored, sel.move, rng, ranges, stored
    )
    if policy.cost.uses_floor and obs.z is not None:
        w = policy.cost.weights
        setpoint, held = floor_guard(setpoint, held, explored, obs.z,
                                     w.z_floor + EXPLORE_FLOOR_MARGIN)  # fmt: skip
    if prediction is not None:  # an agent whose M/P basis completed this tick hovers once
        setpoint = np.nan_to_num(setpoint)
    active = active_agents(policy, state, obs.t)
    if policy.schedule == "cyclic":
        setpoint = np.where(active[:, None], setpoint, 0.0)
        explored = explored & active
    # the raw readings: the shield's error bound is theirs
    escapes = policy.shield is not None and policy.shield.escape_wait is not None
    slopes = (
        np.where(ready[:, None, None], gradient, np.nan) if escapes and prediction is None else None
    )
    setpoint, stopped, shield = shield_tick(
        policy.shield, state.shield, state.index, obs.ranges[:, : policy.layout.n_neighbours],
        setpoint, slopes, obs.links, state.flock_size,
    )  # fmt: skip
    decision = AgentDecision(
        setpoint=np.asarray(setpoint, dtype=np.float64),
        explored=explored,
        index=np.where(explored, -1, sel.index).astype(np.intp),
        ready=ready,
        written=np.asarray(written, dtype=np.bool_),
        cost=np.where(explored, np.nan, sel.cost),
        active=active,
        stopped=stopped,
    )
    new_state = AgentState(
        estimator=new_est,
        held=held,
        sign_open=sign_open,
        index=state.index,
        flock_size=state.flock_size,
        filtered=state.filtered if policy.range_filter is None else filtered,
        gradient=stored,
        shield=shield,
    )
    return decision, new_state
