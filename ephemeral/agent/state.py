"""What an agent remembers between ticks, what it observes, and what it decides.

:class:`AgentState` (the M/P estimator's state plus the held exploration move, the sign
bookkeeping, the agent's range pre-filter and the shield's records),
:class:`AgentObservation` (one tick's own readings) and :class:`AgentDecision` (the set-point
and why). Arrays are batched over B agents (runs x agents flattened).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import ShapeError, as_float_array, check_finite, check_shape
from ephemeral.estimator import EstimatorState, init_state
from ephemeral.shield.state import ShieldState, init_shield_state

if TYPE_CHECKING:
    from ephemeral.agent.policy import AgentPolicy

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
    shield : ShieldState
        The shield's records (:class:`ephemeral.shield.ShieldState`: the graded rule's recent
        classes, the inferred rule's neighbour classes, the escape's counters and probe),
        sized by the policy's shield (:func:`init_agent_state` with ``policy``).
    """

    estimator: EstimatorState
    held: FloatArray
    sign_open: BoolArray
    index: NDArray[np.intp]
    flock_size: int
    filtered: FloatArray
    gradient: FloatArray
    shield: ShieldState

    @property
    def n_agents(self) -> int:
        """Batch size B."""
        return self.estimator.n_agents

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return self.estimator.n_channels

    def _former(self, name: str) -> NDArray[Any]:
        warnings.warn(
            f"AgentState.shield_{name} moved to AgentState.shield.{name}; read it from there",
            DeprecationWarning,
            stacklevel=3,
        )
        value: NDArray[Any] = getattr(self.shield, name)
        return value

    @property
    def shield_recent(self) -> NDArray[np.intp]:
        """Deprecated: :attr:`shield` ``.recent`` (with a :class:`DeprecationWarning`)."""
        return self._former("recent")

    @property
    def shield_seen(self) -> NDArray[np.intp]:
        """Deprecated: :attr:`shield` ``.seen`` (with a :class:`DeprecationWarning`)."""
        return self._former("seen")

    @property
    def shield_quiet(self) -> NDArray[np.intp]:
        """Deprecated: :attr:`shield` ``.quiet`` (with a :class:`DeprecationWarning`)."""
        return self._former("quiet")

    @property
    def shield_band(self) -> NDArray[np.intp]:
        """Deprecated: :attr:`shield` ``.band`` (with a :class:`DeprecationWarning`)."""
        return self._former("band")

    @property
    def shield_probe(self) -> FloatArray:
        """Deprecated: :attr:`shield` ``.probe`` (with a :class:`DeprecationWarning`)."""
        return self._former("probe")


def init_agent_state(
    n_agents: int,
    n_channels: int,
    flock_size: int | None = None,
    shield_memory: int | None = None,
    *,
    policy: AgentPolicy | None = None,
    linked: bool = False,
) -> AgentState:
    """Agents that know nothing yet: empty estimators, no held move, the shield at rest.

    Parameters
    ----------
    n_agents : int
        Batch size B >= 1.
    n_channels : int
        Range channels K >= 1 (with ``policy``: its layout's).
    flock_size : int, optional
        Agents per flock; B must be a multiple of it (runs on the leading axis, run-major).
        Default: one flock of B agents.
    shield_memory : int, optional
        Deprecated (use ``policy``): the shield's memory in ticks, >= 1.
    policy : AgentPolicy, optional
        The policy the agents will fly: its shield sizes the shield's records
        (:func:`ephemeral.shield.init_shield_state`). None: records for no shield (memory 1).
    linked : bool, optional
        The observations will carry the drone on each neighbour channel
        (:attr:`AgentObservation.links`), so a shield that gives way needs no channel per
        other agent (default False).

    Returns
    -------
    AgentState

    Raises
    ------
    ValueError
        For a non-positive size, a batch that is not a whole number of flocks, a shield
        memory below 1, ``n_channels`` other than the policy's layout's, a ``shield_memory``
        other than the policy's shield's, or (without ``linked``) a policy whose shield gives
        way with fewer neighbour channels than ``flock_size - 1``.

    Warns
    -----
    DeprecationWarning
        When ``shield_memory`` is given.

    Examples
    --------
    >>> s = init_agent_state(6, 3, flock_size=3)
    >>> s.index.tolist(), s.n_channels
    ([0, 1, 2, 0, 1, 2], 3)
    >>> from ephemeral import presets
    >>> policy = presets.closed_loop().policy(n_neighbours=2)
    >>> init_agent_state(3, 3, policy=policy).shield.memory == policy.shield.memory
    True
    """
    est = init_state(n_agents, n_channels)
    b = est.n_agents
    n = b if flock_size is None else flock_size
    if isinstance(n, bool) or int(n) != n or n < 1 or b % int(n) != 0:
        raise ValueError(f"flock_size must be an integer >= 1 dividing n_agents {b}, got {n!r}")
    n = int(n)
    memory = _shield_memory(policy, shield_memory, est.n_channels, None if linked else n)
    return AgentState(
        estimator=est,
        held=np.full((b, 3), np.nan),
        sign_open=np.zeros(b, dtype=np.bool_),
        index=(np.arange(b) % n).astype(np.intp),
        flock_size=n,
        filtered=np.full((b, est.n_channels), np.nan),
        gradient=np.full((b, 3, est.n_channels), np.nan),
        shield=init_shield_state(b, est.n_channels, None if policy is None else policy.shield,
                                 memory=memory),
    )


def _shield_memory(
    policy: AgentPolicy | None, shield_memory: int | None, k: int, flock_size: int | None
) -> int:
    """The shield memory for :func:`init_agent_state`: the policy's, or the former keyword's
    (``flock_size`` None: the agents know the drone on each channel, any layout gives way)."""
    shield = None if policy is None else policy.shield
    if policy is not None:
        if policy.layout.n_channels != k:
            raise ValueError(
                f"n_channels must be the policy's layout's {policy.layout.n_channels}, got {k}"
            )
        n_nb = policy.layout.n_neighbours
        if (shield is not None and shield.give_way and flock_size is not None
                and n_nb != flock_size - 1):  # fmt: skip
            raise ValueError(
                f"the shield's give_way needs a channel for each of the {flock_size - 1} other "
                f"agents (it tells them apart by flock index), found {n_nb}"
            )
    if shield_memory is None:
        return 1 if shield is None else shield.memory
    warnings.warn(
        "init_agent_state's shield_memory is deprecated: pass policy=policy, whose shield "
        "sizes the records",
        DeprecationWarning,
        stacklevel=3,
    )
    if isinstance(shield_memory, bool) or int(shield_memory) != shield_memory or shield_memory < 1:
        raise ValueError(f"shield_memory must be an integer >= 1 ticks, got {shield_memory!r}")
    if shield is not None and int(shield_memory) != shield.memory:
        raise ValueError(
            f"shield_memory {shield_memory} is not the policy's shield memory {shield.memory}"
        )
    return int(shield_memory)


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
    links : ndarray of int, shape (B, H), or None
        The drone (flock index) each neighbour channel carries, -1 for none (ranging frames
        carry the sender's id): the shield's give-way and records go by it on local channels
        (:mod:`ephemeral.shield.links`). None: the seed's layout, channel c of agent i
        carrying drone ``c + (c >= i)``. Checked by the shield.
    """

    t: FloatArray
    ranges: FloatArray
    du: FloatArray
    z: FloatArray | None = None
    links: NDArray[np.intp] | None = None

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
        Agents whose set-point the shield replaced by a stop (:mod:`ephemeral.shield`);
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
