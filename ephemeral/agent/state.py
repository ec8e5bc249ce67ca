"""What an agent remembers between ticks, what it observes, and what it decides.

:class:`AgentState` (the M/P estimator's state plus the held exploration move, the sign
bookkeeping and the agent's range pre-filter), :class:`AgentObservation` (one tick's own
readings) and :class:`AgentDecision` (the set-point and why). Arrays are batched over B agents
(runs x agents flattened).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import ShapeError, as_float_array, check_finite, check_shape
from ephemeral.estimator import EstimatorState, init_state

__all__ = ["AgentDecision", "AgentObservation", "AgentState", "init_agent_state"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class AgentState:
    """State of B agents between ticks.

    Attributes
    ----------
    estimator : EstimatorState
        The M/P estimators (seed Sec. 2.1).
    held : ndarray, shape (B, 3)
        Exploration move being held, m, odometry frame; NaN rows hold nothing.
    sign_open : ndarray of bool, shape (B,)
        ``"cost-once"``: the open window has not yet been used to decide the held move's sign.
    index : ndarray of int, shape (B,)
        The agent's index in its flock (0 .. flock_size - 1), used by the cyclic schedule.
    flock_size : int
        Number of agents per flock (the batch may hold several flocks, run-major).
    filtered : ndarray, shape (B, K)
        Low-pass filtered ranges, m (``AgentPolicy.range_filter``); NaN before the first
        accepted reading, and throughout when no filter is in use.
    gradient : ndarray, shape (B, 3, K)
        ``"compare"`` sign rule: range change per metre along each odometry axis from the
        last basis the agent accepted (``M^-1 P``), m/m; NaN while it has none (none yet, or
        a row was since written that left no usable basis).
    shield_recent : ndarray of int, shape (B, memory - 1)
        Graded shield (:func:`ephemeral.agent.shield.shield_graded`): classes of the agent's
        last ``memory - 1`` set-points, oldest first, 0 for a zero set-point; zeros at the
        start (at rest). Shape (B, 0) without the graded rule.
    shield_seen : ndarray of int, shape (B, memory - 1, K)
        Graded shield with ``infer`` (:func:`ephemeral.agent.shield.shield_inferred`): the
        classes each neighbour channel's readings allowed in the last ``memory - 1`` ticks,
        oldest first; zeros at the start (at rest). Only the neighbour channels are used.
    shield_quiet : ndarray of int, shape (B,)
        Shield escape (:func:`ephemeral.agent.shield.shield_escape`): ticks in a row with a
        zero set-point (capped at the escape's wait); 0 at the start.
    shield_band : ndarray of int, shape (B, K)
        Shield escape: ticks in a row each neighbour channel gave way in the band; 0 at the
        start.
    shield_probe : ndarray, shape (B, 4)
        Shield escape: the unit direction of the agent's last escape move (odometry frame)
        and the smallest range to a neighbour giving way in the band at that move, m; NaN
        before the first escape.
    """

    estimator: EstimatorState
    held: FloatArray
    sign_open: BoolArray
    index: NDArray[np.intp]
    flock_size: int
    filtered: FloatArray
    gradient: FloatArray
    shield_recent: NDArray[np.intp]
    shield_seen: NDArray[np.intp]
    shield_quiet: NDArray[np.intp]
    shield_band: NDArray[np.intp]
    shield_probe: FloatArray

    @property
    def n_agents(self) -> int:
        """Batch size B."""
        return self.estimator.n_agents

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return self.estimator.n_channels


def init_agent_state(
    n_agents: int, n_channels: int, flock_size: int | None = None, shield_memory: int = 1
) -> AgentState:
    """Agents that know nothing yet: empty estimators, no held move.

    Parameters
    ----------
    n_agents : int
        Batch size B >= 1.
    n_channels : int
        Range channels K >= 1.
    flock_size : int, optional
        Agents per flock; B must be a multiple of it (runs on the leading axis, run-major).
        Default: one flock of B agents.
    shield_memory : int, optional
        The graded shield's memory in ticks (``ShieldParams.memory``), >= 1; default 1 (no
        record kept).

    Returns
    -------
    AgentState

    Raises
    ------
    ValueError
        For a non-positive size, a batch that is not a whole number of flocks or a shield
        memory below 1.

    Examples
    --------
    >>> s = init_agent_state(6, 3, flock_size=3)
    >>> s.index.tolist(), s.n_channels
    ([0, 1, 2, 0, 1, 2], 3)
    """
    est = init_state(n_agents, n_channels)
    b = est.n_agents
    n = b if flock_size is None else flock_size
    if isinstance(n, bool) or int(n) != n or n < 1 or b % int(n) != 0:
        raise ValueError(f"flock_size must be an integer >= 1 dividing n_agents {b}, got {n!r}")
    n = int(n)
    if isinstance(shield_memory, bool) or int(shield_memory) != shield_memory or shield_memory < 1:
        raise ValueError(f"shield_memory must be an integer >= 1 ticks, got {shield_memory!r}")
    return AgentState(
        estimator=est,
        held=np.full((b, 3), np.nan),
        sign_open=np.zeros(b, dtype=np.bool_),
        index=(np.arange(b) % n).astype(np.intp),
        flock_size=n,
        filtered=np.full((b, est.n_channels), np.nan),
        gradient=np.full((b, 3, est.n_channels), np.nan),
        shield_recent=np.zeros((b, int(shield_memory) - 1), dtype=np.intp),
        shield_seen=np.zeros((b, int(shield_memory) - 1, est.n_channels), dtype=np.intp),
        shield_quiet=np.zeros(b, dtype=np.intp),
        shield_band=np.zeros((b, est.n_channels), dtype=np.intp),
        shield_probe=np.full((b, 4), np.nan),
    )


@dataclass(frozen=True)
class AgentObservation:
    """One tick's readings of B agents, all in each agent's own odometry frame.

    Attributes
    ----------
    t : ndarray, shape (B,)
        Time of the readings, s.
    ranges : ndarray, shape (B, K)
        Measured ranges, m (neighbours, then targets, then obstacles); NaN = not measured.
    du : ndarray, shape (B, 3)
        Own displacement since the previous tick, m (odometry).
    z : ndarray, shape (B,), or None
        Altitude (depth for MARITIME), m; required by AERIAL-G and MARITIME.
    """

    t: FloatArray
    ranges: FloatArray
    du: FloatArray
    z: FloatArray | None = None

    @classmethod
    def build(
        cls, t: ArrayLike, ranges: ArrayLike, du: ArrayLike, z: ArrayLike | None = None
    ) -> AgentObservation:
        """Validate and convert; ``t`` may be a scalar shared by all agents.

        Raises
        ------
        ShapeError
            Arrays of inconsistent shapes.
        ValueError
            Non-finite times or displacements.

        Examples
        --------
        >>> AgentObservation.build(0.0, [[2.0, 3.0]], [[0.0, 0.0, 0.0]]).t.tolist()
        [0.0]
        """
        r = as_float_array("ranges", ranges)
        check_shape("ranges", r, (None, None))
        b = r.shape[0]
        t_arr = as_float_array("t", t)
        if t_arr.ndim == 0:
            t_arr = np.full(b, float(t_arr))
        check_shape("t", t_arr, (b,))
        check_finite("t", t_arr)
        d = as_float_array("du", du)
        check_shape("du", d, (b, 3))
        check_finite("du", d)
        z_arr = None
        if z is not None:
            z_arr = as_float_array("z", z)
            if z_arr.shape != (b,):
                raise ShapeError(f"z must have shape ({b},), found {z_arr.shape}")
        return cls(t=t_arr, ranges=r, du=d, z=z_arr)


@dataclass(frozen=True)
class AgentDecision:
    """What :func:`ephemeral.agent.agent_step` decided for each of B agents.

    Attributes
    ----------
    setpoint : ndarray, shape (B, 3)
        Displacement set-point, m, odometry frame (zero for agents outside their slice).
    explored : ndarray of bool, shape (B,)
        True where the set-point is an exploration move.
    index : ndarray of int, shape (B,)
        Index of the chosen candidate; -1 where exploring.
    ready : ndarray of bool, shape (B,)
        Whether the M/P basis is ready after this tick's observation.
    written : ndarray of bool, shape (B,)
        Whether this tick's observation wrote a row of M/P.
    cost : ndarray, shape (B,)
        Cost of the chosen candidate; NaN where exploring.
    active : ndarray of bool, shape (B,)
        Agents that act this tick (all, except under the cyclic schedule).
    stopped : ndarray of bool, shape (B,), or None
        Agents whose set-point the shield replaced by a stop (:mod:`ephemeral.agent.shield`);
        None when the policy has no shield.
    """

    setpoint: FloatArray
    explored: BoolArray
    index: NDArray[np.intp]
    ready: BoolArray
    written: BoolArray
    cost: FloatArray
    active: BoolArray
    stopped: BoolArray | None = None
