"""The agent, whole: one tick of update -> predict -> choose, its policy and its rules."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from ephemeral.agent import (
    AgentDecision,
    AgentObservation,
    AgentPolicy,
    AgentState,
    agent_step,
    init_agent_state,
)
from ephemeral.agent.sign import hold_exploration, sign_checks
from ephemeral.agent.step import neighbour_mask
from ephemeral.decision import ChannelLayout, CostModel, CostWeights, oracle_change, select
from ephemeral.errors import ShapeError
from ephemeral.estimator import (
    EstimatorParams,
    EstimatorState,
    exploration_moves,
    init_state,
    observe,
    predict,
)
from ephemeral.predictors import Prediction

PARAMS = EstimatorParams()
MODEL = CostModel()
LAYOUT = ChannelLayout(1)  # one neighbour, one target
#: The seed's rules: its estimator, the authors' weights and the random exploration sign.
POLICY = AgentPolicy(estimator=PARAMS, cost=MODEL, layout=LAYOUT, explore_sign="random")
Q = POLICY.candidates


def _world(b: int) -> tuple[np.ndarray, np.ndarray]:
    """Agents at the origin, a neighbour 2.2 m along +x, the target 5 m along +y."""
    p = np.zeros((b, 3))
    ch = np.broadcast_to(np.array([[2.2, 0.0, 0.0], [0.0, 5.0, 0.0]]), (b, 2, 3)).copy()
    return p, ch


def _ranges(p: np.ndarray, ch: np.ndarray) -> np.ndarray:
    return np.asarray(np.linalg.norm(ch - p[:, None, :], axis=-1))


def _agents(est: EstimatorState) -> AgentState:
    """Agents holding nothing, with the given estimators."""
    return dataclasses.replace(init_agent_state(est.n_agents, est.n_channels), estimator=est)


def _step(
    est: EstimatorState | AgentState, t: float, p: np.ndarray, ch: np.ndarray, du: np.ndarray,
    rng: np.random.Generator, prediction: Prediction | None = None, z: Any = None,
    **policy: Any,
) -> tuple[AgentState, AgentDecision]:
    state = est if isinstance(est, AgentState) else _agents(est)
    pol = dataclasses.replace(POLICY, **policy) if policy else POLICY
    obs = AgentObservation.build(t, _ranges(p, ch), du, z)
    dec, new = agent_step(state, obs, pol, rng, prediction)
    return new, dec


def _learned(b: int) -> tuple[EstimatorState, np.ndarray, np.ndarray]:
    """States after three exact axis moves of 0.4 m ending at the origin."""
    p, ch = _world(b)
    pos = p - 0.4
    state = init_state(b, 2)
    state, _ = observe(state, PARAMS, 0.0, _ranges(pos, ch), np.zeros((b, 3)))
    for i in range(3):
        du = np.zeros((b, 3))
        du[:, i] = 0.4
        pos = pos + du
        state, _ = observe(state, PARAMS, 0.1 * (i + 1), _ranges(pos, ch), du)
    return state, p, ch


def test_fresh_agents_explore() -> None:
    p, ch = _world(4)
    state, dec = _step(init_state(4, 2), 0.0, p, ch, np.zeros((4, 3)),
                       np.random.default_rng(0))
    assert dec.explored.all() and not dec.ready.any() and not dec.written.any()
    assert (dec.index == -1).all() and np.isnan(dec.cost).all()
    np.testing.assert_allclose(np.linalg.norm(dec.setpoint, axis=1), PARAMS.w_expl)
    assert np.isfinite(state.estimator.t0).all()  # the estimator was fed (snapshot taken)
    np.testing.assert_array_equal(state.held, dec.setpoint)  # and the move is held


def test_random_sign_is_the_estimators_move() -> None:
    p, ch = _world(3)
    est, _ = observe(init_state(3, 2), PARAMS, 0.0, _ranges(p, ch), np.zeros((3, 3)))
    new, dec = _step(est, 0.05, p, ch, np.zeros((3, 3)), np.random.default_rng(7))
    expected = exploration_moves(new.estimator, PARAMS, np.random.default_rng(7))
    np.testing.assert_array_equal(dec.setpoint, expected)


def test_a_held_move_survives_until_the_window_restarts() -> None:
    p, ch = _world(2)
    state, first = _step(init_state(2, 2), 0.0, p, ch, np.zeros((2, 3)),
                         np.random.default_rng(0))
    # same window (no row written, no timeout): the move is kept whatever the draw
    state, again = _step(state, 0.05, p, ch, np.zeros((2, 3)), np.random.default_rng(99))
    np.testing.assert_array_equal(again.setpoint, first.setpoint)
    # without hold a new draw is taken
    _, fresh = _step(state, 0.1, p, ch, np.zeros((2, 3)), np.random.default_rng(99),
                     hold="none")
    assert not np.array_equal(fresh.setpoint, first.setpoint)


def test_ready_agents_exploit_the_selected_candidate() -> None:
    est, p, ch = _learned(2)
    _, dec = _step(est, 0.35, p, ch, np.zeros((2, 3)), np.random.default_rng(0))
    assert dec.ready.all() and not dec.explored.any()
    manual, _ = observe(est, PARAMS, 0.35, _ranges(p, ch), np.zeros((2, 3)))
    sel = select(MODEL, LAYOUT, Q, predict(manual, Q), _ranges(p, ch), np.ones((2, 1), bool))
    np.testing.assert_array_equal(dec.index, sel.index)
    np.testing.assert_array_equal(dec.setpoint, sel.move)
    np.testing.assert_array_equal(dec.cost, sel.cost)
    # the target (5 m along +y) dominates: the move has a +y component
    assert (dec.setpoint[:, 1] > 0).all()


def test_oracle_prediction_never_explores() -> None:
    p, ch = _world(3)
    change = oracle_change(p, ch, Q)
    pred = Prediction(change, np.ones(3, bool))
    _, dec = _step(init_state(3, 2), 0.0, p, ch, np.zeros((3, 3)), np.random.default_rng(0),
                   prediction=pred)
    assert not dec.explored.any() and not dec.ready.any()
    sel = select(MODEL, LAYOUT, Q, change, _ranges(p, ch), np.ones((3, 1), bool))
    np.testing.assert_array_equal(dec.setpoint, sel.move)


def test_agents_without_a_ready_prediction_fall_back_or_explore() -> None:
    # an external predictor that is ready for agents 0 and 2 only: agent 1 has no basis
    # either, so it explores with the estimator's exploration move
    p, ch = _world(3)
    change = oracle_change(p, ch, Q)
    est0, _ = observe(init_state(3, 2), PARAMS, 0.0, _ranges(p, ch), np.zeros((3, 3)))
    ready = np.array([True, False, True])
    new, dec = _step(est0, 0.05, p, ch, np.zeros((3, 3)), np.random.default_rng(5),
                     prediction=Prediction(change, ready))
    assert dec.explored.tolist() == [False, True, False]
    sel = select(MODEL, LAYOUT, Q, change, _ranges(p, ch), np.ones((3, 1), bool))
    moves = exploration_moves(new.estimator, PARAMS, np.random.default_rng(5))
    np.testing.assert_array_equal(dec.setpoint[ready], sel.move[ready])
    np.testing.assert_array_equal(dec.setpoint[1], moves[1])
    assert dec.index.tolist() == [int(sel.index[0]), -1, int(sel.index[2])]
    assert np.isnan(dec.cost[1]) and np.isfinite(dec.cost[ready]).all()
    # an agent whose own basis is ready uses it where the external prediction is not
    learned, lp, lch = _learned(2)
    bogus = np.full((2, Q.shape[0], 2), 9.0)  # would push every candidate far out
    _, mixed = _step(learned, 0.35, lp, lch, np.zeros((2, 3)), np.random.default_rng(0),
                     prediction=Prediction(bogus, np.array([False, True])))
    sel_mp = select(MODEL, LAYOUT, Q, predict(learned, Q), _ranges(lp, lch), np.ones((2, 1), bool))
    assert not mixed.explored.any()
    assert mixed.index[0] == sel_mp.index[0]


def test_estimator_path_uses_the_linear_prediction() -> None:
    # the estimator path selects from the gradient rows (predict on the unit moves): the
    # same choice as select on the full prediction array, on both backends
    est, p, ch = _learned(2)
    manual, _ = observe(est, PARAMS, 0.35, _ranges(p, ch), np.zeros((2, 3)))
    full = select(MODEL, LAYOUT, Q, predict(manual, Q), _ranges(p, ch), np.ones((2, 1), bool),
                  backend="numpy")
    for backend in ("numpy", "numba"):
        _, dec = _step(est, 0.35, p, ch, np.zeros((2, 3)), np.random.default_rng(0),
                       backend=backend)
        np.testing.assert_array_equal(dec.index, full.index)
        np.testing.assert_allclose(dec.cost, full.cost, rtol=1e-12)


def test_veto_is_applied() -> None:
    p, ch = _world(1)
    ch[0, 1] = [20.0, 0.0, 0.0]  # target behind the neighbour
    change = oracle_change(p, ch, Q)
    model = CostModel(weights=CostWeights(w_coh=0.0, w_sep=0.0))
    pred = Prediction(change, np.ones(1, bool))
    _, free = _step(init_state(1, 2), 0.0, p, ch, np.zeros((1, 3)), np.random.default_rng(0),
                    prediction=pred, cost=model)
    _, dec = _step(init_state(1, 2), 0.0, p, ch, np.zeros((1, 3)), np.random.default_rng(0),
                   prediction=pred, cost=model, veto_distance=2.0)
    assert 2.2 + change[0, free.index[0], 0] < 2.0  # without the veto it would close in
    assert 2.2 + change[0, dec.index[0], 0] >= 2.0


@pytest.mark.slow
@pytest.mark.parametrize("hold", ["none", "window"])
def test_cost_sign_points_away_from_the_nearest_neighbour(hold: str) -> None:
    # the open window says: moving +x by 0.2 m shortened the neighbour's range by 0.2 m
    b = 200
    p, ch = _world(b)
    est, _ = observe(init_state(b, 2), PARAMS, 0.0, _ranges(p, ch), np.zeros((b, 3)))
    du = np.zeros((b, 3))
    du[:, 0] = 0.2
    moved = p + du
    _, rand = _step(est, 0.1, moved, ch, du, np.random.default_rng(11), hold=hold)
    _, cost = _step(est, 0.1, moved, ch, du, np.random.default_rng(11), hold=hold,
                    explore_sign="cost")
    assert rand.explored.all() and cost.explored.all()
    assert (rand.setpoint[:, 0] > 0).sum() > b // 4  # random moves point both ways
    assert (cost.setpoint[:, 0] <= 0).all()  # the cost rule never approaches
    flipped = np.sign(rand.setpoint[:, 0]) != np.sign(cost.setpoint[:, 0])
    np.testing.assert_array_equal(cost.setpoint[flipped], -rand.setpoint[flipped])
    np.testing.assert_array_equal(cost.setpoint[~flipped], rand.setpoint[~flipped])


def test_cost_sign_without_information_keeps_the_move() -> None:
    p, ch = _world(5)
    _, rand = _step(init_state(5, 2), 0.0, p, ch, np.zeros((5, 3)), np.random.default_rng(3))
    for sign in ("cost", "cost-once"):
        _, cost = _step(init_state(5, 2), 0.0, p, ch, np.zeros((5, 3)),
                        np.random.default_rng(3), explore_sign=sign)
        np.testing.assert_array_equal(rand.setpoint, cost.setpoint)


def test_policy_rejects_bad_rules() -> None:
    cases: list[tuple[dict[str, Any], type[Exception], str]] = [
        ({"explore_sign": "greedy"}, ValueError, "explore_sign"),
        ({"hold": "forever"}, ValueError, "hold"),
        ({"explore_sign": "cost-once", "hold": "none"}, ValueError, "cost-once"),
        ({"veto_distance": -1.0}, ValueError, "veto"),
        ({"backend": "fortran"}, ValueError, "backend"),
        ({"neighbourhood": "nearby"}, ValueError, "neighbourhood"),
        ({"schedule": "round-robin"}, ValueError, "schedule"),
        ({"eps_q": 0.0}, ValueError, "eps_q"),
        ({"n_q": 0}, ValueError, "n_q"),
        ({"k": 0}, ValueError, "k must"),
        ({"r_h": -1.0}, ValueError, "r_h"),
        ({"slice_time": 0.0}, ValueError, "slice_time"),
        ({"estimator": {"s_thr": 0.3}}, TypeError, "EstimatorParams"),
        ({"cost": "AERIAL-A"}, TypeError, "CostModel"),
        ({"layout": 3}, TypeError, "ChannelLayout"),
    ]
    for kw, exc, match in cases:
        with pytest.raises(exc, match=match):
            AgentPolicy(**kw)


def test_rejections_consume_nothing_and_change_nothing() -> None:
    p, ch = _world(2)
    state = init_agent_state(2, 2)
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    good = AgentObservation.build(0.0, _ranges(p, ch), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="channels"):
        agent_step(state, good, dataclasses.replace(POLICY, layout=ChannelLayout(2)), rng)
    with pytest.raises(ShapeError, match="prediction"):
        agent_step(state, good, POLICY, rng, Prediction(np.zeros((2, 5, 2)), np.ones(2, bool)))
    with pytest.raises(ValueError, match="altitude"):
        agent_step(state, good, dataclasses.replace(POLICY, cost=CostModel("AERIAL-G")), rng)
    with pytest.raises(ShapeError, match="ranges"):
        agent_step(state, AgentObservation.build(0.0, _ranges(p, ch)[:1], np.zeros((1, 3))),
                   POLICY, rng)
    with pytest.raises(ValueError, match="ranges"):
        bad = AgentObservation.build(0.0, -_ranges(p, ch), np.zeros((2, 3)))
        agent_step(state, bad, POLICY, rng)
    with pytest.raises(ShapeError, match="ready"):
        Prediction(np.zeros((2, Q.shape[0], 2)), np.ones(3, bool))
    with pytest.raises(ValueError, match="boolean"):
        Prediction(np.zeros((2, Q.shape[0], 2)), np.ones(2))
    assert rng.bit_generator.state == before
    assert np.isnan(state.estimator.t0).all() and np.isnan(state.held).all()


def test_altitude_is_passed_through() -> None:
    est, p, ch = _learned(1)
    model = CostModel("AERIAL-G", CostWeights(w_tar=0.0, zeta_elev=10.0))
    _, dec = _step(est, 0.35, p, ch, np.zeros((1, 3)), np.random.default_rng(0), z=[1.0],
                   cost=model)
    assert dec.setpoint[0, 2] > 0.0  # far below the reference elevation: climb


def test_neighbourhood_rules() -> None:
    ranges = np.array([[1.0, 4.0, np.nan, 2.0, 7.0]])  # four neighbours, then the target
    layout = ChannelLayout(4)
    glob = neighbour_mask(AgentPolicy(layout=layout), ranges)
    metric = neighbour_mask(AgentPolicy(layout=layout, neighbourhood="metric", r_h=3.0), ranges)
    topo = neighbour_mask(AgentPolicy(layout=layout, neighbourhood="topological", k=2), ranges)
    assert glob.tolist() == [[True, True, False, True]]  # a missing range is never a member
    assert metric.tolist() == [[True, False, False, True]]
    assert topo.tolist() == [[True, False, False, True]]


def test_cyclic_schedule_one_agent_acts_and_relearns_at_its_slice() -> None:
    # two flocks of three agents, slices of 1 s: at t = 1.2 s agent 1 of each flock acts
    b, n = 6, 3
    est, p, ch = _learned(b)
    state = dataclasses.replace(init_agent_state(b, 2, flock_size=n), estimator=est)
    pol = dataclasses.replace(POLICY, schedule="cyclic", slice_time=1.0)
    obs = AgentObservation.build(1.2, _ranges(p, ch), np.zeros((b, 3)))
    dec, new = agent_step(state, obs, pol, np.random.default_rng(0))
    assert dec.active.tolist() == [False, True, False] * 2
    assert (dec.setpoint[~dec.active] == 0).all() and not dec.explored[~dec.active].any()
    # agent 1's slice started since its last reading (t_last = 0.3 s): it forgot its rows
    # and explores; the others keep their basis
    assert dec.explored.tolist() == [False, True, False] * 2
    assert not new.estimator.filled[dec.active].any()
    assert new.estimator.filled[~dec.active].all()


def test_exploration_moves_are_held_until_the_window_restarts() -> None:
    move_a = np.array([[0.4, 0.0, 0.0]])
    move_b = np.array([[0.0, 0.4, 0.0]])
    yes = np.array([True])
    held = np.full((1, 3), np.nan)
    sp, held, new = hold_exploration(move_a, yes, held, np.array([np.nan]), np.array([0.0]))
    assert np.array_equal(sp, move_a) and new.all()
    sp, held, new = hold_exploration(move_b, yes, held, np.array([0.0]), np.array([0.0]))
    assert np.array_equal(sp, move_a) and not new.any()  # same window: keep the first move
    sp, held, new = hold_exploration(move_b, yes, held, np.array([0.0]), np.array([1.0]))
    assert np.array_equal(sp, move_b) and new.all()  # new window: take the new move
    cand = np.array([[0.07, 0.0, 0.0]])
    sp, held, new = hold_exploration(cand, np.array([False]), held, np.array([1.0]),
                                     np.array([1.0]))
    assert np.array_equal(sp, cand) and np.isnan(held).all() and not new.any()


def _sign_decisions(mode: str, windows: list[float], new_at: set[int]) -> list[bool]:
    """Which ticks re-decide the sign of one agent's held move, given its window lengths."""
    sign_open = np.zeros(1, dtype=bool)
    out = []
    for i, w in enumerate(windows):
        need, sign_open = sign_checks(
            mode, np.array([i in new_at]), np.array([True]), np.array([w]), 0.1, sign_open
        )
        out.append(bool(need[0]))
    return out


def test_cost_once_uses_the_open_window_once_per_move() -> None:
    # a move starts at tick 0, its window grows, flips back below 0.1 m and grows again; a
    # second move starts at tick 6
    windows = [0.0, 0.05, 0.12, 0.2, 0.05, 0.15, 0.0, 0.12, 0.3]
    assert _sign_decisions("cost", windows, {0, 6}) == [
        True, False, True, True, False, True, True, True, True,
    ]
    assert _sign_decisions("cost-once", windows, {0, 6}) == [
        True, False, True, False, False, False, True, True, False,
    ]


def test_nothing_is_drawn_when_no_agent_explores() -> None:
    est, p, ch = _learned(2)  # ready: nobody explores
    rng = np.random.default_rng(4)
    before = rng.bit_generator.state
    _, dec = _step(est, 0.35, p, ch, np.zeros((2, 3)), rng)
    assert not dec.explored.any() and rng.bit_generator.state == before
