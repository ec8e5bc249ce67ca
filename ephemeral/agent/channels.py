"""Neighbour channels that change source: what an agent forgets about them.

When a range channel starts to carry another neighbour (or none, or a first one; see
:func:`ephemeral.decision.assign_channels`), everything the agent holds per channel belongs
to the previous source: the estimator's column of P and its open window
(:func:`ephemeral.estimator.forget_channels`), the range pre-filter's value and the stored
gradient of the ``"compare"`` sign rule, and the shield's records of them.

With a channel for every other agent of the flock, the neighbour channels never change
source and follow the order of :class:`~ephemeral.decision.ChannelLayout` (channel c of
agent i carries agent ``c + (c >= i)``, :meth:`~ephemeral.decision.ChannelLayout.neighbour_index`):
the order the shield's give-way rule relies on.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike

from ephemeral.agent.state import AgentState
from ephemeral.estimator import forget_channels
from ephemeral.shield.state import forget_shield_channels

__all__ = ["forget_agent_channels"]


def forget_agent_channels(state: AgentState, channels: ArrayLike) -> AgentState:
    """The agents with what they knew about the chosen channels dropped.

    Parameters
    ----------
    state : AgentState
        B agents, K channels.
    channels : (B, K) array_like of bool
        True for the channels whose source changed.

    Returns
    -------
    AgentState
        Estimator columns forgotten (:func:`ephemeral.estimator.forget_channels`), the
        filtered range and the stored gradient of those channels NaN, the shield's record of
        them -1 (unknown neighbour, :func:`ephemeral.shield.shield_inferred`); everything
        else, and
        the state itself when nothing is selected, unchanged.

    Raises
    ------
    ShapeError
        If ``channels`` is not of shape (B, K).
    ValueError
        If ``channels`` is not boolean.

    Examples
    --------
    >>> from ephemeral.agent import init_agent_state
    >>> s = init_agent_state(2, 3)
    >>> forget_agent_channels(s, np.zeros((2, 3), dtype=bool)) is s
    True
    """
    estimator = forget_channels(state.estimator, channels)  # validates the mask
    m = np.asarray(channels)
    if estimator is state.estimator:
        return state
    return dataclasses.replace(
        state,
        estimator=estimator,
        filtered=np.where(m, np.nan, state.filtered),
        gradient=np.where(m[:, None, :], np.nan, state.gradient),
        shield=forget_shield_channels(state.shield, m),
    )
