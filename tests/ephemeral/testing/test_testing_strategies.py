"""ephemeral.testing.strategies: every draw lies in its documented range, and records are valid."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import find, given

from ephemeral.agent import AgentPolicy
from ephemeral.decision.costs import CostWeights
from ephemeral.estimator import EstimatorParams, predict
from ephemeral.testing import strategies as S


@given(u=S.unit_vectors())
def test_unit_vectors_have_unit_length(u: np.ndarray) -> None:
    assert u.shape == (3,)
    assert abs(np.linalg.norm(u) - 1.0) < 1e-12


@given(r=S.rotations())
def test_rotations_are_proper_orthogonal(r: np.ndarray) -> None:
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(r) - 1.0) < 1e-12


@given(scene=S.scenes(1.5, 6.0))
def test_scenes_respect_their_ranges_and_layout(scene: S.Scene) -> None:
    h = scene.neighbours.shape[0]
    assert 1 <= h <= 6 and scene.layout.n_neighbours == h and scene.layout.n_targets == 1
    assert np.all(scene.ranges[:h] >= 1.5 - 1e-12) and np.all(scene.ranges[:h] <= 6.0 + 1e-12)
    assert 0.5 - 1e-12 <= scene.ranges[h] <= 10.0 + 1e-12
    assert not scene.neighbours.flags.writeable


@given(scene=S.scenes(2.0, 4.0, max_step=0.3, target_range=None))
def test_moving_neighbours_step_at_most_max_step(scene: S.Scene) -> None:
    assert scene.layout.n_targets == 0
    assert np.all(np.linalg.norm(scene.steps, axis=1) <= 0.3 + 1e-12)
    moved = scene.transformed(np.diag([-1.0, 1.0, 1.0]))
    np.testing.assert_array_equal(moved.steps[:, 0], -scene.steps[:, 0])


@given(scene=S.two_agent_scenes(2.0, 3.0))
def test_two_agent_scenes_have_one_neighbour_and_no_target(scene: S.Scene) -> None:
    assert scene.layout.n_channels == 1
    assert 2.0 - 1e-12 <= scene.ranges[0] <= 3.0 + 1e-12


@given(scene=S.clustered_scenes(8.0, 15.0))
def test_clustered_scenes_lie_within_the_spread_of_a_far_centre(scene: S.Scene) -> None:
    # the centre is 8-15 m away and the neighbours within 1 m of it
    assert np.all(scene.ranges >= 7.0 - 1e-9) and np.all(scene.ranges <= 16.0 + 1e-9)
    spread = np.linalg.norm(scene.neighbours[:, None] - scene.neighbours[None], axis=-1)
    assert spread.max() <= 2.0 + 1e-9


@given(a=S.approaches(2.0, 2.5, max_angle=np.pi / 6, max_closing=0.4))
def test_approaches_stay_within_their_angle_and_closing_step(a: S.Approach) -> None:
    angle = np.arccos(np.clip(a.toward[0], -1.0, 1.0))
    assert angle <= np.pi / 6 + 1e-12
    assert -0.4 - 1e-12 <= a.neighbour_step[0] <= 0.0 and not np.any(a.neighbour_step[1:])
    np.testing.assert_allclose(a.frame @ a.frame.T, np.eye(3), atol=1e-12)


@given(m=S.move_sets(0.36, 1.0))
def test_move_sets_are_long_enough_and_well_conditioned(m: np.ndarray) -> None:
    lengths = np.linalg.norm(m, axis=1)
    assert np.all(lengths >= 0.36 - 1e-12) and np.all(lengths <= 1.0 + 1e-12)
    unit = m / lengths[:, None]
    cos = np.abs(unit @ unit.T)[np.triu_indices(3, 1)]
    assert np.all(cos < 0.85)  # the bound the docstring states for max_skew = 0.2


@given(m=S.unit_move_sets(near_degenerate=True))
def test_near_degenerate_move_sets_are_nearly_coplanar(m: np.ndarray) -> None:
    np.testing.assert_allclose(np.linalg.norm(m, axis=1), 1.0, atol=1e-12)
    det = abs(np.linalg.det(m))
    assert 1e-7 < det < 1e-2


@given(state=S.mp_states(3, 2, near_degenerate=True))
def test_mp_states_predict_like_an_lu_solve(state) -> None:
    # even near-degenerate bases: the estimator's prediction against LAPACK, to eps cond(M)
    u = np.array([[0.3, -0.1, 0.2], [0.0, 0.4, 0.0]])
    out = predict(state, u)
    for b in range(3):
        ref = u @ np.linalg.solve(state.M[b], state.P[b])
        scale = np.abs(u).sum(axis=1, keepdims=True) * np.abs(np.linalg.solve(
            state.M[b], state.P[b])).max()
        # relative rounding, plus the absolute error of gradual underflow (subnormal P entries
        # keep fewer bits: each operation may lose up to one smallest subnormal)
        cond = np.linalg.cond(state.M[b])
        tol = 32 * cond * (np.finfo(float).eps * scale + np.finfo(float).smallest_subnormal)
        assert np.all(np.abs(out[b] - ref) <= tol)


@given(field=S.linear_fields(2, 3))
def test_linear_fields_are_affine(field: S.LinearField) -> None:
    p, q = np.array([0.3, -0.2, 0.1]), np.array([-0.5, 0.4, 0.9])
    np.testing.assert_allclose(field.ranges(p + q) - field.ranges(q), p @ field.G.T, atol=1e-12)
    assert 2 <= field.n_channels <= 3


@given(noise=S.range_noise((4, 3), 0.1))
def test_range_noise_is_bounded(noise: np.ndarray) -> None:
    assert noise.shape == (4, 3) and np.all(np.abs(noise) <= 0.4)


@given(p=S.estimator_params(), w=S.cost_weights(), policy=S.agent_policies(3))
def test_parameter_records_are_valid(p: EstimatorParams, w: CostWeights, policy: AgentPolicy
                                     ) -> None:
    # construction validates them: reaching here means they lie within the validated ranges
    assert isinstance(p, EstimatorParams) and isinstance(w, CostWeights)
    assert policy.layout.n_neighbours == 3 and policy.candidates.shape == (26 * policy.n_q + 1, 3)


def test_strategies_shrink_towards_the_simplest_geometry() -> None:
    # the minimal draws are the documented simplest cases
    assert find(S.unit_vectors(), lambda _: True).tolist() == [1.0, 0.0, 0.0]
    assert find(S.rotations(), lambda _: True).tolist() == np.eye(3).tolist()
    minimal = find(S.scenes(2.0, 6.0), lambda _: True)
    assert minimal.neighbours.tolist() == [[2.0, 0.0, 0.0]]


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: S.separations(3.0, 2.0), "min_range"),
        (lambda: S.line_of_sight_angles(4.0), "max_angle"),
        (lambda: S.range_noise((2,), -1.0), "sigma"),
        (lambda: S.neighbour_motions(2, -0.1), "max_step"),
        (lambda: S.Scene(np.zeros((0, 3))), "neighbours"),
        (lambda: S.Scene(np.ones((1, 3)), neighbour_steps=np.ones((2, 3))), "neighbour_steps"),
        (lambda: S.Approach(-1.0, np.array([1.0, 0, 0]), np.zeros(3), np.eye(3)), "d must"),
        (lambda: S.Approach(1.0, np.array([2.0, 0, 0]), np.zeros(3), np.eye(3)), "toward"),
        (lambda: S.LinearField(np.ones(2), np.ones((3, 3))), "G"),
    ],
)
def test_invalid_arguments_raise(build, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        build()
