"""What the shield remembers between ticks: :class:`ShieldState`, one record per batch.

The graded rule keeps each agent's recent set-point classes, the inferred rule the classes
each neighbour channel's readings allowed, and the escape its still-tick counters and last
escape move. :func:`init_shield_state` builds the record at the switch-on (every drone at
rest, assumption A3), sized by the shield's parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.shield.params import ShieldParams

__all__ = ["ShieldState", "forget_shield_channels", "init_shield_state"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class ShieldState:
    """The shield's records of B agents over K range channels.

    Attributes
    ----------
    recent : ndarray of int, shape (B, memory - 1)
        Graded shield (:func:`ephemeral.shield.shield_graded`): classes of the agent's last
        ``memory - 1`` set-points, oldest first, 0 for a zero set-point; zeros at the start
        (at rest). Shape (B, 0) without the graded rule.
    seen : ndarray of int, shape (B, memory - 1, K)
        Graded shield with ``infer`` (:func:`ephemeral.shield.shield_inferred`): the classes
        each neighbour channel's readings allowed in the last ``memory - 1`` ticks, oldest
        first; zeros at the start (at rest), -1 for an unknown neighbour. Only the neighbour
        channels are used.
    quiet : ndarray of int, shape (B,)
        Shield escape (:func:`ephemeral.shield.shield_escape`): ticks in a row with a zero
        set-point (capped at the escape's wait); 0 at the start.
    band : ndarray of int, shape (B, K)
        Shield escape: ticks in a row each neighbour channel gave way in the band; 0 at the
        start.
    probe : ndarray, shape (B, 4)
        Shield escape: the unit direction of the agent's last escape move (odometry frame)
        and the smallest range to a neighbour giving way in the band at that move, m; NaN
        before the first escape.
    window : ndarray, shape (B, window - 1, K), or None
        Shield with ``window > 1``: each channel's last ``window - 1`` readings, oldest
        first, m; NaN at the start and for a missing reading. None with ``window = 1``.
    links : ndarray of int, shape (B, H), or None
        Local channels (:mod:`ephemeral.shield.links`): the drone each neighbour channel
        carried at the last tick (-1: none), so that the records of a channel whose drone
        changed are forgotten; None before the first tick and in the seed's layout.
    """

    recent: IntArray
    seen: IntArray
    quiet: IntArray
    band: IntArray
    probe: FloatArray
    window: FloatArray | None = None
    links: IntArray | None = None

    @property
    def memory(self) -> int:
        """The memory m (ticks) the records are sized for."""
        return int(self.recent.shape[1]) + 1


def init_shield_state(
    n_agents: int, n_channels: int, params: ShieldParams | None = None, *, memory: int | None = None
) -> ShieldState:
    """The records at the switch-on: every drone at rest, no escape yet.

    Parameters
    ----------
    n_agents, n_channels : int
        B and K.
    params : ShieldParams, optional
        The shield the records are for (its ``memory``); None: no shield, memory 1 (no
        record kept).
    memory : int, optional
        The memory in ticks, >= 1, instead of ``params.memory`` (checked by the caller).

    Returns
    -------
    ShieldState

    Examples
    --------
    >>> from ephemeral.shield import ShieldParams
    >>> s = init_shield_state(2, 3, ShieldParams(caps=(0.1,), stop_lengths=(0.2,), memory=4))
    >>> s.recent.shape, s.seen.shape, s.memory
    ((2, 3), (2, 3, 3), 4)
    """
    if memory is None:
        memory = 1 if params is None else params.memory
    b, k = n_agents, n_channels
    w = 1 if params is None else params.window
    return ShieldState(
        recent=np.zeros((b, memory - 1), dtype=np.intp),
        seen=np.zeros((b, memory - 1, k), dtype=np.intp),
        quiet=np.zeros(b, dtype=np.intp),
        band=np.zeros((b, k), dtype=np.intp),
        probe=np.full((b, 4), np.nan),
        window=np.full((b, w - 1, k), np.nan) if w > 1 else None,
    )


def forget_shield_channels(state: ShieldState, channels: ArrayLike) -> ShieldState:
    """The records with the chosen channels' neighbours unknown (-1) and their band counts 0.

    ``channels`` (B, K) bool: the channels whose source changed (validated by the caller,
    :func:`ephemeral.agent.forget_agent_channels`).
    """
    m = np.asarray(channels)
    return ShieldState(
        recent=state.recent,
        seen=np.where(m[:, None, :], -1, state.seen),
        quiet=state.quiet,
        band=np.where(m, 0, state.band),
        probe=state.probe,
        window=None if state.window is None else np.where(m[:, None, :], np.nan, state.window),
        links=state.links,
    )
