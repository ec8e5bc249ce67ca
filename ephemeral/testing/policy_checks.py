"""Conformance checks for an :class:`ephemeral.agent.AgentPolicy`: the seed's Section 4.2.

Every decision goes through :func:`ephemeral.agent.agent_step`, so the checks see the policy
as it flies (its cost model, candidate grid, neighbourhood rule and veto). The predictions the
policy decides on come from one of:

``"oracle"``
    exact range changes from the geometry (:func:`ephemeral.decision.oracle_change`): the
    decision rule alone;
``"mp"``
    the policy's own M/P estimator (``policy.estimator``), taught by three exact moves of
    length ``learn_length`` along a drawn frame, in the true geometry, without noise;
a factory
    ``factory(n_agents, n_channels) -> Predictor``, taught the same way.

The properties (``a = 2 r_drone + chi_sep``, ``d_eq`` the two-agent equilibrium distance of
:func:`ephemeral.decision.equilibrium_distance`, ``R = n_q eps_q`` the longest candidate):

``separation_barrier``
    with every neighbour farther than ``a + R``, the chosen move is predicted to keep every
    range above ``a`` (target included);
``closes_in_above_equilibrium`` / ``opens_up_below_equilibrium``
    two agents (Sec. 4.2 step 3): above ``d_eq + margin`` the true distance shrinks, below
    ``d_eq - margin`` it grows; the margin is ``eps_q`` with the oracle, ``1.2 R`` otherwise
    (``papers/decision_findings.md``);
``non_dispersion``
    an agent far from a cluster of neighbours lowers its mean squared range to them;
``approach_static_neighbour`` / ``approach_moving_neighbour``
    Sec. 4.2 step 4: an agent that moved towards a neighbour (static, or closing head-on by up
    to the agent's own step) and ended inside ``d_eq - R`` predicts that continuing shrinks the
    range, and its next move opens the distance;
``neighbour_permutation`` / ``cube_symmetry``
    reordering the neighbours does not change the chosen candidate; mapping the scene by one of
    the 48 symmetries of the candidate grid maps the chosen move the same way (near-ties are
    screened out).

The scenes are those of the seed's argument, for the AERIAL-A case: the policy's layout is
replaced by the scene's (H neighbours, one target or none).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from itertools import permutations, product
from typing import Any, Final, Literal

import hypothesis
import numpy as np
from hypothesis import assume
from hypothesis import strategies as st
from numpy.typing import NDArray

from ephemeral.agent import AgentObservation, AgentPolicy, agent_step, init_agent_state
from ephemeral.agent.step import neighbour_mask
from ephemeral.choices import choices
from ephemeral.decision.candidates import oracle_change
from ephemeral.decision.costs import equilibrium_distance, total_cost
from ephemeral.estimator import init_state, observe, predict
from ephemeral.predictors import Prediction, Predictor
from ephemeral.testing._runner import PropertyViolation, run_search
from ephemeral.testing.report import ConformanceReport, SuiteReport
from ephemeral.testing.strategies import (
    Approach,
    Scene,
    approaches,
    clustered_scenes,
    rotations,
    scenes,
    two_agent_scenes,
)

__all__ = [
    "CUBE_GROUP",
    "PolicyGeometry",
    "approach_outcome",
    "check_approach_moving_neighbour",
    "check_approach_static_neighbour",
    "check_closes_in_above_equilibrium",
    "check_cube_symmetry",
    "check_neighbour_permutation",
    "check_non_dispersion",
    "check_opens_up_below_equilibrium",
    "check_policy",
    "check_separation_barrier",
]

FloatArray = NDArray[np.float64]
#: The built-in predictions a check can decide with: exact range changes or the policy's own
#: M/P estimator learned in the scene.
BuiltInPredictor = Literal["oracle", "mp"]
PredictorSpec = BuiltInPredictor | Callable[[int, int], Predictor]
Examples = Sequence[dict[str, Any]]

#: The 48 signed permutation matrices (3, 3): the symmetries of the cubic candidate grid.
CUBE_GROUP: Final = tuple(
    np.eye(3)[list(p)] * np.array(s)[:, None]
    for p in permutations(range(3))
    for s in product((-1.0, 1.0), repeat=3)
)

_DT = 0.1  # s between the teaching readings
_IDENTITY: Final = np.eye(3)  # teaching frame where none is drawn (the oracle learns nothing)
_IDENTITY.flags.writeable = False
_MAX_RANGE = 8.0  # m, largest two-agent range drawn


@dataclass(frozen=True)
class PolicyGeometry:
    """The lengths of a policy that the Section 4.2 argument uses, in m.

    Attributes
    ----------
    offset : float
        ``a = 2 r_drone + chi_sep``, where the separation term reaches its floor (Eq. 17).
    d_eq : float
        Two-agent equilibrium distance of cohesion + separation.
    eps_q : float
        Candidate spacing (Eq. 26).
    reach : float
        Longest candidate ``R = n_q eps_q``.
    """

    offset: float
    d_eq: float
    eps_q: float
    reach: float

    @classmethod
    def of(cls, policy: AgentPolicy) -> PolicyGeometry:
        """The geometry of ``policy``."""
        w = policy.cost.weights
        return cls(w.sep_offset, equilibrium_distance(w), policy.eps_q, policy.n_q * policy.eps_q)

    def margin(self, predictor: PredictorSpec) -> float:
        """Distance from d_eq beyond which the two-agent steps must hold, m."""
        if isinstance(predictor, str) and predictor == "oracle":
            return self.eps_q + 1e-6
        return 1.2 * self.reach


def _label(predictor: PredictorSpec) -> str:
    if isinstance(predictor, str):
        if predictor not in choices(BuiltInPredictor):
            raise ValueError(
                f"predictor must be one of {choices(BuiltInPredictor)} or a factory, "
                f"got {predictor!r}"
            )
        return {"oracle": "oracle predictions", "mp": "its own M/P estimator"}[predictor]
    return f"{getattr(predictor, '__qualname__', type(predictor).__name__)} predictions"


def _subject(policy: AgentPolicy, predictor: PredictorSpec, name: str | None) -> str:
    if name is None:
        w = policy.cost.weights
        name = (f"AgentPolicy(eps_q={policy.eps_q:g}, n_q={policy.n_q}, "
                f"floor={w.separation_floor}, neighbourhood={policy.neighbourhood})")
    return f"{name} with {_label(predictor)}"


def _learn_length(policy: AgentPolicy, learn_length: float | None) -> float:
    if learn_length is not None:
        return float(learn_length)
    return max(0.4, 1.1 * policy.estimator.s_thr)


@dataclass(frozen=True)
class _Outcome:
    move: FloatArray  # (3,) chosen displacement, m
    index: int
    changes: FloatArray  # (C, K) the predictions the choice was made on, m
    predicted: FloatArray  # (K,) predicted ranges after the move, m
    ranges: FloatArray  # (K,) ranges before the move, m


class _Agent:
    """One agent of ``policy`` in a scene, with its predictions from ``predictor``."""

    def __init__(self, policy: AgentPolicy, scene: Scene, predictor: PredictorSpec,
                 learn: float) -> None:
        self.policy = replace(policy, layout=scene.layout)
        self.predictor = predictor
        self.k = self.policy.layout.n_channels
        self.learn = learn
        self.t = 0.0
        self.agent = init_agent_state(1, self.k)
        self.external: Predictor | None = None
        if not isinstance(predictor, str):
            self.external = predictor(1, self.k)
        self.est = init_state(1, self.k)

    def _feed(self, ranges: FloatArray, du: FloatArray) -> None:
        if self.external is not None:
            self.external.observe(self.t, ranges[None], du[None])
        elif self.predictor == "mp":
            self.est, _ = observe(self.est, self.policy.estimator, self.t, ranges[None], du[None])

    def teach(self, channels: FloatArray, frame: FloatArray) -> None:
        """Three exact moves ``learn * frame`` ending at the origin; static channels."""
        if self.predictor == "oracle":
            return
        dt = min(_DT, 0.5 * self.policy.estimator.t_thr)
        p = -self.learn * frame.sum(axis=0)
        self._feed(np.linalg.norm(channels - p, axis=1), np.zeros(3))
        for row in frame:
            self.t += dt
            p = p + self.learn * row
            self._feed(np.linalg.norm(channels - p, axis=1), self.learn * row)
        ready = (self.est.ready[0] if self.external is None
                 else bool(np.asarray(self.external.ready)[0]))
        if not ready:
            raise PropertyViolation(
                f"not ready after three exact {self.learn:g} m moves along the frame "
                f"{frame.round(6).tolist()}"
            )
        self.t += dt

    def decide(self, channels: FloatArray, du: FloatArray) -> _Outcome:
        """Observe the ranges to ``channels`` after the own move ``du`` and choose."""
        ranges = np.linalg.norm(channels, axis=1)
        q = self.policy.candidates
        z = (np.array([self.policy.cost.weights.zeta_elev])
             if self.policy.cost.needs_altitude else None)
        prediction = None
        if self.predictor == "oracle":
            prediction = Prediction(oracle_change(np.zeros((1, 3)), channels[None], q),
                                    np.ones(1, dtype=np.bool_))
        elif self.external is not None:
            self.external.observe(self.t, ranges[None], du[None])
            prediction = Prediction.from_predictor(self.external, q)
        else:
            self.agent = replace(self.agent, estimator=self.est)
        obs = AgentObservation.build(self.t, ranges[None], du[None], z)
        # nobody explores here; agent_step takes a generator all the same
        dec, new_state = agent_step(self.agent, obs, self.policy, np.random.default_rng(0),
                                    prediction)
        if dec.explored[0]:
            raise PropertyViolation("the agent explored: its predictions were not ready")
        self.est = new_state.estimator
        changes = (prediction.changes[0] if prediction is not None
                   else predict(new_state.estimator, q)[0])
        idx = int(dec.index[0])
        # as the selection reads them: a NaN change of a measured range counts as no change
        predicted = ranges + np.nan_to_num(changes[idx], nan=0.0)
        return _Outcome(dec.setpoint[0], idx, changes, predicted, ranges)

    def continuing(self, direction: FloatArray) -> float:
        """Predicted change of the first range for a move along ``direction``, m."""
        if self.external is not None:
            return float(np.asarray(self.external.predict(direction[None]))[0, 0, 0])
        return float(predict(self.est, direction[None])[0, 0, 0])


def _decide(policy: AgentPolicy, scene: Scene, predictor: PredictorSpec, frame: FloatArray,
            learn: float) -> _Outcome:
    agent = _Agent(policy, scene, predictor, learn)
    agent.teach(scene.channels, frame)
    return agent.decide(scene.channels, np.zeros(3))


def _search(
    prop: str, statement: str, policy: AgentPolicy, predictor: PredictorSpec,
    body: Callable[..., None], strategies: dict[str, st.SearchStrategy[Any]],
    name: str | None, settings: hypothesis.settings | None, seed: int | None,
    examples: Examples,
) -> ConformanceReport:
    subject = _subject(policy, predictor, name)
    if not isinstance(predictor, str) or predictor != "oracle":
        strategies = {**strategies, "frame": rotations()}
    return run_search(prop, statement, subject, body, strategies,
                      settings=settings, seed=seed, examples=examples)


def _bounds_error(prop: str, statement: str, subject: str, lo: float, hi: float
                  ) -> ConformanceReport | None:
    if np.isfinite(lo) and np.isfinite(hi) and lo < hi:
        return None
    return ConformanceReport(prop, subject, "error", statement,
                             message=f"no scene to check: the range interval [{lo:.4g}, "
                             f"{hi:.4g}] m is empty for this policy")


# --- separation barrier ------------------------------------------------------------------


def check_separation_barrier(
    policy: AgentPolicy, *, predictor: PredictorSpec = "oracle", min_range: float | None = None,
    learn_length: float | None = None, name: str | None = None,
    settings: hypothesis.settings | None = None, seed: int | None = None,
    examples: Examples = (),
) -> ConformanceReport:
    """No chosen move is predicted to bring a neighbour inside the offset ``a`` (Eq. 17).

    Scenes: 1-6 static neighbours at ranges in [min_range, 6] m (default ``a + R + 1e-6``)
    and a target at 0.5-10 m. Property: every predicted neighbour range after the chosen move
    exceeds ``a``.

    Parameters
    ----------
    policy : AgentPolicy
        The decision rule (AERIAL-A; its layout is replaced by the scene's).
    predictor : "oracle", "mp" or factory
        Where the predictions come from (module docstring).
    min_range : float, optional
        Smallest neighbour range drawn, m.
    learn_length : float, optional
        Teaching move length, m; default ``max(0.4, 1.1 s_thr)``.
    name : str, optional
        Policy name in the report.
    settings, seed, examples
        As for :func:`ephemeral.testing.run_search`; examples take ``scene`` (and
        ``frame`` unless the oracle predicts).

    Returns
    -------
    ConformanceReport
    """
    geo = PolicyGeometry.of(policy)
    lo = geo.offset + geo.reach + 1e-6 if min_range is None else min_range
    learn = _learn_length(policy, learn_length)
    statement = (f"every neighbour stays predicted beyond a = {geo.offset:.4g} m when all "
                 f"start beyond {lo:.4g} m (Eq. 17)")

    def body(scene: Scene, frame: FloatArray = _IDENTITY) -> None:
        out = _decide(policy, scene, predictor, frame, learn)
        h = scene.neighbours.shape[0]
        closest = float(out.predicted[:h].min())
        if not closest > geo.offset:
            raise PropertyViolation(
                f"the chosen move {out.move.tolist()} m is predicted to bring a neighbour to "
                f"{closest!r} m <= a = {geo.offset!r} m"
            )

    err = _bounds_error("separation_barrier", statement, _subject(policy, predictor, name),
                        lo, 6.0)
    return err or _search("separation_barrier", statement, policy, predictor, body,
                          {"scene": scenes(lo, 6.0)}, name, settings, seed, examples)


# --- two agents ------------------------------------------------------------------------------


def _two_agent_check(
    prop: str, closes: bool, policy: AgentPolicy, predictor: PredictorSpec,
    ranges: tuple[float, float] | None, learn_length: float | None, name: str | None,
    settings: hypothesis.settings | None, seed: int | None, examples: Examples,
) -> ConformanceReport:
    geo = PolicyGeometry.of(policy)
    m = geo.margin(predictor)
    oracle = isinstance(predictor, str) and predictor == "oracle"
    if ranges is None:
        ranges = (geo.d_eq + m, _MAX_RANGE) if closes else (
            geo.offset + (0.01 if oracle else 0.05), geo.d_eq - m)
    lo, hi = ranges
    learn = _learn_length(policy, learn_length)
    verb = "shrinks" if closes else "grows"
    statement = (f"two agents at a range in [{lo:.4g}, {hi:.4g}] m: the distance {verb} "
                 f"(d_eq = {geo.d_eq:.4g} m, Sec. 4.2 step 3)")

    def body(scene: Scene, frame: FloatArray = _IDENTITY) -> None:
        out = _decide(policy, scene, predictor, frame, learn)
        d = float(out.ranges[0])
        after = float(np.linalg.norm(scene.neighbours[0] - out.move))
        if not (after < d if closes else after > d):
            raise PropertyViolation(
                f"the chosen move {out.move.tolist()} m takes the distance from {d!r} m to "
                f"{after!r} m"
            )

    err = _bounds_error(prop, statement, _subject(policy, predictor, name), lo, hi)
    return err or _search(prop, statement, policy, predictor, body,
                          {"scene": two_agent_scenes(lo, hi)}, name, settings, seed, examples)


def check_closes_in_above_equilibrium(
    policy: AgentPolicy, *, predictor: PredictorSpec = "oracle",
    ranges: tuple[float, float] | None = None, learn_length: float | None = None,
    name: str | None = None, settings: hypothesis.settings | None = None,
    seed: int | None = None, examples: Examples = (),
) -> ConformanceReport:
    """Two agents above ``d_eq + margin``: the chosen move shortens the true distance.

    ``ranges`` (m) overrides the interval of the drawn range, default ``[d_eq + margin, 8]``.
    Other arguments as :func:`check_separation_barrier`.
    """
    return _two_agent_check("closes_in_above_equilibrium", True, policy, predictor, ranges,
                            learn_length, name, settings, seed, examples)


def check_opens_up_below_equilibrium(
    policy: AgentPolicy, *, predictor: PredictorSpec = "oracle",
    ranges: tuple[float, float] | None = None, learn_length: float | None = None,
    name: str | None = None, settings: hypothesis.settings | None = None,
    seed: int | None = None, examples: Examples = (),
) -> ConformanceReport:
    """Two agents below ``d_eq - margin`` (above ``a``): the chosen move lengthens the true
    distance. ``ranges`` (m) overrides the interval, default ``[a + 0.01, d_eq - margin]``
    (``a + 0.05`` with learned predictions). Other arguments as
    :func:`check_separation_barrier`.
    """
    return _two_agent_check("opens_up_below_equilibrium", False, policy, predictor, ranges,
                            learn_length, name, settings, seed, examples)


# --- non-dispersion -------------------------------------------------------------------------


def check_non_dispersion(
    policy: AgentPolicy, *, predictor: PredictorSpec = "oracle",
    learn_length: float | None = None, name: str | None = None,
    settings: hypothesis.settings | None = None, seed: int | None = None,
    examples: Examples = (),
) -> ConformanceReport:
    """A far agent (1-6 neighbours within 1 m of a centre at ``d_eq + R + 3`` to 15 m, no
    target) lowers the mean of its squared true ranges (the cohesion term, Eq. 16).
    Arguments as :func:`check_separation_barrier`."""
    geo = PolicyGeometry.of(policy)
    lo = geo.d_eq + geo.reach + 3.0
    learn = _learn_length(policy, learn_length)
    statement = "an agent far from its neighbours reduces its mean squared range (Eq. 16)"

    def body(scene: Scene, frame: FloatArray = _IDENTITY) -> None:
        out = _decide(policy, scene, predictor, frame, learn)
        before = float(np.mean(out.ranges**2))
        after = float(np.mean(np.linalg.norm(scene.neighbours - out.move, axis=1) ** 2))
        if not after < before:
            raise PropertyViolation(
                f"the chosen move {out.move.tolist()} m takes the mean squared range from "
                f"{before!r} to {after!r} m^2"
            )

    err = _bounds_error("non_dispersion", statement, _subject(policy, predictor, name), lo, 15.0)
    return err or _search("non_dispersion", statement, policy, predictor, body,
                          {"scene": clustered_scenes(lo, 15.0)}, name, settings, seed, examples)


# --- step 4: approaching ---------------------------------------------------------------------


def approach_outcome(
    policy: AgentPolicy, approach: Approach, predictor: PredictorSpec = "mp",
    learn_length: float | None = None,
) -> tuple[float, float, float]:
    """Run one approach (Sec. 4.2 step 4) and return what the seed's argument is about.

    The agent learns its rows from three exact moves along ``approach.frame`` (static
    neighbour at ``(d, 0, 0)`` m), moves ``learn_length * toward`` while the neighbour moves
    ``neighbour_step``, observes and decides.

    Returns
    -------
    continuing : float
        Predicted range change for continuing the approach move, m.
    before : float
        True range after the approach move, m.
    after : float
        True range after the chosen move, m.
    """
    if isinstance(predictor, str) and predictor == "oracle":
        raise ValueError("the approach properties are about learned predictions, not the oracle")
    learn = _learn_length(policy, learn_length)
    scene = Scene(np.array([[approach.d, 0.0, 0.0]]))
    agent = _Agent(policy, scene, predictor, learn)
    agent.teach(scene.channels, approach.frame)
    step = learn * approach.toward
    neighbour = scene.neighbours[0] + approach.neighbour_step
    out = agent.decide((neighbour - step)[None], step)
    before = float(out.ranges[0])
    after = float(np.linalg.norm(neighbour - step - out.move))
    return agent.continuing(approach.toward), before, after


def _approach_check(
    prop: str, closing: float, max_angle: float, policy: AgentPolicy,
    predictor: PredictorSpec, learn_length: float | None, name: str | None,
    settings: hypothesis.settings | None, seed: int | None, examples: Examples,
) -> ConformanceReport:
    if isinstance(predictor, str) and predictor == "oracle":
        raise ValueError("the approach properties are about learned predictions, not the oracle")
    geo = PolicyGeometry.of(policy)
    learn = _learn_length(policy, learn_length)
    lo, hi = geo.offset + 0.6, geo.d_eq + 0.2
    who = ("a static neighbour" if closing == 0 else
           f"a neighbour closing head-on by up to the agent's own step ({learn:g} m)")
    statement = (f"after approaching {who} to inside d_eq - R = {geo.d_eq - geo.reach:.4g} m, "
                 "continuing is predicted to shrink the range and the next move opens it "
                 "(Sec. 4.2 step 4)")

    def body(approach: Approach) -> None:
        cont, before, after = approach_outcome(policy, approach, predictor, learn)
        assume(before < geo.d_eq - geo.reach)
        if not cont < 0.0:
            raise PropertyViolation(f"continuing the approach is predicted to change the "
                                    f"range by {cont!r} m (>= 0)")
        if not after > before:
            raise PropertyViolation(f"the chosen move takes the distance from {before!r} m "
                                    f"to {after!r} m")

    strategy = approaches(lo, hi, max_angle=max_angle, max_closing=closing * learn)
    return run_search(prop, statement, _subject(policy, predictor, name), body,
                      {"approach": strategy}, settings=settings, seed=seed, examples=examples)


def check_approach_static_neighbour(
    policy: AgentPolicy, *, predictor: PredictorSpec = "mp", learn_length: float | None = None,
    name: str | None = None, settings: hypothesis.settings | None = None,
    seed: int | None = None, examples: Examples = (),
) -> ConformanceReport:
    """Sec. 4.2 step 4 with a static neighbour: approaches within 60 deg of the line of sight
    from ``a + 0.6`` to ``d_eq + 0.2`` m. ``predictor``: ``"mp"`` or a factory. Other arguments
    as :func:`check_separation_barrier`; examples take ``approach``
    (:class:`~ephemeral.testing.strategies.Approach`)."""
    return _approach_check("approach_static_neighbour", 0.0, np.pi / 3, policy, predictor,
                           learn_length, name, settings, seed, examples)


def check_approach_moving_neighbour(
    policy: AgentPolicy, *, predictor: PredictorSpec = "mp", learn_length: float | None = None,
    name: str | None = None, settings: hypothesis.settings | None = None,
    seed: int | None = None, examples: Examples = (),
) -> ConformanceReport:
    """Sec. 4.2 step 4 with a moving neighbour: it closes head-on by up to the agent's own
    step while the agent approaches within 30 deg of the line of sight. Arguments as
    :func:`check_approach_static_neighbour`."""
    return _approach_check("approach_moving_neighbour", 1.0, np.pi / 6, policy, predictor,
                           learn_length, name, settings, seed, examples)


# --- symmetries -----------------------------------------------------------------------------


def _cost_gap(policy: AgentPolicy, scene: Scene, out: _Outcome) -> float:
    """Relative gap between the best and second-best candidate cost (tie screening)."""
    pol = replace(policy, layout=scene.layout)
    h = scene.neighbours.shape[0]
    d_hat = out.ranges[None, :] + out.changes
    mask = neighbour_mask(pol, out.ranges[None])[0]
    l_hat = d_hat[:, h] if scene.targets.shape[0] == 1 else np.full(d_hat.shape[0], np.nan)
    z = pol.cost.weights.zeta_elev if pol.cost.needs_altitude else None
    costs = np.sort(total_cost(pol.cost, d_hat[:, :h], mask, l_hat, z=z))
    return float((costs[1] - costs[0]) / max(abs(costs[0]), 1.0))


@st.composite
def _scene_and_permutation(draw: st.DrawFn, min_range: float) -> tuple[Scene, list[int]]:
    scene = draw(scenes(min_range))
    return scene, draw(st.permutations(list(range(scene.neighbours.shape[0]))))


def check_neighbour_permutation(
    policy: AgentPolicy, *, predictor: PredictorSpec = "oracle",
    learn_length: float | None = None, name: str | None = None,
    settings: hypothesis.settings | None = None, seed: int | None = None,
    examples: Examples = (),
) -> ConformanceReport:
    """Reordering the neighbours leaves the chosen candidate unchanged.

    Scenes as :func:`check_separation_barrier` with neighbours beyond ``a + 0.2`` m; scenes
    whose two best candidates are within a relative cost of 1e-9 are screened out (a tie
    is decided by position, not by the rule). Arguments as :func:`check_separation_barrier`;
    examples take ``case=(scene, perm)``.
    """
    geo = PolicyGeometry.of(policy)
    learn = _learn_length(policy, learn_length)
    statement = "the order of the neighbour channels does not change the decision"

    def body(case: tuple[Scene, list[int]], frame: FloatArray = _IDENTITY) -> None:
        scene, perm = case
        first = _decide(policy, scene, predictor, frame, learn)
        assume(_cost_gap(policy, scene, first) > 1e-9)
        second = _decide(policy, scene.permuted(np.asarray(perm)), predictor, frame, learn)
        if first.index != second.index:
            raise PropertyViolation(
                f"candidate {first.index} {first.move.tolist()} m before, {second.index} "
                f"{second.move.tolist()} m after permuting the neighbours by {perm}"
            )

    return _search("neighbour_permutation", statement, policy, predictor, body,
                   {"case": _scene_and_permutation(geo.offset + 0.2)}, name, settings, seed,
                   examples)


def check_cube_symmetry(
    policy: AgentPolicy, *, predictor: PredictorSpec = "oracle",
    learn_length: float | None = None, name: str | None = None,
    settings: hypothesis.settings | None = None, seed: int | None = None,
    examples: Examples = (),
) -> ConformanceReport:
    """Mapping the scene (and the teaching moves) by a symmetry ``g`` of the candidate grid
    maps the chosen move to ``g`` times it (to 1e-12 m). Scenes and tie screening as
    :func:`check_neighbour_permutation`; examples take ``scene``, ``g_index`` (0-47 into
    :data:`CUBE_GROUP`) and ``frame``."""
    geo = PolicyGeometry.of(policy)
    learn = _learn_length(policy, learn_length)
    statement = "the decision commutes with the 48 symmetries of the candidate grid (Eq. 26)"

    def body(scene: Scene, g_index: int, frame: FloatArray = _IDENTITY) -> None:
        g = CUBE_GROUP[g_index]
        first = _decide(policy, scene, predictor, frame, learn)
        assume(_cost_gap(policy, scene, first) > 1e-9)
        second = _decide(policy, scene.transformed(g), predictor, frame @ g.T, learn)
        if not np.allclose(second.move, g @ first.move, rtol=0.0, atol=1e-12):
            raise PropertyViolation(
                f"chose {second.move.tolist()} m in the mapped scene, expected g @ "
                f"{first.move.tolist()} = {(g @ first.move).tolist()} m (g = {g.tolist()})"
            )

    return _search("cube_symmetry", statement, policy, predictor, body,
                   {"scene": scenes(geo.offset + 0.2), "g_index": st.integers(0, 47)},
                   name, settings, seed, examples)


# --- the whole suite ----------------------------------------------------------------------


def check_policy(
    policy: AgentPolicy, *, predictor: PredictorSpec = "oracle",
    learn_length: float | None = None, name: str | None = None,
    settings: hypothesis.settings | None = None, seed: int | None = None,
) -> SuiteReport:
    """Every Section 4.2 property of ``policy``; the approach properties only with learned
    predictions (``"mp"`` or a factory).

    Examples
    --------
    >>> from hypothesis import settings
    >>> suite = check_policy(AgentPolicy(), settings=settings(max_examples=3), seed=2)
    >>> [r.property for r in suite if not r.passed]
    []
    """
    common: dict[str, Any] = {"predictor": predictor, "learn_length": learn_length,
                              "name": name, "settings": settings, "seed": seed}
    checks: list[Callable[..., ConformanceReport]] = [
        check_separation_barrier, check_closes_in_above_equilibrium,
        check_opens_up_below_equilibrium, check_non_dispersion,
    ]
    if not (isinstance(predictor, str) and predictor == "oracle"):
        checks += [check_approach_static_neighbour, check_approach_moving_neighbour]
    checks += [check_neighbour_permutation, check_cube_symmetry]
    reports = tuple(check(policy, **common) for check in checks)
    return SuiteReport(_subject(policy, predictor, name), reports)
