"""The shield in the closed loop: one tick of B agents on their own records.

:func:`shield_tick` applies the policy's shield to the set-points an agent chose
(:func:`ephemeral.agent.agent_step` calls it last) and returns the records for the next tick
(:class:`~ephemeral.shield.ShieldState`). It picks the rule from the parameters: the binary
rule (:func:`~ephemeral.shield.shield_setpoint`), the graded one
(:func:`~ephemeral.shield.shield_graded`) or the inferred one
(:func:`~ephemeral.shield.shield_inferred`, with :func:`~ephemeral.shield.shield_escape`
when ``escape_wait`` is set). With numba the inferred rule and its escape run as one compiled
pass on records the agent built itself (:func:`ephemeral.shield._fastpath.inferred_tick`);
:func:`check_shield_state` validates what that pass takes for granted.

Give-way relies on the neighbour channel order of
:class:`~ephemeral.decision.ChannelLayout`: with a channel for every other agent of the flock,
channel c of agent i carries agent ``c + (c >= i)``, so the agents i gives way to (the lower
flock indices) are its channels ``c < i``. With ``links`` (the drone on each channel, local
channels) the shield reads the ids instead, keeps each drone's records with it and charges
the drones an agent does not hear (:mod:`ephemeral.shield.links`, assumption A6); the seed's
layout with its ids gives the same bits as without them.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ephemeral.errors import ShapeError
from ephemeral.shield._fastpath import inferred_tick, use_kernel
from ephemeral.shield.binary import shield_setpoint
from ephemeral.shield.escape import shield_escape
from ephemeral.shield.graded import shield_graded
from ephemeral.shield.inferred import shield_inferred
from ephemeral.shield.links import check_links, follow_links, link_inputs
from ephemeral.shield.params import ShieldParams
from ephemeral.shield.state import ShieldState

__all__ = ["check_shield_state", "gives_way_to", "shield_tick", "window_readings"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]
#: The inferred shield's outputs: set-points (B, 3), stops (B,), the own-class record, the
#: neighbour record, the escape's counters (still ticks, band ticks) and the probes (B, 4).
_Inferred = tuple[FloatArray, BoolArray, IntArray, IntArray, tuple[IntArray, IntArray], FloatArray]


def check_shield_state(
    params: ShieldParams | None, state: ShieldState, n_agents: int, n_channels: int,
    n_neighbours: int, flock_size: int, *, linked: bool = False,
) -> None:  # fmt: skip
    """Whether ``state`` fits the shield ``params`` for B = ``n_agents`` agents over
    ``n_channels`` channels, ``n_neighbours`` of them neighbours, in flocks of ``flock_size``
    (``linked``: the observation carries each channel's drone, :mod:`ephemeral.shield.links`).

    Raises
    ------
    ShapeError
        A record of the wrong shape for the graded or inferred rule's memory.
    ValueError
        ``give_way`` without ``linked`` and without a neighbour channel for each of the
        ``flock_size - 1`` other agents (the order of
        :class:`~ephemeral.decision.ChannelLayout`), or a
        ``range_error`` that does not cover the window's motion
        (:meth:`~ephemeral.shield.ShieldParams.check_window`).
    """
    if params is None:
        return
    b, k = n_agents, n_channels
    if params.graded and state.recent.shape != (b, params.memory - 1):
        raise ShapeError(
            f"agent state's shield record must have shape ({b}, {params.memory - 1}) for the "
            f"graded shield's memory, found {state.recent.shape} (build the state with "
            "init_agent_state(..., policy=policy))"
        )
    if params.give_way and not linked and n_neighbours != flock_size - 1:
        raise ValueError(
            f"the shield's give_way needs a channel for each of the {flock_size - 1} other "
            f"agents (it tells them apart by flock index), found {n_neighbours}; or pass the "
            "drone on each channel (links)"
        )
    params.check_window()
    if params.window > 1 and (state.window is None
                              or state.window.shape != (b, params.window - 1, k)):
        found = None if state.window is None else state.window.shape
        raise ShapeError(
            f"agent state's window record must have shape ({b}, {params.window - 1}, {k}) for "
            f"the shield's window, found {found} (build the state with "
            "init_agent_state(..., policy=policy))"
        )
    if params.infer and state.seen.shape != (b, params.memory - 1, k):
        raise ShapeError(
            f"agent state's neighbour record must have shape ({b}, {params.memory - 1}, {k}) "
            f"for the inferred shield, found {state.seen.shape} (build the state with "
            "init_agent_state(..., policy=policy))"
        )


def shield_tick(
    params: ShieldParams | None, state: ShieldState, index: IntArray, ranges: FloatArray,
    setpoint: FloatArray, slopes: FloatArray | None, links: IntArray | None = None,
    flock_size: int | None = None,
) -> tuple[FloatArray, BoolArray | None, ShieldState]:  # fmt: skip
    """The shield ``params`` on the chosen set-points of B agents, and the next records.

    Parameters
    ----------
    params : ShieldParams or None
        The policy's shield; None: no shield (the set-points and ``state`` come back as they
        are, with no stops).
    state : ShieldState
        The records before this tick (:func:`check_shield_state` has accepted them).
    index : (B,) int
        Flock indices (give-way: agent b gives way to its channels h < index[b], or with
        ``links`` to the drones of a lower id).
    ranges : (B, H) float
        The raw neighbour readings, m (NaN: missing); the records' channels H.. are kept.
    setpoint : (B, 3) float
        The chosen set-points, m, odometry frame.
    slopes : (B, 3, K) float or None
        Each agent's range change per metre along its odometry axes (M/P), m/m, NaN without
        a basis, or None (the escape's direction, :func:`_escape_direction`).
    links : (B, H) int, optional
        The drone (flock index) each neighbour channel carries, -1: none
        (:mod:`ephemeral.shield.links`). None: the seed's layout, channel c of agent i
        carrying drone ``c + (c >= i)``.
    flock_size : int, optional
        N, needed with ``links`` (an agent that hears N - 1 drones has no unheard ones).

    Returns
    -------
    setpoint : (B, 3) float
        m, odometry frame.
    stopped : (B,) bool or None
        The agents the shield stopped; None without a shield.
    state : ShieldState
        The records for the next tick.

    Raises
    ------
    ShapeError, ValueError
        ``links`` rejected by :func:`ephemeral.shield.links.check_links`, or given without
        ``flock_size`` (nothing is changed).
    """
    if params is None:
        return setpoint, None, state
    h = ranges.shape[1]
    n_flock = 0
    if links is not None:
        if flock_size is None:
            raise ValueError("shield_tick with links needs flock_size, the drones of a flock")
        links = check_links(links, (ranges.shape[0], h), index, flock_size, state.links)
        state, n_flock = follow_links(state, links), flock_size
    nb, window = window_readings(ranges, state.window, params.window)
    if links is None:
        r, ahead = nb, gives_way_to(index, h)
    else:
        r, ahead = link_inputs(nb, links, index, n_flock)
    if params.infer:
        q, stopped, recent, seen, (quiet, band), probe = _linked_inferred(
            params, state, ahead, r, setpoint, slopes, h
        )
        return q, stopped, ShieldState(recent, seen, quiet, band, probe, window, links)
    if params.graded:
        q, stopped, recent = shield_graded(r, setpoint, state.recent, params)
        return q, stopped, ShieldState(recent, state.seen, state.quiet, state.band, state.probe,
                                       window, links)  # fmt: skip
    q, stopped = shield_setpoint(r, setpoint, params)
    return q, stopped, replace(state, window=window, links=links)


def _linked_inferred(
    params: ShieldParams, state: ShieldState, ahead: BoolArray, r: FloatArray,
    chosen: FloatArray, slopes: FloatArray | None, k: int,
) -> _Inferred:
    """:func:`_shield_inferred` on readings ``r`` that may carry one column more than the
    neighbour channels (the unheard drones, :func:`ephemeral.shield.links.link_inputs`):
    that column is charged as an unknown neighbour (record -1, never in the band, no
    slope) and dropped from the records afterwards; ``k``: the neighbour channels H."""
    if r.shape[1] == k:
        return _shield_inferred(params, state, ahead, r, chosen, slopes)
    b = r.shape[0]
    records = ShieldState(
        state.recent,
        np.concatenate([state.seen[:, :, :k], np.full((b, state.seen.shape[1], 1), -1,
                                                      dtype=np.intp)], axis=2),
        state.quiet,
        np.concatenate([state.band[:, :k], np.zeros((b, 1), dtype=np.intp)], axis=1),
        state.probe,
    )  # fmt: skip
    grad = None if slopes is None else np.concatenate(
        [slopes[:, :, :k], np.full((b, 3, 1), np.nan)], axis=2
    )  # fmt: skip
    q, stopped, recent, seen, (quiet, band), probe = _shield_inferred(
        params, records, ahead, r, chosen, grad
    )
    seen = np.concatenate([seen[:, :, :k], state.seen[:, :, k:]], axis=2)
    band = np.concatenate([band[:, :k], state.band[:, k:]], axis=1)
    return q, stopped, recent, seen, (quiet, band), probe


def window_readings(
    ranges: FloatArray, past: FloatArray | None, window: int
) -> tuple[FloatArray, FloatArray | None]:
    """The readings the shield decides on and the window record for the next tick.

    Parameters
    ----------
    ranges : (B, H) float
        This tick's neighbour readings, m (NaN: missing).
    past : (B, window - 1, K) float or None
        The last ``window - 1`` readings of each of K >= H channels, oldest first (None with
        ``window = 1``); channels H.. are kept as they are.
    window : int
        k, readings per channel (``ShieldParams.window``).

    Returns
    -------
    readings : (B, H) float
        With k = 1 ``ranges`` itself; else the mean of each channel's last k readings, NaN
        where one of them is missing (a missing reading stops the agent).
    past : (B, k - 1, K) float or None
        The record shifted by this tick's readings.

    Examples
    --------
    >>> r, past = window_readings(np.array([[3.0]]), np.array([[[1.0], [2.0]]]), 3)
    >>> r.tolist(), past[0, :, 0].tolist()
    ([[2.0]], [2.0, 3.0])
    """
    if window == 1 or past is None:
        return ranges, past
    h = ranges.shape[1]
    if past.shape[:2] != (ranges.shape[0], window - 1) or past.shape[2] < h:
        raise ShapeError(
            f"the shield's window record must have shape ({ranges.shape[0]}, {window - 1}, "
            f">= {h}), found {past.shape} (build the state with init_agent_state(..., "
            "policy=policy))"
        )
    stack = np.concatenate([past[:, :, :h], ranges[:, None, :]], axis=1)
    readings = np.asarray(stack.mean(axis=1), dtype=np.float64)
    shifted = stack[:, 1:, :]
    if h < past.shape[2]:  # the other channels' records stay as they are
        shifted = np.concatenate([shifted, past[:, :, h:]], axis=2)
    return readings, np.ascontiguousarray(shifted)


def _shield_inferred(
    shield: ShieldParams, state: ShieldState, ahead: BoolArray, nb: FloatArray,
    chosen: FloatArray, slopes: FloatArray | None,
) -> _Inferred:
    """:func:`shield_inferred` (and :func:`shield_escape` when set) on the H neighbour
    channels ``nb`` (B, H), ``ahead`` (B, H) the neighbours each agent gives way to
    (:func:`gives_way_to`); the records of the other channels are kept as they are. With
    numba, one compiled pass on these inputs, which the agent built itself or
    :func:`ephemeral.estimator.observe` checked (:func:`inferred_tick`: no second
    validation, the same bits); else :func:`_shield_inferred_arrays`."""
    if use_kernel(nb.shape[0]):
        records = (state.recent, state.seen, state.quiet, state.band, state.probe)
        setpoint, stopped, recent, seen, quiet, band, probe = inferred_tick(
            shield, nb, chosen, records, ahead, slopes
        )
        return setpoint, stopped, recent, seen, (quiet, band), probe
    return _shield_inferred_arrays(shield, state, ahead, nb, chosen, slopes)


def _shield_inferred_arrays(
    shield: ShieldParams, state: ShieldState, ahead: BoolArray, nb: FloatArray,
    chosen: FloatArray, slopes: FloatArray | None,
) -> _Inferred:
    """:func:`_shield_inferred` by the public (validated) shield functions: the reference."""
    h = nb.shape[1]
    old = state.seen[:, :, :h]
    out = shield_inferred(nb, chosen, state.recent, old, shield, ahead)
    setpoint, stopped, recent, seen_nb = out
    quiet, band, probe = state.quiet, state.band, state.probe
    if shield.escape_wait is not None:
        shielded = (setpoint, stopped, recent)
        # only a stopped agent that has been still for W ticks can escape: the direction is
        # worked out only on ticks that have one (the result is the same either way)
        ready = bool(np.any(stopped & (quiet >= shield.escape_wait)))
        # the neighbours that give way in the band (shield_escape's test)
        band_now = ~ahead & (nb + 2.0 * shield.range_error < shield.give_way_range)
        near = np.where(band_now, nb, np.inf).min(axis=1, initial=np.inf) if ready else None
        esc = chosen
        if near is not None:
            way = _escape_direction(
                band_now, None if slopes is None else slopes[:, :, :h], probe, near
            )
            esc = np.where(np.all(np.isfinite(way), axis=1, keepdims=True), way, chosen)
        setpoint, after, recent, (quiet, band_nb) = shield_escape(
            nb, esc, shielded, old, (quiet, band[:, :h]), shield, ahead
        )
        went = stopped & ~after
        if near is not None and went.any():
            size = np.linalg.norm(setpoint, axis=1, keepdims=True)
            unit = setpoint / np.where(size > 0.0, size, 1.0)
            probe = np.where(went[:, None], np.concatenate([unit, near[:, None]], axis=1), probe)
        stopped = after
        band = band_nb if h == band.shape[1] else np.concatenate([band_nb, band[:, h:]], axis=1)
    seen = (
        seen_nb
        if h == state.seen.shape[2]
        else np.concatenate([seen_nb, state.seen[:, :, h:]], axis=2)
    )
    return setpoint, stopped, recent, seen, (quiet, band), probe


def _escape_direction(
    band: BoolArray, slopes: FloatArray | None, probe: FloatArray, near: FloatArray
) -> FloatArray:
    """(B, 3) unit direction of the next escape move, odometry frame; NaN rows: the chosen
    set-point's. Liveness only (the escape is safe in any direction): the neighbours that
    give way in the band (``band``, (B, H)) hold still, so the change of the smallest such
    range since the last escape is this agent's doing. If it grew, the last direction
    again; if it shrank, the opposite one; without a last escape (or no change), the
    direction in which the M/P slopes say those ranges grow (:func:`_away`), else the chosen
    set-point's."""
    last, was = probe[:, :3], probe[:, 3]
    with np.errstate(invalid="ignore"):  # NaN before the first escape
        sign = np.where(near > was, 1.0, np.where(near < was, -1.0, np.nan))
    again = sign[:, None] * last
    away = _away(band, slopes)
    return np.asarray(np.where(np.isfinite(again).all(axis=1, keepdims=True), again, away),
                      dtype=np.float64)  # fmt: skip


def _away(band: BoolArray, slopes: FloatArray | None) -> FloatArray:
    """(B, 3) unit direction, odometry frame, in which the ranges of the neighbours of
    ``band`` (B, H) grow (the sum of their unit range gradients); NaN rows where there is no
    such neighbour or no basis. Liveness only: the escape is safe in any direction."""
    if slopes is None:
        return np.full((band.shape[0], 3), np.nan)
    norm = np.linalg.norm(slopes, axis=1, keepdims=True)  # (B, 1, H)
    unit = slopes / np.where(norm > 0.0, norm, np.nan)
    total = np.sum(np.where(band[:, None, :], unit, 0.0), axis=2)  # NaN if any basis is NaN
    size = np.linalg.norm(total, axis=1, keepdims=True)
    ok = band.any(axis=1, keepdims=True) & (size > 0.0)
    return np.asarray(np.where(ok, total / np.where(ok, size, 1.0), np.nan), np.float64)


def gives_way_to(index: IntArray, h: int) -> BoolArray:
    """(B, H) the neighbours each agent gives way to: those of a lower flock index.

    ``index`` (B,) holds the flock indices. In the neighbour channel order of
    :class:`~ephemeral.decision.ChannelLayout` (channel c of agent i carries agent
    ``c + (c >= i)`` when every other agent has a channel) these are the channels c < i.

    Examples
    --------
    >>> gives_way_to(np.array([0, 1, 2]), 2).tolist()
    [[False, False], [True, False], [True, True]]
    """
    return np.asarray(np.arange(h)[None, :] < index[:, None], dtype=np.bool_)
