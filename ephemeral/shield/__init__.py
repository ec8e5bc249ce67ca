"""A range-only safety shield: stop when a neighbour may be within reach (an extension).

The shield runs after the choice of :func:`ephemeral.agent.agent_step` and needs nothing but
the agent's own neighbour ranges (no bearings, no basis): it works during blind exploration
and under dropouts. Per agent and tick:

* the set-point is shortened to at most ``max_step`` (m) when a cap is set;
* the agent is *free* when every neighbour range is present and
  ``r_measured - range_error >= dist_thr + 2 stop_length``; a free agent keeps its
  set-point, any other one commands the zero displacement (stop, hold where it is).

``stop_length = speed_limit (tick + delay) + braking_distance`` bounds the path a drone can
still fly from the tick at which it decides to the moment it is at rest, if every later
set-point is zero: at most one tick plus the reaction delay at the speed limit, then the
braking distance.

Why it is safe (both agents of every pair run this rule; assumptions A1-A4)::

    A1  every reading r~_ij of a present range satisfies |r~_ij - r_ij| <= range_error;
    A2  a drone's path length from a tick on, while every later set-point is zero,
        is at most stop_length (the LLC's speed limit, reaction delay and braking);
    A3  at the switch-on every drone is at rest (hover) and every pair is >= dist_thr apart;
    A4  the readings of tick k are the distances at the tick's time t_k.

Take a pair (i, j) and a time t. If neither went (was free) at any tick up to t, both have
been stopped since the switch-on and are at rest (A2, A3 with a zero stop length at rest):
the separation is the initial one. Otherwise let k be the last tick up to t at which either
went, say i. Then ``r_ij(t_k) >= r~_ij - range_error >= dist_thr + 2 stop_length`` (A1, A4);
since t_k neither goes again before t, so each has flown at most ``stop_length`` since t_k
(A2; j's last go was at or before t_k, so its remaining path from t_k is shorter still), and
by the triangle inequality ``r_ij(t) >= r_ij(t_k) - 2 stop_length >= dist_thr``. The argument
is pairwise, so it holds for any number K of neighbours and whatever the neighbours do within
the rule. :func:`analysis.formal.shield_proofs.shield_separation` checks it with z3;
``papers/formal_notes.md`` lists where A1 and A2 hold in the simulation.

The price: an agent with a neighbour closer than ``free_range`` stops until that neighbour
leaves; two stopped agents stay where they are. The shield trades motion for a guarantee.

**Graded rule** (``ShieldParams.caps``; :func:`shield_graded`). Classes c = 1..n with caps
``s_1 < ... < s_n`` (m) and stop lengths ``L_1 < ... < L_n`` (m). A set-point of length
``|q|`` has the lowest class c with ``|q| <= s_c`` (class 0: the zero set-point). An agent's
own class at tick k is the highest class of its set-points of ticks ``k - m + 1 .. k``
(``m = memory``, the new one included). It goes with the largest new cap it can afford: own
class c' such that every neighbour reading satisfies ``r~ - range_error >= dist_thr + L_c' +
L_n`` (``ShieldParams.free_ranges``), the chosen move shortened to that class's cap; if no
class is affordable (the recent record alone may be too high) it commands zero. Assumption
A2g replaces A2::

    A2g a drone's path from a tick on, while every later set-point is zero, is at most L_c
        when all its set-points of the last m ticks (that tick's included) had length
        <= s_c, and at most L_n whatever its history.

Why it is safe: let k be the last tick up to t at which i or j went, say i with own class c.
Then ``r_ij(t_k) >= dist_thr + L_c + L_n``; from t_k, i flies at most ``L_c`` (A2g) and j at
most ``L_n`` (j last went at or before t_k), so ``r_ij(t) >= dist_thr``. With one class and
memory 1 the rule is the binary one with ``stop_length = L_1``.
:func:`analysis.formal.shield_proofs.graded_separation` checks it with z3.

The package, by role:

* :mod:`ephemeral.shield.params`: :class:`ShieldParams`, the bounds and their tables;
* :mod:`ephemeral.shield.binary`, :mod:`~ephemeral.shield.graded`,
  :mod:`~ephemeral.shield.inferred`, :mod:`~ephemeral.shield.escape`: the set-point filters
  (:func:`shield_free`, :func:`shield_setpoint`, :func:`shield_graded`,
  :func:`neighbour_classes`, :func:`shield_inferred`, :func:`shield_escape`), each validating
  its inputs;
* :mod:`ephemeral.shield.state`: :class:`ShieldState`, the records an agent keeps between
  ticks (:attr:`ephemeral.agent.AgentState.shield`);
* :mod:`ephemeral.shield.tick`: :func:`shield_tick`, the shield as the agent's tick applies
  it;
* :mod:`ephemeral.shield.links`: the shield on local channels (give-way and records by the
  drone on each channel, unheard drones charged at the largest heard reading; assumption A6,
  every unheard drone at least as far as every heard one);
* internal: :mod:`ephemeral.shield._fastpath` (pre-checked paths) and
  :mod:`ephemeral.shield._kernel` (the optional numba pass, the same bits as the array form).
"""

from ephemeral.shield.binary import shield_free, shield_setpoint
from ephemeral.shield.escape import shield_escape
from ephemeral.shield.graded import shield_graded
from ephemeral.shield.inferred import neighbour_classes, shield_inferred
from ephemeral.shield.params import ShieldParams
from ephemeral.shield.state import ShieldState, forget_shield_channels, init_shield_state
from ephemeral.shield.tick import check_shield_state, gives_way_to, shield_tick

__all__ = [
    "ShieldParams",
    "ShieldState",
    "check_shield_state",
    "forget_shield_channels",
    "gives_way_to",
    "init_shield_state",
    "neighbour_classes",
    "shield_escape",
    "shield_free",
    "shield_graded",
    "shield_inferred",
    "shield_setpoint",
    "shield_tick",
]
