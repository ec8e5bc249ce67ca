"""What an agent does, as one frozen record: :class:`AgentPolicy`.

A policy holds every rule of the decision that :func:`ephemeral.agent.agent_step` applies:
the estimator's parameters (seed Sec. 2), the cost model (Secs. 3-4), the channel layout, the
candidate set (Eq. 26), the neighbourhood rule (Eq. 14), the exploration sign and hold rules,
the optional veto, the schedule and the compute backend. Its defaults are the closed-loop
default, the decision rules the toolkit flies unless told otherwise (without the shield, whose
bounds are the vehicle's and the loop's: :data:`ephemeral.presets.CLOSED_LOOP_SHIELD`).
:mod:`ephemeral.presets` builds the policies the toolkit ships (the seed read literally, the
authors' set, the closed-loop default).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Final, Literal

import numpy as np
from numpy.typing import NDArray

from ephemeral.agent.sign import ExploreSign
from ephemeral.choices import BACKENDS, Backend, check_choice, choices
from ephemeral.decision.candidates import ChannelLayout, candidate_set
from ephemeral.decision.costs import CostModel, CostWeights
from ephemeral.decision.neighbourhood import NEIGHBOURHOODS, Neighbourhood
from ephemeral.estimator import EstimatorParams
from ephemeral.shield.params import ShieldParams

__all__ = [
    "BACKENDS",
    "CLOSED_LOOP_ESTIMATOR",
    "CLOSED_LOOP_WEIGHTS",
    "HOLD_RULES",
    "NEIGHBOURHOODS",
    "SCHEDULES",
    "AgentPolicy",
    "Hold",
    "Schedule",
]

#: Exploration hold rule (``AgentPolicy.hold``).
Hold = Literal["window", "none"]
#: Who acts at a tick (``AgentPolicy.schedule``).
Schedule = Literal["simultaneous", "cyclic"]
HOLD_RULES: Final = choices(Hold)
SCHEDULES: Final = choices(Schedule)

#: The closed-loop default's estimator (``AgentPolicy().estimator``). Relative to the seed's
#: :class:`~ephemeral.estimator.EstimatorParams`: ``t_thr = 4.0`` s instead of 0.5 s (an
#: exploration leg starts from hover, and with the LLC's position gain of 2 1/s the drone
#: needs about 0.7 s to travel 0.4 m; with 0.5 s every window times out before ``|u|``
#: exceeds ``s_thr`` and the agents explore forever; the longer window also lets an agent
#: that moves slowly, 0.1 m/s, still write rows); ``w_expl = 0.4`` m instead of 0.35 m (the
#: move must be longer than ``s_thr``, 0.35 m, for the strict test ``|u| > s_thr`` of Sec. 2.1
#: step 3 to fire); the ``"fresh"`` row rule (a new row replaces the oldest row that leaves a
#: usable basis: under the seed's most-similar rule a row the moves never lean towards is kept
#: for good, and one bad range difference in it steers the agent away); least-squares slopes
#: (the authors', half the variance of a difference); rows re-explored after 30 s (without it
#: a flock that has barely moved for 30 s can creep off the target on stale rows).
#: ``papers/tuning.md`` measures each part.
CLOSED_LOOP_ESTIMATOR: Final = EstimatorParams(
    t_thr=4.0, w_expl=0.4, replacement="fresh", slope="lsq", max_age=30.0
)
#: The closed-loop default's cost weights (``AgentPolicy().cost.weights``): the authors'
#: (:class:`~ephemeral.decision.costs.CostWeights`) but ``w_tar = 12000`` per m (authors:
#: 6000; a stronger pull to the target keeps the outer agents of a noisy 15-drone flock inside
#: radius_thr) and ``w_elev = 3000`` per m^2 (authors: 800; keeps the AERIAL-G and MARITIME
#: flocks compact under that pull; the elevation term acts only in those cases).
CLOSED_LOOP_WEIGHTS: Final = CostWeights(w_tar=12000.0, w_elev=3000.0)


@dataclass(frozen=True)
class AgentPolicy:
    """Every rule an agent's decision follows (seed Secs. 2-4), validated on construction.

    The defaults are the closed-loop default (:func:`ephemeral.presets.closed_loop`, which
    adds the shield): :data:`CLOSED_LOOP_ESTIMATOR`, :data:`CLOSED_LOOP_WEIGHTS` and the
    ``"cost-once"`` sign rule; the other defaults are the seed's.

    ``AgentPolicy()`` differs from the policy the closed-loop flock flies
    (``presets.closed_loop().policy(n_neighbours)``, the ``aerial-a`` scenario) in two
    fields only, by design: ``layout`` (a placeholder with one neighbour channel; a flock of
    n has n - 1) and ``shield`` (None: the closed-loop shield's bounds are those of the
    simulated vehicle at the 17 Hz tick with exact ranges, and its give-way rule needs a
    channel for every other drone, which agents among static beacons do not have; see the
    field below). A test compares the two field by field.

    Attributes
    ----------
    estimator : EstimatorParams
        The M/P estimator's parameters (window threshold ``s_thr`` in m, timeout ``t_thr`` in
        s, exploration step ``w_expl`` in m, row replacement and slope rules, row age in s).
        Default :data:`CLOSED_LOOP_ESTIMATOR`.
    cost : CostModel
        Case study (AERIAL-A, AERIAL-G, MARITIME) and cost weights (Eqs. 15-21). Default
        AERIAL-A with :data:`CLOSED_LOOP_WEIGHTS`.
    layout : ChannelLayout
        Order of the range channels: neighbours, then targets, then obstacles.
    eps_q : float
        Candidate spacing epsilon_Q, m, > 0 (Eq. 26).
    n_q : int
        Candidate rings N_Q >= 1; the candidate set has 26 N_Q + 1 moves (Eq. 26).
    explore_sign : {"random", "cost", "cost-once", "compare"}
        ``"random"``: the exploration move as the estimator draws it (the seed, Sec. 2.2).
        ``"cost"``: turned away from the nearest neighbour whenever the known rows or the open
        window say it approaches (:func:`ephemeral.agent.explore_away`), re-decided each tick.
        ``"cost-once"``: the same, decided when the move starts and once more when the open
        window first reaches ``s_thr / 4`` (needs ``hold = "window"``).
        ``"compare"`` (the authors' code): once the agent has accepted a basis, both signs of
        the move are scored on separation plus target cost of a ``sign_step`` step predicted
        with that basis, at every tick (:func:`ephemeral.agent.compare_signs`). Default
        ``"cost-once"`` (``papers/mitigations_notes.md``: with every agent moving, the window's
        range change under ``"cost"`` is mostly the neighbours' motion, and the move flips
        back and forth).
    sign_step : float
        Trial step of the ``"compare"`` rule, m, > 0 (authors: twice their candidate spacing,
        0.14 m).
    range_filter : float or None
        Coefficient ``a`` in (0, 1] of a first-order low-pass on each range channel, one step
        per reading: ``f <- (1 - a) f + a r`` (the authors' code: 0.05). The filtered ranges
        feed the cost, the neighbourhood and the sign rules; the estimator's rows use the raw
        readings. None (default): no filter, raw ranges everywhere.
    range_floor : float
        With ``range_filter``: readings at or below this are rejected (the filter keeps its
        value), m, >= 0 (authors: 0.25).
    hold : {"window", "none"}
        ``"window"``: an exploration move is held until the estimator writes a row or its
        window restarts (the seed applies ``q_expl`` "as control action"; a loop that ticks
        faster than a move takes must hold it). ``"none"``: a new move every tick.
    neighbourhood : {"global", "metric", "topological"}
        H_i: every measured neighbour, those measured closer than ``r_h`` (Eq. 14), or the
        ``k`` nearest by measured range.
    r_h : float
        Metric neighbourhood radius, m, > 0.
    k : int
        Topological neighbourhood size, >= 1 (capped at the number of neighbours).
    veto_distance : float or None
        Candidates predicted to come closer than this to a neighbour are excluded, m, > 0
        (an extension, not in the seed). None: no veto.
    shield : ShieldParams or None
        The range-only safety shield (:mod:`ephemeral.shield`, an extension, not in the
        seed), applied to the raw neighbour ranges after the choice and the schedule. None
        (default): no shield. The closed-loop flock flies
        :data:`ephemeral.presets.CLOSED_LOOP_SHIELD` (``presets.closed_loop().policy(n)``);
        it is not the default because its bounds (separation, tick, range error) are the
        vehicle's and the loop's, not the decision's, and its give-way rule needs a channel
        per drone (not so among static beacons). ``init_agent_state(..., policy=policy)``
        sizes the shield's state from it.
    schedule : {"simultaneous", "cyclic"}
        ``"simultaneous"``: every agent acts every tick (the seed). ``"cyclic"``: one agent of
        the flock at a time, for ``slice_time`` each, forgets its rows at the start of its
        slice and acts; the others hold still (the authors' time-sliced mode).
    slice_time : float
        Length of one agent's slice in the cyclic schedule, s, > 0.
    backend : {"auto", "numba", "numpy"}
        Kernel used by the selection; results are bit-identical.

    Examples
    --------
    >>> policy = AgentPolicy(layout=ChannelLayout(4), n_q=2)
    >>> policy.candidates.shape
    (53, 3)
    """

    estimator: EstimatorParams = CLOSED_LOOP_ESTIMATOR
    cost: CostModel = field(default_factory=lambda: CostModel(weights=CLOSED_LOOP_WEIGHTS))
    layout: ChannelLayout = field(default_factory=lambda: ChannelLayout(1))
    eps_q: float = 0.07
    n_q: int = 6
    explore_sign: ExploreSign = "cost-once"
    sign_step: float = 0.14
    range_filter: float | None = None
    range_floor: float = 0.0
    hold: Hold = "window"
    neighbourhood: Neighbourhood = "global"
    r_h: float = 3.0
    k: int = 6
    veto_distance: float | None = None
    shield: ShieldParams | None = None
    schedule: Schedule = "simultaneous"
    slice_time: float = 3.0
    backend: Backend = "auto"

    def __post_init__(self) -> None:
        if not isinstance(self.estimator, EstimatorParams):
            raise TypeError(
                f"estimator must be an EstimatorParams, got {type(self.estimator).__name__}"
            )
        if not isinstance(self.cost, CostModel):
            raise TypeError(f"cost must be a CostModel, got {type(self.cost).__name__}")
        if not isinstance(self.layout, ChannelLayout):
            raise TypeError(f"layout must be a ChannelLayout, got {type(self.layout).__name__}")
        if not (np.isfinite(self.eps_q) and self.eps_q > 0):
            raise ValueError(f"eps_q must be a finite number > 0 m, got {self.eps_q!r}")
        if isinstance(self.n_q, bool) or int(self.n_q) != self.n_q or self.n_q < 1:
            raise ValueError(f"n_q must be an integer >= 1, got {self.n_q!r}")
        check_choice("explore_sign", self.explore_sign, ExploreSign)
        check_choice("hold", self.hold, Hold)
        check_choice("neighbourhood", self.neighbourhood, Neighbourhood)
        check_choice("schedule", self.schedule, Schedule)
        check_choice("backend", self.backend, Backend)
        if self.explore_sign == "cost-once" and self.hold != "window":
            raise ValueError('explore_sign "cost-once" needs hold "window" (a move to decide once)')
        if not (np.isfinite(self.sign_step) and self.sign_step > 0):
            raise ValueError(f"sign_step must be a finite number > 0 m, got {self.sign_step!r}")
        if self.range_filter is not None and not (0.0 < self.range_filter <= 1.0):
            raise ValueError(f"range_filter must be None or in (0, 1], got {self.range_filter!r}")
        if not (np.isfinite(self.range_floor) and self.range_floor >= 0):
            raise ValueError(
                f"range_floor must be a finite number >= 0 m, got {self.range_floor!r}"
            )
        if not (np.isfinite(self.r_h) and self.r_h > 0):
            raise ValueError(f"r_h must be a finite number > 0 m, got {self.r_h!r}")
        if isinstance(self.k, bool) or int(self.k) != self.k or self.k < 1:
            raise ValueError(f"k must be an integer >= 1, got {self.k!r}")
        if self.veto_distance is not None and not (
            np.isfinite(self.veto_distance) and self.veto_distance > 0
        ):
            raise ValueError(f"veto_distance must be None or > 0 m, got {self.veto_distance!r}")
        if self.shield is not None and not isinstance(self.shield, ShieldParams):
            raise TypeError(
                f"shield must be None or a ShieldParams, got {type(self.shield).__name__}"
            )
        if not (np.isfinite(self.slice_time) and self.slice_time > 0):
            raise ValueError(f"slice_time must be a finite number > 0 s, got {self.slice_time!r}")

    @cached_property
    def candidates(self) -> NDArray[np.float64]:
        """(26 N_Q + 1, 3) candidate displacements, m, odometry frame (Eq. 26); read-only."""
        q = candidate_set(self.eps_q, self.n_q)
        q.flags.writeable = False
        return q

    @property
    def min_window(self) -> float:
        """Open-window length from which the sign rules use it, m (``s_thr / 4``)."""
        return self.estimator.s_thr / 4.0

