"""The batched agent step: observe, then explore or select."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from ephemeral.agent import AgentDecision, agent_step
from ephemeral.decision.candidates import ChannelLayout, candidate_set, oracle_change, select
from ephemeral.decision.costs import CostModel, CostWeights
from ephemeral.errors import ShapeError
from ephemeral.estimator import (
    EstimatorParams,
    EstimatorState,
    exploration_moves,
    init_state,
    observe,
    predict,
)

Q = candidate_set(0.07, 6)
PARAMS = EstimatorParams()
MODEL = CostModel()
LAYOUT = ChannelLayout(1)  # one neighbour, one target


def _world(b: int) -> tuple[np.ndarray, np.ndarray]:
    """Agents at the origin, a neighbour 2.2 m along +x, the target 5 m along +y."""
    p = np.zeros((b, 3))
    ch = np.broadcast_to(np.array([[2.2, 0.0, 0.0], [0.0, 5.0, 0.0]]), (b, 2, 3)).copy()
    return p, ch


def _ranges(p: np.ndarray, ch: np.ndarray) -> np.ndarray:
    return np.asarray(np.linalg.norm(ch - p[:, None, :], axis=-1))


def _step(
    state: EstimatorState, t: float, p: np.ndarray, ch: np.ndarray, du: np.ndarray,
    rng: np.random.Generator, **kw: Any,
) -> tuple[EstimatorState, AgentDecision]:
    b = p.shape[0]
    return agent_step(state, PARAMS, t, _ranges(p, ch), du, rng, MODEL, LAYOUT, Q,
                      np.ones((b, 1), bool), **kw)


def test_fresh_agents_explore() -> None:
    p, ch = _world(4)
    state, dec = _step(init_state(4, 2), 0.0, p, ch, np.zeros((4, 3)),
                       np.random.default_rng(0))
    assert dec.explored.all() and not dec.ready.any() and not dec.written.any()
    assert (dec.index == -1).all() and np.isnan(dec.cost).all()
    np.testing.assert_allclose(np.linalg.norm(dec.setpoint, axis=1), PARAMS.w_expl)
    assert np.isfinite(state.t0).all()  # the estimator was fed (snapshot taken)


def test_random_sign_is_the_estimators_move() -> None:
    p, ch = _world(3)
    state, _ = observe(init_state(3, 2), PARAMS, 0.0, _ranges(p, ch), np.zeros((3, 3)))
    du = np.zeros((3, 3))
    new_state, dec = _step(state, 0.05, p, ch, du, np.random.default_rng(7))
    expected = exploration_moves(new_state, PARAMS, np.random.default_rng(7))
    np.testing.assert_array_equal(dec.setpoint, expected)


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


def test_ready_agents_exploit_the_selected_candidate() -> None:
    state, p, ch = _learned(2)
    _, dec = _step(state, 0.35, p, ch, np.zeros((2, 3)), np.random.default_rng(0))
    assert dec.ready.all() and not dec.explored.any()
    manual, _ = observe(state, PARAMS, 0.35, _ranges(p, ch), np.zeros((2, 3)))
    sel = select(MODEL, LAYOUT, Q, predict(manual, Q), _ranges(p, ch), np.ones((2, 1), bool))
    np.testing.assert_array_equal(dec.index, sel.index)
    np.testing.assert_array_equal(dec.setpoint, sel.move)
    np.testing.assert_array_equal(dec.cost, sel.cost)
    # the target (5 m along +y) dominates: the move has a +y component
    assert (dec.setpoint[:, 1] > 0).all()


def test_oracle_predictor_never_explores() -> None:
    p, ch = _world(3)
    change = oracle_change(p, ch, Q)
    _, dec = _step(init_state(3, 2), 0.0, p, ch, np.zeros((3, 3)), np.random.default_rng(0),
                   predictor=change)
    assert not dec.explored.any() and not dec.ready.any()
    sel = select(MODEL, LAYOUT, Q, change, _ranges(p, ch), np.ones((3, 1), bool))
    np.testing.assert_array_equal(dec.setpoint, sel.move)


def test_predictor_ready_makes_the_others_explore() -> None:
    # an external predictor that is ready for agents 0 and 2 only: agent 1 explores with the
    # estimator's exploration move, as an agent whose estimator is not ready
    p, ch = _world(3)
    change = oracle_change(p, ch, Q)
    state0, _ = observe(init_state(3, 2), PARAMS, 0.0, _ranges(p, ch), np.zeros((3, 3)))
    ready = np.array([True, False, True])
    new_state, dec = _step(state0, 0.05, p, ch, np.zeros((3, 3)), np.random.default_rng(5),
                           predictor=change, predictor_ready=ready)
    assert dec.explored.tolist() == [False, True, False]
    sel = select(MODEL, LAYOUT, Q, change, _ranges(p, ch), np.ones((3, 1), bool))
    moves = exploration_moves(new_state, PARAMS, np.random.default_rng(5))
    np.testing.assert_array_equal(dec.setpoint[ready], sel.move[ready])
    np.testing.assert_array_equal(dec.setpoint[1], moves[1])
    assert dec.index.tolist() == [int(sel.index[0]), -1, int(sel.index[2])]
    assert np.isnan(dec.cost[1]) and np.isfinite(dec.cost[ready]).all()
    # all ready: the same as no readiness given (nobody explores, nothing drawn)
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    _, dec_all = _step(state0, 0.05, p, ch, np.zeros((3, 3)), rng, predictor=change,
                       predictor_ready=np.ones(3, bool))
    _, dec_none = _step(state0, 0.05, p, ch, np.zeros((3, 3)), np.random.default_rng(5),
                        predictor=change)
    np.testing.assert_array_equal(dec_all.setpoint, dec_none.setpoint)
    assert not dec_all.explored.any() and rng.bit_generator.state == before


def test_estimator_path_uses_the_linear_prediction() -> None:
    # the estimator path selects from the gradient rows (predict on the unit moves): the
    # same choice as select on the full prediction array, on both backends
    state, p, ch = _learned(2)
    manual, _ = observe(state, PARAMS, 0.35, _ranges(p, ch), np.zeros((2, 3)))
    full = select(MODEL, LAYOUT, Q, predict(manual, Q), _ranges(p, ch), np.ones((2, 1), bool),
                  backend="numpy")
    for backend in ("numpy", "numba"):
        _, dec = _step(state, 0.35, p, ch, np.zeros((2, 3)), np.random.default_rng(0),
                       backend=backend)
        np.testing.assert_array_equal(dec.index, full.index)
        np.testing.assert_allclose(dec.cost, full.cost, rtol=1e-12)


def test_veto_is_passed_to_select() -> None:
    p, ch = _world(1)
    ch[0, 1] = [20.0, 0.0, 0.0]  # target behind the neighbour
    change = oracle_change(p, ch, Q)
    model = CostModel(weights=CostWeights(w_coh=0.0, w_sep=0.0))
    _, dec = agent_step(init_state(1, 2), PARAMS, 0.0, _ranges(p, ch), np.zeros((1, 3)),
                        np.random.default_rng(0), model, LAYOUT, Q, np.ones((1, 1), bool),
                        predictor=change, veto_distance=2.0)
    assert 2.2 + change[0, dec.index[0], 0] >= 2.0


def test_cost_sign_points_away_from_the_nearest_neighbour() -> None:
    # the open window says: moving +x by 0.2 m shortened the neighbour's range by 0.2 m
    b = 200
    p, ch = _world(b)
    state, _ = observe(init_state(b, 2), PARAMS, 0.0, _ranges(p, ch), np.zeros((b, 3)))
    du = np.zeros((b, 3))
    du[:, 0] = 0.2
    moved = p + du
    _, rand = _step(state, 0.1, moved, ch, du, np.random.default_rng(11))
    _, cost = _step(state, 0.1, moved, ch, du, np.random.default_rng(11), explore_sign="cost")
    assert rand.explored.all() and cost.explored.all()
    assert (rand.setpoint[:, 0] > 0).sum() > b // 4  # random moves point both ways
    assert (cost.setpoint[:, 0] <= 0).all()  # the cost rule never approaches
    flipped = np.sign(rand.setpoint[:, 0]) != np.sign(cost.setpoint[:, 0])
    np.testing.assert_array_equal(cost.setpoint[flipped], -rand.setpoint[flipped])
    np.testing.assert_array_equal(cost.setpoint[~flipped], rand.setpoint[~flipped])


def test_cost_sign_without_information_keeps_the_move() -> None:
    p, ch = _world(5)
    _, rand = _step(init_state(5, 2), 0.0, p, ch, np.zeros((5, 3)), np.random.default_rng(3))
    _, cost = _step(init_state(5, 2), 0.0, p, ch, np.zeros((5, 3)), np.random.default_rng(3),
                    explore_sign="cost")
    np.testing.assert_array_equal(rand.setpoint, cost.setpoint)


def test_rejections_consume_nothing() -> None:
    p, ch = _world(2)
    state = init_state(2, 2)
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    r = _ranges(p, ch)
    mask = np.ones((2, 1), bool)
    cases: list[tuple[dict[str, Any], type[Exception], str]] = [
        ({"explore_sign": "greedy"}, ValueError, "explore_sign"),
        ({"predictor": "oracle"}, ValueError, "predictor"),
        ({"predictor": np.zeros((2, 5, 2))}, ShapeError, "predictor"),
        ({"veto_distance": -1.0}, ValueError, "veto"),
        ({"predictor_ready": np.ones(2, bool)}, ValueError, "predictor_ready"),
        ({"predictor": np.zeros((2, 157, 2)), "predictor_ready": np.ones(3, bool)}, ShapeError,
         "predictor_ready"),
        ({"predictor": np.zeros((2, 157, 2)), "predictor_ready": np.ones(2)}, ValueError,
         "predictor_ready"),
        ({"backend": "fortran"}, ValueError, "backend"),
    ]
    for kw, exc, match in cases:
        with pytest.raises(exc, match=match):
            agent_step(state, PARAMS, 0.0, r, np.zeros((2, 3)), rng, MODEL, LAYOUT, Q, mask,
                       **kw)
    with pytest.raises(ValueError, match="channels"):
        agent_step(state, PARAMS, 0.0, r, np.zeros((2, 3)), rng, MODEL, ChannelLayout(2), Q,
                   mask)
    with pytest.raises(ShapeError, match="neighbour_mask"):
        agent_step(state, PARAMS, 0.0, r, np.zeros((2, 3)), rng, MODEL, LAYOUT, Q, mask[:1])
    with pytest.raises(ValueError, match="altitude"):
        agent_step(state, PARAMS, 0.0, r, np.zeros((2, 3)), rng, CostModel("AERIAL-G"),
                   LAYOUT, Q, mask)
    assert rng.bit_generator.state == before
    assert np.isnan(state.t0).all()  # the input state is untouched


def test_altitude_is_passed_through() -> None:
    state, p, ch = _learned(1)
    model = CostModel("AERIAL-G", CostWeights(w_tar=0.0, zeta_elev=10.0))
    _, dec = agent_step(state, PARAMS, 0.35, _ranges(p, ch), np.zeros((1, 3)),
                        np.random.default_rng(0), model, LAYOUT, Q, np.ones((1, 1), bool),
                        z=[1.0])
    assert dec.setpoint[0, 2] > 0.0  # far below the reference elevation: climb
