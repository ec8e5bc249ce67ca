"""Metric (Eq. 14) and topological neighbourhoods."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ephemeral.decision.neighbourhood import metric_neighbourhood, topological_neighbourhood
from ephemeral.errors import ShapeError

range_rows = st.lists(
    st.one_of(st.floats(0.0, 20.0), st.just(float("nan"))), min_size=1, max_size=10
)


@given(r=range_rows, r_h=st.floats(0.1, 25.0))
def test_metric_is_strict_threshold(r: list[float], r_h: float) -> None:
    mask = metric_neighbourhood(r, r_h)
    for value, member in zip(r, mask, strict=True):
        assert member == (not np.isnan(value) and value < r_h)


def test_metric_default_is_global_and_batched() -> None:
    r = np.array([[[1.0, np.nan, 100.0]], [[2.0, 3.0, np.nan]]])
    mask = metric_neighbourhood(r)
    assert mask.shape == r.shape
    assert mask.tolist() == [[[True, False, True]], [[True, True, False]]]


@pytest.mark.parametrize("r_h", [0.0, -1.0, float("nan")])
def test_metric_rejects_bad_radius(r_h: float) -> None:
    with pytest.raises(ValueError, match="r_h"):
        metric_neighbourhood([1.0], r_h)


@given(r=range_rows, k=st.integers(1, 12))
def test_topological_takes_the_k_nearest(r: list[float], k: int) -> None:
    x = np.array(r)
    mask = topological_neighbourhood(x, k)
    known = np.isfinite(x)
    assert mask.sum() == min(k, known.sum())
    assert not np.any(mask & ~known)
    if mask.any() and (known & ~mask).any():
        assert x[mask].max() <= x[known & ~mask].min()


def test_topological_ties_and_batch() -> None:
    r = np.array([[2.0, 1.0, 2.0, 2.0], [np.nan, np.nan, 5.0, 1.0]])
    assert topological_neighbourhood(r, 2).tolist() == [
        [True, True, False, False],
        [False, False, True, True],
    ]


@pytest.mark.parametrize("k", [0, -2, 1.5, True])
def test_topological_rejects_bad_k(k: int) -> None:
    with pytest.raises(ValueError, match="k"):
        topological_neighbourhood([1.0, 2.0], k)


def test_scalar_ranges_rejected() -> None:
    with pytest.raises(ShapeError):
        metric_neighbourhood(1.0)
    with pytest.raises(ShapeError):
        topological_neighbourhood(1.0, 1)
