"""Fixed-seed NEES / NIS checks (analysis.studies.consistency).

Each band test has a nominal false-alarm rate of 5 % at its fixed seed; the seeds are fixed, so
the outcome is deterministic. Where the method is inconsistent by design (curvature, moving
neighbours) the test asserts the direction and size of the violation.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.studies.consistency import (
    CONDITIONS,
    ConsistencyCondition,
    chi2_band,
    filter_consistency,
    mean_nees,
    mp_consistency,
)

DISTANT, NEAR, NEAR_SMALL, MOVING = CONDITIONS


def test_chi2_band_coverage_by_monte_carlo() -> None:
    """Mean of N chi2(n) variates falls in the band about 95 % of the time."""
    rng = np.random.default_rng(20)
    N, n = 50, 3
    lo, hi = chi2_band(N, n)
    means = rng.chisquare(n, size=(20_000, N)).mean(axis=1)
    cover = np.mean((means >= lo) & (means <= hi))
    assert cover == pytest.approx(0.95, abs=0.01)


def test_mean_nees_of_correctly_distributed_errors_is_in_band() -> None:
    rng = np.random.default_rng(21)
    N = 400
    A = rng.normal(size=(N, 3, 3))
    S = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(3)
    e = np.einsum("nij,nj->ni", np.linalg.cholesky(S), rng.normal(size=(N, 3)))
    lo, hi = chi2_band(N, 3)
    assert lo <= mean_nees(e, S) <= hi
    assert mean_nees(2 * e, S) > hi  # errors twice as large: optimistic


def test_mp_covariance_consistent_for_distant_static_neighbours() -> None:
    row = mp_consistency(np.random.default_rng(22), DISTANT, 200)
    assert row["n_runs"] > 150
    assert row["band_lo"] <= row["mean"] <= row["band_hi"]


def test_mp_covariance_optimistic_with_curvature_at_small_noise() -> None:
    """Near neighbours, 1 cm noise: the curvature bias dominates; NEES several times 1."""
    row = mp_consistency(np.random.default_rng(23), NEAR_SMALL, 200)
    assert row["mean"] > 3 * row["band_hi"]


def test_mp_covariance_optimistic_with_moving_neighbours() -> None:
    row = mp_consistency(np.random.default_rng(24), MOVING, 200)
    assert row["mean"] > row["band_hi"]


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["ekf", "ukf"])
def test_filterpy_filters_not_optimistic_for_static_neighbours(kind: str) -> None:
    """Static model, static neighbour: NIS in band, NEES not above it (the process noise of
    the 'static' model makes the filters slightly pessimistic)."""
    nees, nis = filter_consistency(np.random.default_rng(25), NEAR, 40, kind=kind)
    assert nees["mean"] <= nees["band_hi"]
    assert nis["band_lo"] <= nis["mean"] <= nis["band_hi"]


def test_filterpy_ekf_optimistic_with_moving_neighbours() -> None:
    nees, nis = filter_consistency(np.random.default_rng(26), MOVING, 30, kind="ekf")
    assert nees["mean"] > 10 * nees["band_hi"]
    assert nis["mean"] > nis["band_hi"]


def test_condition_validation() -> None:
    with pytest.raises(ValueError, match="sigma"):
        ConsistencyCondition("x", 1.0, 2.0, 0.0)
    with pytest.raises(ValueError, match="d_min"):
        ConsistencyCondition("x", 2.0, 1.0, 0.1)
    with pytest.raises(ValueError, match="n_runs"):
        chi2_band(0, 1)
