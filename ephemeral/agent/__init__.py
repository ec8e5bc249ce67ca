"""The agent, whole: state, policy and one control tick (seed Secs. 2 and 4.1).

:func:`agent_step` runs the method as it flies, for B agents at once::

    decision, state = agent_step(state, obs, policy, rng, prediction=None)

:class:`AgentPolicy` holds every rule (estimator, cost, candidates, neighbourhood, sign and
hold rules, veto, schedule, backend); :mod:`ephemeral.presets` ships the toolkit's policies.
"""

from ephemeral.agent.channels import forget_agent_channels
from ephemeral.agent.policy import AgentPolicy
from ephemeral.agent.shield import (
    ShieldParams,
    neighbour_classes,
    shield_free,
    shield_graded,
    shield_inferred,
    shield_setpoint,
)
from ephemeral.agent.sign import (
    EXPLORE_SIGNS,
    compare_signs,
    explore_away,
    hold_exploration,
    sign_checks,
)
from ephemeral.agent.state import AgentDecision, AgentObservation, AgentState, init_agent_state
from ephemeral.agent.step import (
    active_agents,
    agent_step,
    blend_prediction,
    explore_step,
    filter_ranges,
    neighbour_mask,
    schedule_reset,
)

__all__ = [
    "EXPLORE_SIGNS",
    "AgentDecision",
    "AgentObservation",
    "AgentPolicy",
    "AgentState",
    "ShieldParams",
    "active_agents",
    "agent_step",
    "blend_prediction",
    "compare_signs",
    "explore_away",
    "explore_step",
    "filter_ranges",
    "forget_agent_channels",
    "hold_exploration",
    "init_agent_state",
    "neighbour_classes",
    "neighbour_mask",
    "schedule_reset",
    "shield_free",
    "shield_graded",
    "shield_inferred",
    "shield_setpoint",
    "sign_checks",
]
