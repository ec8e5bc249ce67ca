"""Where the seed's Section 2.2 reasoning fails, shown on concrete states.

Write-up with the measured numbers: papers/estimator_findings.md.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from ephemeral.estimator import BasisEstimator, EstimatorParams, init_state
from ephemeral.estimator.explore import choose_row, row_to_replace

DT = 0.1  # s between readings
EPS = 0.3  # rad between the two similar rows: |cos| = 0.955 > kappa_thr = 0.9
SIMILAR_PAIR_MOVES = 0.4 * np.array([[1.0, 0.0, 0.0], [np.cos(EPS), np.sin(EPS), 0.0], [0, 0, 1.0]])
G = np.array([[0.6, -0.8, 0.0], [0.0, 0.6, 0.8]])  # a linear two-channel range field
C = np.array([100.0, 120.0])  # far enough that a long livelock stays at positive range


def _field(p: np.ndarray) -> np.ndarray:
    return C + G @ p


class _Agent:
    """An estimator plus its true position, moved exactly as commanded."""

    def __init__(self, params: EstimatorParams) -> None:
        self.est = BasisEstimator(2, params)
        self.p = np.zeros(3)
        self.t = 0.0
        self.est.observe(self.t, _field(self.p), np.zeros(3))

    def move(self, m: np.ndarray, dt: float = DT) -> bool:
        self.p = self.p + m
        self.t += dt
        return self.est.observe(self.t, _field(self.p), m)

    def explore_until_ready(self, rng: np.random.Generator, max_moves: int) -> int:
        """Number of exact exploration moves until ready (max_moves if never)."""
        for n in range(max_moves):
            if self.est.ready:
                return n
            q = self.est.exploration_action(rng)
            assert q is not None
            assert self.move(q)  # every exploration move writes a row
        return max_moves


def _similar_pair_agent(rule: str, order: tuple[int, ...] = (0, 1, 2)) -> _Agent:
    agent = _Agent(EstimatorParams(replacement=rule, w_expl=0.4))
    for m in SIMILAR_PAIR_MOVES[list(order)]:
        agent.move(m)
    assert agent.est.filled.all() and not agent.est.ready
    return agent


@pytest.mark.parametrize("order", list(itertools.permutations(range(3))))
def test_literal_rule_livelocks_from_similar_pair(order) -> None:
    agent = _similar_pair_agent("paper", order)
    M_before = agent.est.M.copy()
    n = agent.explore_until_ready(np.random.default_rng(0), max_moves=100)
    assert n == 100 and not agent.est.ready
    # the similar pair is never touched: the move is orthogonal to it, so step 4 replaces
    # the third row with the same direction again and again
    pair_rows = [i for i in range(3) if order[i] in (0, 1)]
    assert np.array_equal(agent.est.M[pair_rows], M_before[pair_rows])
    gram = np.abs(agent.est.M @ agent.est.M.T)
    assert gram[pair_rows[0], pair_rows[1]] == pytest.approx(np.cos(EPS))


@pytest.mark.parametrize("rule", ["pair", "fresh"])
@pytest.mark.parametrize("order", list(itertools.permutations(range(3))))
def test_pair_rule_ready_after_one_move(order, rule: str) -> None:
    agent = _similar_pair_agent(rule, order)
    assert agent.explore_until_ready(np.random.default_rng(0), max_moves=200) == 1
    assert np.allclose(agent.est.M @ agent.est.M.T, np.eye(3), atol=1e-12)
    assert np.allclose(agent.est.predict(np.eye(3)), G.T, atol=1e-12)


def test_weighted_rule_livelocks_when_the_free_row_is_row_zero() -> None:
    """The authors' weighted rule scores every row 0 after an exact Eq.-9 move (ties -> row 0)."""
    escapes = _similar_pair_agent("weighted", (0, 1, 2))
    assert escapes.explore_until_ready(np.random.default_rng(0), max_moves=200) == 4
    stuck = _similar_pair_agent("weighted", (2, 0, 1))
    assert stuck.explore_until_ready(np.random.default_rng(0), max_moves=100) == 100


def test_weighted_rule_on_an_orthonormal_basis_is_decided_by_rounding() -> None:
    """On an orthonormal basis every row's redundancy is 0, so the weighted rule's choice is a
    tie; a change of 2e-16 in one row (below the rounding of a unit vector) decides it.

    Moving along ``M_2`` should replace row 2 (the "paper" rule does); the weighted rule
    replaces row 0 for the exact basis and row 2 once ``M_2`` tilts by one ulp towards x.
    """
    u_hat = np.array([[0.0, 0.0, 1.0]])
    exact = np.eye(3)
    tilted = exact.copy()
    tilted[2, 0] = 2e-16
    assert np.linalg.norm(tilted[2]) == 1.0  # still a unit vector to double precision
    picks = {}
    for name, M in (("exact", exact), ("tilted", tilted)):
        state = dataclasses.replace(
            init_state(1, 1),
            M=M[None],
            row_time=np.array([[0.0, 1.0, 2.0]]),
            row_end=np.array([[0, 1, 2]]),
        )
        for rule in ("paper", "weighted"):
            picks[name, rule] = int(choose_row(state, EstimatorParams(replacement=rule), u_hat)[0])
    assert picks["exact", "paper"] == picks["tilted", "paper"] == 2
    assert picks["exact", "weighted"] == 0
    assert picks["tilted", "weighted"] == 2


def test_literal_and_default_rules_differ_on_the_same_moves() -> None:
    rng_a, rng_b = np.random.default_rng(4), np.random.default_rng(4)
    paper, pair = _similar_pair_agent("paper"), _similar_pair_agent("pair")
    qa, qb = paper.est.exploration_action(rng_a), pair.est.exploration_action(rng_b)
    assert qa is not None and qb is not None
    # the seed's Eq. 9 (normal of the similar pair) vs the normal of the rows that are kept
    assert np.allclose(qa, [0.0, 0.0, 0.4]) and abs(qb[2]) < 1e-12
    paper.move(qa)
    pair.move(qa)  # the same move, recorded under both rules
    assert not np.array_equal(paper.est.M, pair.est.M)
    assert not paper.est.ready
    assert np.allclose(np.abs(paper.est.M[2]), [0.0, 0.0, 1.0])  # third row rewritten
    assert np.allclose(np.abs(pair.est.M[2]), [0.0, 0.0, 1.0])
    assert np.allclose(pair.est.M[0], [0.0, 0.0, 1.0])  # the older row of the pair replaced


# ----------------------------------------------------------------------------- coplanarity

HEADINGS = [(0.0, 1e-3), (60.0, -1e-3), (120.0, 0.0)]  # deg, vertical wobble (m)


def _horizontal_refill(rule: str) -> _Agent:
    """Explore a basis, let every row expire, then fly three level 0.4 m legs.

    Level flight at headings 0, 60 and 120 deg gives rows that are pairwise dissimilar
    (|cos| = 0.5) but within 2.5e-3 rad of a common plane.
    """
    agent = _Agent(EstimatorParams(replacement=rule, w_expl=0.4, max_age=1.0))
    assert agent.explore_until_ready(np.random.default_rng(1), max_moves=3) == 3
    assert abs(np.linalg.det(agent.est.M)) == pytest.approx(1.0)
    agent.move(np.zeros(3), dt=1.2)  # rows older than max_age are dropped
    assert not agent.est.filled.any()
    for heading, wobble in HEADINGS:
        h = np.radians(heading)
        agent.move(np.array([0.4 * np.cos(h), 0.4 * np.sin(h), wobble]))
    assert agent.est.filled.all()
    return agent


@pytest.mark.parametrize("rule", ["paper", "weighted"])
def test_coplanar_rows_accepted_by_seed_rule(rule: str) -> None:
    agent = _horizontal_refill(rule)
    M = agent.est.M
    gram = np.abs(M @ M.T)[np.triu_indices(3, 1)]
    assert np.all(gram < 0.9)  # no similar pair: the seed's 4(b) declares a basis
    assert agent.est.ready
    assert np.linalg.cond(M) > 400.0
    assert abs(np.linalg.det(M)) < 5e-3
    # exact on this noise-free linear field, but range noise is amplified by cond(M)
    assert np.allclose(agent.est.predict([0.0, 0.0, 0.07]), G @ [0.0, 0.0, 0.07], atol=1e-10)
    std = np.sqrt(agent.est.predict_covariance([0.0, 0.0, 0.07], sigma_range=0.1))
    assert np.all(std > 10.0)  # m, for a 7 cm vertical candidate with 0.1 m range noise


def test_pair_rule_explores_out_of_the_plane() -> None:
    agent = _horizontal_refill("pair")
    assert not agent.est.ready
    q = agent.est.exploration_action(np.random.default_rng(2))
    assert q is not None and abs(q[2]) == pytest.approx(0.4, rel=1e-4)  # the plane's normal
    agent.move(q)
    assert agent.est.ready
    assert np.linalg.cond(agent.est.M) < 2.0
    std = np.sqrt(agent.est.predict_covariance([0.0, 0.0, 0.07], sigma_range=0.1))
    assert np.all(std < 0.05)


def test_exact_exploration_step_at_default_threshold_rarely_writes() -> None:
    """With the seed's w_expl = s_thr = 0.35 m an exact step has |u| = s_thr up to rounding.

    Step 3 needs |u| > s_thr, so whether the step writes a row is decided by rounding: the
    drone has to overshoot. The other tests use w_expl = 0.4 m for that reason.
    """
    writes = []
    for seed in range(40):
        agent = _Agent(EstimatorParams())
        q = agent.est.exploration_action(np.random.default_rng(seed))
        assert q is not None and np.linalg.norm(q) == pytest.approx(0.35, abs=1e-15)
        writes.append(agent.move(q))
    assert 0 < sum(writes) < 20


# ----------------------------------------------------------------------------- the seed's claims


@pytest.mark.xfail(strict=True, reason="seed 2.2 step 4a livelocks: Eq. 9 + step 4 keep the pair")
def test_seed_claim_exploration_terminates_from_similar_pair() -> None:
    agent = _similar_pair_agent("paper")
    assert agent.explore_until_ready(np.random.default_rng(0), max_moves=50) < 50


@pytest.mark.xfail(strict=True, reason="seed 2.2 step 4b: dissimilar rows can be coplanar")
def test_seed_claim_no_similar_pair_means_a_usable_basis() -> None:
    M = _horizontal_refill("paper").est.M
    assert np.all(np.abs(M @ M.T)[np.triu_indices(3, 1)] < 0.9)
    assert abs(np.linalg.det(M)) >= 0.2  # what "linearly independent" has to mean numerically


# -- Finding 6: under the most-similar rule a row can go stale (papers/estimator_findings.md) --

#: Moves that each lean towards x or y more than towards z, yet together span all of space.
LEANING_MOVES = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [1.0, -1.0, 0.4], [1.0, 1.0, 0.3]])


def _write_moves(rule: str, moves: np.ndarray, n_writes: int) -> np.ndarray:
    """Rows e_x, e_y, e_z, then ``n_writes`` rows from ``moves`` in turn; returns the write
    number at which each row was last written after every write (shape (n_writes, 3))."""
    M = np.eye(3)[None].copy()
    row_time = np.zeros((1, 3))
    row_end = np.array([[0, 1, 2]])
    params = EstimatorParams(replacement=rule)
    history = np.empty((n_writes, 3))
    for w in range(n_writes):
        u = moves[w % len(moves)] / np.linalg.norm(moves[w % len(moves)])
        k = int(row_to_replace(M, row_time, row_end, params, u[None])[0])
        M[0, k] = u
        row_time[0, k] = w + 1
        row_end[0, k] = w + 3
        history[w] = row_time[0]
    return history


@pytest.mark.parametrize("rule", ["paper", "pair"])
def test_most_similar_rule_never_refreshes_a_row_the_moves_lean_away_from(rule: str) -> None:
    """Every move has a z component of 0.2-0.45, but each is closer to a written x/y row than
    to e_z, so e_z (and its range changes, measured once) is kept for all 40 writes."""
    history = _write_moves(rule, LEANING_MOVES, 40)
    assert np.all(history[:, 2] == 0.0)


def test_fresh_rule_rewrites_every_row_within_four_writes() -> None:
    history = _write_moves("fresh", LEANING_MOVES, 40)
    ages = np.arange(1, 41)[:, None] - history
    assert ages[4:].max() <= 3


def _basis(rows: list[list[float]]) -> np.ndarray:
    M = np.array(rows, dtype=float)
    return (M / np.linalg.norm(M, axis=1, keepdims=True))[None]


@pytest.mark.parametrize(
    ("rows", "order", "u", "expected"),
    [
        # every replacement is usable: the oldest row (write order 2) goes
        (np.eye(3).tolist(), [5, 2, 9], [1.0, 1.0, 1.0], 1),
        # the oldest row (e_x) would leave |det| = 0.1 < det_min: the next oldest goes
        (np.eye(3).tolist(), [0, 5, 9], [0.1, 0.995, 0.0], 1),
        # replacing e_x would leave |det| = 0.3 but u and e_y 0.95 alike (> kappa_thr): e_y goes
        (np.eye(3).tolist(), [0, 5, 9], [0.3, 0.954, 0.0], 1),
    ],
)
def test_fresh_rule_takes_the_oldest_usable_row(rows, order, u, expected) -> None:
    u_hat = np.array(u) / np.linalg.norm(u)
    pick = row_to_replace(
        _basis(rows), np.ones((1, 3)), np.array([order]), EstimatorParams(replacement="fresh"),
        u_hat[None],
    )  # fmt: skip
    assert int(pick[0]) == expected


def test_fresh_rule_falls_back_to_the_largest_determinant() -> None:
    """Rows e_x, e_y and a third almost in their plane, a move almost in it too: every
    replacement leaves |det| < det_min (0, 0.0995, 0.0705), so the row whose replacement
    leaves the largest |det| (row 1) goes, although row 0 is the oldest."""
    M = _basis([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.1]])
    u_hat = np.array([1.0, -1.0, 0.1]) / np.linalg.norm([1.0, -1.0, 0.1])
    dets = []
    for i in range(3):
        trial = M[0].copy()
        trial[i] = u_hat
        dets.append(abs(np.linalg.det(trial)))
    params = EstimatorParams(replacement="fresh")
    assert max(dets) < params.det_min
    pick = row_to_replace(M, np.ones((1, 3)), np.array([[0, 1, 2]]), params, u_hat[None])
    assert int(pick[0]) == int(np.argmax(dets)) == 1
