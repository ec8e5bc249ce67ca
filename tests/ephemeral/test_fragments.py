"""Large-flock metrics: the neighbourhood graph, its fragments, their radii, and the k-d tree
paths of the minimum distance, each against an independent dense computation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ephemeral import metrics
from ephemeral.metrics import (
    flock_radius,
    fragment_radii,
    fragments,
    min_distance,
    neighbourhood_graph,
)


def _dense_graph(p, rule, r_h, k, channels, max_range) -> np.ndarray:
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    n = len(p)
    g = np.zeros((n, n), dtype=bool)
    c = n - 1 if channels is None else min(channels, n - 1)
    for i in range(n):
        order = [j for j in np.argsort(d[i], kind="stable") if j != i]
        heard = [j for j in order[:c] if d[i, j] <= max_range]
        if rule == "metric":
            heard = [j for j in heard if d[i, j] < r_h]
        elif rule == "topological":
            heard = heard[:k]
        g[i, heard] = True
    return g


def _components(g: np.ndarray) -> list[set[int]]:
    """Weakly connected components by repeated flooding of the symmetric adjacency."""
    sym = g | g.T
    left, out = set(range(len(g))), []
    while left:
        front, comp = {left.pop()}, set()
        while front:
            comp |= front
            front = {int(j) for i in front for j in np.flatnonzero(sym[i])} - comp
        left -= comp
        out.append(comp)
    return out


@given(
    seed=st.integers(0, 2**16),
    n=st.integers(2, 40),
    rule=st.sampled_from(["global", "metric", "topological"]),
    k=st.integers(1, 6),
    channels=st.sampled_from([None, 2, 5]),
    max_range=st.sampled_from([np.inf, 2.0, 3.5]),
)
def test_graph_and_fragments_match_a_dense_computation(seed, n, rule, k, channels, max_range):
    p = np.random.default_rng(seed).uniform(0.0, 8.0, (n, 3))
    g = neighbourhood_graph(p, rule, r_h=2.5, k=k, channels=channels, max_range=max_range)
    want = _dense_graph(p, rule, 2.5, k, channels, max_range)
    np.testing.assert_array_equal(g.toarray() > 0, want)
    count, labels = fragments(g)
    comps = _components(want)
    assert count == len(comps)
    assert sorted(sorted(np.flatnonzero(labels == f).tolist()) for f in range(count)) == sorted(
        sorted(c) for c in comps
    )
    radii = fragment_radii(p, labels)
    for f in range(count):
        assert radii[f] == pytest.approx(float(flock_radius(p[labels == f])), abs=1e-12)


def test_two_separated_clusters_are_two_fragments() -> None:
    rng = np.random.default_rng(1)
    p = np.concatenate([rng.uniform(0, 2, (20, 3)), rng.uniform(0, 2, (20, 3)) + 50.0])
    count, labels = fragments(neighbourhood_graph(p, "topological", k=5))
    assert count == 2 and len(set(labels[:20])) == 1 and len(set(labels[20:])) == 1


@pytest.mark.parametrize("n", [129, 400])
def test_tree_min_distance_equals_the_pairwise_loop(n: int, monkeypatch) -> None:
    p = np.random.default_rng(n).uniform(0.0, 30.0, (4, n, 3))
    tree = min_distance(p)
    monkeypatch.setattr(metrics, "_TREE_ABOVE", 10**9)
    np.testing.assert_array_equal(tree, min_distance(p))
