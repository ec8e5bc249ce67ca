"""Flock-quality metrics (Eqs. 22-25)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ephemeral.errors import ShapeError
from ephemeral.metrics import (
    centroid,
    centroid_target_error,
    dist_threshold,
    flock_radius,
    min_distance,
    radius_threshold,
)

seeds = st.integers(0, 2**32 - 1)


@given(seed=seeds, n=st.integers(2, 8))
def test_min_distance_matches_pair_loop(seed: int, n: int) -> None:
    p = np.random.default_rng(seed).uniform(-5, 5, (3, n, 3))
    got = min_distance(p)
    for r in range(3):
        pairs = [np.linalg.norm(p[r, i] - p[r, j]) for i in range(n) for j in range(i + 1, n)]
        assert got[r] == pytest.approx(min(pairs), rel=1e-12)


@given(seed=seeds, n=st.integers(1, 8))
def test_radius_and_centroid_invariances(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    p = rng.uniform(-5, 5, (n, 3))
    rot, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    shift = rng.uniform(-10, 10, 3)
    moved = p @ rot.T + shift
    assert float(flock_radius(moved)) == pytest.approx(float(flock_radius(p)), abs=1e-9)
    np.testing.assert_allclose(centroid(moved), centroid(p) @ rot.T + shift, atol=1e-9)
    if n >= 2:
        assert float(min_distance(moved)) == pytest.approx(float(min_distance(p)), abs=1e-9)
    # the radius bounds every distance from the centroid and is attained
    dists = np.linalg.norm(p - p.mean(axis=0), axis=1)
    assert float(flock_radius(p)) == pytest.approx(dists.max(), rel=1e-12)


def test_radius_hand_values() -> None:
    assert float(flock_radius([[1.0, 2.0, 3.0]])) == 0.0
    square = np.array([[1.0, 1, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0]])
    assert float(flock_radius(square)) == pytest.approx(np.sqrt(2))
    assert float(min_distance(square)) == pytest.approx(2.0)


def test_centroid_target_error() -> None:
    p = np.array([[[0.0, 0, 0], [2.0, 0, 0]], [[0.0, 0, 0], [0.0, 4.0, 0]]])
    np.testing.assert_allclose(centroid_target_error(p, [1.0, 0.0, 0.0]), [0.0, np.sqrt(5)])


def test_thresholds() -> None:
    assert dist_threshold(0.07, 0.14) == pytest.approx(0.28)
    for n in (1, 5, 9, 15):
        seed = radius_threshold(0.07, n, 30.0, form="seed")
        grow = radius_threshold(0.07, n, 30.0, form="cube-root")
        assert seed == pytest.approx(30.0 * 0.07 / n ** (1 / 3))
        assert grow == pytest.approx(30.0 * 0.07 * n ** (1 / 3))
    # the printed form shrinks with the flock, the cube-root form grows
    assert radius_threshold(0.07, 15, 30.0) < radius_threshold(0.07, 5, 30.0)
    assert radius_threshold(0.07, 15, 30.0, "cube-root") > radius_threshold(0.07, 5, 30.0,
                                                                            "cube-root")


@pytest.mark.parametrize(
    "args",
    [(0.0, 5, 30.0, "seed"), (0.07, 0, 30.0, "seed"), (0.07, 5, -1.0, "seed"),
     (0.07, 5, 30.0, "square"), (0.07, 2.5, 30.0, "seed")],
)
def test_radius_threshold_rejects(args: tuple[float, int, float, str]) -> None:
    with pytest.raises(ValueError):
        radius_threshold(*args)


def test_bad_shapes_and_values() -> None:
    with pytest.raises(ShapeError):
        min_distance(np.zeros((1, 3)))
    with pytest.raises(ShapeError):
        flock_radius(np.zeros((4, 2)))
    with pytest.raises(ShapeError):
        centroid_target_error(np.zeros((2, 3)), [1.0, 2.0])
    with pytest.raises(ValueError, match="r_safety"):
        dist_threshold(0.07, -0.1)
