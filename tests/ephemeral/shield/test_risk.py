"""The risk budget's laws and margins (ephemeral.shield.risk), against sampling and tables."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ephemeral.shield.risk import (
    GaussianMixtureTail,
    best_window,
    margin_for_risk,
    per_reading_risk,
    window_margin,
)


def test_gaussian_tails_match_the_normal_table() -> None:
    t = GaussianMixtureTail.gaussian(0.1)
    # 1 - Phi(3) = 0.0013499 and 1 - Phi(2) = 0.0227501 (normal table)
    assert t.beyond(0.3) == pytest.approx(0.0013499, rel=1e-4)
    assert t.below(0.2) == pytest.approx(0.0227501, rel=1e-4)
    shifted = GaussianMixtureTail.gaussian(0.1, mean=0.1)  # a bias of one sigma
    assert shifted.beyond(0.3) == pytest.approx(0.0227501, rel=1e-4)
    assert shifted.below(0.3) == pytest.approx(3.1671e-5, rel=1e-3)  # 1 - Phi(4)


def test_a_mixture_tail_matches_sampling() -> None:
    t = GaussianMixtureTail((0.7, 0.3), (-0.02, 0.2), (0.05, 0.3))
    rng = np.random.default_rng(7)
    n = 400_000
    comp = rng.random(n) < 0.3
    x = np.where(comp, 0.2 + 0.3 * rng.standard_normal(n), -0.02 + 0.05 * rng.standard_normal(n))
    for m in (0.1, 0.4, 0.8):
        for p_emp, p in ((np.mean(x > m), t.beyond(m)), (np.mean(x < -m), t.below(m))):
            se = math.sqrt(p * (1 - p) / n)
            assert abs(p_emp - p) <= 5 * se + 1e-6


def test_a_point_mass_counts_only_beyond_its_value() -> None:
    t = GaussianMixtureTail((0.5, 0.5), (0.0, 0.4), (0.0, 0.0))
    assert t.beyond(0.3) == 0.5 and t.beyond(0.4) == 0.0 and t.below(0.0) == 0.0
    assert margin_for_risk(GaussianMixtureTail.gaussian(0.0), 1e-9) == 0.0


@settings(max_examples=60)
@given(std=st.floats(0.01, 1.0), mean=st.floats(-0.2, 0.2), log_risk=st.floats(-12.0, -1.0))
def test_the_margin_is_the_smallest_with_its_risk(std: float, mean: float,
                                                  log_risk: float) -> None:  # fmt: skip
    t = GaussianMixtureTail((0.8, 0.2), (mean, mean + 0.1), (std, 2 * std))
    risk = 10.0**log_risk
    e = margin_for_risk(t, risk)
    assert t.outside(e) <= risk * (1 + 1e-6)
    assert t.outside(max(e - 1e-6 - 1e-4 * e, 0.0)) > risk or e == 0.0


def test_per_reading_risk_divides_the_budget_and_refuses_bad_input() -> None:
    assert per_reading_risk(1e-3, 1000) == pytest.approx(1e-6)
    for delta, n in ((0.0, 10), (1.0, 10), (0.1, 0), (0.1, 2.5), (float("nan"), 3)):
        with pytest.raises(ValueError):
            per_reading_risk(delta, n)  # type: ignore[arg-type]


def test_the_window_margin_solved_by_hand() -> None:
    # k = 5 readings 0.1 s apart, range rate <= 1 m/s: the mean reading is 0.2 s old
    z = margin_for_risk(GaussianMixtureTail.gaussian(1.0), 0.01)  # 2.5758 (table)
    assert z == pytest.approx(2.5758, abs=1e-4)
    assert window_margin(0.1, 5, 1.0, 0.1, 0.01) == pytest.approx(0.2 + z * 0.1 / math.sqrt(5))
    assert window_margin(0.1, 1, 5.0, 0.1, 0.01) == pytest.approx(0.1 * z)
    k, e = best_window(0.1, 1.0, 0.1, 0.01, k_max=8)
    assert e == min(window_margin(0.1, j, 1.0, 0.1, 0.01) for j in range(1, 9))
    assert window_margin(0.1, k, 1.0, 0.1, 0.01) == e
    with pytest.raises(ValueError, match="k must be"):
        window_margin(0.1, 0, 1.0, 0.1, 0.01)


def test_the_window_margin_holds_for_a_moving_pair() -> None:
    """Monte Carlo: a distance that changes at the largest allowed rate (the worst case
    for the mean's lag) with white noise; the window's mean misses the distance now by more
    than the margin at most as often as the risk allows (within Monte Carlo error)."""
    rng = np.random.default_rng(3)
    sigma, k, v, dt, risk = 0.1, 6, 1.5, 0.058, 0.02
    e = window_margin(sigma, k, v, dt, risk)
    n = 200_000
    ages = np.arange(k)[::-1] * dt  # oldest first
    r_now = 2.0
    sign = rng.choice([-1.0, 1.0], size=(n, 1))
    truth = r_now + sign * v * ages[None, :]  # approaching or leaving at the rate bound
    mean = (truth + sigma * rng.standard_normal((n, k))).mean(axis=1)
    miss = np.mean(np.abs(mean - r_now) > e)
    assert miss <= risk + 4 * math.sqrt(risk * (1 - risk) / n)
    # and the bound is not loose by more than the motion term: without it, it fails
    assert np.mean(np.abs(mean - r_now) > e - v * dt * (k - 1) / 2) > risk
