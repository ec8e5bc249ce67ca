"""Estimator lifecycle: ageing and re-exploration, dropouts on some
channels, neighbour sets that change over time, and forgetting.

``tests/test_estimator_state_machine.py`` drives the single-agent wrapper through arbitrary
call orders and checks validation and coarse invariants. The machine here drives the batched
pure core and checks the lifecycle against a reference model written out in this file: the
model records every window's readings, so the exact NaN pattern and value of every P entry,
the expiry of rows and the effect of :func:`forget_rows` are predicted independently. A twin
estimator fed the same motion with complete readings shows that dropouts on one channel leave
the others untouched.

Documented NaN semantics under test. ``"difference"``: ``P_kj`` is NaN exactly when the
reading of channel j at either end of row k's window was NaN. ``"lsq"``: the slope of the
finite readings of the window when there are at least 3 of them spread in ``|u|``, else the
difference rule. :func:`predict` gives NaN for channel j (all candidates) exactly when some row
of P has NaN in column j; nothing else changes.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from ephemeral.estimator import (
    EstimatorParams,
    EstimatorState,
    exploration_moves,
    forget_rows,
    init_state,
    is_ready,
    observe,
    predict,
)
from ephemeral.estimator._observe_kernel import NUMBA_AVAILABLE

B, K = 2, 4  # agents, channels
TARGETS = np.array([[4.0, 1.0, 0.5], [-2.0, 3.0, 1.0], [0.5, -5.0, 2.0], [3.0, 3.0, -4.0]])
EPS = np.finfo(np.float64).eps
U_TEST = np.array([[0.3, 0.0, 0.0], [0.0, -0.2, 0.1], [0.1, 0.1, 0.1], [-0.25, 0.05, -0.3]])


def _ranges(pos: np.ndarray) -> np.ndarray:
    """(B, K) true ranges from positions (B, 3) to fixed points (m)."""
    return np.asarray(np.linalg.norm(pos[:, None, :] - TARGETS[None], axis=2))


def _reference_row(
    samples: list[tuple[float, np.ndarray]], slope: str
) -> tuple[np.ndarray, np.ndarray]:
    """P row (K,) from a window's readings [(|u|, ranges (K,)), ...], first = snapshot.

    Also returns a rounding tolerance (K,) for the estimator's running-sum form: the lsq
    slope loses ``sum s^2 / S_xx`` digits to cancellation.
    """
    s_end = samples[-1][0]
    start, end = samples[0][1], samples[-1][1]
    out = (end - start) / s_end  # NaN where either end is missing
    r_max = max(float(np.nanmax(x[1], initial=0.0)) for x in samples)
    tol = np.full(K, 16 * EPS * (1.0 + r_max) / s_end)
    if slope == "difference":
        return out, tol
    s = np.array([x[0] for x in samples])
    r = np.array([x[1] for x in samples])  # (n, K)
    for j in range(K):
        ok = np.isfinite(r[:, j])
        if ok.sum() < 3:
            continue
        sj, rj = s[ok], r[ok, j]
        sxx = np.sum((sj - sj.mean()) ** 2)
        if sxx > 1e-12 * s_end**2:
            out[j] = np.sum((sj - sj.mean()) * (rj - rj.mean())) / sxx
            gain = np.sum(sj**2) * (1.0 + abs(out[j])) + np.sum(sj) * r_max
            tol[j] = 64 * EPS * len(sj) * gain / sxx
    return out, tol


@dataclasses.dataclass
class _Row:
    m: np.ndarray  # unit move (3,)
    time: float  # s
    samples: list[tuple[float, np.ndarray]]  # readings of the window that wrote the row


@dataclasses.dataclass
class _Agent:
    """Reference model of one agent's estimator."""

    rows: dict[int, _Row] = dataclasses.field(default_factory=dict)
    t0: float | None = None
    u: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    samples: list[tuple[float, np.ndarray]] = dataclasses.field(default_factory=list)

    def snapshot(self, t: float, r: np.ndarray) -> None:
        self.t0, self.u, self.samples = t, np.zeros(3), [(0.0, r.copy())]


class LifecycleMachine(RuleBasedStateMachine):
    @initialize(
        replacement=st.sampled_from(["paper", "weighted", "pair", "fresh"]),
        slope=st.sampled_from(["difference", "lsq"]),
        max_age=st.sampled_from([None, 0.8, 2.0]),
    )
    def start(self, replacement: str, slope: str, max_age: float | None) -> None:
        self.params = EstimatorParams(
            replacement=replacement, slope=slope, max_age=max_age, w_expl=0.4
        )
        self.state = init_state(B, K)
        self.twin = init_state(B, K)  # same motion, complete readings
        self.model = [_Agent() for _ in range(B)]
        self.pos = np.zeros((B, 3))
        self.present = np.ones((B, K), dtype=np.bool_)  # neighbour set of each agent
        self.t = 0.0

    # ------------------------------------------------------------------ driving the estimator

    def _step(self, dt: float, du: np.ndarray, dropout: np.ndarray) -> None:
        self.t += dt
        self.pos = self.pos + du
        full = _ranges(self.pos)
        r = np.where(self.present & ~dropout, full, np.nan)
        idx = self.state.n_obs.copy()
        before = self.state
        self.state, written = observe(before, self.params, self.t, r, du, backend="numpy")
        self.twin, written_twin = observe(self.twin, self.params, self.t, full, du)
        assert np.array_equal(written, written_twin)
        if NUMBA_AVAILABLE:  # the compiled step gives the same bits as the numpy step
            compiled, written_c = observe(before, self.params, self.t, r, du, backend="numba")
            assert np.array_equal(written_c, written)
            for f in dataclasses.fields(EstimatorState):
                a, c = getattr(self.state, f.name), getattr(compiled, f.name)
                assert a.dtype == c.dtype and a.tobytes() == c.tobytes(), f.name
        for b, agent in enumerate(self.model):
            self._model_step(b, agent, r[b], du[b], int(idx[b]), bool(written[b]))

    def _model_step(
        self, b: int, agent: _Agent, r: np.ndarray, du: np.ndarray, idx: int, written: bool
    ) -> None:
        p = self.params
        if p.max_age is not None:
            agent.rows = {k: w for k, w in agent.rows.items() if self.t - w.time <= p.max_age}
        if agent.t0 is None:
            agent.snapshot(self.t, r)
            assert not written
            return
        agent.u = agent.u + du
        norm = float(np.linalg.norm(agent.u[None], axis=1)[0])
        agent.samples.append((norm, r.copy()))
        assert written == (norm > p.s_thr)
        if written:
            (k,) = np.flatnonzero(self.state.row_end[b] == idx)
            agent.rows[int(k)] = _Row(agent.u / norm, self.t, agent.samples)
            agent.snapshot(self.t, r)
        elif self.t - agent.t0 > p.t_thr:
            agent.snapshot(self.t, r)

    @rule(
        dt=st.sampled_from([0.02, 0.1, 0.3]),
        steps=st.lists(st.tuples(*[st.integers(-4, 4)] * 3), min_size=B, max_size=B),
        dropped=st.lists(st.tuples(st.integers(0, B - 1), st.integers(0, K - 1)), max_size=2),
    )
    def move(self, dt: float, steps, dropped) -> None:
        """A control move (0.05 m grid) with a few single-reading dropouts."""
        dropout = np.zeros((B, K), dtype=np.bool_)
        for b, j in dropped:
            dropout[b, j] = True
        self._step(dt, 0.05 * np.array(steps, dtype=float), dropout)

    @rule(seed=st.integers(0, 2**16), drop_channel=st.sampled_from([None, *range(K)]))
    def explore(self, seed: int, drop_channel: int | None) -> None:
        """Agents that are not ready make their exploration move; ready ones hover."""
        q = exploration_moves(self.state, self.params, np.random.default_rng(seed))
        ready = np.isnan(q).any(axis=1)
        assert np.array_equal(ready, self.state.ready)
        dropout = np.zeros((B, K), dtype=np.bool_)
        if drop_channel is not None:
            dropout[:, drop_channel] = True
        self._step(0.1, np.where(ready[:, None], 0.0, q), dropout)

    @rule(dt=st.sampled_from([0.6, 1.0, 2.5]))
    def hover(self, dt: float) -> None:
        """No motion for a while: windows time out and rows age."""
        self._step(dt, np.zeros((B, 3)), np.zeros((B, K), dtype=np.bool_))

    @rule(agent=st.integers(0, B - 1), channel=st.integers(0, K - 1))
    def neighbour_set_changes(self, agent: int, channel: int) -> None:
        """A neighbour leaves the agent's set or (re)joins it."""
        self.present[agent, channel] = ~self.present[agent, channel]

    @precondition(lambda self: self.state.filled.any())
    @rule(mask=st.lists(st.booleans(), min_size=B, max_size=B))
    def forget(self, mask) -> None:
        m = np.array(mask)
        before = self.state
        self.state = forget_rows(self.state, m)
        self.twin = forget_rows(self.twin, m)
        for b in np.flatnonzero(m):
            self.model[b] = _Agent()
        for f in dataclasses.fields(EstimatorState):
            old, new = getattr(before, f.name), getattr(self.state, f.name)
            assert old[~m].tobytes() == new[~m].tobytes(), f.name

    # ------------------------------------------------------------------------------ invariants

    @invariant()
    def rows_match_reference_model(self) -> None:
        s = self.state
        for b, agent in enumerate(self.model):
            assert set(np.flatnonzero(s.filled[b])) == set(agent.rows)
            for k in range(3):
                if k not in agent.rows:
                    assert np.all(s.M[b, k] == 0.0) and np.all(np.isnan(s.P[b, k]))
                    continue
                row = agent.rows[k]
                assert np.array_equal(s.M[b, k], row.m)
                assert s.row_time[b, k] == row.time
                ref, tol = _reference_row(row.samples, self.params.slope)
                assert np.array_equal(np.isnan(s.P[b, k]), np.isnan(ref))
                ok = np.isfinite(ref)
                assert np.all(np.abs(s.P[b, k, ok] - ref[ok]) <= tol[ok])

    @invariant()
    def no_row_outlives_max_age(self) -> None:
        if self.params.max_age is not None and self.state.n_obs[0] > 0:
            age = self.state.t_last[:, None] - self.state.row_time
            assert not np.any(age[self.state.filled] > self.params.max_age)

    @invariant()
    def twin_sees_the_same_basis(self) -> None:
        """Readiness and M depend on motion only; complete channels agree bit for bit."""
        assert np.array_equal(self.state.M, self.twin.M)
        assert np.array_equal(self.state.ready, self.twin.ready)
        assert np.array_equal(self.state.ready, is_ready(self.state, self.params))
        for b, agent in enumerate(self.model):
            rows = list(agent.rows.values())
            for j in range(K):
                if all(np.isfinite(x[1][j]) for w in rows for x in w.samples):
                    assert self.state.P[b, :, j].tobytes() == self.twin.P[b, :, j].tobytes()

    @invariant()
    def predictions_per_channel(self) -> None:
        out = predict(self.state, U_TEST)  # (B, C, K)
        twin = predict(self.twin, U_TEST)
        nan_channel = np.isnan(self.state.P).any(axis=1)[self.state.ready]  # (ready, K)
        mixed = nan_channel.any(axis=1) & ~nan_channel.all(axis=1)
        for n_nan, mix in zip(nan_channel.sum(axis=1), mixed, strict=True):
            event(f"ready agent: {K - n_nan} channel(s) predicted, mixed={mix}")
        for b in range(B):
            if not self.state.ready[b]:
                assert np.all(np.isnan(out[b]))
                continue
            M, P = self.state.M[b], self.state.P[b]
            cond = np.linalg.cond(M)
            for j in range(K):
                if np.isnan(P[:, j]).any():
                    assert np.all(np.isnan(out[b, :, j]))
                    continue
                ref = U_TEST @ np.linalg.solve(M, P[:, j])  # this channel on its own
                tol = 64 * EPS * cond * (1.0 + np.abs(P[:, j]).max())
                np.testing.assert_allclose(out[b, :, j], ref, rtol=0, atol=tol)
                if P[:, j].tobytes() == self.twin.P[b, :, j].tobytes():
                    np.testing.assert_array_equal(out[b, :, j], twin[b, :, j])


TestLifecycleMachine = LifecycleMachine.TestCase
TestLifecycleMachine.settings = settings(TestLifecycleMachine.settings, stateful_step_count=30)


# ------------------------------------------------------------------------- helpers

ROW_MOVES = 0.4 * np.eye(3)
G = np.array([[0.6, -0.8, 0.0], [0.0, 0.6, 0.8], [0.48, 0.6, -0.64]])  # rows: unit gradients


def _linear(p: np.ndarray) -> np.ndarray:
    return np.asarray(10.0 + G @ p)


# ----------------------------------------------------------------- ageing and re-exploration


def _explored(params: EstimatorParams, gaps: list[float], seed: int):
    """One agent explores three rows at times 0.1, 0.1 + gaps[0], ... (hovering between)."""
    rng = np.random.default_rng(seed)
    s = init_state(1, 3)
    pos = np.zeros((1, 3))
    s, _ = observe(s, params, 0.0, _linear(pos[0])[None], np.zeros((1, 3)))
    times = np.cumsum([0.1, *gaps])
    for t in times:
        s, _ = observe(s, params, t - 0.05, _linear(pos[0])[None], np.zeros((1, 3)))  # hover
        q = exploration_moves(s, params, rng)
        pos = pos + q
        s, written = observe(s, params, t, _linear(pos[0])[None], q)
        assert written[0]
    assert s.ready[0]
    return s, pos, times, rng


@given(
    replacement=st.sampled_from(["paper", "weighted", "pair", "fresh"]),
    gaps=st.lists(st.floats(0.1, 1.0), min_size=2, max_size=2),
    n_expired=st.integers(1, 3),
    margin=st.floats(0.05, 2.0),
    seed=st.integers(0, 2**16),
)
def test_expiry_then_one_exploration_move_per_lost_row(
    replacement: str, gaps: list[float], n_expired: int, margin: float, seed: int
) -> None:
    max_age = sum(gaps) + margin  # nothing expires while the basis is explored
    params = EstimatorParams(replacement=replacement, w_expl=0.4, max_age=max_age)
    s, pos, times, rng = _explored(params, gaps, seed)
    t = times[n_expired - 1] + max_age + 0.02  # between two expiry times (gaps >= 0.1 s)
    s, _ = observe(s, params, t, _linear(pos[0])[None], np.zeros((1, 3)))
    assert int(s.filled.sum()) == 3 - n_expired
    assert not s.ready[0]
    assert np.all(np.isnan(predict(s, U_TEST)))
    for _ in range(n_expired):
        assert not s.ready[0]
        q = exploration_moves(s, params, rng)
        pos = pos + q
        t += 0.01
        s, written = observe(s, params, t, _linear(pos[0])[None], q)
        assert written[0]
    assert s.ready[0]
    M = s.M[0]
    # the kept rows were pairwise |cos| <= kappa_thr, the new ones are normal to them
    assert abs(np.linalg.det(M)) >= np.sqrt(1.0 - params.kappa_thr**2) - 1e-12
    if n_expired >= 2:  # rebuilt from at most one row: orthonormal
        np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-12)
    # kept and new rows together predict exactly on a linear field
    tol = 64 * EPS * np.linalg.cond(M)
    np.testing.assert_allclose(predict(s, U_TEST)[0], U_TEST @ G.T, rtol=0, atol=tol)


# ------------------------------------------------------------------ neighbour sets changing


def _fly(s, params, t, p, moves, visible):
    for m in moves:
        p = p + m
        t += 0.1
        r = np.where(visible, _linear(p), np.nan)
        s, _ = observe(s, params, t, r[None], m[None])
    return s, t, p


def test_channel_that_appears_is_nan_until_every_row_is_rewritten() -> None:
    params = EstimatorParams(replacement="paper", w_expl=0.4)
    absent = np.array([True, True, False])
    s, _ = observe(init_state(1, 3), params, 0.0, np.where(absent, 10.0, np.nan)[None], [[0, 0, 0]])
    s, t, p = _fly(s, params, 0.0, np.zeros(3), ROW_MOVES, absent)
    assert s.ready[0] and np.all(np.isnan(s.P[0, :, 2]))
    # the neighbour joins; the first window after it starts at a NaN snapshot
    s, t, p = _fly(s, params, t, p, [ROW_MOVES[0]], np.ones(3, dtype=np.bool_))
    assert np.isnan(s.P[0, 0, 2])
    for n, m in enumerate(ROW_MOVES):  # the "paper" rule overwrites the row along the move
        out = predict(s, U_TEST)[0]
        assert np.all(np.isnan(out[:, 2]))
        np.testing.assert_allclose(out[:, :2], U_TEST @ G[:2].T, atol=1e-12)
        s, t, p = _fly(s, params, t, p, [m], np.ones(3, dtype=np.bool_))
        assert np.isfinite(s.P[0, : n + 1, 2]).all()
    np.testing.assert_allclose(predict(s, U_TEST)[0], U_TEST @ G.T, atol=1e-12)


def test_channel_that_disappears_keeps_its_old_rows_until_they_are_rewritten() -> None:
    params = EstimatorParams(replacement="paper", w_expl=0.4)
    s, _ = observe(init_state(1, 3), params, 0.0, _linear(np.zeros(3))[None], [[0, 0, 0]])
    s, t, p = _fly(s, params, 0.0, np.zeros(3), ROW_MOVES, np.ones(3, dtype=np.bool_))
    gone = np.array([True, False, True])
    s, t, p = _fly(s, params, t, p, [0.05 * ROW_MOVES[1]], gone)  # short: no row written
    # stale rows still predict channel 1: the caller sees its range is NaN
    np.testing.assert_allclose(predict(s, U_TEST)[0], U_TEST @ G.T, atol=1e-12)
    s, t, p = _fly(s, params, t, p, [-ROW_MOVES[1]], gone)  # rewrites row 1 without it
    assert np.isnan(s.P[0, 1, 1]) and np.isfinite(s.P[0, [0, 2], 1]).all()
    out = predict(s, U_TEST)[0]
    assert np.all(np.isnan(out[:, 1]))
    np.testing.assert_allclose(out[:, [0, 2]], U_TEST @ G[[0, 2]].T, atol=1e-12)


def _appears_then_line_flight(max_age: float | None, n_legs: int):
    """Basis explored without channel 2; it appears; then back-and-forth flight along x.

    With ``max_age``, whenever the basis expires the agent makes its exploration moves.
    """
    params = EstimatorParams(replacement="pair", w_expl=0.4, max_age=max_age)
    rng = np.random.default_rng(3)
    vis = np.array([True, True, False])
    s, _ = observe(init_state(1, 3), params, 0.0, np.where(vis, 10.0, np.nan)[None], [[0, 0, 0]])
    s, t, p = _fly(s, params, 0.0, np.zeros(3), ROW_MOVES, vis)
    everything = np.ones(3, dtype=np.bool_)
    for leg in range(n_legs):
        q = exploration_moves(s, params, rng)[0]
        move = (-1) ** leg * ROW_MOVES[0] if np.isnan(q).any() else q
        s, t, p = _fly(s, params, t, p, [move], everything)
    return s


def test_ageing_makes_a_new_channel_predictable() -> None:
    s = _appears_then_line_flight(max_age=2.0, n_legs=40)  # 4 s of flight
    out = predict(s, U_TEST)[0]
    np.testing.assert_allclose(out, U_TEST @ G.T, atol=1e-12)


@pytest.mark.xfail(
    strict=True,
    reason="seed 2.2 says exploration is needed only initially; a neighbour that joins later "
    "stays unpredictable while control moves span fewer than three directions",
)
def test_seed_claim_control_moves_refresh_a_new_channel() -> None:
    s = _appears_then_line_flight(max_age=None, n_legs=200)  # 20 s along one line
    assert np.all(np.isfinite(predict(s, U_TEST)[0, :, 2]))
