"""The parameter sets the toolkit ships, declared once: the seed read literally, the authors'
set (as an earlier reading had it, and as their code does it), and the closed-loop default.

Each preset is a :class:`Preset`: the agent's decision rules (an :class:`AgentPolicy`, whose
defaults are the closed-loop preset's rules), plus how the flyer hands the set-point to its
low-level controller and the clock the authors' code counts in. Everything else
that uses one of these sets (the simulation's defaults, the scenario files, the mitigation
study) refers to it here instead of repeating its numbers. Where a value departs from the seed,
``papers/README.md`` lists it with the measurement that chose it.

Examples
--------
The shipped method on a static scene (one agent, two static neighbours and a target, exact
ranges; a drone that covers a quarter of its set-point per tick):

>>> import numpy as np
>>> from ephemeral import AgentObservation, agent_step, init_agent_state, presets
>>> others = np.array([[1.5, 0.0, 0.0], [0.0, 1.5, 0.0], [3.0, 3.0, 4.0]])  # m; last: target
>>> policy = presets.closed_loop().policy(n_neighbours=2, shield=False)  # beacons: no flock
>>> state, p, du = init_agent_state(1, 3, policy=policy), np.zeros(3), np.zeros((1, 3))
>>> rng = np.random.default_rng(0)
>>> for tick in range(600):                                   # 17 Hz ticks
...     ranges = np.linalg.norm(others - p, axis=1)[None]     # (1, 3), m
...     obs = AgentObservation.build(tick / 17, ranges, du)
...     dec, state = agent_step(state, obs, policy, rng)
...     du = 0.25 * dec.setpoint                               # (1, 3), m
...     p = p + du[0]
>>> bool(dec.ready[0]), float(np.linalg.norm(others[2] - p)) < 1.0
(True, True)
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Final, Literal

from ephemeral.agent.policy import AgentPolicy
from ephemeral.choices import check_choice, choices
from ephemeral.decision.candidates import ChannelLayout
from ephemeral.decision.costs import Case, CostModel, CostWeights
from ephemeral.estimator import EstimatorParams
from ephemeral.shield.params import ShieldParams

__all__ = [
    "ACTIONS",
    "AUTHORS_AGE_CALLBACKS",
    "AUTHORS_CALLBACK_HZ",
    "AUTHORS_WINDOW_CALLBACKS",
    "CLOSED_LOOP_SHIELD",
    "PRESETS",
    "VEHICLE_SHIELDS",
    "Action",
    "Actuation",
    "Preset",
    "authors",
    "authors_code",
    "closed_loop",
    "get",
    "seed_literal",
]

#: How the flyer applies the set-point ``q``: a position set-point ``p + q`` (the seed) or a
#: velocity set-point ``velocity_gain q`` (the authors' code).
Action = Literal["position", "velocity"]
ACTIONS: Final = choices(Action)

#: Window timeout of the authors' code, odometry callbacks (``HISTORY_CNT_MAX``).
AUTHORS_WINDOW_CALLBACKS: Final = 512
#: Row lifetime of the authors' code, odometry callbacks (five windows).
AUTHORS_AGE_CALLBACKS: Final = 2560
#: Callback rate assumed by :func:`authors_code` unless told otherwise, Hz: an assumption (the
#: authors' code never states its rate), chosen in ``papers/authors_notes.md``.
AUTHORS_CALLBACK_HZ: Final = 250.0


@dataclass(frozen=True)
class Actuation:
    """How the flyer hands the agent's set-point ``q`` to its low-level controller; not part
    of the agent's decision. Declared once: :class:`Preset` and the scenario's ``[search]``
    section (keys ``action`` and ``velocity_gain``) hold this record.

    Attributes
    ----------
    action : {"position", "velocity"}
        ``"position"``: ``q`` is a position set-point relative to the current odometry
        position, ``p + q`` (the seed). ``"velocity"``: ``velocity_gain q`` is a velocity
        set-point (the authors' code).
    velocity_gain : float
        Velocity set-point per metre of set-point, 1/s, > 0 (authors: 1.5); read only by the
        ``"velocity"`` action.

    Raises
    ------
    ValueError
        For an unknown action or a gain that is not > 0.
    """

    action: Action = "position"
    velocity_gain: float = 1.5

    def __post_init__(self) -> None:
        check_choice("action", self.action, Action)
        if not self.velocity_gain > 0:
            raise ValueError(f"velocity_gain must be > 0 1/s, got {self.velocity_gain!r}")


@dataclass(frozen=True)
class Preset:
    """One shipped parameter set.

    Attributes
    ----------
    name : str
        Its name (``"seed-literal"``, ``"authors"``, ``"authors-code"``, ``"closed-loop"``).
    rules : AgentPolicy
        The agent's decision rules: the estimator's parameters, the cost weights, the sign,
        hold and range-filter rules and the shield (its range error bound for exact ranges;
        set ``range_error`` for noisy ones), with :class:`AgentPolicy`'s defaults for the
        rest. Its case and channel layout are placeholders that :meth:`policy` sets.
    actuation : Actuation
        How the flyer applies the set-point ``q`` (a position or a velocity set-point); not
        part of the agent's decision. :attr:`action` and :attr:`velocity_gain` read it.
    callback_hz : float or None
        The odometry callback rate the preset's ``t_thr`` and ``max_age`` were derived from,
        Hz (:func:`authors_code`); it also steps the pink range noise. None: not in use.
    """

    name: str
    rules: AgentPolicy = field(default_factory=AgentPolicy)
    actuation: Actuation = field(default_factory=Actuation)
    callback_hz: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.rules, AgentPolicy):
            raise TypeError(f"rules must be an AgentPolicy, got {type(self.rules).__name__}")
        if not isinstance(self.actuation, Actuation):
            raise TypeError(
                f"actuation must be an Actuation, got {type(self.actuation).__name__}"
            )
        if self.callback_hz is not None and not self.callback_hz > 0:
            raise ValueError(f"callback_hz must be None or > 0 Hz, got {self.callback_hz!r}")

    @property
    def action(self) -> Action:
        """The set-point action of :attr:`actuation`."""
        return self.actuation.action

    @property
    def velocity_gain(self) -> float:
        """The velocity gain of :attr:`actuation`, 1/s."""
        return self.actuation.velocity_gain

    @property
    def estimator(self) -> EstimatorParams:
        """The estimator's parameters of :attr:`rules`."""
        return self.rules.estimator

    @property
    def shield(self) -> ShieldParams | None:
        """The shield of :attr:`rules` (None: no shield)."""
        return self.rules.shield

    def policy(
        self, n_neighbours: int, case: Case = "AERIAL-A", n_targets: int = 1, shield: bool = True
    ) -> AgentPolicy:
        """This preset as an agent policy for ``n_neighbours`` neighbour channels.

        :attr:`rules` with the case study ``case`` and this channel layout; change the
        other rules with ``dataclasses.replace``.
        With ``shield`` (default) the preset's shield, if it has one. The shield is a rule
        of the flock: it is safe only when every drone runs it, and its give-way rule needs
        a channel for each of the other drones. Agents among static beacons, or with fewer
        channels than drones, take ``shield=False``.
        """
        return replace(
            self.rules,
            cost=replace(self.rules.cost, case=case),
            layout=ChannelLayout(n_neighbours=n_neighbours, n_targets=n_targets),
            shield=self.rules.shield if shield else None,
        )


#: The closed-loop preset's shield: the inferred-class rule with give-way and escape
#: (``papers/formal_notes.md`` Section 5.2), for the simulated Crazyflie 2.1 at the 17 Hz tick
#: and exact ranges. Caps 0.05 / 0.12 / 0.2 / 0.3 / 0.42 m (the last is the longest candidate
#: move), stop lengths 0.12 / 0.17 / 0.23 / 0.30 / 0.38 m, ``L_0`` 0.09 m, a memory of 10 ticks
#: with the integrator reset on a stop; escapes after 40 still ticks with R = 0.028 m and
#: g = 0.887: the linear model's bounds rounded up
#: (:func:`dynamics.control_design.graded_stop_lengths`,
#: :func:`dynamics.control_design.escape_bounds`; checked on the nonlinear model and in
#: flight). ``dist_thr`` is 0.28 m (seed Eq. 23 with the simulation's radii).
CLOSED_LOOP_SHIELD: Final = ShieldParams(
    dist_thr=0.28,
    range_error=0.0,
    caps=(0.05, 0.12, 0.2, 0.3, 0.42),
    stop_lengths=(0.12, 0.17, 0.23, 0.3, 0.38),
    memory=10,
    reset_on_stop=True,
    infer=True,
    rest_length=0.09,
    give_way=True,
    escape_wait=40,
    escape_rest=0.028,
    escape_gain=0.887,
)


#: The closed-loop shield's rules with the bounds derived for each named vehicle set
#: (:data:`dynamics.params.VEHICLE_PRESETS`, by its name), at the default LLC and the 17 Hz
#: tick: the same caps, memory, reset, give-way and escape wait as
#: :data:`CLOSED_LOOP_SHIELD` (``"cf21"``, the default vehicle), with the stop lengths,
#: ``L_0`` and the escape's R and g from the same linear bounds for that vehicle, rounded up
#: as there (0.01 m; 0.001 for R and g). ``"p250"``: 0.0859 / 0.1196 / 0.1668 / 0.2207 /
#: 0.2880 / 0.3689 m, R = 0.0285 m, g = 0.8783; ``"l250"``: 0.0851 / 0.1190 / 0.1665 /
#: 0.2207 / 0.2885 / 0.3699 m, R = 0.0285 m, g = 0.8806. Both fitted sets need a longer R than
#: the default's 0.028 m: the default's escape bound does not hold for them. A config that
#: selects a vehicle set gets its entry (:func:`analysis.engine.config.apply_overrides`).
VEHICLE_SHIELDS: Final = MappingProxyType({
    "cf21": CLOSED_LOOP_SHIELD,
    "p250": replace(CLOSED_LOOP_SHIELD, stop_lengths=(0.12, 0.17, 0.23, 0.29, 0.37),
                    rest_length=0.09, escape_rest=0.029, escape_gain=0.879),
    "l250": replace(CLOSED_LOOP_SHIELD, stop_lengths=(0.12, 0.17, 0.23, 0.29, 0.37),
                    rest_length=0.09, escape_rest=0.029, escape_gain=0.881),
})  # fmt: skip


def _authors_cost() -> CostModel:
    """The authors' cost weights (the defaults of :class:`CostWeights`) with Eq. 17 flat below
    its floor, as the seed prints it."""
    return CostModel(weights=CostWeights(separation_floor="flat", w_tar=6000.0, w_elev=800.0))


def seed_literal() -> Preset:
    """The seed read literally (Secs. 2-4).

    The most-similar row replacement (Sec. 2.1 step 4), P rows as the differences of Eqs. 4-5,
    rows kept for good, random exploration signs, Eq. 17 flat below its floor and the authors'
    cost weights. Two values are not the seed's printed ones because without them no row is
    written from hover: the window ``t_thr = 1.5`` s and the exploration step
    ``w_expl = 0.4`` m (longer than ``s_thr``, so that the strict test ``|u| > s_thr`` fires).
    """
    return Preset(
        name="seed-literal",
        rules=AgentPolicy(
            estimator=EstimatorParams(
                t_thr=1.5, w_expl=0.4, replacement="paper", slope="difference", max_age=None
            ),
            cost=_authors_cost(),
            explore_sign="random",
        ),
    )


def authors() -> Preset:
    """The authors' own parameter set as the earlier reading of their code had it (kept as
    ``"authors-seconds"`` in ``papers/authors_notes.md``; :func:`authors_code` is their method).

    Velocity set-point of 1.5 x the selected displacement, row replacement weighted by
    redundancy, least-squares slopes, rows forgotten after 2.6 s, a 0.5 s window, an
    exploration step equal to ``s_thr``, Eq. 17 flat below its floor and the authors' cost
    weights (``/work/shared/reference.md`` section 1 of the project's reference data).
    """
    return Preset(
        name="authors",
        rules=AgentPolicy(
            estimator=EstimatorParams(
                s_thr=0.35, t_thr=0.5, w_expl=0.35, replacement="weighted", slope="lsq",
                max_age=2.6,
            ),
            cost=_authors_cost(),
            explore_sign="random",
        ),
        actuation=Actuation("velocity", velocity_gain=1.5),
    )


def authors_code(callback_hz: float = AUTHORS_CALLBACK_HZ) -> Preset:
    """The authors' method as their C++ node runs it, point by point.

    Their final parameter set (``crazyflie2_mpc1_fin.yaml``) with every rule of
    ``relative_distance_controller.cpp`` (branch ``eel``) that an earlier reading replaced
    by the seed's: windows time out after 512 odometry callbacks and rows after 2560, read at
    ``callback_hz`` (their rate is never stated: an assumption, see
    ``papers/authors_notes.md``); P rows as least-squares slopes of the raw ranges against
    the reading index, the closing reading excluded (``"lsq-index"``); a basis when every pair
    is below 0.9 and each axis spreads by more than 0.01 (``"similarity-span"``); with three
    rows and no basis the normal of the first dissimilar pair (``"first-dissimilar"``); the
    exploration sign from both signs' separation and target cost with the last accepted
    basis (``"compare"``, 0.14 m); ranges low-passed with coefficient 0.05, readings of
    0.25 m and less rejected, for cost, neighbourhood and sign; the redundancy-weighted row
    replacement; the velocity action of 1.5 x the set-point; Eq. 17 flat below its floor.
    The pink range noise steps at ``callback_hz`` too (set in the scenario's range section).

    Parameters
    ----------
    callback_hz : float
        Assumed odometry callback rate, Hz, > 0.

    Examples
    --------
    >>> p = authors_code(256.0)
    >>> p.estimator.t_thr, p.estimator.max_age
    (2.0, 10.0)
    """
    if not callback_hz > 0:
        raise ValueError(f"callback_hz must be > 0 Hz, got {callback_hz!r}")
    return Preset(
        name="authors-code",
        rules=AgentPolicy(
            estimator=EstimatorParams(
                s_thr=0.35,
                t_thr=AUTHORS_WINDOW_CALLBACKS / callback_hz,
                w_expl=0.35,
                replacement="weighted",
                slope="lsq-index",
                max_age=AUTHORS_AGE_CALLBACKS / callback_hz,
                readiness="similarity-span",
                exploration="first-dissimilar",
            ),
            cost=_authors_cost(),
            explore_sign="compare",
            sign_step=0.14,
            range_filter=0.05,
            range_floor=0.25,
        ),
        actuation=Actuation("velocity", velocity_gain=1.5),
        callback_hz=callback_hz,
    )


def closed_loop() -> Preset:
    """The closed-loop default: what the toolkit flies unless told otherwise.

    :class:`AgentPolicy`'s defaults with the shield. Relative to the seed: the ``"fresh"``
    row rule (the oldest row that keeps a usable basis), least-squares slopes, a 4 s window, a
    0.4 m exploration step, rows re-explored after 30 s, exploration moves held and turned
    away from the nearest neighbour once per move (``"cost-once"``), the separation ramp
    inside its offset, ``w_tar = 12000`` and ``w_elev = 3000``
    (:data:`ephemeral.agent.policy.CLOSED_LOOP_ESTIMATOR`,
    :data:`ephemeral.agent.policy.CLOSED_LOOP_WEIGHTS`). ``papers/tuning.md`` measures each
    part. Every agent runs the range-only shield :data:`CLOSED_LOOP_SHIELD`
    (``papers/formal_notes.md`` Section 5.2 measures its cost).
    """
    return Preset(name="closed-loop", rules=AgentPolicy(shield=CLOSED_LOOP_SHIELD))


#: Preset name -> builder.
PRESETS: Final = {
    "seed-literal": seed_literal,
    "authors": authors,
    "authors-code": authors_code,
    "closed-loop": closed_loop,
}


def get(name: str) -> Preset:
    """The preset called ``name``.

    Raises
    ------
    KeyError
        For an unknown name; the message lists the known ones.
    """
    if name not in PRESETS:
        raise KeyError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return PRESETS[name]()
