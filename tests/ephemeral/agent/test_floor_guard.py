"""Exploration near the floor (ephemeral.agent.step.floor_guard) and the agent's tick with the
floor term on."""

from __future__ import annotations

import numpy as np
import pytest

from ephemeral.agent import AgentObservation, AgentPolicy, init_agent_state
from ephemeral.agent.step import EXPLORE_FLOOR_MARGIN, agent_step, floor_guard
from ephemeral.decision import ChannelLayout
from ephemeral.decision.costs import CostModel, CostWeights


def test_floor_guard_flips_only_low_exploring_moves() -> None:
    sp = np.array([[0.1, 0.2, -0.3], [0.1, 0.2, -0.3], [0.0, 0.0, -0.3], [0.0, 0.1, 0.2]])
    held = sp.copy()
    explored = np.array([True, False, True, True])
    z = np.array([1.0, 1.0, 3.0, 0.6])  # guard 1.5 m: only agent 0 would end below it
    got_sp, got_held = floor_guard(sp, held, explored, z, 1.5)
    want = sp.copy()
    want[0, 2] = 0.3
    np.testing.assert_array_equal(got_sp, want)
    np.testing.assert_array_equal(got_held, want)
    np.testing.assert_array_equal(sp[0], [0.1, 0.2, -0.3])  # inputs untouched
    assert np.linalg.norm(got_sp[0]) == pytest.approx(np.linalg.norm(sp[0]))  # length kept


def _tick(w_floor: float, z0: float, n_ticks: int = 40) -> np.ndarray:
    """Lowest predicted height (z plus the set-point's z) of 64 agents exploring from z0,
    an agent moving by its set-point each tick (no neighbours heard)."""
    layout = ChannelLayout(1)
    policy = AgentPolicy(layout=layout, cost=CostModel(weights=CostWeights(w_floor=w_floor)))
    b = 64
    state = init_agent_state(b, 2)
    rng = np.random.default_rng(4)
    z = np.full(b, z0)
    lowest = np.full(b, np.inf)
    for i in range(n_ticks):
        ranges = np.column_stack([np.full(b, np.nan), np.full(b, 5.0)])
        obs = AgentObservation.build(0.1 * i, ranges, np.zeros((b, 3)), z=z)
        dec, state = agent_step(state, obs, policy, rng)
        step = np.nan_to_num(dec.setpoint[:, 2])
        lowest = np.minimum(lowest, np.where(dec.explored, z + step, np.inf))
        z = z + step
    return lowest


def test_exploring_agents_stay_above_the_guard_only_with_the_floor() -> None:
    guard = CostWeights().z_floor + EXPLORE_FLOOR_MARGIN
    assert _tick(1000.0, guard + 0.05).min() >= guard
    assert _tick(0.0, guard + 0.05).min() < guard  # the seed's exploration goes below
