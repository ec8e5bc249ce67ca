"""Tests of analysis.formal.stl: numpy robustness against a loop reference and against rtamt."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from analysis.formal.stl import (
    STL_SPECS,
    SpecThresholds,
    evaluate_specs,
    evaluate_specs_rtamt,
    longest_run_duration,
    window_max,
)
from ephemeral.errors import ShapeError

TH = SpecThresholds(dist_thr=0.3, radius_thr=1.0, r_tar=0.5, t_switch=0.4, t_settle=1.0,
                    t_hold=0.6, tau=0.25)


def reference(t, dmin, radius, err, th):
    """Direct loop transcription of the definitions in the module docstring."""
    s = [ti - t[0] for ti in t]
    n = len(t)
    span = s[-1]
    eps = 1e-9
    after = [k for k in range(n) if s[k] >= th.t_switch - eps]
    safety = min((dmin[k] - th.dist_thr for k in after), default=math.inf)

    def ev_alw(margin, bound):
        cands = [min(margin[j] for j in range(k, n)) for k in range(n) if s[k] <= bound + eps]
        return max(cands, default=-math.inf)

    compact = ev_alw([th.radius_thr - r for r in radius], th.t_settle)
    target = ev_alw([th.r_tar - e for e in err], span - th.t_hold)
    outer = [k for k in after if s[k] <= span - th.tau + eps]
    bounded = min(
        (max(dmin[j] - th.dist_thr for j in range(n) if s[k] - eps <= s[j] <= s[k] + th.tau + eps)
         for k in outer),
        default=math.inf,
    )
    ends = [*t, t[-1] + (t[-1] - t[-2])]
    longest, start = 0.0, None
    for k in range(n + 1):
        bad = k < n and k in after and dmin[k] < th.dist_thr
        if bad and start is None:
            start = k
        if not bad and start is not None:
            longest = max(longest, ends[k] - ends[start])
            start = None
    return {
        "safety": safety,
        "compactness": compact,
        "target_holding": target,
        "bounded_violation": bounded,
        "longest_violation": longest,
        "bounded_violation_time": th.tau - longest,
    }


def random_run(rng, n, uniform=True):
    if uniform:
        t = 3.0 + 0.1 * np.arange(n)
    else:
        t = 3.0 + np.cumsum(rng.uniform(0.02, 0.2, size=n))
    dmin = 0.3 + rng.normal(0, 0.1, size=n)
    radius = 1.0 + np.cumsum(rng.normal(0, 0.1, size=n)) * 0.3
    err = np.abs(0.5 + rng.normal(0, 0.2, size=n))
    return t, dmin, radius, err


@st.composite
def thresholds(draw):
    f = st.floats(0.0, 2.5, allow_nan=False)
    return SpecThresholds(
        dist_thr=0.3, radius_thr=1.0, r_tar=0.5, t_switch=draw(f), t_settle=draw(f),
        t_hold=draw(f), tau=draw(st.floats(0.01, 1.0)),
    )


@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 40), uniform=st.booleans(),
       th=thresholds())
def test_numpy_matches_loop_reference(seed, n, uniform, th):
    t, dmin, radius, err = random_run(np.random.default_rng(seed), n, uniform)
    got = evaluate_specs(t, dmin, radius, err, th)
    want = reference(list(t), list(dmin), list(radius), list(err), th)
    assert set(got) == set(want)
    for key in want:
        assert got[key] == pytest.approx(want[key], abs=1e-12), key


def test_batch_equals_rows():
    rng = np.random.default_rng(3)
    runs = [random_run(rng, 50) for _ in range(7)]
    t = runs[0][0]
    d, r, e = (np.stack([run[i] for run in runs]) for i in (1, 2, 3))
    batch = evaluate_specs(t, d, r, e, TH)
    for i in range(7):
        one = evaluate_specs(t, d[i], r[i], e[i], TH)
        for key, value in one.items():
            assert batch[key].shape == (7,)
            assert batch[key][i] == value


@pytest.mark.parametrize("seed", range(12))
def test_rtamt_agrees_with_numpy(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(10, 60))
    t, dmin, radius, err = random_run(rng, n)
    dt = 0.1
    th = SpecThresholds(
        dist_thr=0.3, radius_thr=1.0, r_tar=0.5,
        t_switch=float(rng.uniform(0, 0.3 * n * dt)), t_settle=float(rng.uniform(0, n * dt)),
        t_hold=float(rng.uniform(0, 0.5 * n * dt)), tau=float(rng.uniform(0.05, 0.6)),
    )
    ours = evaluate_specs(t, dmin, radius, err, th)
    theirs = evaluate_specs_rtamt(t, dmin, radius, err, th)
    assert set(theirs) == set(STL_SPECS)
    for key in STL_SPECS:
        assert theirs[key] == pytest.approx(ours[key], abs=1e-12), key


def test_rtamt_agrees_on_bounds_that_fall_on_samples():
    """Bounds that are whole multiples of dt (the rounding edge) agree too."""
    rng = np.random.default_rng(99)
    t, dmin, radius, err = random_run(rng, 40)
    th = SpecThresholds(dist_thr=0.3, radius_thr=1.0, r_tar=0.5, t_switch=0.5, t_settle=1.2,
                        t_hold=0.7, tau=0.3)
    ours = evaluate_specs(t, dmin, radius, err, th)
    theirs = evaluate_specs_rtamt(t, dmin, radius, err, th)
    for key in STL_SPECS:
        assert theirs[key] == pytest.approx(ours[key], abs=1e-12), key


def test_known_violation_lengths():
    t = 0.1 * np.arange(30)
    dmin = np.full(30, 0.5)
    dmin[5:8] = 0.2  # 3 samples: 0.3 s
    dmin[12:14] = 0.1  # 2 samples: 0.2 s
    ones = np.ones(30)
    th_short = SpecThresholds(dist_thr=0.3, radius_thr=2, r_tar=2, t_switch=0, tau=0.25)
    th_long = SpecThresholds(dist_thr=0.3, radius_thr=2, r_tar=2, t_switch=0, tau=0.35)
    short = evaluate_specs(t, dmin, ones, ones, th_short)
    long_ = evaluate_specs(t, dmin, ones, ones, th_long)
    assert short["longest_violation"] == pytest.approx(0.3)
    assert short["bounded_violation"] < 0 < long_["bounded_violation"]
    assert short["bounded_violation_time"] < 0 < long_["bounded_violation_time"]
    assert short["safety"] == pytest.approx(0.1 - 0.3)
    # a violation before the switch is ignored by every safety formula
    late = SpecThresholds(dist_thr=0.3, radius_thr=2, r_tar=2, t_switch=1.5, tau=0.25)
    rob = evaluate_specs(t, dmin, ones, ones, late)
    assert rob["safety"] == pytest.approx(0.2)
    assert rob["longest_violation"] == 0.0


@pytest.mark.parametrize("seed", range(20))
def test_stl_and_duration_forms_agree_in_sign(seed):
    """Uniform sampling, violations away from the end: both bounded forms share the sign."""
    rng = np.random.default_rng(seed)
    n, dt = 80, 0.1
    t = dt * np.arange(n)
    dmin = np.full(n, 1.0)
    for _ in range(int(rng.integers(0, 4))):
        start, length = int(rng.integers(0, n - 20)), int(rng.integers(1, 9))
        dmin[start : start + length] = 0.1
    tau = dt * (int(rng.integers(1, 8)) + 0.5)
    th = SpecThresholds(dist_thr=0.3, radius_thr=2, r_tar=2, tau=tau)
    rob = evaluate_specs(t, dmin, np.ones(n), np.ones(n), th)
    assert np.sign(rob["bounded_violation"]) == np.sign(rob["bounded_violation_time"])


def test_shift_invariance_of_safety():
    rng = np.random.default_rng(5)
    t, dmin, radius, err = random_run(rng, 30)
    base = evaluate_specs(t, dmin, radius, err, TH)
    up = evaluate_specs(t, dmin + 0.25, radius - 0.25, err - 0.1, TH)
    assert up["safety"] == pytest.approx(base["safety"] + 0.25)
    assert up["bounded_violation"] == pytest.approx(base["bounded_violation"] + 0.25)
    assert up["compactness"] == pytest.approx(base["compactness"] + 0.25)
    assert up["target_holding"] == pytest.approx(base["target_holding"] + 0.1)


def test_empty_windows_are_vacuous():
    t = 0.1 * np.arange(5)
    ones = np.ones(5)
    th = SpecThresholds(dist_thr=0.3, radius_thr=2, r_tar=2, t_switch=10.0, t_hold=10.0)
    rob = evaluate_specs(t, ones, ones, ones, th)
    assert rob["safety"] == math.inf and rob["bounded_violation"] == math.inf
    assert rob["target_holding"] == -math.inf
    assert evaluate_specs_rtamt(t, ones, ones, ones, th)["target_holding"] == -math.inf


def test_window_max_and_runs_against_loops():
    rng = np.random.default_rng(8)
    x = rng.normal(size=(3, 37))
    lo = rng.integers(0, 37, size=50)
    hi = np.minimum(lo + rng.integers(0, 20, size=50), 36)
    got = window_max(x, lo, hi)
    want = np.array([[row[a : b + 1].max() for a, b in zip(lo, hi, strict=True)] for row in x])
    np.testing.assert_array_equal(got, want)
    v = np.array([[True, True, False, True], [False, False, False, False]])
    np.testing.assert_allclose(longest_run_duration(v, np.array([0.0, 1.0, 3.0, 4.0])), [3.0, 0])


@pytest.mark.parametrize(
    ("times", "dmin", "exc", "match"),
    [
        (np.arange(5.0), np.ones(4), ShapeError, r"\(T,\) or \(R, T\)"),
        (np.arange(1.0), np.ones(1), ShapeError, "T >= 2"),
        (np.array([0.0, 1.0, 1.0]), np.ones(3), ValueError,
         r"must increase from sample to sample, found equal time stamps: t\[1\] = 1.0"),
        (np.array([0.0, 2.0, 1.0]), np.ones(3), ValueError, "a time stamp going back"),
        (np.arange(3.0), np.array([1.0, np.nan, 1.0]), ValueError, "finite"),
        (np.arange(3.0), np.ones((2, 2, 3)), ShapeError, "dmin"),
    ],
)
def test_bad_signals(times, dmin, exc, match):
    n = times.shape[0]
    with pytest.raises(exc, match=match):
        evaluate_specs(times, dmin, np.ones(n), np.ones(n), TH)


def test_mismatched_batch_shapes():
    with pytest.raises(ShapeError, match="same shape"):
        evaluate_specs(np.arange(4.0), np.ones((2, 4)), np.ones((3, 4)), np.ones((2, 4)), TH)


def test_rtamt_rejects_batches_and_nonuniform_times():
    with pytest.raises(ShapeError, match="one run"):
        evaluate_specs_rtamt(np.arange(4.0), np.ones((2, 4)), np.ones((2, 4)), np.ones((2, 4)),
                             TH)
    t = np.array([0.0, 0.1, 0.3, 0.4])
    with pytest.raises(ValueError, match="uniform"):
        evaluate_specs_rtamt(t, np.ones(4), np.ones(4), np.ones(4), TH)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dist_thr": 0.0}, "dist_thr must be > 0"),
        ({"tau": -1.0}, "tau must be > 0"),
        ({"t_settle": -0.1}, "t_settle must be >= 0"),
        ({"r_tar": float("inf")}, "finite"),
        ({"radius_thr": "1"}, "finite number"),
    ],
)
def test_bad_thresholds(kwargs, match):
    base = {"dist_thr": 0.3, "radius_thr": 1.0, "r_tar": 0.5}
    with pytest.raises(ValueError, match=match):
        SpecThresholds(**{**base, **kwargs})
