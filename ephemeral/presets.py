"""The parameter sets the toolkit ships, declared once: the seed read literally, the authors'
set, and the closed-loop default.

Each preset is a :class:`Preset`: the estimator's parameters, the cost weights and the agent's
rules, plus how the flyer hands the set-point to its low-level controller. Everything else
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
>>> policy = presets.closed_loop().policy(n_neighbours=2)
>>> state, p, du = init_agent_state(1, 3), np.zeros(3), np.zeros((1, 3))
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

from dataclasses import dataclass, field
from typing import Final

from ephemeral.agent.policy import AgentPolicy
from ephemeral.agent.sign import EXPLORE_SIGNS
from ephemeral.decision.candidates import ChannelLayout
from ephemeral.decision.costs import CostModel, CostWeights
from ephemeral.estimator import EstimatorParams

__all__ = ["ACTIONS", "PRESETS", "Preset", "authors", "closed_loop", "get", "seed_literal"]

ACTIONS: Final = ("position", "velocity")


@dataclass(frozen=True)
class Preset:
    """One shipped parameter set.

    Attributes
    ----------
    name : str
        Its name (``"seed-literal"``, ``"authors"``, ``"closed-loop"``).
    estimator : EstimatorParams
        The M/P estimator's parameters (s_thr, w_expl in m; t_thr, max_age in s).
    cost : CostWeights
        Cost weights and constants (seed Sec. 3).
    explore_sign : {"random", "cost", "cost-once"}
        Exploration sign rule (see :class:`ephemeral.agent.AgentPolicy`).
    hold : {"window", "none"}
        Exploration hold rule.
    action : {"position", "velocity"}
        How the flyer applies the set-point ``q``: as a position set-point ``p + q`` (the
        seed) or as a velocity set-point ``velocity_gain q`` (the authors' code). Not part of
        the agent's decision.
    velocity_gain : float
        Velocity set-point per metre of set-point, 1/s, > 0 (authors: 1.5).
    """

    name: str
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    cost: CostWeights = field(default_factory=CostWeights)
    explore_sign: str = "random"
    hold: str = "window"
    action: str = "position"
    velocity_gain: float = 1.5

    def __post_init__(self) -> None:
        if self.explore_sign not in EXPLORE_SIGNS:
            raise ValueError(
                f"explore_sign must be one of {EXPLORE_SIGNS}, got {self.explore_sign!r}"
            )
        if self.action not in ACTIONS:
            raise ValueError(f"action must be one of {ACTIONS}, got {self.action!r}")
        if not self.velocity_gain > 0:
            raise ValueError(f"velocity_gain must be > 0 1/s, got {self.velocity_gain!r}")

    def policy(
        self, n_neighbours: int, case: str = "AERIAL-A", n_targets: int = 1
    ) -> AgentPolicy:
        """This preset as an agent policy for ``n_neighbours`` neighbour channels.

        The other rules (candidate grid, neighbourhood, veto, schedule) keep the defaults
        of :class:`ephemeral.agent.AgentPolicy`; change them with ``dataclasses.replace``.
        """
        return AgentPolicy(
            estimator=self.estimator,
            cost=CostModel(case=case, weights=self.cost),
            layout=ChannelLayout(n_neighbours=n_neighbours, n_targets=n_targets),
            explore_sign=self.explore_sign,
            hold=self.hold,
        )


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
        estimator=EstimatorParams(
            t_thr=1.5, w_expl=0.4, replacement="paper", slope="difference", max_age=None
        ),
        cost=CostWeights(separation_floor="flat", w_tar=6000.0, w_elev=800.0),
        explore_sign="random",
    )


def authors() -> Preset:
    """The authors' own parameter set as the earlier reading of their code had it.

    Velocity set-point of 1.5 x the selected displacement, row replacement weighted by
    redundancy, least-squares slopes, rows forgotten after 2.6 s, a 0.5 s window, an
    exploration step equal to ``s_thr``, Eq. 17 flat below its floor and the authors' cost
    weights (``/work/shared/reference.md`` section 1 of the project's reference data).
    """
    return Preset(
        name="authors",
        estimator=EstimatorParams(
            s_thr=0.35, t_thr=0.5, w_expl=0.35, replacement="weighted", slope="lsq", max_age=2.6
        ),
        cost=CostWeights(separation_floor="flat", w_tar=6000.0, w_elev=800.0),
        explore_sign="random",
        action="velocity",
        velocity_gain=1.5,
    )


def closed_loop() -> Preset:
    """The closed-loop default: what the toolkit flies unless told otherwise.

    Relative to the seed: the ``"fresh"`` row rule (the oldest row that keeps a usable basis),
    least-squares slopes, a 4 s window, a 0.4 m exploration step, rows re-explored after 30 s,
    exploration moves held and turned away from the nearest neighbour once per move
    (``"cost-once"``), the separation ramp inside its offset, ``w_tar = 12000`` and
    ``w_elev = 3000``. ``papers/tuning.md`` measures each part.
    """
    return Preset(
        name="closed-loop",
        estimator=EstimatorParams(
            t_thr=4.0, w_expl=0.4, replacement="fresh", slope="lsq", max_age=30.0
        ),
        cost=CostWeights(w_tar=12000.0, w_elev=3000.0),
        explore_sign="cost-once",
    )


#: Preset name -> builder.
PRESETS: Final = {"seed-literal": seed_literal, "authors": authors, "closed-loop": closed_loop}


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
