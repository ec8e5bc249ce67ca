"""The numba backend of select (ephemeral.decision._select_kernel) against the numpy path."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ephemeral.decision import _select_kernel
from ephemeral.decision._fastpath import select_linear_checked as _select_linear_validated
from ephemeral.decision.candidates import (
    ChannelLayout,
    candidate_set,
    linear_change,
    select,
    select_linear,
)
from ephemeral.decision.costs import CASES, SEPARATION_FLOORS, CostModel, CostWeights

pytest.importorskip("numba")

Q = candidate_set(0.07, 6)


def _problem(
    rng: np.random.Generator, b: int, layout: ChannelLayout
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Random ranges (some in the floor zone, some unknown), gradients, masks, altitudes."""
    k = layout.n_channels
    ranges = rng.uniform(0.0, 5.0, (b, k))
    ranges[rng.random((b, k)) < 0.15] = np.nan
    grad = rng.normal(0.0, 0.7, (b, 3, k))
    grad[rng.random((b, 1, k)).repeat(3, axis=1) < 0.1] = np.nan  # channels that cannot predict
    grad[rng.random(b) < 0.1] = np.nan  # agents that cannot predict
    mask = rng.random((b, layout.n_neighbours)) < 0.8
    z = rng.uniform(0.0, 9.0, b)
    return ranges, grad, mask, z, linear_change(Q, grad)


def _assert_same(a: object, b: object) -> None:
    for name in ("index", "move", "cost", "predicted"):
        x, y = getattr(a, name), getattr(b, name)
        if name == "cost":
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=0.0)
        else:
            np.testing.assert_array_equal(x, y)


@given(
    seed=st.integers(0, 2**32 - 1),
    case=st.sampled_from(CASES),
    floor=st.sampled_from(SEPARATION_FLOORS),
    h=st.integers(0, 6),
    n_t=st.integers(0, 2),
    n_o=st.integers(0, 2),
    veto=st.sampled_from([None, 0.0, 1.0, 3.0]),
    calm_on=st.booleans(),
    obstacles_on=st.booleans(),
    floor_on=st.booleans(),
)
def test_numba_matches_numpy(
    seed: int, case: str, floor: str, h: int, n_t: int, n_o: int, veto: float | None,
    calm_on: bool, obstacles_on: bool, floor_on: bool,
) -> None:  # fmt: skip
    rng = np.random.default_rng(seed)
    layout = ChannelLayout(h, n_t, n_o)
    ranges, grad, mask, z, change = _problem(rng, 5, layout)
    change[rng.random(change.shape) < 0.05] = np.nan
    w_floor = 400.0 if floor_on and case != "MARITIME" else 0.0  # some z in its ramp zone
    w = CostWeights(separation_floor=floor, w_calm=50.0, r_obs=0.3, w_floor=w_floor,
                    z_floor=1.0)  # fmt: skip
    model = CostModel(case, w, use_calm=calm_on, use_obstacles=obstacles_on)
    kw = {"z": z, "veto_distance": veto}
    _assert_same(select(model, layout, Q, change, ranges, mask, backend="numba", **kw),
                 select(model, layout, Q, change, ranges, mask, backend="numpy", **kw))
    lin = select_linear(model, layout, Q, grad, ranges, mask, backend="numba", **kw)
    _assert_same(lin, select_linear(model, layout, Q, grad, ranges, mask, backend="numpy", **kw))
    # select_linear is select on the linear prediction
    _assert_same(lin, select(model, layout, Q, linear_change(Q, grad), ranges, mask,
                             backend="numba", **kw))


@given(
    seed=st.integers(0, 2**32 - 1),
    case=st.sampled_from(CASES),
    h=st.integers(0, 6),
    veto=st.sampled_from([None, 1.0]),
    backend=st.sampled_from(["numba", "numpy"]),
)
def test_validated_path_is_select_linear(
    seed: int, case: str, h: int, veto: float | None, backend: str
) -> None:
    # the agent's path, which skips the checks its caller made, selects what the public one does
    rng = np.random.default_rng(seed)
    layout = ChannelLayout(h, 1)
    ranges, grad, mask, z, _ = _problem(rng, 7, layout)
    model = CostModel(case)
    public = select_linear(model, layout, Q, grad, ranges, mask, z=z, veto_distance=veto,
                           backend=backend)  # fmt: skip
    inner = _select_linear_validated(model, layout, Q, grad, ranges, mask, z, veto, backend)
    for name in ("index", "move", "cost", "predicted"):
        np.testing.assert_array_equal(getattr(inner, name), getattr(public, name))


def test_validated_path_still_checks_altitude_and_veto() -> None:
    rng = np.random.default_rng(3)
    layout = ChannelLayout(2, 1)
    ranges, grad, mask, _, _ = _problem(rng, 3, layout)
    with pytest.raises(ValueError, match="altitude"):
        _select_linear_validated(CostModel("AERIAL-G"), layout, Q, grad, ranges, mask, None,
                                 None, "numpy")  # fmt: skip
    with pytest.raises(ValueError, match="veto_distance"):
        _select_linear_validated(CostModel(), layout, Q, grad, ranges, mask, None, -1.0, "numpy")


@pytest.mark.slow
@pytest.mark.parametrize("floor", SEPARATION_FLOORS)
def test_flock_sized_batch_matches(floor: str) -> None:
    # 64 runs of 15 drones: every neighbour close (many candidates in the floor zone)
    rng = np.random.default_rng(11)
    layout = ChannelLayout(14)
    ranges, _, mask, _, change = _problem(rng, 960, layout)
    ranges[:, :14] = rng.uniform(0.5, 3.0, (960, 14))
    model = CostModel(weights=CostWeights(separation_floor=floor))
    fast = select(model, layout, Q, change, ranges, mask, backend="numba")
    _assert_same(fast, select(model, layout, Q, change, ranges, mask, backend="numpy"))
    _assert_same(fast, select(model, layout, Q, change, ranges, mask))  # "auto"


def test_ties_and_all_vetoed_agents() -> None:
    layout = ChannelLayout(2)
    # no information: every candidate costs the same and the last (zero) move wins
    zero = np.zeros((2, Q.shape[0], 3))
    ranges = np.full((2, 3), 2.0)
    mask = np.ones((2, 2), bool)
    for backend in ("numba", "numpy"):
        sel = select(CostModel(), layout, Q, zero, ranges, mask, backend=backend)
        assert (sel.index == Q.shape[0] - 1).all()
    # every candidate vetoed: the largest predicted minimum range wins, cost inf
    rng = np.random.default_rng(2)
    change = rng.normal(0.0, 0.1, (2, Q.shape[0], 3))
    fast = select(CostModel(), layout, Q, change, ranges, mask, veto_distance=5.0,
                  backend="numba")
    slow = select(CostModel(), layout, Q, change, ranges, mask, veto_distance=5.0,
                  backend="numpy")
    _assert_same(fast, slow)
    assert np.isinf(fast.cost).all()
    nearest = (ranges[:, None, :2] + change[:, :, :2]).min(axis=-1)
    np.testing.assert_array_equal(fast.index, nearest.shape[1] - 1 - np.argmax(
        nearest[:, ::-1], axis=1))


def test_rejections_match() -> None:
    layout = ChannelLayout(1)
    change = np.zeros((1, Q.shape[0], 2))
    change[0, 3, 1] = np.inf
    for backend in ("numba", "numpy"):
        with pytest.raises(ValueError, match="infinite"):
            select(CostModel(), layout, Q, change, [[2.0, 3.0]], [[True]], backend=backend)
        grad = np.zeros((1, 3, 2))
        grad[0, 1, 0] = np.inf
        with pytest.raises(ValueError, match="infinite"):
            select_linear(CostModel(), layout, Q, grad, [[2.0, 3.0]], [[True]],
                          backend=backend)
    with pytest.raises(ValueError, match="backend"):
        select(CostModel(), layout, Q, np.zeros((1, Q.shape[0], 2)), [[2.0, 3.0]], [[True]],
               backend="cuda")
    with pytest.raises(ValueError, match="gradient"):
        select_linear(CostModel(), layout, Q, np.zeros((1, 2, 2)), [[2.0, 3.0]], [[True]])


def test_without_numba(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_select_kernel, "NUMBA_AVAILABLE", False)
    layout = ChannelLayout(1)
    change = np.random.default_rng(3).normal(0.0, 0.1, (2, Q.shape[0], 2))
    args = (CostModel(), layout, Q, change, [[2.0, 3.0], [1.0, 4.0]], [[True], [True]])
    with pytest.raises(ImportError, match="numba"):
        select(*args, backend="numba")
    _assert_same(select(*args), select(*args, backend="numpy"))


@pytest.mark.slow
def test_pure_python_kernel_is_the_compiled_one() -> None:
    # the uncompiled loop (what numba compiles) gives the same result: no numba-only semantics
    rng = np.random.default_rng(4)
    layout = ChannelLayout(3, 1, 1)
    ranges, _, mask, z, change = _problem(rng, 3, layout)
    model = CostModel("AERIAL-G")
    sel = select(model, layout, Q, change, ranges, mask, z=z, backend="numba")
    x0, value, slope = model.weights.floor_constants
    w = model.weights
    wp = np.array([w.w_coh, w.w_sep, w.w_tar, w.w_elev, w.w_obs, w.sep_offset, w.r_obs,
                   w.r_drone, w.zeta_elev, x0, value, slope, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0,
                   w.w_floor, w.z_floor, float(model.uses_floor)])
    assert len(wp) == len(_select_kernel.PARAM_INDEX)
    index = np.empty(3, dtype=np.intp)
    cost = np.empty(3)
    status = _select_kernel.select_py(Q, change, np.zeros((0, 3, 0)), False, ranges, mask, z,
                                      np.zeros(Q.shape[0]), 3, 1, wp, index, cost)
    assert status == 0
    np.testing.assert_array_equal(index, sel.index)
    np.testing.assert_allclose(cost, sel.cost, rtol=1e-12)
