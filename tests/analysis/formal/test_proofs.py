"""Tests of analysis.formal.proofs: the z3 claims, each within a solver resource limit.

Counterexamples are re-checked here in exact rational arithmetic, independently of z3.
"""

from __future__ import annotations

import os
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import pytest

from analysis.formal.proofs import (
    AUTHORS,
    GENERAL,
    ParameterRanges,
    barrier_argmin_clear,
    barrier_argmin_near_floor,
    barrier_triangle,
    equilibrium_right_of_floor,
    ramp_inside_no_shortening,
    two_agent_above,
    two_agent_above_with_error,
    two_agent_above_with_target,
    two_agent_below,
    two_agent_below_oblique,
    two_agent_collapse,
    two_agent_dead_band,
)


def cost(x: Fraction, m: dict[str, Fraction]) -> Fraction:
    """c(x) / w_coh of Eqs. 16-17 for one neighbour, exact."""
    floor = max(x - m["a"], m["zero_hat"])
    return x * x + m["k"] / (floor * floor)


def right_of_equilibrium(d: Fraction, m: dict[str, Fraction]) -> bool:
    """d > d_eq, decided exactly: x (x - a)^3 increases on x > a and equals k at d_eq."""
    return d > m["a"] and d * (d - m["a"]) ** 3 > m["k"]


def test_authors_instance_inside_general_ranges():
    assert GENERAL.contains(AUTHORS)
    assert not AUTHORS.contains(GENERAL)
    assert AUTHORS.a == pytest.approx((1.49, 1.49))
    assert AUTHORS.k == pytest.approx((100 / 30, 100 / 30))


@pytest.mark.parametrize("ranges", [AUTHORS, GENERAL], ids=["authors", "general"])
def test_equilibrium_is_off_the_floor(ranges):
    assert equilibrium_right_of_floor(ranges).status == "proved"


@pytest.mark.parametrize("ranges", [AUTHORS, GENERAL], ids=["authors", "general"])
def test_two_agent_below_oblique_proved(ranges):
    """Off the floor zone the argmin lengthens d for a line of sight in any direction."""
    res = two_agent_below_oblique(ranges)
    assert res.status == "proved", res
    assert res.steps[0].name == "below oblique: geometry"
    assert all(s.status == "proved" for s in res.steps)
    assert 0 < res.resources < res.rlimit


def test_two_agent_below_oblique_rejects_bad_arguments():
    with pytest.raises(ValueError, match="margin_factor"):
        two_agent_below_oblique(AUTHORS, margin_factor=0.5)
    with pytest.raises(ValueError, match="cos_min"):
        two_agent_below_oblique(AUTHORS, cos_min=1.5)


def test_two_agent_below_oblique_exact_instances():
    # independent of z3: the authors' values in exact arithmetic, d over the lemma's interval,
    # the step away at the worst allowed angle against ranges r on a grid of [0, d]
    m = {"a": Fraction("1.49"), "zero_hat": Fraction(1, 10**6), "k": Fraction(100, 30)}
    eps, cm = Fraction("0.07"), Fraction("0.88")
    lo, hi = m["a"] + m["zero_hat"], Fraction("2.5792") - eps  # d_eq = 2.57925 (> 2.5792)
    assert not right_of_equilibrium(hi + eps, m)
    for i in range(11):
        d = lo + (hi - lo) * i / 10
        y_sq = d * d + 2 * d * eps * cm + eps * eps  # y = sqrt(y_sq) > d + cm eps - 1e-9
        y_lo = d + cm * eps  # c decreases on the interval, so c(y) <= c(y_lo) for y >= y_lo
        assert y_lo * y_lo <= y_sq
        worst = cost(y_lo, m)
        for j in range(101):
            r = d * j / 100
            assert worst < cost(r, m), (d, r)


@pytest.mark.parametrize("cos_min", [1.0, 0.88])
def test_two_agent_above_proved(cos_min):
    """Above d_eq + eps_q the argmin shortens d (general ranges, so the authors' too)."""
    res = two_agent_above(GENERAL, cos_min=cos_min)
    assert res.status == "proved", res
    assert [s.status for s in res.steps] == ["proved", "proved"]


def test_two_agent_dead_band_counterexample():
    """Just above d_eq no line-of-sight move beats holding: the lemma needs its margin."""
    res = two_agent_dead_band(GENERAL)
    assert res.status == "counterexample"
    m = res.exact
    d = m["d"]
    assert right_of_equilibrium(d, m)
    for n in range(1, GENERAL.n_q + 1):
        assert cost(d - n * m["eps_q"], m) >= cost(d, m)


def test_dead_band_of_the_authors_instance_exact():
    """The authors' values: d = 2.59 m is above d_eq (2.579 m) and still inside the band."""
    m = {"a": Fraction("1.49"), "k": Fraction(100, 30), "zero_hat": Fraction(1, 10**6),
         "eps_q": Fraction("0.07")}
    d = Fraction("2.59")
    assert right_of_equilibrium(d, m)
    assert all(cost(d - n * m["eps_q"], m) > cost(d, m) for n in range(1, 7))
    # and 2.62 m (d_eq + 0.6 eps_q) is out of it: the first step toward now wins
    assert cost(Fraction("2.62") - m["eps_q"], m) < cost(Fraction("2.62"), m)


def test_margin_zero_breaks_the_above_proof():
    res = two_agent_above(GENERAL, margin_factor=0.0)
    assert res.status == "unknown"
    assert res.steps[1].status == "counterexample"


@pytest.mark.slow
@pytest.mark.parametrize("ranges", [AUTHORS, GENERAL], ids=["authors", "general"])
def test_two_agent_below_proved(ranges):
    """Between the floor reach and d_eq - eps_q the argmin lengthens d."""
    res = two_agent_below(ranges)
    assert res.status == "proved", [(s.name, s.status) for s in res.steps]


def test_two_agent_below_fails_deep_inside_the_barrier():
    """The seed's step 4 fails for d <= a - n_q eps_q: a genuine counterexample."""
    res = two_agent_below(AUTHORS, d_lo=0.14)
    assert res.status == "counterexample"
    m = res.exact
    d, eps = m["d"], m["eps_q"]
    assert Fraction("0.14") <= d <= m["a"] - 6 * eps + m["zero_hat"]
    for n in range(1, 7):
        r_n = m[f"r{n}"]
        assert max(Fraction(0), d - 6 * eps) <= r_n <= d
        assert cost(d + n * eps, m) >= cost(r_n, m)


@pytest.mark.slow
@pytest.mark.parametrize("ranges", [AUTHORS, GENERAL], ids=["authors", "general"])
def test_collapse_proved(ranges):
    """Deep inside the floor the argmin heads straight for the neighbour."""
    assert two_agent_collapse(ranges).status == "proved"


@pytest.mark.parametrize("ranges", [AUTHORS, GENERAL], ids=["authors", "general"])
def test_barrier_triangle_proved(ranges):
    assert barrier_triangle(ranges).status == "proved"


@pytest.mark.parametrize("ranges", [AUTHORS, GENERAL], ids=["authors", "general"])
def test_barrier_argmin_near_floor_counterexample(ranges):
    res = barrier_argmin_near_floor(ranges)
    assert res.status == "counterexample"
    m = res.exact
    r_in, x = m["r_in"], m["x"]
    assert r_in <= m["a"] < x
    assert x - m["a"] < 2 * m["zero_hat"]  # consistent with barrier_argmin_clear
    assert cost(x, m) >= cost(r_in, m)


@pytest.mark.parametrize("ranges", [AUTHORS, GENERAL], ids=["authors", "general"])
def test_barrier_argmin_clear_proved(ranges):
    assert barrier_argmin_clear(ranges).status == "proved"


def test_a_small_resource_limit_gives_unknown():
    """The same claim that is proved under the default limit is unknown under a tiny one."""
    res = two_agent_above(GENERAL, rlimit=1000)
    assert res.status == "unknown"
    assert not res.proved and res.rlimit == 1000


def _spin(seconds: float) -> subprocess.Popen[bytes]:
    """A second process that keeps one core busy (the load that made timeouts flaky)."""
    code = f"import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end: pass"
    return subprocess.Popen([sys.executable, "-c", code])


@pytest.mark.slow
def test_status_and_resources_are_a_function_of_the_claim():
    """Twice, after another claim, in a fresh process and under two busy processes: the same
    status and the same resource count.

    The claim spends 1.6 million resource units (about a second of solver time); under a
    wall-clock limit its status would depend on how busy the machine is.
    """
    first = two_agent_above(GENERAL)
    a = two_agent_dead_band(GENERAL)  # another claim decided in between
    second = two_agent_above(GENERAL)
    code = ("from analysis.formal.proofs import GENERAL, two_agent_above\n"
            "r = two_agent_above(GENERAL)\nprint(r.status, r.resources)")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[3])}
    fresh = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, check=True).stdout.split()
    busy = [_spin(120.0), _spin(120.0)]
    try:
        loaded = two_agent_above(GENERAL)
    finally:
        for proc in busy:
            proc.kill()
            proc.wait()
    assert first.status == second.status == loaded.status == fresh[0] == "proved"
    assert first.resources == second.resources == loaded.resources == int(fresh[1]) > 1000
    assert [s.resources for s in first.steps] == [s.resources for s in loaded.steps]
    # and a claim with a counterexample returns the same model each time
    b = two_agent_dead_band(GENERAL)
    assert a.status == b.status == "counterexample" and a.exact == b.exact


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"w_coh": (2.0, 1.0)}, "lo <= hi"),
        ({"w_sep": (0.0, 1.0)}, "w_sep lower bound must be > 0"),
        ({"chi_sep": (-0.1, 1.0)}, "chi_sep lower bound must be >= 0"),
        ({"eps_q": (0.1, float("inf"))}, "finite"),
        ({"n_q": 0}, "n_q"),
    ],
)
def test_bad_ranges(kwargs, match):
    base = {"w_coh": (30.0, 30.0), "w_sep": (100.0, 100.0), "chi_sep": (1.35, 1.35),
            "r_drone": (0.07, 0.07), "zero_hat": (1e-6, 1e-6), "eps_q": (0.07, 0.07)}
    with pytest.raises(ValueError, match=match):
        ParameterRanges(**{**base, **kwargs})


def test_bad_options():
    with pytest.raises(ValueError, match="margin_factor"):
        two_agent_above(GENERAL, margin_factor=-1.0)
    with pytest.raises(ValueError, match="cos_min"):
        two_agent_above(GENERAL, cos_min=0.0)
    with pytest.raises(ValueError, match="margin_factor"):
        two_agent_below(GENERAL, margin_factor=float("nan"))


def test_far_side_survives_prediction_errors_below_half_a_step():
    """Non-dispersion step under bounded prediction error e = eps_q / 4 (general ranges)."""
    res = two_agent_above_with_error(GENERAL, error_factor=0.25)
    assert res.status == "proved", res
    assert [s.status for s in res.steps] == ["proved", "proved"]


def test_far_side_fails_at_half_a_step_of_prediction_error():
    """At e = eps_q / 2 the shortening step and a non-shortening one can be predicted alike."""
    res = two_agent_above_with_error(AUTHORS, error_factor=0.5)
    assert res.status == "counterexample"
    m = res.exact
    e = m["eps_q"] / 2
    assert abs(m["y_hat"] - (m["d"] - m["eps_q"])) <= e and abs(m["r_hat"] - m["r"]) <= e
    low = m["d"] - m["eps_q"] - e  # must be at or right of d_eq: low (low - a)^3 >= k
    assert m["r"] >= m["d"] and low > m["a"] and low * (low - m["a"]) ** 3 >= m["k"]
    assert cost(m["y_hat"], m) >= cost(m["r_hat"], m)  # no strict preference for shortening


@pytest.mark.slow
def test_target_term_can_outweigh_the_far_side_pull():
    """With w_tar / w_coh = tau > 0 a pair far apart need not close: exact re-check."""
    res = two_agent_above_with_target(AUTHORS)
    assert res.status == "counterexample"
    m = res.exact
    reach = (AUTHORS.n_q + 1) * m["eps_q"]
    assert 0 <= m["tau"] <= 400 and abs(m["l_y_minus_l_r"]) <= reach
    assert right_of_equilibrium(m["d"] - m["eps_q"], m) and m["r"] >= m["d"]
    assert m["r"] <= m["d"] + AUTHORS.n_q * m["eps_q"]
    y = m["d"] - m["eps_q"]
    # not (c(y) + tau l_y < c(r) + tau l_r)
    assert cost(y, m) + m["tau"] * m["l_y_minus_l_r"] >= cost(m["r"], m)
    assert two_agent_above_with_target(AUTHORS, tau_max=0.0).status == "proved"


def test_ramp_floor_never_shortens_inside_with_the_target_term():
    assert ramp_inside_no_shortening(GENERAL).status == "proved"
    assert ramp_inside_no_shortening(AUTHORS, tau_max=1e6).status == "proved"


def test_the_authors_ranges_lie_within_the_general_ones():
    """What is proved for GENERAL holds for AUTHORS (the docstring examples rely on it)."""
    import dataclasses

    for f in dataclasses.fields(AUTHORS):
        a, g = getattr(AUTHORS, f.name), getattr(GENERAL, f.name)
        if isinstance(a, tuple):
            assert g[0] <= a[0] <= a[1] <= g[1], f.name
        else:
            assert a == g, f.name
