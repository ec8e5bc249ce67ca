"""Candidate set (Eqs. 26-27), selection (Eqs. 28-30), the veto layer and the oracle."""

from __future__ import annotations

from itertools import product

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ephemeral.decision.candidates import ChannelLayout, candidate_set, oracle_change, select
from ephemeral.decision.costs import CostModel, CostWeights
from ephemeral.errors import ShapeError

Q = candidate_set(0.07, 6)
MODEL = CostModel()


def test_candidate_set_order_and_shells() -> None:
    q = candidate_set(0.1, 3)
    assert q.shape == (79, 3)
    assert np.all(q[-1] == 0.0)
    dirs = [v for v in product((-1, 0, 1), repeat=3) if v != (0, 0, 0)]
    for n in range(3):
        for i, v in enumerate(dirs):
            expected = 0.1 * (n + 1) * np.array(v) / np.linalg.norm(v)
            np.testing.assert_allclose(q[26 * n + i], expected, rtol=1e-15, atol=1e-17)
    assert candidate_set(0.07, 6).shape == (157, 3)


@pytest.mark.parametrize("eps_q, n_q", [(0.0, 1), (-0.1, 2), (float("nan"), 1), (0.1, 0),
                                        (0.1, 1.5)])
def test_candidate_set_rejects_bad_parameters(eps_q: float, n_q: int) -> None:
    with pytest.raises(ValueError):
        candidate_set(eps_q, n_q)


def test_layout_validation() -> None:
    assert ChannelLayout(3, 1, 2).n_channels == 6
    for bad in ({"n_neighbours": -1}, {"n_neighbours": 2, "n_targets": -1},
                {"n_neighbours": 1.5}):
        with pytest.raises(ValueError):
            ChannelLayout(**bad)


def _reference_select(model: CostModel, h: int, q: np.ndarray, change: np.ndarray,
                      ranges: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Loop over agents and candidates with the equations written out (AERIAL-A)."""
    w = model.weights
    a = 2 * w.r_drone + w.chi_sep
    out = []
    for b in range(ranges.shape[0]):
        best, best_i = np.inf, -1
        for c in range(q.shape[0]):
            members = [j for j in range(h) if mask[b, j] and np.isfinite(ranges[b, j])]
            d = np.array([ranges[b, j] + np.nan_to_num(change[b, c, j]) for j in members])
            cost = 0.0
            if members:
                cost += w.w_coh * np.mean(d**2)
                x = d - a
                x0 = w.zero_hat
                if w.separation_floor == "flat":
                    barrier = 1 / np.maximum(x, x0) ** 2
                else:  # tangent line of 1/x^2 at x0 below x0
                    barrier = np.where(x > x0, 1 / np.maximum(x, x0) ** 2,
                                       1 / x0**2 + 2 / x0**3 * (x0 - x))
                cost += w.w_sep * np.mean(barrier)
            if np.isfinite(ranges[b, h]):
                cost += w.w_tar * (ranges[b, h] + np.nan_to_num(change[b, c, h]))
            if cost <= best:  # "<=": the last minimum wins
                best, best_i = cost, c
        out.append(best_i)
    return np.array(out)


@pytest.mark.parametrize("floor", ["flat", "ramp"])
@given(seed=st.integers(0, 2**32 - 1), b=st.integers(1, 4), h=st.integers(0, 5))
def test_select_matches_reference_loop(floor: str, seed: int, b: int, h: int) -> None:
    model = CostModel(weights=CostWeights(separation_floor=floor))
    rng = np.random.default_rng(seed)
    q = candidate_set(0.1, 2)
    ranges = rng.uniform(1.0, 6.0, (b, h + 1))
    ranges[rng.random((b, h + 1)) < 0.15] = np.nan
    change = rng.normal(0.0, 0.2, (b, q.shape[0], h + 1))
    change[rng.random(change.shape) < 0.1] = np.nan
    mask = rng.random((b, h)) < 0.8
    sel = select(model, ChannelLayout(h), q, change, ranges, mask, backend="numpy")
    np.testing.assert_array_equal(sel.index, _reference_select(model, h, q, change, ranges, mask))
    np.testing.assert_array_equal(sel.move, q[sel.index])


@pytest.mark.slow
def test_ties_go_to_the_last_candidate() -> None:
    # no channel information at all: every candidate costs the same, the zero move wins
    sel = select(MODEL, ChannelLayout(2), Q, np.zeros((3, 157, 3)), np.full((3, 3), 2.0),
                 np.ones((3, 2), bool))
    assert np.all(sel.index == 156) and np.all(sel.move == 0.0)
    # two candidates share the best target change: the later one wins
    change = np.zeros((1, 157, 1))
    change[0, [4, 90], 0] = -1.0
    sel = select(MODEL, ChannelLayout(0), Q, change, [[3.0]], np.zeros((1, 0), bool))
    assert int(sel.index[0]) == 90


def test_nan_prediction_with_known_range_means_zero_change() -> None:
    rng = np.random.default_rng(1)
    change = rng.normal(0, 0.2, (2, 157, 3))
    ranges = np.array([[2.0, 3.0, 4.0], [2.5, 3.5, 1.0]])
    nan_change = change.copy()
    nan_change[:, :, 1] = np.nan
    zero_change = change.copy()
    zero_change[:, :, 1] = 0.0
    mask = np.ones((2, 2), bool)
    a = select(MODEL, ChannelLayout(2), Q, nan_change, ranges, mask)
    b = select(MODEL, ChannelLayout(2), Q, zero_change, ranges, mask)
    np.testing.assert_array_equal(a.index, b.index)


def test_unknown_range_is_not_a_neighbour() -> None:
    rng = np.random.default_rng(2)
    change = rng.normal(0, 0.2, (1, 157, 3))
    ranges = np.array([[2.0, np.nan, 4.0]])
    a = select(MODEL, ChannelLayout(2), Q, change, ranges, np.ones((1, 2), bool))
    b = select(MODEL, ChannelLayout(1), Q, change[:, :, [0, 2]], ranges[:, [0, 2]],
               np.ones((1, 1), bool))
    np.testing.assert_array_equal(a.index, b.index)
    assert np.isnan(a.predicted[0, 1])


def test_altitude_cases_use_the_vertical_component() -> None:
    # no neighbours, no target information: only the elevation term acts
    w = CostWeights(zeta_elev=5.0)
    change = np.zeros((2, 157, 1))
    ranges = np.full((2, 1), np.nan)
    no_nb = np.zeros((2, 0), bool)
    for case, z, up in (("AERIAL-G", [3.0, 7.0], [True, False]),
                        ("MARITIME", [3.0, 7.0], [False, True])):
        sel = select(CostModel(case, w), ChannelLayout(0), Q, change, ranges, no_nb, z=z)
        np.testing.assert_allclose(np.abs(sel.move[:, 2]), 0.42, rtol=1e-12)
        assert ((sel.move[:, 2] > 0) == np.array(up)).all()
    with pytest.raises(ValueError, match="altitude"):
        select(CostModel("AERIAL-G"), ChannelLayout(0), Q, change, ranges, no_nb)


def test_veto_excludes_close_candidates() -> None:
    # neighbour at 1 m along +x, target pulling hard towards +x (behind the neighbour)
    p_self = np.zeros((1, 3))
    p_ch = np.array([[[1.0, 0, 0], [10.0, 0, 0]]])
    change = oracle_change(p_self, p_ch, Q)
    ranges = np.array([[1.0, 10.0]])
    weights = CostWeights(w_coh=0.0, w_sep=0.0)
    plain = select(CostModel(weights=weights), ChannelLayout(1), Q, change, ranges, [[True]])
    assert plain.predicted[0, 0] < 0.8
    vetoed = select(CostModel(weights=weights), ChannelLayout(1), Q, change, ranges, [[True]],
                    veto_distance=0.8)
    assert vetoed.predicted[0, 0] >= 0.8
    # it is the best among the admissible ones
    admissible = (ranges[0, 0] + change[0, :, 0]) >= 0.8
    target_hat = ranges[0, 1] + change[0, :, 1]
    assert target_hat[vetoed.index[0]] == pytest.approx(target_hat[admissible].min())


def test_veto_fallback_when_everything_is_vetoed() -> None:
    p_self = np.zeros((1, 3))
    p_ch = np.array([[[0.3, 0, 0], [-0.3, 0.0, 0.0], [5.0, 5.0, 0.0]]])
    change = oracle_change(p_self, p_ch, Q)
    ranges = np.linalg.norm(p_ch[0], axis=1)[None]
    sel = select(MODEL, ChannelLayout(2), Q, change, ranges, np.ones((1, 2), bool),
                 veto_distance=2.0)
    nearest = (ranges[0, None, :2] + change[0, :, :2]).min(axis=1)
    assert nearest[sel.index[0]] == pytest.approx(nearest.max())
    assert np.isinf(sel.cost[0])


def test_veto_zero_is_no_veto() -> None:
    rng = np.random.default_rng(5)
    change = rng.normal(0, 0.2, (3, 157, 4))
    ranges = rng.uniform(1.0, 5.0, (3, 4))
    mask = np.ones((3, 3), bool)
    a = select(MODEL, ChannelLayout(3), Q, change, ranges, mask)
    b = select(MODEL, ChannelLayout(3), Q, change, ranges, mask, veto_distance=0.0)
    np.testing.assert_array_equal(a.index, b.index)


def test_select_rejects_bad_input_and_leaves_it_unchanged() -> None:
    change = np.zeros((2, 157, 3))
    ranges = np.full((2, 3), 2.0)
    mask = np.ones((2, 2), bool)
    snapshot = (change.copy(), ranges.copy(), mask.copy())
    layout = ChannelLayout(2)
    with pytest.raises(ShapeError, match="d_change"):
        select(MODEL, layout, Q, change[:, :10], ranges, mask)
    with pytest.raises(ShapeError, match="ranges"):
        select(MODEL, layout, Q, change, ranges[:, :2], mask)
    with pytest.raises(ShapeError, match="neighbour_mask"):
        select(MODEL, layout, Q, change, ranges, mask[:, :1])
    with pytest.raises(ShapeError, match="candidates"):
        select(MODEL, layout, Q[:, :2], change, ranges, mask)
    with pytest.raises(ValueError, match="boolean"):
        select(MODEL, layout, Q, change, ranges, mask.astype(float))
    bad = change.copy()
    bad[0, 0, 0] = np.inf
    with pytest.raises(ValueError, match="infinite"):
        select(MODEL, layout, Q, bad, ranges, mask)
    with pytest.raises(ValueError, match="ranges"):
        select(MODEL, layout, Q, change, -ranges, mask)
    with pytest.raises(ValueError, match="veto"):
        select(MODEL, layout, Q, change, ranges, mask, veto_distance=-1.0)
    for before, after in zip(snapshot, (change, ranges, mask), strict=True):
        np.testing.assert_array_equal(before, after)


@given(seed=st.integers(0, 2**32 - 1))
def test_oracle_change_is_exact(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = rng.uniform(-5, 5, (3, 3))
    pc = rng.uniform(-5, 5, (3, 4, 3))
    q = candidate_set(0.2, 2)
    got = oracle_change(p, pc, q)
    for b in range(3):
        for c in range(q.shape[0]):
            new = np.linalg.norm(pc[b] - p[b] - q[c], axis=1)
            old = np.linalg.norm(pc[b] - p[b], axis=1)
            np.testing.assert_allclose(got[b, c], new - old, atol=1e-12)


def test_oracle_change_nan_channels_and_shapes() -> None:
    pc = np.array([[[1.0, 0, 0], [np.nan, np.nan, np.nan]]])
    out = oracle_change(np.zeros((1, 3)), pc, Q)
    assert out.shape == (1, 157, 2)
    assert np.all(np.isnan(out[..., 1])) and np.all(np.isfinite(out[..., 0]))
    with pytest.raises(ShapeError, match="p_channels"):
        oracle_change(np.zeros((2, 3)), pc, Q)
