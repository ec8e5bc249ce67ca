"""The agent, whole: state, policy and one control tick (seed Secs. 2 and 4.1).

:func:`agent_step` runs the method as it flies, for B agents at once::

    decision, state = agent_step(state, obs, policy, rng, prediction=None)

:class:`AgentPolicy` holds every rule (estimator, cost, candidates, neighbourhood, sign and
hold rules, veto, schedule, shield, backend); :mod:`ephemeral.presets` ships the toolkit's
policies; :func:`init_agent_state` builds the state a policy needs. The stages of a tick live
in their modules: :mod:`ephemeral.agent.step` (schedule, range filter, prediction blend,
exploration), :mod:`ephemeral.agent.sign` (the exploration sign rules) and
:mod:`ephemeral.shield` (the shield). The names this package exported before resolve for one
release, with a :class:`DeprecationWarning` that names their home.
"""

from ephemeral._deprecated import moved
from ephemeral.agent.channels import forget_agent_channels
from ephemeral.agent.policy import AgentPolicy
from ephemeral.agent.state import AgentDecision, AgentObservation, AgentState, init_agent_state
from ephemeral.agent.step import agent_step
from ephemeral.shield.params import ShieldParams

__all__ = [
    "AgentDecision",
    "AgentObservation",
    "AgentPolicy",
    "AgentState",
    "ShieldParams",
    "agent_step",
    "forget_agent_channels",
    "init_agent_state",
]

#: The stages of a tick this package exported before, and their homes.
__getattr__ = moved(
    __name__,
    {
        **{
            name: f"ephemeral.agent.sign:{name}"
            for name in (
                "EXPLORE_SIGNS", "compare_signs", "explore_away", "hold_exploration",
                "sign_checks",
            )
        },
        **{
            name: f"ephemeral.agent.step:{name}"
            for name in (
                "active_agents", "blend_prediction", "explore_step", "filter_ranges",
                "neighbour_mask", "schedule_reset",
            )
        },
        **{
            name: f"ephemeral.shield:{name}"
            for name in (
                "neighbour_classes", "shield_free", "shield_graded", "shield_inferred",
                "shield_setpoint",
            )
        },
    },
)  # fmt: skip
