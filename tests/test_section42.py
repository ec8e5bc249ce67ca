"""The seed's Section 4.2 (non-collision, non-dispersion) as properties.

Each step of the argument is checked first with the oracle predictor (exact range changes),
then with M/P estimators whose rows were learned from exact moves in the true geometry (no
noise). Where the argument fails, the test keeps the concrete counterexample as a strict xfail.

Margins (derived in ``papers/decision_findings.md``): with the oracle, a candidate of length
``eps_q`` changes a range by at most ``eps_q`` and the best of the 26 directions always has a
component along the line of sight, so ``d > d_eq + eps_q`` forces a shortening and
``d < d_eq - eps_q`` (above the floor zone) a lengthening. With the linear estimator the
predicted ranges after any candidate lie in ``[d - R g, d + R g]`` (``R = n_q eps_q``, ``g``
the estimated gradient norm, about 1), and beyond ``d_eq +- R g`` the full-length step along
the grid direction closest to the estimated gradient is chosen; the margin used is ``1.2 R``.
"""

from __future__ import annotations

from itertools import permutations, product

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from ephemeral.decision.candidates import ChannelLayout, candidate_set, oracle_change, select
from ephemeral.decision.costs import CostModel, CostWeights, total_cost
from ephemeral.estimator import EstimatorParams, init_state, observe, predict

EPS_Q, N_Q = 0.07, 6
R_MAX = EPS_Q * N_Q
Q = candidate_set(EPS_Q, N_Q)
NO_TARGET = CostWeights(w_tar=0.0)
A_SEP = 2 * NO_TARGET.r_drone + NO_TARGET.chi_sep  # 1.49 m
PARAMS = EstimatorParams()
S_LEARN = 0.4  # m, exact learning moves (> s_thr = 0.35)


def _d_eq(w: CostWeights) -> float:
    """Root of w_coh d (d - a)^3 = w_sep above a, from the quartic's companion matrix."""
    a = 2 * w.r_drone + w.chi_sep
    # w_coh (d^4 - 3 a d^3 + 3 a^2 d^2 - a^3 d) - w_sep = 0
    roots = np.roots([w.w_coh, -3 * a * w.w_coh, 3 * a * a * w.w_coh, -(a**3) * w.w_coh, -w.w_sep])
    real = roots[np.abs(roots.imag) < 1e-9].real
    return float(real[real > a].min())


D_EQ = _d_eq(NO_TARGET)  # about 2.58 m


def _unit(v: tuple[float, ...]) -> np.ndarray:
    x = np.asarray(v, dtype=float)
    return np.asarray(x / np.linalg.norm(x))


directions = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.2)
quaternions = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda v: np.linalg.norm(v) > 0.2)


def _rotation(qv: tuple[float, ...]) -> np.ndarray:
    w, x, y, z = np.asarray(qv) / np.linalg.norm(qv)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def learned_change(
    p_end: np.ndarray, p_channels: np.ndarray, moves: np.ndarray, candidates: np.ndarray = Q
) -> np.ndarray:
    """Predicted changes (B, C, K) of estimators that made the exact ``moves`` (B, 3, 3).

    The agent starts at ``p_end - sum(moves)``, observes exact ranges to static channels,
    makes the three moves and ends at ``p_end``.
    """
    b, k = p_channels.shape[:2]
    pos = p_end - moves.sum(axis=1)
    state = init_state(b, k)

    def ranges(p: np.ndarray) -> np.ndarray:
        return np.asarray(np.linalg.norm(p_channels - p[:, None, :], axis=-1))

    state, _ = observe(state, PARAMS, 0.0, ranges(pos), np.zeros((b, 3)))
    for i in range(3):
        pos = pos + moves[:, i]
        state, written = observe(state, PARAMS, 0.1 * (i + 1), ranges(pos), moves[:, i])
        assert written.all()
    assert state.ready.all()
    return np.asarray(predict(state, candidates))


def _two_agent(d: float, direction: np.ndarray, predictor: str, rot: np.ndarray) -> float:
    """True distance after the selected move; agent at 0, neighbour at d * direction."""
    p_self = np.zeros((1, 3))
    p_nb = (d * direction)[None, None, :]
    if predictor == "oracle":
        change = oracle_change(p_self, p_nb, Q)
    else:
        change = learned_change(p_self, p_nb, S_LEARN * rot[None])
    sel = select(CostModel(weights=NO_TARGET), ChannelLayout(1, 0), Q, change, [[d]], [[True]])
    return float(np.linalg.norm(p_nb[0, 0] - sel.move[0]))


def test_equilibrium_distance_value() -> None:
    # d_eq solves the first-order condition and lies between a and a + (w_sep/(w_coh a))^(1/3)
    lhs = NO_TARGET.w_coh * D_EQ * (D_EQ - A_SEP) ** 3
    assert lhs == pytest.approx(NO_TARGET.w_sep, rel=1e-9)
    assert A_SEP < D_EQ < A_SEP + (NO_TARGET.w_sep / (NO_TARGET.w_coh * A_SEP)) ** (1 / 3)


# --- step 3: above d_eq the controller closes in, below it opens up -------------------


@given(d=st.floats(D_EQ + EPS_Q + 1e-6, 8.0), direction=directions)
def test_oracle_shortens_above_equilibrium(d: float, direction: tuple[float, ...]) -> None:
    assert _two_agent(d, _unit(direction), "oracle", np.eye(3)) < d


@given(d=st.floats(A_SEP + 0.01, D_EQ - EPS_Q - 1e-6), direction=directions)
def test_oracle_lengthens_below_equilibrium(d: float, direction: tuple[float, ...]) -> None:
    assert _two_agent(d, _unit(direction), "oracle", np.eye(3)) > d


@given(d=st.floats(A_SEP + 0.01, 8.0), direction=directions)
def test_oracle_never_moves_away_from_equilibrium(d: float, direction: tuple[float, ...]) -> None:
    # exact for any d off the floor zone: the zero move wins ties, f is convex around d_eq
    new = _two_agent(d, _unit(direction), "oracle", np.eye(3))
    if d > D_EQ:
        assert new <= d + 1e-12
    else:
        assert new >= d - 1e-12


@given(d=st.floats(D_EQ + 1.2 * R_MAX, 8.0), direction=directions, rot=quaternions)
def test_estimator_shortens_above_equilibrium(
    d: float, direction: tuple[float, ...], rot: tuple[float, ...]
) -> None:
    new = _two_agent(d, _unit(direction), "estimator", _rotation(rot))
    assert new < d


@given(d=st.floats(A_SEP + 0.05, D_EQ - 1.2 * R_MAX), direction=directions, rot=quaternions)
def test_estimator_lengthens_below_equilibrium(
    d: float, direction: tuple[float, ...], rot: tuple[float, ...]
) -> None:
    new = _two_agent(d, _unit(direction), "estimator", _rotation(rot))
    assert new > d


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


@given(d=st.floats(D_EXIT + 0.01, A_SEP), direction=directions)
def test_oracle_leaves_floor_zone_when_it_can(d: float, direction: tuple[float, ...]) -> None:
    # inside 2 r_drone + chi_sep but close enough to its edge: a candidate leaves the zone
    assert _two_agent(d, _unit(direction), "oracle", np.eye(3)) > d


FLAT = CostWeights(w_tar=0.0, separation_floor="flat")
D_ZONE = A_SEP - R_MAX - 0.1  # 0.97 m: inside the zone and more than one step from its edge


def _oracle_two_agent(d: float, direction: np.ndarray, w: CostWeights, **kw: float) -> float:
    p_nb = (d * direction)[None, None, :]
    change = oracle_change(np.zeros((1, 3)), p_nb, Q)
    sel = select(CostModel(weights=w), ChannelLayout(1, 0), Q, change, [[d]], [[True]], **kw)
    return float(np.linalg.norm(p_nb[0, 0] - sel.move[0]))


@pytest.mark.xfail(
    strict=True,
    reason="finding: with the literal Eq. 17 (separation_floor='flat'), below 2 r_drone + "
    "chi_sep - n_q eps_q every candidate has the same floored separation cost w_sep / 0-hat^2, "
    "so cohesion decides and the agent moves towards its neighbour",
)
def test_floor_zone_counterexample_moves_apart() -> None:
    assert _oracle_two_agent(D_ZONE, np.array([1.0, 0.0, 0.0]), FLAT) > D_ZONE


def test_ramp_floor_repairs_floor_zone_counterexample() -> None:
    # the tangent-line floor (the default) keeps a gradient: the agent steps straight away
    new = _oracle_two_agent(D_ZONE, np.array([1.0, 0.0, 0.0]), NO_TARGET)
    assert new == pytest.approx(D_ZONE + R_MAX, abs=1e-12)


@given(d=st.floats(0.01, A_SEP), direction=directions)
def test_ramp_floor_always_moves_apart_inside_the_zone(
    d: float, direction: tuple[float, ...]
) -> None:
    # from contact up to the offset, in any direction (no target)
    assert _oracle_two_agent(d, _unit(direction), NO_TARGET) > d


def test_veto_repairs_floor_zone_counterexample() -> None:
    new = _oracle_two_agent(D_ZONE, np.array([1.0, 0.0, 0.0]), FLAT, veto_distance=1.0)
    assert new > D_ZONE


# --- separation barrier ---------------------------------------------------------------


@st.composite
def flocks(draw: st.DrawFn, min_range: float) -> tuple[np.ndarray, np.ndarray]:
    """Agent at the origin, 1-6 neighbours at ranges in [min_range, 6] and one target."""
    n = draw(st.integers(1, 6))
    dirs = [_unit(draw(directions)) for _ in range(n)]
    dists = [draw(st.floats(min_range, 6.0)) for _ in range(n)]
    target = _unit(draw(directions)) * draw(st.floats(0.5, 10.0))
    p = np.array([r * u for r, u in zip(dists, dirs, strict=True)] + [target])
    return np.zeros((1, 3)), p[None]


def _predicted_min(
    p_self: np.ndarray, p_ch: np.ndarray, predictor: str, rot: np.ndarray, w: CostWeights
) -> tuple[float, float]:
    h = p_ch.shape[1] - 1
    if predictor == "oracle":
        change = oracle_change(p_self, p_ch, Q)
    else:
        change = learned_change(p_self, p_ch, S_LEARN * rot[None])
    ranges = np.linalg.norm(p_ch - p_self[:, None], axis=-1)
    sel = select(CostModel(weights=w), ChannelLayout(h), Q, change, ranges, np.ones((1, h), bool))
    true_new = np.linalg.norm(p_ch[0, :h] - p_self[0] - sel.move[0], axis=-1)
    return float(sel.predicted[0, :h].min()), float(true_new.min())


@pytest.mark.parametrize("predictor", ["oracle", "estimator"])
@given(flock=flocks(A_SEP + R_MAX + 1e-6), rot=quaternions)
def test_separation_barrier(
    predictor: str, flock: tuple[np.ndarray, np.ndarray], rot: tuple[float, ...]
) -> None:
    # with the authors' target weight included: the barrier dominates any target gain
    predicted, _ = _predicted_min(*flock, predictor, _rotation(rot), CostWeights())
    assert predicted > A_SEP


@given(flock=flocks(A_SEP + 1e-3))
def test_separation_barrier_needs_no_step_margin(flock: tuple[np.ndarray, np.ndarray]) -> None:
    # the floor makes any candidate predicted at or below the offset cost >= w_sep / (H 0-hat^2),
    # far above the zero move's cost, so ranges just above the offset already suffice
    predicted, _ = _predicted_min(*flock, "oracle", np.eye(3), CostWeights())
    assert predicted > A_SEP


# --- non-dispersion ---------------------------------------------------------------------


@st.composite
def stragglers(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    """Agent at the origin, 1-6 neighbours clustered within 1 m, all ranges > d_eq + R + 2."""
    n = draw(st.integers(1, 6))
    centre = _unit(draw(directions)) * draw(st.floats(D_EQ + R_MAX + 3.0, 15.0))
    offsets = [_unit(draw(directions)) * draw(st.floats(0.0, 1.0)) for _ in range(n)]
    return np.zeros((1, 3)), (centre + np.array(offsets))[None]


@pytest.mark.parametrize("predictor", ["oracle", "estimator"])
@given(flock=stragglers(), rot=quaternions)
def test_non_dispersion_reduces_cohesion(
    predictor: str, flock: tuple[np.ndarray, np.ndarray], rot: tuple[float, ...]
) -> None:
    p_self, p_nb = flock
    h = p_nb.shape[1]
    if predictor == "oracle":
        change = oracle_change(p_self, p_nb, Q)
    else:
        change = learned_change(p_self, p_nb, S_LEARN * _rotation(rot)[None])
    ranges = np.linalg.norm(p_nb[0], axis=-1)[None]
    layout = ChannelLayout(h, 0)
    sel = select(CostModel(weights=NO_TARGET), layout, Q, change, ranges, np.ones((1, h), bool))
    true_new = np.linalg.norm(p_nb[0] - sel.move[0], axis=-1)
    assert np.mean(true_new**2) < np.mean(ranges**2)


# --- step 4: the estimator update while approaching --------------------------------------


def _approach(
    d: float, toward: np.ndarray, nb_step: np.ndarray, rot: np.ndarray
) -> tuple[float, float, float]:
    """Agent learns a basis (static neighbour), then moves ``S_LEARN * toward`` while the
    neighbour moves ``nb_step``. Returns (predicted change for continuing, distance before
    the controller's move, true distance after it)."""
    p_nb = np.array([[d, 0.0, 0.0]])
    start = np.zeros(3) - S_LEARN * rot.sum(axis=0)
    state = init_state(1, 1)
    pos = start.copy()
    state, _ = observe(state, PARAMS, 0.0, [[np.linalg.norm(p_nb[0] - pos)]], np.zeros((1, 3)))
    for i in range(3):
        pos = pos + S_LEARN * rot[i]
        r = [[np.linalg.norm(p_nb[0] - pos)]]
        state, _ = observe(state, PARAMS, 0.1 * (i + 1), r, S_LEARN * rot[i][None])
    step = S_LEARN * toward
    pos = pos + step
    p_nb = p_nb + nb_step
    r_now = np.linalg.norm(p_nb[0] - pos)
    state, written = observe(state, PARAMS, 0.4, [[r_now]], step[None])
    assert written[0] and state.ready[0]
    cont = float(predict(state, toward[None])[0, 0, 0])
    sel = select(
        CostModel(weights=NO_TARGET), ChannelLayout(1, 0), Q, predict(state, Q), [[r_now]],
        [[True]],
    )
    return cont, float(r_now), float(np.linalg.norm(p_nb[0] - pos - sel.move[0]))


def _toward(angle: float, roll: float) -> np.ndarray:
    """Unit approach direction at ``angle`` to the line of sight (+x)."""
    return np.array([np.cos(angle), np.sin(angle) * np.cos(roll), np.sin(angle) * np.sin(roll)])


@given(
    d=st.floats(A_SEP + 0.6, D_EQ + 0.2),
    angle=st.floats(0.0, np.pi / 3),
    roll=st.floats(0.0, 2 * np.pi),
    rot=quaternions,
)
def test_step4_static_neighbour(
    d: float, angle: float, roll: float, rot: tuple[float, ...]
) -> None:
    # agent moves towards a static neighbour (within 60 deg of the line of sight)
    cont, before, after = _approach(d, _toward(angle, roll), np.zeros(3), _rotation(rot))
    assume(before < D_EQ - R_MAX)  # now inside d_eq by more than a step
    assert cont < 0.0  # continuing is predicted to shrink the distance
    assert after > before  # and the controller opens it up


@given(
    d=st.floats(A_SEP + 0.6, D_EQ + 0.2),
    angle=st.floats(0.0, np.pi / 6),
    roll=st.floats(0.0, 2 * np.pi),
    ratio=st.floats(0.0, 1.0),
    rot=quaternions,
)
def test_step4_both_approaching_head_on(
    d: float, angle: float, roll: float, ratio: float, rot: tuple[float, ...]
) -> None:
    # the neighbour also approaches along the line of sight, by up to the agent's own step;
    # the agent's approach is within 30 deg of the line of sight
    nb_step = np.array([-ratio * S_LEARN, 0.0, 0.0])
    cont, before, after = _approach(d, _toward(angle, roll), nb_step, _rotation(rot))
    assume(before < D_EQ - R_MAX)
    assert cont < 0.0
    assert after > before


@pytest.mark.xfail(
    strict=True,
    reason="finding: both agents approach, the agent obliquely (1 rad off the line of sight); "
    "the neighbour's 0.4 m enters only the new row of P, M^-1 spreads that bias onto the "
    "other directions and the chosen move (mostly sideways) closes the distance",
)
def test_step4_counterexample_oblique_mutual_approach() -> None:
    rot = _rotation((0.0, 0.0, 1.0, 0.0))
    cont, before, after = _approach(2.625, _toward(1.0, 1.0), np.array([-S_LEARN, 0.0, 0.0]), rot)
    assert before < D_EQ - R_MAX
    assert cont < 0.0  # this part of the seed's step 4 holds
    assert after > before


@pytest.mark.xfail(
    strict=True,
    reason="finding: the neighbour's own motion enters P. Agent flees 0.4 m along -x while the "
    "neighbour chases 0.6 m: the row learned for -x says fleeing shrinks the range, so the "
    "controller steers towards the neighbour",
)
def test_step4_counterexample_chasing_neighbour() -> None:
    cont, before, after = _approach(
        2.2, np.array([-1.0, 0.0, 0.0]), np.array([-0.6, 0.0, 0.0]), np.eye(3)
    )
    assert before < D_EQ
    assert cont < 0.0  # the seed's claim "continuing shrinks the distance" still holds
    assert after > before  # but the move it implies is towards the neighbour


# --- symmetries ---------------------------------------------------------------------------


def _cost_gap(change: np.ndarray, ranges: np.ndarray, h: int, w: CostWeights) -> float:
    """Relative gap between the best and second-best candidate cost (tie screening)."""
    costs = total_cost(CostModel(weights=w), ranges[0, None, :h] + change[0, :, :h],
                       np.ones(h, bool), ranges[0, None, h] + change[0, :, h])
    best = np.sort(costs)[:2]
    return float((best[1] - best[0]) / max(abs(best[0]), 1.0))


@pytest.mark.parametrize("predictor", ["oracle", "estimator"])
@given(flock=flocks(A_SEP + 0.2), rot=quaternions, perm_seed=st.integers(0, 2**32 - 1))
def test_neighbour_permutation_invariance(
    predictor: str, flock: tuple[np.ndarray, np.ndarray], rot: tuple[float, ...], perm_seed: int
) -> None:
    p_self, p_ch = flock
    h = p_ch.shape[1] - 1
    perm = np.random.default_rng(perm_seed).permutation(h)
    p_perm = np.concatenate([p_ch[:, perm], p_ch[:, h:]], axis=1)
    moves = S_LEARN * _rotation(rot)[None]
    out: list[int] = []
    for pc in (p_ch, p_perm):
        change = oracle_change(p_self, pc, Q) if predictor == "oracle" else learned_change(
            p_self, pc, moves)
        ranges = np.linalg.norm(pc - p_self[:, None], axis=-1)
        if not out:
            assume(_cost_gap(change, ranges, h, CostWeights()) > 1e-9)
        sel = select(CostModel(), ChannelLayout(h), Q, change, ranges, np.ones((1, h), bool))
        out.append(int(sel.index[0]))
    assert out[0] == out[1]


CUBE_GROUP = [
    np.eye(3)[list(p)] * np.array(s)[:, None]
    for p in permutations(range(3))
    for s in product((-1.0, 1.0), repeat=3)
]


def test_cube_group_maps_candidates_to_candidates() -> None:
    assert len(CUBE_GROUP) == 48
    for g in CUBE_GROUP:
        mapped = Q @ g.T
        dist = np.linalg.norm(mapped[:, None, :] - Q[None, :, :], axis=-1)
        assert np.all(dist.min(axis=1) < 1e-12)


@pytest.mark.parametrize("predictor", ["oracle", "estimator"])
@given(flock=flocks(A_SEP + 0.2), rot=quaternions, g_index=st.integers(0, 47))
def test_cube_symmetry(
    predictor: str, flock: tuple[np.ndarray, np.ndarray], rot: tuple[float, ...], g_index: int
) -> None:
    p_self, p_ch = flock
    h = p_ch.shape[1] - 1
    g = CUBE_GROUP[g_index]
    moves = S_LEARN * _rotation(rot)[None]
    selected: list[np.ndarray] = []
    for pc, mv in ((p_ch, moves), (p_ch @ g.T, moves @ g.T)):
        change = oracle_change(p_self, pc, Q) if predictor == "oracle" else learned_change(
            p_self, pc, mv)
        ranges = np.linalg.norm(pc - p_self[:, None], axis=-1)
        if not selected:
            assume(_cost_gap(change, ranges, h, CostWeights()) > 1e-9)
        sel = select(CostModel(), ChannelLayout(h), Q, change, ranges, np.ones((1, h), bool))
        selected.append(sel.move[0])
    np.testing.assert_allclose(selected[1], g @ selected[0], atol=1e-12)
