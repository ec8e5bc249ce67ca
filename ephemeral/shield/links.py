"""The shield on local channels: each link known by its sender's id, unheard drones bounded.

In the seed's layout every agent has a channel per other drone, in a fixed order. With local
channels (:func:`ephemeral.decision.assign_channels`) an agent hears a few drones, and the
drone a channel carries changes. The shield then reads, per neighbour channel, the id of the
drone it carries (``links``, (B, H) int, -1 for an empty channel; ranging frames carry the
sender's id):

* give-way compares ids: agent b gives way to the drone on channel h when
  ``links[b, h] < index[b]`` (the seed's layout, channel c of agent i carrying drone
  ``c + (c >= i)``, gives the channels ``c < i`` of :func:`ephemeral.shield.gives_way_to`);
* the records follow the ids (:func:`follow_links`): a drone that moved to another channel
  takes its records along, a channel whose drone is new to the agent starts unknown
  (class n);
* an empty channel constrains nothing (its reading counts as +inf);
* the drones an agent does not hear are charged as one more neighbour, the worst case, read
  at the largest heard reading (:func:`unheard_reading`), with an unknown class (n) and
  given way to (so the agent stops while that reading is below ``give_way_range``).

Assumption A6 (hearing), added to A1-A4: at every tick, a drone that is not on an agent's
channels is at least as far from it (true distance) as every drone that is. A radio that
links to the c nearest drones gives it (``analysis.engine.world.heard_neighbours``), with or
without a range cut: a drone beyond the cut is farther than every heard one, which are within
it. A6 says nothing about an agent that hears no drone while others exist: it stops.

Why the theorem then holds (A1 on the heard readings, A6). Let ``v_i`` be agent i's largest
heard reading, x* of drone h*. For a drone j that i does not hear,
``v_i - e <= d_ih* <= d_ij`` (A1, A6): charging j at ``v_i`` with class n is the bound of
:func:`ephemeral.shield.shield_inferred` on a reading no closer than j. If j hears i (reading
x of i) while i does not hear j, ``v_i <= d_ij + e <= x + 2e`` (A1 twice), so j's two
inferences about i stay true: i's own class is capped by ``K(v_i) <= K(x + 2e)`` (the cap
of :func:`ephemeral.shield.neighbour_classes`), and if i gives way to j and
``x + 2e < give_way_range``, then ``v_i < give_way_range`` and i stops (it gives way to its
unheard drones). So give-way needs no knowledge of which links both drones hear: a drone that
does not hear the other is held by its worst-case charge whenever the other may count on it
standing still. :func:`analysis.formal.shield_proofs.hearing_lemma` checks both steps with z3.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ephemeral.errors import ShapeError
from ephemeral.shield.state import ShieldState

__all__ = ["check_links", "follow_links", "link_inputs", "unheard_reading"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]


def check_links(
    links: object, shape: tuple[int, int], index: IntArray, flock_size: int,
    last: IntArray | None = None,
) -> IntArray:  # fmt: skip
    """``links`` as a (B, H) intp array, validated.

    ``last``: the links accepted at the last tick (``ShieldState.links``); a read-only array
    that is that very object (the seed layout's ids, the same every tick) is not checked
    again.

    Raises
    ------
    ShapeError
        ``links`` not integer of shape ``shape``.
    ValueError
        An id outside -1 .. ``flock_size - 1``, an agent's own index among its links, or
        an id on two channels of one agent.
    """
    if links is last and isinstance(links, np.ndarray) and not links.flags.writeable:
        return links
    a = np.asarray(links)
    if a.shape != shape or not np.issubdtype(a.dtype, np.integer):
        raise ShapeError(
            f"links must be integer with shape {shape} (the drone on each neighbour channel, "
            f"-1: none), found {a.dtype} {a.shape}"
        )
    a = a.astype(np.intp, copy=False)
    if a.size and (a.min() < -1 or a.max() >= flock_size):
        raise ValueError(f"links must hold drone ids in -1 .. {flock_size - 1} (-1: none)")
    if np.any(a == np.asarray(index)[:, None]):
        raise ValueError("links must not hold the agent's own index")
    s = np.sort(a, axis=1)
    if np.any((s[:, 1:] == s[:, :-1]) & (s[:, 1:] >= 0)):
        raise ValueError("links must not carry one drone on two channels of an agent")
    return a


def follow_links(state: ShieldState, links: IntArray) -> ShieldState:
    """The records keyed by the drones of ``links`` (B, H) instead of last tick's.

    For each channel whose drone changed since ``state.links``: if the drone was on another
    channel of the agent last tick, that channel's records (neighbour classes, band count,
    window readings) move here; else the channel's records are those of an unknown
    neighbour (-1, 0, NaN: :func:`ephemeral.shield.forget_shield_channels`). Channels H..
    (the targets) are kept. Without last tick's links (the first tick: every drone at rest,
    A3) the records stay as they are.

    Examples
    --------
    >>> from ephemeral.shield import ShieldParams, init_shield_state
    >>> p = ShieldParams(caps=(0.1,), stop_lengths=(0.2,), memory=2, infer=True,
    ...                  rest_length=0.05)
    >>> s = init_shield_state(1, 3, p)
    >>> s = ShieldState(s.recent, np.array([[[1, 0, 0]]]), s.quiet, s.band, s.probe,
    ...                 links=np.array([[4, 7]]))
    >>> follow_links(s, np.array([[9, 4]])).seen.tolist()  # 4 moved, 9 is new
    [[[-1, 1, 0]]]
    """
    old = state.links
    if old is None or old.shape != links.shape or np.array_equal(old, links):
        return state
    b, h = links.shape
    changed = links != old
    same = (old[:, None, :] == links[:, :, None]) & (links[:, :, None] >= 0)  # (B, H, H')
    found = same.any(axis=2) & changed
    src = np.where(found, same.argmax(axis=2), np.arange(h)[None, :])  # (B, H)
    rows = np.arange(b)[:, None]
    found3, changed3 = found[:, None, :], changed[:, None, :]

    def follow(record: NDArray[np.generic], unknown: float) -> NDArray[np.generic]:
        """(B, W, K) ``record`` with its first H channels following the drones."""
        out = record.copy()
        moved = record[rows, :, src].transpose(0, 2, 1)  # (B, W, H): each drone's old channel
        out[:, :, :h] = np.where(found3, moved, np.where(changed3, unknown, record[:, :, :h]))
        return out

    seen = follow(state.seen, -1)
    band = follow(state.band[:, None, :], 0)[:, 0, :]
    window = None if state.window is None else follow(state.window, np.nan)
    return ShieldState(state.recent, np.asarray(seen, dtype=np.intp), state.quiet,
                       np.asarray(band, dtype=np.intp), state.probe,
                       None if window is None else np.asarray(window, dtype=np.float64),
                       state.links)  # fmt: skip


def unheard_reading(readings: FloatArray, links: IntArray, flock_size: int) -> FloatArray:
    """(B,) the reading at which each agent charges the drones it does not hear, m.

    Parameters
    ----------
    readings : (B, H) float
        The readings the shield decides on, m (NaN: missing).
    links : (B, H) int
        The drone on each channel, -1: none.
    flock_size : int
        N, the drones of a flock.

    Returns
    -------
    (B,) float
        +inf where the agent hears all N - 1 others (no drone is unheard); else the largest
        heard reading (A6 puts every unheard drone at least that far), NaN where a heard
        reading is missing or nothing is heard (the agent stops).

    Examples
    --------
    >>> unheard_reading(np.array([[1.0, 2.0], [1.0, 5.0]]), np.array([[3, -1], [3, 4]]), 6)
    array([1., 5.])
    >>> unheard_reading(np.array([[1.0, 2.0]]), np.array([[1, 2]]), 3)
    array([inf])
    """
    heard = links >= 0
    n_heard = heard.sum(axis=1)
    top = np.where(heard, readings, -np.inf).max(axis=1, initial=-np.inf)
    missing = np.any(heard & np.isnan(readings), axis=1) | (n_heard == 0)
    out = np.where(missing, np.nan, top)
    return np.asarray(np.where(n_heard >= flock_size - 1, np.inf, out), dtype=np.float64)


def link_inputs(
    readings: FloatArray, links: IntArray, index: IntArray, flock_size: int
) -> tuple[FloatArray, BoolArray]:
    """The readings and give-way mask the rules decide on, from the links.

    Parameters
    ----------
    readings : (B, H) float
        The readings of the neighbour channels, m (NaN: missing).
    links : (B, H) int
        The drone on each channel, -1: none (validated: :func:`check_links`).
    index : (B,) int
        Each agent's own id (its flock index).
    flock_size : int
        N.

    Returns
    -------
    readings : (B, H) or (B, H + 1) float
        Empty channels +inf (no constraint); with a column more, the unheard drones'
        reading (:func:`unheard_reading`), when some agent of the batch does not hear every
        other drone. The seed's layout (every channel carries a drone, N - 1 channels) comes
        back as it is, the same array.
    ahead : same shape, bool
        The drones each agent gives way to: a lower id; the unheard column always.

    Examples
    --------
    >>> r, a = link_inputs(np.array([[1.0, 2.0]]), np.array([[4, -1]]), np.array([2]), 6)
    >>> r.tolist(), a.tolist()
    ([[1.0, inf, 1.0]], [[False, False, True]])
    """
    r = readings
    empty = links < 0
    if empty.any():
        r = np.where(empty, np.inf, readings)
    ahead = np.asarray(~empty & (links < index[:, None]), dtype=np.bool_)
    if links.shape[1] >= flock_size - 1 and not empty.any():
        return r, ahead
    v = unheard_reading(readings, links, flock_size)
    r = np.concatenate([r, v[:, None]], axis=1)
    ahead = np.concatenate([ahead, np.ones((ahead.shape[0], 1), dtype=np.bool_)], axis=1)
    return r, ahead
