"""The flocking field's metrics (ephemeral.metrics.order, laplacian, algebraic_connectivity)
against hand-solved graphs and velocity sets and against independent computations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix

from ephemeral.errors import ShapeError
from ephemeral.metrics import (
    DENSE_BELOW,
    algebraic_connectivity,
    laplacian,
    neighbourhood_graph,
    order,
)


def _adjacency(n: int, edges: list[tuple[int, int]]) -> csr_matrix:
    """A directed graph with one link per edge (i -> j only: the metric symmetrises)."""
    rows = [i for i, _ in edges]
    cols = [j for _, j in edges]
    return csr_matrix((np.ones(len(edges)), (rows, cols)), shape=(n, n))


@pytest.mark.parametrize("n", [2, 3, 7, 40, 600])
def test_path_graph_has_the_closed_form_fiedler_value(n: int) -> None:
    # the path P_n: eigenvalues 2 - 2 cos(pi k / n), k = 0 .. n - 1
    graph = _adjacency(n, [(i, i + 1) for i in range(n - 1)])
    want = 2.0 - 2.0 * np.cos(np.pi / n)
    assert algebraic_connectivity(graph) == pytest.approx(want, rel=1e-7, abs=1e-12)


@pytest.mark.parametrize("n", [3, 5, 12, 550])
def test_ring_graph_has_the_closed_form_fiedler_value(n: int) -> None:
    # the cycle C_n: eigenvalues 2 - 2 cos(2 pi k / n)
    graph = _adjacency(n, [(i, (i + 1) % n) for i in range(n)])
    want = 2.0 - 2.0 * np.cos(2.0 * np.pi / n)
    assert algebraic_connectivity(graph) == pytest.approx(want, rel=1e-7, abs=1e-12)


def test_complete_graph_has_fiedler_value_n() -> None:
    n = 9
    graph = _adjacency(n, [(i, j) for i in range(n) for j in range(n) if i != j])
    assert algebraic_connectivity(graph) == pytest.approx(float(n), rel=1e-12)


@pytest.mark.parametrize("n", [10, 700])
def test_two_components_have_zero_connectivity(n: int) -> None:
    half = n // 2
    edges = [(i, i + 1) for i in range(half - 1)] + [(i, i + 1) for i in range(half, n - 1)]
    assert algebraic_connectivity(_adjacency(n, edges)) == 0.0
    # one more link joins them: positive again
    assert algebraic_connectivity(_adjacency(n, [*edges, (half - 1, half)])) > 0.0


def test_sparse_and_dense_agree_with_an_independent_laplacian() -> None:
    # a random geometric graph above DENSE_BELOW: the sparse shift-invert path, against the
    # dense spectrum of a Laplacian built here from all pairwise distances
    rng = np.random.default_rng(11)
    n = DENSE_BELOW + 100
    pos = rng.uniform(0.0, 1.0, (n, 3)) * np.array([30.0, 30.0, 4.0])
    r_h = 3.5
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    adj = ((d < r_h) & ~np.eye(n, dtype=bool)).astype(float)
    lap = np.diag(adj.sum(axis=1)) - adj
    graph = neighbourhood_graph(pos, "metric", r_h=r_h)
    np.testing.assert_array_equal(laplacian(graph).toarray(), lap)
    spectrum = np.linalg.eigvalsh(lap)
    assert spectrum[1] > 1e-6  # connected, or the test shows nothing
    assert algebraic_connectivity(graph) == pytest.approx(spectrum[1], rel=1e-7)


def test_fiedler_value_is_the_least_rayleigh_quotient_orthogonal_to_ones() -> None:
    # Courant-Fischer: lambda_2 <= x'Lx / x'x for every x orthogonal to the ones vector
    rng = np.random.default_rng(3)
    pos = rng.uniform(0.0, 8.0, (60, 3))
    graph = neighbourhood_graph(pos, "topological", k=4)
    lap = laplacian(graph).toarray()
    lam = algebraic_connectivity(graph)
    x = rng.normal(size=(500, 60))
    x -= x.mean(axis=1, keepdims=True)
    quotients = np.einsum("ij,jk,ik->i", x, lap, x) / np.einsum("ij,ij->i", x, x)
    assert lam > 0.0 and quotients.min() >= lam * (1 - 1e-12)


def test_laplacian_symmetrises_and_rejects_a_non_square_graph() -> None:
    lap = laplacian(_adjacency(3, [(0, 1), (1, 0), (2, 1)])).toarray()
    np.testing.assert_array_equal(lap, [[1, -1, 0], [-1, 2, -1], [0, -1, 1]])
    with pytest.raises(ShapeError, match="square"):
        laplacian(csr_matrix((2, 3)))


def test_order_hand_solved_cases() -> None:
    assert float(order([[1.0, 0, 0], [0.5, 0, 0], [3.0, 0, 0]])) == pytest.approx(1.0)
    assert float(order([[1.0, 0, 0], [-2.0, 0, 0]])) == pytest.approx(-1.0)
    ang = 2 * np.pi * np.arange(3) / 3
    star = np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], axis=-1)
    assert float(order(star)) == pytest.approx(-0.5)  # cos 120 degrees for every pair


def test_order_equals_the_pairwise_mean_of_cosines() -> None:
    rng = np.random.default_rng(8)
    v = rng.normal(size=(4, 25, 3))
    v[:, :3] *= 1e-5  # three slow drones per set: no heading, left out
    got = order(v, min_speed=1e-3)
    for s in range(4):
        u = v[s, 3:] / np.linalg.norm(v[s, 3:], axis=1, keepdims=True)
        cos = u @ u.T
        n = u.shape[0]
        want = (cos.sum() - np.trace(cos)) / (n * (n - 1))
        assert got[s] == pytest.approx(want, rel=1e-12, abs=1e-14)


def test_order_is_nan_with_fewer_than_two_moving_and_checks_input() -> None:
    assert np.isnan(order([[0.0, 0, 0], [1.0, 0, 0]]))
    with pytest.raises(ValueError, match="min_speed"):
        order([[1.0, 0, 0], [1.0, 0, 0]], min_speed=-1.0)
    with pytest.raises(ShapeError, match="3"):
        order([[1.0, 0], [1.0, 0]])
