"""Stateful property test of BasisEstimator: observe / explore / predict / forget in any order.

The lifecycle against an exact reference model (ageing, dropouts, changing neighbour sets)
is checked by the batched machine in ``tests/test_estimator_lifecycle.py``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import event
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule

from ephemeral.errors import NotReadyError, ShapeError
from ephemeral.estimator import (
    BasisEstimator,
    EstimatorParams,
    EstimatorState,
    exploration_moves,
    is_ready,
)
from ephemeral.estimator._observe_kernel import NUMBA_AVAILABLE

K = 3  # channel 0 is always measured; channels 1, 2 may be missing
finite = st.floats(-1.0, 1.0, allow_nan=False, width=64)


def _state_copy(state: EstimatorState) -> dict[str, np.ndarray]:
    return {f.name: getattr(state, f.name).copy() for f in dataclasses.fields(EstimatorState)}


class EstimatorMachine(RuleBasedStateMachine):
    @initialize(
        replacement=st.sampled_from(["paper", "weighted", "pair", "fresh"]),
        slope=st.sampled_from(["difference", "lsq"]),
        max_age=st.sampled_from([None, 1.5]),
    )
    def start(self, replacement: str, slope: str, max_age: float | None) -> None:
        self.params = EstimatorParams(
            replacement=replacement, slope=slope, max_age=max_age, w_expl=0.4
        )
        self.est = BasisEstimator(K, self.params)
        self.t = 0.0
        self.pos = np.zeros(3)
        self.targets = np.array([[4.0, 1.0, 0.0], [-2.0, 3.0, 1.0], [0.0, -5.0, 2.0]])
        self.nan_channels: set[int] = set()
        self.prev_filled = 0
        self.aged = False

    def _ranges(self, drop: list[bool]) -> np.ndarray:
        r = np.linalg.norm(self.targets - self.pos, axis=1)
        for j in (1, 2):
            if drop[j - 1]:
                r[j] = np.nan
                self.nan_channels.add(j)
        return r

    def _observe(self, dt: float, move: np.ndarray, drop: list[bool]) -> None:
        self.t += dt
        self.pos = self.pos + move
        age = self.t - self.est.state.row_time[0]
        self.aged = self.params.max_age is not None and bool(np.any(age > self.params.max_age))
        self.est.observe(self.t, self._ranges(drop), move)

    @rule(
        dt=st.sampled_from([0.0, 0.02, 0.1, 0.3, 0.8]),
        move=st.tuples(finite, finite, finite),
        scale=st.sampled_from([0.0, 0.05, 0.2, 0.5]),
        drop=st.lists(st.booleans(), min_size=2, max_size=2),
    )
    def observe(self, dt: float, move: tuple[float, float, float], scale: float, drop) -> None:
        self._observe(dt, scale * np.array(move), drop)

    @rule(seed=st.integers(0, 2**16), drop=st.lists(st.booleans(), min_size=2, max_size=2))
    def explore(self, seed: int, drop) -> None:
        q = self.est.exploration_action(np.random.default_rng(seed))
        assert (q is None) == self.est.ready
        if q is not None:
            assert np.linalg.norm(q) == pytest.approx(self.params.w_expl)
            self._observe(0.1, q, drop)

    @rule(U=st.lists(st.tuples(finite, finite, finite), min_size=1, max_size=4))
    def predict(self, U) -> None:
        u = np.array(U)
        event(f"predict when ready={self.est.ready}")
        if self.est.ready:
            out = self.est.predict(u)
            assert out.shape == (len(U), K)
            assert np.all(np.isfinite(out[:, 0]))
            var = self.est.predict_covariance(u, sigma_range=0.1, sigma_disp=0.01)
            assert np.all(var[:, 0] >= 0.0)
        else:
            with pytest.raises(NotReadyError):
                self.est.predict(u)

    @rule()
    def forget(self) -> None:
        t_last = self.est.state.t_last.copy()
        self.est.forget()
        assert not self.est.ready and not self.est.filled.any()
        assert np.array_equal(self.est.state.t_last, t_last, equal_nan=True)
        self.prev_filled = 0

    @rule(
        kind=st.sampled_from(["shape_r", "shape_du", "nan_t", "back_t", "nan_du", "neg_r", "inf_r"])
    )
    def rejected_observe(self, kind: str) -> None:
        before = _state_copy(self.est.state)
        r = np.ones(K)
        du = np.zeros(3)
        t = self.t + 0.1
        exc: type[Exception] = ValueError
        if kind == "shape_r":
            r, exc = np.ones(K + 1), ShapeError
        elif kind == "shape_du":
            du, exc = np.zeros(2), ShapeError
        elif kind == "nan_t":
            t = np.nan
        elif kind == "back_t":
            t = self.t - 0.1
            if not self.est.state.n_obs[0]:
                return
        elif kind == "nan_du":
            du = np.array([0.0, np.nan, 0.0])
        elif kind == "neg_r":
            r[1] = -0.5
        else:
            r[0] = np.inf
        with pytest.raises(exc):
            self.est.observe(t, r, du)
        after = _state_copy(self.est.state)
        for name, value in before.items():
            assert np.array_equal(value, after[name], equal_nan=True), name

    @invariant()
    def rows_are_unit_or_empty(self) -> None:
        norms = np.linalg.norm(self.est.M, axis=1)
        filled = self.est.filled
        assert np.allclose(norms[filled], 1.0, atol=1e-12)
        assert np.all(norms[~filled] == 0.0)
        assert np.all(np.isnan(self.est.P[~filled]))

    @invariant()
    def filled_count_only_drops_by_ageing(self) -> None:
        n = int(self.est.filled.sum())
        assert n >= self.prev_filled or self.aged
        self.prev_filled = n

    @invariant()
    def p_finite_where_readings_finite(self) -> None:
        filled = self.est.filled
        assert np.all(np.isfinite(self.est.P[filled, 0]))
        for j in (1, 2):
            if j not in self.nan_channels:
                assert np.all(np.isfinite(self.est.P[filled, j]))

    @invariant()
    def ready_iff_exploration_is_nan(self) -> None:
        state = self.est.state
        q = exploration_moves(state, self.params, np.random.default_rng(0), backend="numpy")
        if NUMBA_AVAILABLE:  # the compiled exploration gives the same bits
            q_nb = exploration_moves(state, self.params, np.random.default_rng(0), backend="numba")
            assert q_nb.tobytes() == q.tobytes()
        ready = is_ready(state, self.params)
        assert np.array_equal(np.isnan(q).any(axis=1), ready)
        assert np.array_equal(np.isnan(q).all(axis=1), ready)
        assert np.array_equal(state.ready, ready)
        assert self.est.ready == bool(ready[0])


TestEstimatorMachine = EstimatorMachine.TestCase
