"""The seed's Section 4.2 (non-collision, non-dispersion) as properties.

The properties are the conformance checks of :mod:`ephemeral.testing.policy_checks` (the same
ones a user runs on their own decision rule), applied here to the seed's rule (the seed's
estimator, the authors' weights, the ramp floor, eps_Q = 0.07 m, N_Q = 6). Each step is
checked first with the oracle predictor (exact range changes), then with the policy's M/P
estimator whose rows were learned from exact 0.4 m moves in the true geometry (no noise). Where
the argument fails, the concrete counterexample runs through the same check as an explicit
example and stays a strict xfail.

Margins (derived in ``papers/decision_findings.md``): with the oracle, a candidate of length
``eps_q`` changes a range by at most ``eps_q`` and the best of the 26 directions always has a
component along the line of sight, so ``d > d_eq + eps_q`` forces a shortening and
``d < d_eq - eps_q`` (above the floor zone) a lengthening. With the linear estimator the
predicted ranges after any candidate lie in ``[d - R g, d + R g]`` (``R = n_q eps_q``, ``g``
the estimated gradient norm, about 1), and beyond ``d_eq +- R g`` the full-length step along
the grid direction closest to the estimated gradient is chosen; the margin used is ``1.2 R``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from ephemeral.agent import AgentPolicy
from ephemeral.decision.candidates import ChannelLayout, candidate_set, oracle_change, select
from ephemeral.decision.costs import CostModel, CostWeights
from ephemeral.estimator import EstimatorParams
from ephemeral.testing import (
    CUBE_GROUP,
    PolicyGeometry,
    approach_outcome,
    assert_conforms,
    check_approach_moving_neighbour,
    check_approach_static_neighbour,
    check_closes_in_above_equilibrium,
    check_cube_symmetry,
    check_neighbour_permutation,
    check_non_dispersion,
    check_opens_up_below_equilibrium,
    check_separation_barrier,
)
from ephemeral.testing.strategies import Approach, Scene, unit_vectors

EPS_Q, N_Q = 0.07, 6
R_MAX = EPS_Q * N_Q
Q = candidate_set(EPS_Q, N_Q)
NO_TARGET = CostWeights(w_tar=0.0)
A_SEP = 2 * NO_TARGET.r_drone + NO_TARGET.chi_sep  # 1.49 m
S_LEARN = 0.4  # m, exact learning moves (> s_thr = 0.35)
#: The seed's estimator and random sign, the authors' weights (w_tar = 6000), the ramp floor.
POLICY = AgentPolicy(estimator=EstimatorParams(), cost=CostModel(), eps_q=EPS_Q, n_q=N_Q,
                     explore_sign="random")  # fmt: skip
FLAT = replace(POLICY, cost=CostModel(weights=CostWeights(separation_floor="flat")))
EXPLICIT = settings(phases=[Phase.explicit])  # run the given examples only, no search


def _d_eq(w: CostWeights) -> float:
    """Root of w_coh d (d - a)^3 = w_sep above a, from the quartic's companion matrix."""
    a = 2 * w.r_drone + w.chi_sep
    # w_coh (d^4 - 3 a d^3 + 3 a^2 d^2 - a^3 d) - w_sep = 0
    roots = np.roots([w.w_coh, -3 * a * w.w_coh, 3 * a * a * w.w_coh, -(a**3) * w.w_coh, -w.w_sep])
    real = roots[np.abs(roots.imag) < 1e-9].real
    return float(real[real > a].min())


D_EQ = _d_eq(NO_TARGET)  # about 2.58 m


def test_equilibrium_distance_value() -> None:
    # d_eq solves the first-order condition and lies between a and a + (w_sep/(w_coh a))^(1/3)
    lhs = NO_TARGET.w_coh * D_EQ * (D_EQ - A_SEP) ** 3
    assert lhs == pytest.approx(NO_TARGET.w_sep, rel=1e-9)
    assert A_SEP < D_EQ < A_SEP + (NO_TARGET.w_sep / (NO_TARGET.w_coh * A_SEP)) ** (1 / 3)
    # the checks use the same lengths
    geo = PolicyGeometry.of(POLICY)
    assert geo.d_eq == pytest.approx(D_EQ, rel=1e-9)
    assert (geo.offset, geo.reach) == pytest.approx((A_SEP, R_MAX), rel=1e-12)


# --- steps 1-3, non-dispersion and symmetries: the checks, with both predictors ------------

SECTION42 = [
    check_separation_barrier,  # with the authors' target weight: the barrier dominates it
    check_closes_in_above_equilibrium,  # step 3, above d_eq + margin
    check_opens_up_below_equilibrium,  # step 3, below d_eq - margin, above the floor zone
    check_non_dispersion,
    check_neighbour_permutation,
    check_cube_symmetry,
]


@pytest.mark.parametrize("predictor", ["oracle", "mp"])
@pytest.mark.parametrize("check", SECTION42, ids=lambda c: c.__name__.removeprefix("check_"))
def test_section42_property(check, predictor: str) -> None:
    assert_conforms(check(POLICY, predictor=predictor, learn_length=S_LEARN))


def test_separation_barrier_needs_no_step_margin() -> None:
    # the floor makes any candidate predicted at or below the offset cost >= w_sep / (H 0-hat^2),
    # far above the zero move's cost, so ranges just above the offset already suffice
    assert_conforms(check_separation_barrier(POLICY, min_range=A_SEP + 1e-3))


def _oracle_two_agent(d: float, direction: np.ndarray, w: CostWeights, **kw: float) -> float:
    """True distance after the selected move; agent at 0, neighbour at d * direction."""
    p_nb = (d * direction)[None, None, :]
    change = oracle_change(np.zeros((1, 3)), p_nb, Q)
    sel = select(CostModel(weights=w), ChannelLayout(1, 0), Q, change, [[d]], [[True]], **kw)
    return float(np.linalg.norm(p_nb[0, 0] - sel.move[0]))


@given(d=st.floats(A_SEP + 0.01, 8.0), direction=unit_vectors())
def test_oracle_never_moves_away_from_equilibrium(d: float, direction: np.ndarray) -> None:
    # exact for any d off the floor zone: the zero move wins ties, f is convex around d_eq
    new = _oracle_two_agent(d, direction, NO_TARGET)
    if d > D_EQ:
        assert new <= d + 1e-12
    else:
        assert new >= d - 1e-12


# worst angle between a unit vector and the nearest of the 26 grid directions: the point
# equidistant from a face (1,0,0), an edge (1,1,0)/sqrt2 and a corner (1,1,1)/sqrt3 (27.6 deg)
COS_COVER = 1.0 / np.sqrt(1.0 + (np.sqrt(2) - 1) ** 2 + (np.sqrt(3) - np.sqrt(2)) ** 2)
# smallest range from which a full step along the best direction surely leaves the floor zone:
# d^2 + R^2 + 2 d R cos = a^2
D_EXIT = -R_MAX * COS_COVER + np.sqrt(R_MAX**2 * COS_COVER**2 - R_MAX**2 + A_SEP**2)


def test_covering_angle() -> None:
    rng = np.random.default_rng(3)
    v = rng.standard_normal((20000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    best = (v @ Q[:26].T / EPS_Q).max(axis=1)
    assert best.min() >= COS_COVER - 1e-12
    assert best.min() < COS_COVER + 1e-3  # the bound is attained (nearly) by sampling


@pytest.mark.parametrize("policy", [POLICY, FLAT], ids=["ramp", "flat"])
def test_oracle_leaves_floor_zone_when_it_can(policy: AgentPolicy) -> None:
    # inside 2 r_drone + chi_sep but close enough to its edge: a candidate leaves the zone
    # (with the literal flat floor too, for which this is the only way out)
    assert_conforms(check_opens_up_below_equilibrium(policy, ranges=(D_EXIT + 0.01, A_SEP)))


D_ZONE = A_SEP - R_MAX - 0.1  # 0.97 m: inside the zone and more than one step from its edge
IN_ZONE = [{"scene": Scene(np.array([[D_ZONE, 0.0, 0.0]]))}]


@pytest.mark.xfail(
    strict=True,
    reason="finding: with the literal Eq. 17 (separation_floor='flat'), below 2 r_drone + "
    "chi_sep - n_q eps_q every candidate has the same floored separation cost w_sep / 0-hat^2, "
    "so cohesion decides and the agent moves towards its neighbour",
)
def test_floor_zone_counterexample_moves_apart() -> None:
    assert_conforms(check_opens_up_below_equilibrium(FLAT, examples=IN_ZONE, settings=EXPLICIT))


def test_ramp_floor_repairs_floor_zone_counterexample() -> None:
    # the tangent-line floor (the default) keeps a gradient: the agent steps straight away
    assert_conforms(check_opens_up_below_equilibrium(POLICY, examples=IN_ZONE, settings=EXPLICIT))
    new = _oracle_two_agent(D_ZONE, np.array([1.0, 0.0, 0.0]), NO_TARGET)
    assert new == pytest.approx(D_ZONE + R_MAX, abs=1e-12)


def test_ramp_floor_always_moves_apart_inside_the_zone() -> None:
    # from contact up to the offset, in any direction (no target)
    assert_conforms(check_opens_up_below_equilibrium(POLICY, ranges=(0.01, A_SEP)))


def test_veto_repairs_floor_zone_counterexample() -> None:
    vetoed = replace(FLAT, veto_distance=1.0)
    assert_conforms(check_opens_up_below_equilibrium(vetoed, examples=IN_ZONE, settings=EXPLICIT))


# --- step 4: the estimator update while approaching --------------------------------------


def test_step4_static_neighbour() -> None:
    # agent moves towards a static neighbour (within 60 deg of the line of sight)
    assert_conforms(check_approach_static_neighbour(POLICY, learn_length=S_LEARN))


def test_step4_both_approaching_head_on() -> None:
    # the neighbour also approaches along the line of sight, by up to the agent's own step;
    # the agent's approach is within 30 deg of the line of sight
    assert_conforms(check_approach_moving_neighbour(POLICY, learn_length=S_LEARN))


def _toward(angle: float, roll: float) -> np.ndarray:
    """Unit approach direction at ``angle`` to the line of sight (+x)."""
    return np.array([np.cos(angle), np.sin(angle) * np.cos(roll), np.sin(angle) * np.sin(roll)])


# 180 deg about y (the quaternion (0, 0, 1, 0)): the learning frame of the oblique case
OBLIQUE = Approach(2.625, _toward(1.0, 1.0), np.array([-S_LEARN, 0.0, 0.0]),
                   np.diag([-1.0, 1.0, -1.0]))
CHASING = Approach(2.2, np.array([-1.0, 0.0, 0.0]), np.array([-0.6, 0.0, 0.0]), np.eye(3))


@pytest.mark.xfail(
    strict=True,
    reason="finding: both agents approach, the agent obliquely (1 rad off the line of sight); "
    "the neighbour's 0.4 m enters only the new row of P, M^-1 spreads that bias onto the "
    "other directions and the chosen move (mostly sideways) closes the distance",
)
def test_step4_counterexample_oblique_mutual_approach() -> None:
    cont, before, _ = approach_outcome(POLICY, OBLIQUE, learn_length=S_LEARN)
    assert before < D_EQ - R_MAX
    assert cont < 0.0  # this part of the seed's step 4 holds
    assert_conforms(check_approach_moving_neighbour(
        POLICY, learn_length=S_LEARN, examples=[{"approach": OBLIQUE}], settings=EXPLICIT))


@pytest.mark.xfail(
    strict=True,
    reason="finding: the neighbour's own motion enters P. Agent flees 0.4 m along -x while the "
    "neighbour chases 0.6 m: the row learned for -x says fleeing shrinks the range, so the "
    "controller steers towards the neighbour",
)
def test_step4_counterexample_chasing_neighbour() -> None:
    cont, before, _ = approach_outcome(POLICY, CHASING, learn_length=S_LEARN)
    assert before < D_EQ
    assert cont < 0.0  # the seed's claim "continuing shrinks the distance" still holds
    # but the move it implies is towards the neighbour
    assert_conforms(check_approach_moving_neighbour(
        POLICY, learn_length=S_LEARN, examples=[{"approach": CHASING}], settings=EXPLICIT))


def test_step4_counterexamples_fail_only_the_last_step() -> None:
    # the strict xfails above fail where the finding says, not in their set-up
    for approach in (OBLIQUE, CHASING):
        cont, before, after = approach_outcome(POLICY, approach, learn_length=S_LEARN)
        assert cont < 0.0 and before < D_EQ - R_MAX and after < before


# --- symmetries ---------------------------------------------------------------------------


def test_cube_group_maps_candidates_to_candidates() -> None:
    assert len(CUBE_GROUP) == 48
    for g in CUBE_GROUP:
        mapped = Q @ g.T
        dist = np.linalg.norm(mapped[:, None, :] - Q[None, :, :], axis=-1)
        assert np.all(dist.min(axis=1) < 1e-12)
