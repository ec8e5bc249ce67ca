"""Cost terms (seed Eqs. 15-21), the obstacle term and the case-study compositions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ephemeral.decision.costs import (
    CostModel,
    CostWeights,
    aerial_target,
    calm,
    cohesion,
    elevation,
    equilibrium_distance,
    ground_target,
    obstacle,
    separation,
    total_cost,
)
from ephemeral.errors import ShapeError
from ephemeral.testing.strategies import cost_weights

W = CostWeights()
ranges_lists = st.lists(st.floats(0.0, 20.0), min_size=1, max_size=8)


def test_defaults_are_the_authors_final_set() -> None:
    assert (W.w_coh, W.w_sep, W.w_tar, W.w_elev) == (30.0, 100.0, 6000.0, 800.0)
    assert (W.chi_sep, W.zero_hat, W.r_drone) == (1.35, 1e-6, 0.07)


@pytest.mark.parametrize(
    "field", ["w_coh", "w_sep", "w_tar", "w_calm", "w_elev", "w_obs", "chi_sep", "r_drone", "r_obs"]
)
@pytest.mark.parametrize("value", [-1e-3, float("nan"), float("inf")])
def test_weights_reject_negative_or_non_finite(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        CostWeights(**{field: value})


@pytest.mark.parametrize("value", [0.0, -1e-6, float("nan")])
def test_zero_hat_must_be_positive(value: float) -> None:
    with pytest.raises(ValueError, match="zero_hat"):
        CostWeights(zero_hat=value)


def test_weights_frozen_and_case_checked() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        W.w_coh = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="case"):
        CostModel("AERIAL-B")
    with pytest.raises(ValueError, match="zeta_elev"):
        CostWeights(zeta_elev=float("nan"))


def test_cohesion_and_separation_hand_values() -> None:
    w = CostWeights(w_coh=2.0, w_sep=3.0, r_drone=0.25, chi_sep=0.5)  # offset 1.0
    d = np.array([2.0, 3.0])
    assert float(cohesion(d, [True, True], w)) == pytest.approx(2.0 * (4 + 9) / 2)
    assert float(separation(d, [True, True], w)) == pytest.approx(3.0 * (1 / 1 + 1 / 4) / 2)
    # only the members count, NaN outside the mask is ignored
    d3 = np.array([2.0, np.nan, 3.0])
    assert float(cohesion(d3, [True, False, True], w)) == pytest.approx(13.0)


def test_mask_broadcasting_and_shape_errors() -> None:
    d = np.array([[2.0, 3.0], [4.0, 5.0]])
    np.testing.assert_allclose(cohesion(d, True, W), cohesion(d, np.ones((2, 2), bool), W))
    np.testing.assert_allclose(separation(d, [[True], [False]], W)[1], 0.0)
    with pytest.raises(ShapeError, match="mask"):
        cohesion(d, [True, True, True], W)


def test_empty_neighbourhood_is_zero_not_nan() -> None:
    for d, m in ((np.zeros((4, 0)), np.zeros((4, 0), bool)), (np.full((2, 3), np.nan),
                                                            np.zeros((2, 3), bool))):
        for term in (cohesion, separation):
            out = term(d, m, W)
            assert out.shape == d.shape[:-1]
            assert np.all(out == 0.0)


def test_separation_floor_is_flat() -> None:
    w = CostWeights(separation_floor="flat")
    offset = 2 * w.r_drone + w.chi_sep
    d = np.array([[0.0], [0.5], [offset - 1e-3], [offset]])
    out = separation(d, np.ones((4, 1), bool), w)
    np.testing.assert_allclose(out, w.w_sep / w.zero_hat**2, rtol=1e-12)


def _tangent(x: np.ndarray, x0: float) -> np.ndarray:
    """The tangent line of 1/x^2 at x0, written from its definition f(x0) + f'(x0) (x - x0)."""
    return np.asarray(x0**-2 + (-2 * x0**-3) * (x - x0))


def test_separation_ramp_is_the_tangent_line_and_keeps_falling() -> None:
    assert W.separation_floor == "ramp"
    x0 = W.zero_hat
    offset = 2 * W.r_drone + W.chi_sep
    d = np.array([0.0, 0.3, 1.0, offset - 1e-3, offset, offset + 0.5 * x0])
    out = separation(d[:, None], np.ones((d.size, 1), bool), W)
    np.testing.assert_allclose(out, W.w_sep * _tangent(d - offset, x0), rtol=1e-12)
    assert np.all(np.diff(out) < 0)  # strictly decreasing in the range, down to contact
    # value and slope match 1/x^2 at x0 (C1): one-sided difference quotients of the barrier
    # (offset 0, so that the range is the gap itself)
    w0 = CostWeights(r_drone=0.0, chi_sep=0.0)
    h = 1e-3 * x0
    left = separation([x0 - h], [True], w0)
    at = separation([x0], [True], w0)
    right = separation([x0 + h], [True], w0)
    assert float(at) == pytest.approx(w0.w_sep / x0**2, rel=1e-12)
    slope = -2 * w0.w_sep / x0**3
    assert float((at - left) / h) == pytest.approx(slope, rel=1e-9)  # linear below x0
    # above x0, 1/x^2 curves: the quotient is off by about f'' h / 2 = 1.5 h / x0 relative
    assert float((right - at) / h) == pytest.approx(slope, rel=3e-3)


def test_ramp_stays_finite_for_the_defaults() -> None:
    # ranges down to 0 and predicted ranges below it (a candidate step past contact), many
    # neighbours: no overflow, and the sum still orders the candidates
    d = np.linspace(-1.0, 20.0, 4001)
    out = separation(np.broadcast_to(d[:, None], (d.size, 200)), True, W)
    assert np.all(np.isfinite(out)) and np.all(np.diff(out) <= 0) and out.max() < 1e22
    obs = obstacle(d[:, None], W)
    assert np.all(np.isfinite(obs)) and np.all(np.diff(obs) <= 0)
    with pytest.raises(ValueError, match="zero_hat"):
        CostWeights(zero_hat=1e-120)  # 2 / zero_hat^3 overflows
    with pytest.raises(ValueError, match="separation_floor"):
        CostWeights(separation_floor="steep")
    CostWeights(zero_hat=1e-120, separation_floor="flat")  # no ramp, no slope needed


@given(d=st.lists(st.floats(1.6, 20.0), min_size=1, max_size=6), extra=st.floats(1e-3, 2.0))
def test_separation_decreases_and_cohesion_increases_with_range(
    d: list[float], extra: float
) -> None:
    x = np.array(d)
    m = np.ones(len(d), bool)
    moved = x.copy()
    moved[0] += extra
    assert separation(moved, m, W) < separation(x, m, W)
    assert cohesion(moved, m, W) > cohesion(x, m, W)


@given(d=ranges_lists, seed=st.integers(0, 2**32 - 1), w=cost_weights())
def test_terms_are_permutation_invariant(d: list[float], seed: int, w: CostWeights) -> None:
    # for any weights within their validated ranges, either floor
    x = np.array(d)
    perm = np.random.default_rng(seed).permutation(len(d))
    m = np.ones(len(d), bool)
    for term in (cohesion, separation):
        assert term(x[perm], m, w) == pytest.approx(float(term(x, m, w)), rel=1e-12)


@given(
    horizontal=st.tuples(st.floats(-20, 20), st.floats(-20, 20)), altitude=st.floats(0.0, 10.0)
)
def test_ground_target_is_the_horizontal_distance(
    horizontal: tuple[float, float], altitude: float
) -> None:
    # target on the ground at the origin, agent above (x, y) at the given altitude
    l_range = np.sqrt(horizontal[0] ** 2 + horizontal[1] ** 2 + altitude**2)
    expected = W.w_tar * np.hypot(*horizontal)
    assert float(ground_target(l_range, altitude, W)) == pytest.approx(
        expected, rel=1e-9, abs=1e-6 * W.w_tar * max(l_range, 1.0)
    )


def test_ground_target_clips_at_zero() -> None:
    assert float(ground_target(1.0, 2.0, W)) == 0.0  # a range below the altitude (noise)


def test_simple_terms() -> None:
    w = CostWeights(w_tar=2.0, w_calm=3.0, w_elev=4.0, zeta_elev=1.5)
    assert float(aerial_target(5.0, w)) == 10.0
    assert float(calm([0.0, 3.0, 4.0], w)) == 15.0
    assert float(elevation(0.5, w)) == 4.0
    with pytest.raises(ShapeError):
        calm([1.0, 2.0], w)


def test_obstacle_term() -> None:
    w = CostWeights(w_obs=2.0, r_obs=0.5, r_drone=0.1)
    out = obstacle([[1.6, 2.6, np.nan]], w)  # gaps 1.0 and 2.0; NaN unknown
    assert float(out[0]) == pytest.approx(2.0 * (1.0 + 0.25))
    flat = CostWeights(w_obs=2.0, r_obs=0.5, r_drone=0.1, separation_floor="flat")
    assert float(obstacle([0.2], flat)) == pytest.approx(2.0 / w.zero_hat**2)
    # the ramp: gap 0.2 - 0.6 = -0.4 m
    assert float(obstacle([0.2], w)) == pytest.approx(2.0 * _tangent(np.array(-0.4), 1e-6))


def _independent_total(case: str, d: np.ndarray, l_r: float, z: float, w: CostWeights) -> float:
    a = 2 * w.r_drone + w.chi_sep
    coh = w.w_coh * np.mean(d**2)
    x = d - a
    barrier = np.where(x > w.zero_hat, 1.0 / np.maximum(x, w.zero_hat) ** 2,
                       _tangent(x, w.zero_hat))
    sep = w.w_sep * np.mean(barrier)
    if case == "AERIAL-A":
        return float(coh + sep + w.w_tar * l_r)
    tar = w.w_tar * np.sqrt(max(l_r**2 - z**2, 0.0))
    return float(coh + sep + tar + w.w_elev * (w.zeta_elev - z) ** 2)


@pytest.mark.parametrize("case", ["AERIAL-A", "AERIAL-G", "MARITIME"])
@given(d=st.lists(st.floats(0.5, 10.0), min_size=1, max_size=5), l_r=st.floats(0.0, 20.0),
       z=st.floats(0.0, 8.0))
def test_total_cost_composition(case: str, d: list[float], l_r: float, z: float) -> None:
    x = np.array(d)
    got = total_cost(CostModel(case), x, np.ones(len(d), bool), l_r, z=z)
    assert float(got) == pytest.approx(_independent_total(case, x, l_r, z, W), rel=1e-12)


def test_total_cost_options() -> None:
    w = CostWeights(w_calm=1.0)
    d, m = np.array([3.0]), np.array([True])
    base = float(total_cost(CostModel(weights=w), d, m, 2.0))
    calm_on = CostModel(weights=w, use_calm=True)
    assert float(total_cost(calm_on, d, m, 2.0, v=[0.0, 0.0, 2.0])) == pytest.approx(base + 2.0)
    with_obs = float(total_cost(CostModel(weights=w), d, m, 2.0, d_obs=[np.nan]))
    assert with_obs == pytest.approx(base)
    # unknown target: no target cost
    no_tar = float(total_cost(CostModel(weights=w), d, m, np.nan))
    assert no_tar == pytest.approx(base - w.w_tar * 2.0)
    with pytest.raises(ValueError, match="altitude"):
        total_cost(CostModel("AERIAL-G"), d, m, 2.0)
    with pytest.raises(ValueError, match="use_calm"):
        total_cost(calm_on, d, m, 2.0)


def test_total_cost_batched_shapes() -> None:
    d = np.full((4, 5, 3), 3.0)
    m = np.ones((4, 1, 3), bool)
    assert total_cost(CostModel(), d, m, np.ones((4, 5))).shape == (4, 5)


def test_equilibrium_distance_is_the_minimum() -> None:
    for w in (W, CostWeights(w_coh=1.0, w_sep=5.0, chi_sep=0.5), CostWeights(chi_sep=0.0)):
        a = 2 * w.r_drone + w.chi_sep
        d = np.linspace(a + 1e-3, a + 6.0, 200001)
        f = w.w_coh * d**2 + w.w_sep / (d - a) ** 2
        grid_min = d[np.argmin(f)]
        assert equilibrium_distance(w) == pytest.approx(grid_min, abs=2 * (d[1] - d[0]))
    assert equilibrium_distance(CostWeights(w_sep=0.0)) == pytest.approx(2 * 0.07 + 1.35)
    assert equilibrium_distance(CostWeights(w_coh=0.0)) == float("inf")


def test_defaults_numbers_reported() -> None:
    # d_eq about 2.58 m; with the target pulling both agents together (target between them)
    # the pair settles where 2 w_sep/(d - a)^3 = w_tar + 2 w_coh d: about 1.81 m
    assert equilibrium_distance(W) == pytest.approx(2.579, abs=1e-3)
    a = 2 * W.r_drone + W.chi_sep
    d = np.linspace(a + 1e-3, 3.0, 300001)
    balance = 2 * W.w_sep / (d - a) ** 3 - W.w_tar - 2 * W.w_coh * d
    assert d[np.argmin(np.abs(balance))] == pytest.approx(1.81, abs=0.01)


# --- the floor term (extension, off by default) ---------------------------------------------


def test_floor_is_the_separation_barrier_on_the_height() -> None:
    from ephemeral.decision.costs import floor

    w = CostWeights(w_floor=3.0, z_floor=0.5, w_sep=3.0, r_drone=0.0, chi_sep=0.5)
    z = np.array([0.7, 1.5, 4.0, 0.5, 0.2])
    # the ground as one neighbour at range z: separation's barrier at offset z_floor
    want = separation(z[:, None], np.ones((5, 1), bool), w)
    np.testing.assert_allclose(floor(z, w), want, rtol=1e-15)
    np.testing.assert_allclose(floor(z[:3], w), 3.0 / (z[:3] - 0.5) ** 2, rtol=1e-15)
    assert floor(0.2, w) > floor(0.5, w)  # the ramp keeps growing below the offset


def test_floor_is_off_by_default_and_rejected_for_a_depth() -> None:
    assert CostWeights().w_floor == 0.0 and not CostModel().uses_floor
    assert not CostModel().uses_altitude and CostModel("AERIAL-G").uses_altitude
    with pytest.raises(ValueError, match="w_floor"):
        CostWeights(w_floor=-1.0)
    with pytest.raises(ValueError, match="z_floor"):
        CostWeights(z_floor=float("nan"))
    with pytest.raises(ValueError, match="MARITIME"):
        CostModel("MARITIME", CostWeights(w_floor=1.0))


def test_total_cost_adds_the_floor_and_needs_the_altitude() -> None:
    from ephemeral.decision.costs import aerial_target, floor

    w = CostWeights(w_floor=50.0)
    on = CostModel("AERIAL-A", w)
    d, mask = np.array([[2.0, 3.0]]), np.ones((1, 2), bool)
    base = total_cost(CostModel("AERIAL-A", w.__class__()), d, mask, np.array([1.5]))
    got = total_cost(on, d, mask, np.array([1.5]), z=np.array([0.9]))
    want = cohesion(d, mask, w) + separation(d, mask, w) + aerial_target(1.5, w) + floor(0.9, w)
    np.testing.assert_allclose(got, want, rtol=1e-15)
    assert float(got[0] - base[0]) == pytest.approx(50.0 / 0.4**2)
    with pytest.raises(ValueError, match="floor term"):
        total_cost(on, d, mask, np.array([1.5]))


def test_selection_with_the_floor_climbs_where_the_seed_cost_descends() -> None:
    # one agent 0.8 m up, a neighbour 2 m straight above pressing it down, no target: the
    # seed's cost (floor off) moves it down, away from the neighbour (down 0.2 m: 198 + 145
    # against 384 + 120 staying); with w_floor = 1000 it climbs (up 0.2 m: 1040 + 96 + 4000
    # against 11111 more staying)
    from ephemeral.decision.candidates import ChannelLayout, candidate_set, select_linear

    q = candidate_set(0.2, 6)
    layout = ChannelLayout(1, 0)
    grad = np.zeros((1, 3, 1))
    grad[0, 2, 0] = -1.0  # the range to the neighbour above shrinks as the agent climbs
    ranges, mask, z = np.array([[2.0]]), np.array([[True]]), np.array([0.8])
    for backend in ("numpy", "numba"):
        if backend == "numba":
            pytest.importorskip("numba")
        seed = select_linear(CostModel(), layout, q, grad, ranges, mask, z=z, backend=backend)
        on = CostModel(weights=CostWeights(w_floor=1000.0, z_floor=0.5))
        with_floor = select_linear(on, layout, q, grad, ranges, mask, z=z, backend=backend)
        assert seed.move[0, 2] < 0.0  # towards the ground
        assert with_floor.move[0, 2] > 0.0
