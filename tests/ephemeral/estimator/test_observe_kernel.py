"""The numba backend of observe (ephemeral.estimator._observe_kernel) against the numpy path."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ephemeral.estimator import (
    EstimatorParams,
    EstimatorState,
    _observe_kernel,
    exploration_moves,
    init_state,
    observe,
)
from ephemeral.estimator.explore import GEOMETRIC_RULES, _exploration_numpy

pytest.importorskip("numba")

FIELDS = [f.name for f in dataclasses.fields(EstimatorState)]
RULES = ["paper", "weighted", "pair", "fresh"]
SLOPES = ["difference", "lsq", "lsq-index"]


def _assert_same_bits(a: EstimatorState, b: EstimatorState) -> None:
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), name  # NaN payloads and signed zeros included


def _fly(params: EstimatorParams, seed: int, b: int, k: int, n_steps: int) -> dict[str, int]:
    """Drive both backends from the same states with mixed moves; count what happened.

    Moves: exploration steps (scaled so that some stay under ``s_thr``), random walks, hovers;
    time steps include 0 (repeated time stamps) and jumps past ``t_thr`` and ``max_age``;
    readings: 15 % missing at random, and a channel missing for whole stretches.
    """
    rng = np.random.default_rng(seed)
    state = init_state(b, k)
    t = 0.0
    seen = {"written": 0, "ready": 0, "timeout_or_age": 0}
    for step in range(n_steps):
        dt = float(rng.choice([0.0, 0.05, 0.1, 0.7, 2.5], p=[0.1, 0.4, 0.3, 0.15, 0.05]))
        t += dt
        gen_np, gen_nb = np.random.default_rng(step), np.random.default_rng(step)
        q = exploration_moves(state, params, gen_np, backend="numpy")
        q_nb = exploration_moves(state, params, gen_nb, backend="numba")
        assert q.tobytes() == q_nb.tobytes()
        assert gen_np.random() == gen_nb.random()  # the generators advanced alike
        walk = rng.normal(0.0, 0.15, (b, 3))
        du = np.where(np.isnan(q), walk, q) * rng.choice([0.0, 0.3, 0.9, 1.05], (b, 1))
        r = rng.uniform(0.0, 6.0, (b, k))
        r[rng.random((b, k)) < 0.15] = np.nan
        if (step // 20) % 2:
            r[:, -1] = np.nan
        expected, w_np = observe(state, params, t, r, du, backend="numpy")
        got, w_nb = observe(state, params, t, r, du, backend="numba")
        assert np.array_equal(w_np, w_nb)
        _assert_same_bits(expected, got)
        seen["written"] += int(w_np.sum())
        seen["ready"] += int(expected.ready.sum())
        seen["timeout_or_age"] += int(dt > params.t_thr)
        state = expected
    return seen


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("slope", SLOPES)
@pytest.mark.parametrize("max_age", [None, 1.2])
def test_numba_step_is_bit_identical_to_numpy(rule: str, slope: str, max_age: float | None) -> None:
    params = EstimatorParams(replacement=rule, slope=slope, max_age=max_age)
    seen = _fly(params, seed=len(rule) + 7 * len(slope), b=24, k=5, n_steps=120)
    # the trajectories exercise writes, ready bases and timeouts, not just snapshots
    assert seen["written"] > 100 and seen["ready"] > 100 and seen["timeout_or_age"] > 5


@pytest.mark.slow
@settings(deadline=None)
@given(
    rule=st.sampled_from(RULES),
    slope=st.sampled_from(SLOPES),
    max_age=st.sampled_from([None, 0.4, 3.0]),
    s_thr=st.floats(0.05, 0.5),
    kappa_thr=st.floats(0.3, 0.99),
    det_min=st.floats(0.0, 0.9),
    seed=st.integers(0, 2**16),
    k=st.integers(1, 4),
)
def test_numba_matches_numpy_for_any_parameters(
    rule: str,
    slope: str,
    max_age: float | None,
    s_thr: float,
    kappa_thr: float,
    det_min: float,
    seed: int,
    k: int,
) -> None:
    params = EstimatorParams(
        s_thr=s_thr,
        kappa_thr=kappa_thr,
        det_min=det_min,
        replacement=rule,
        slope=slope,
        max_age=max_age,
    )
    _fly(params, seed, b=6, k=k, n_steps=40)


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("slope", SLOPES)
def test_authors_readiness_and_exploration_rules_are_bit_identical(rule: str, slope: str) -> None:
    """The ``"similarity-span"`` readiness and ``"first-dissimilar"`` exploration, compiled."""
    params = EstimatorParams(
        replacement=rule, slope=slope, max_age=1.2, readiness="similarity-span",
        exploration="first-dissimilar",
    )  # fmt: skip
    seen = _fly(params, seed=11 + len(rule), b=24, k=4, n_steps=120)
    assert seen["written"] > 100 and seen["ready"] > 50


def test_lsq_window_with_coincident_samples_falls_back_identically() -> None:
    """Windows whose samples all sit at one |u| (S_xx ~ 0) and windows of < 3 samples."""
    for slope in SLOPES:
        params = EstimatorParams(slope=slope, s_thr=0.3)
        s = init_state(2, 2)
        s, _ = observe(s, params, 0.0, [[1.0, 2.0], [1.0, np.nan]], np.zeros((2, 3)))
        for i, du in enumerate(([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.31, 0.0, 0.0])):
            args = (params, 0.1 * (i + 1), [[1.1, 2.2], [0.9, 3.0]], np.array([du, du]))
            a, wa = observe(s, *args, backend="numpy")
            b, wb = observe(s, *args, backend="numba")
            _assert_same_bits(a, b)
            assert np.array_equal(wa, wb)
            s = a
        assert s.filled[:, 0].all()


@pytest.mark.parametrize("rule", RULES)
def test_exploration_fallbacks_are_bit_identical(rule: str) -> None:
    """Vanishing cross products: a repeated row (a x b = 0) and draws along the row (a x r = 0).

    Agents: 0 two equal rows; 1 two opposite rows; 2 one row along z; 3 a full basis with a
    repeated row; 4 one row along a diagonal. The draw is chosen as the first row itself
    (exactly parallel), a multiple of it, or a random direction.
    """
    params = EstimatorParams(replacement=rule)
    rows = np.full((5, 3), np.nan)
    M = np.zeros((5, 3, 3))
    d = np.array([0.6, 0.0, 0.8])
    M[0, :2] = d
    M[1, 0], M[1, 1] = d, -d
    M[2, 0] = [0.0, 0.0, 1.0]
    M[3] = np.array([d, d, [0.0, 1.0, 0.0]])
    M[4, 0] = np.ones(3) / np.sqrt(3.0)
    rows[0, :2] = rows[1, :2] = rows[2, 0] = rows[4, 0] = 1.0
    rows[3] = [1.0, 2.0, 3.0]
    state = dataclasses.replace(
        init_state(5, 1),
        M=M,
        row_time=rows,
        row_end=np.where(np.isnan(rows), -1, np.arange(3)[None, :]),
    )
    kernel = _observe_kernel.get_exploration_kernel()
    wp = np.array([params.w_expl, params.kappa_thr, params.det_min, params.span_min])
    for r in (M[:, 0].copy(), -2.5 * M[:, 0], np.random.default_rng(1).normal(size=(5, 3))):
        expected = _exploration_numpy(state, params, r)
        out = np.empty((5, 3))
        geometric = rule in GEOMETRIC_RULES
        kernel(state.M, state.row_time, state.row_end, r, wp, geometric, False, False, out)
        assert out.tobytes() == expected.tobytes()
        ok = ~np.isnan(expected).any(axis=1)
        assert np.allclose(np.linalg.norm(expected[ok], axis=1), params.w_expl)


def test_numba_leaves_the_input_state_alone_and_returns_read_only_arrays() -> None:
    params = EstimatorParams()
    s, _ = observe(init_state(3, 2), params, 0.0, np.ones((3, 2)), np.zeros((3, 3)))
    before = {name: getattr(s, name).copy() for name in FIELDS}
    new, _ = observe(s, params, 0.1, np.full((3, 2), 0.5), np.full((3, 3), 0.3), backend="numba")
    numpy_state, _ = observe(s, params, 0.1, np.full((3, 2), 0.5), np.full((3, 3), 0.3))
    for name in FIELDS:
        assert getattr(s, name).tobytes() == before[name].tobytes(), name
        assert not getattr(new, name).flags.writeable, name
        assert not getattr(numpy_state, name).flags.writeable, name
    assert list(vars(new)) == list(vars(numpy_state)) == FIELDS  # no field more, none less
    assert new.filled[:, 0].all()


def test_uncompiled_kernel_source_agrees_with_numpy() -> None:
    """observe_py run as Python (the source numba compiles) gives the numpy result."""
    params = EstimatorParams(replacement="weighted", slope="lsq", max_age=0.5)
    s = init_state(2, 3)
    rng = np.random.default_rng(3)
    for i in range(12):
        t, r, du = 0.1 * i, rng.uniform(0.0, 3.0, (2, 3)), rng.normal(0.0, 0.2, (2, 3))
        expected, written = observe(s, params, t, r, du, backend="numpy")
        arrays = [getattr(s, name).copy() for name in FIELDS]
        wp = np.array([params.s_thr, params.t_thr, params.kappa_thr, params.det_min, 0.5, 0.01])
        out = np.empty(2, dtype=np.bool_)
        kernel: Callable[..., None] = _observe_kernel.observe_py  # run as Python
        kernel(*arrays, np.full(2, t), r, du, wp, 1, 1, False, out)
        for name, value in zip(FIELDS, arrays, strict=True):
            assert value.tobytes() == getattr(expected, name).tobytes(), name
        assert np.array_equal(out, written)
        s = expected


def test_unknown_backend_raises_and_numba_is_optional(monkeypatch: pytest.MonkeyPatch) -> None:
    params = EstimatorParams()
    s = init_state(1, 1)
    with pytest.raises(ValueError, match="backend must be one of"):
        observe(s, params, 0.0, [[1.0]], [[0.0, 0.0, 0.0]], backend="fortran")
    monkeypatch.setattr(_observe_kernel, "NUMBA_AVAILABLE", False)

    def no_kernel() -> None:
        raise AssertionError("the compiled kernel must not be used without numba")

    monkeypatch.setattr(_observe_kernel, "get_kernel", no_kernel)
    monkeypatch.setattr(_observe_kernel, "get_exploration_kernel", no_kernel)
    q = exploration_moves(s, params, np.random.default_rng(0))  # numpy, via "auto"
    assert np.linalg.norm(q) == pytest.approx(params.w_expl)
    with pytest.raises(ImportError, match="needs numba"):
        observe(s, params, 0.0, [[1.0]], [[0.0, 0.0, 0.0]], backend="numba")
    with pytest.raises(ImportError, match="needs numba"):
        exploration_moves(s, params, np.random.default_rng(0), backend="numba")
    with pytest.raises(ValueError, match="backend must be one of"):
        exploration_moves(s, params, np.random.default_rng(0), backend="")
    auto, _ = observe(s, params, 0.0, [[1.0]], [[0.0, 0.0, 0.0]])  # falls back to numpy
    assert auto.t0.tolist() == [0.0] and auto.d0.tolist() == [[1.0]]
