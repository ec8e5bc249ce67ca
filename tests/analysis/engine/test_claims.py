"""Claims over seeds: per-run figures from true positions, per-case verdicts and CIs."""

from __future__ import annotations

import numpy as np
import pytest
from configs import sim_config

from analysis.engine.claims import F_GRID, bootstrap_ci, case_summary, radius_growth, run_rows
from analysis.engine.config import SimConfig
from analysis.engine.results import FlockRun
from ephemeral.metrics import flock_radius, min_distance, radius_threshold


def _run(positions: np.ndarray, times: np.ndarray, cfg: SimConfig) -> FlockRun:
    r, t, n, _ = positions.shape
    return FlockRun(
        times=times, positions=positions, velocities=np.zeros_like(positions),
        setpoints=np.zeros_like(positions), explored=np.zeros((r, t, n), bool),
        ready=np.ones((r, t, n), bool), min_distance=min_distance(positions),
        radius=flock_radius(positions), centroid_error=np.zeros((r, t)),
        targets=np.zeros((t, 3)), seeds=list(range(1, r + 1)), config={}, dist_thr=0.28,
        radius_thr=radius_threshold(0.07, n, 20.0, form="cube-root"),
    )  # fmt: skip


def test_growth_separates_a_trend_from_noise() -> None:
    rng = np.random.default_rng(0)
    t = np.linspace(-2.0, 120.0, 2000)
    still = 2.0 + 0.1 * rng.standard_normal(t.size)
    assert radius_growth(t, still, 20.0)["bounded"]
    grows = still + 0.01 * t  # 1 m over the run against a 0.4 m spread
    g = radius_growth(t, grows, 20.0)
    assert not g["bounded"] and g["slope"] == pytest.approx(0.01, rel=0.05)
    with pytest.raises(ValueError, match="three samples"):
        radius_growth(t, still, 500.0)


@pytest.mark.parametrize("eps", [0.0, 1e-15, -1e-15, 1e-12])
def test_a_still_flock_is_bounded_whatever_the_rounding(eps: float) -> None:
    """A constant radius is bounded with trend and spread at rounding level, of either sign:
    the verdict must not hang on the BLAS or numpy build (it did, with ``trend <= spread``)."""
    t = np.linspace(0.0, 60.0, 601)
    ramp = eps * np.arange(t.size)  # a rounding-level drift, no spread to speak of
    g = radius_growth(t, 2.0 + ramp, 5.0)
    assert g["bounded"] and g["tolerance"] == pytest.approx(0.002, rel=1e-9)  # 0.1 % of 2 m


def test_growth_tolerance_is_a_share_of_the_radius_and_nothing_more() -> None:
    """Noiseless ramps: a trend of 0.05 % of the radius is bounded, one of 0.2 % is not (the
    tolerance is 0.1 % of the median radius); rel_tol = 0 is the plain trend-vs-spread rule."""
    t = np.linspace(0.0, 100.0, 1001)
    span = t[-1] - 0.0
    for share, bounded in ((0.0005, True), (0.002, False)):
        g = radius_growth(t, 2.0 + share * 2.0 * t / span, 0.0)
        assert g["bounded"] is bounded, (share, g)
    assert not radius_growth(t, 2.0 + 1e-6 * t, 0.0, rel_tol=0.0)["bounded"]
    with pytest.raises(ValueError, match="rel_tol"):
        radius_growth(t, 2.0 + 0.0 * t, 0.0, rel_tol=-0.1)


def test_bootstrap_ci_covers_the_mean_about_as_often_as_it_says() -> None:
    rng = np.random.default_rng(1)
    hits = 0
    for _ in range(300):
        x = rng.normal(3.0, 1.0, 10)
        lo, hi = bootstrap_ci(x, rng, n_boot=500)
        hits += lo <= 3.0 <= hi
    # percentile bootstrap of a 10-sample mean under-covers a little (about 0.91)
    assert 0.85 <= hits / 300 <= 0.98
    with pytest.raises(ValueError, match="at least one"):
        bootstrap_ci([], rng)


def test_crashes_and_contacts_are_read_from_positions_and_fail_every_claim() -> None:
    cfg = sim_config({"metrics.settle_window": 1.0})
    times = np.linspace(-0.5, 4.0, 46)
    base = np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]])
    pos = np.broadcast_to(base, (3, times.size, 3, 3)).copy()
    pos[1, 30:, 2, 2] = -0.01  # run 2: drone 2 under the floor from t = 2.5 s
    pos[2, 40:, 1] = pos[2, 40:, 0] + [0.1, 0.0, 0.0]  # run 3: a pair 0.1 m apart (< 0.14)
    rows = run_rows(_run(pos, times, cfg), cfg, "synthetic")
    assert [r["crashed"] for r in rows] == [False, True, False]
    assert rows[1]["first_crash_time"] == pytest.approx(times[30])
    assert [r["contact"] for r in rows] == [False, False, True]
    assert rows[1]["dist_ok"] == 1.0  # the crash does not show in the distances ...
    s = case_summary(rows, np.random.default_rng(2))
    assert s["n_crashed"] == 1 and s["n_contact"] == 1
    assert s["dist_ok_worst"] == 0.0 and not s["dist_claim"]  # ... but fails the claim
    assert s["radius_ok_by_F"]["20"]["pass_share"] == pytest.approx(1 / 3)


def test_compactness_flips_where_radius_thr_passes_the_flock_radius() -> None:
    """A still 5-drone flock of radius 2.0 m is compact from the first F with radius_thr >= 2."""
    cfg = sim_config({"metrics.settle_window": 1.0})
    times = np.linspace(0.0, 5.0, 51)
    ang = np.linspace(0.0, 2 * np.pi, 5, endpoint=False)
    ring = np.stack([2.0 * np.cos(ang), 2.0 * np.sin(ang), np.full(5, 2.0)], axis=-1)
    pos = np.broadcast_to(ring, (2, times.size, 5, 3)).copy()
    s = case_summary(run_rows(_run(pos, times, cfg), cfg, "ring"), np.random.default_rng(3))
    first = min(f for f in F_GRID if radius_threshold(0.07, 5, f, form="cube-root") >= 2.0)
    assert s["compact_from_F"] == first
    assert s["radius_ok_by_F"][f"{first - 1:g}"]["median"] == 0.0
    assert s["n_bounded"] == 2


def test_the_growth_tolerance_changes_no_committed_verdict() -> None:
    """The committed reproduction's runs (papers/figures/reproduce, decided by the plain
    ``|trend| <= spread`` rule) keep their verdicts under the tolerance: it absorbs rounding,
    not growth that a run resolves."""
    import json
    from pathlib import Path

    from analysis.engine.claims import GROWTH_TOL

    path = Path(__file__).resolve().parents[3] / "papers/figures/reproduce/summary.json"
    runs = [r for c in json.loads(path.read_text(encoding="utf-8"))["claims"] for r in c["runs"]]
    assert len(runs) > 100
    for r in runs:
        g = r["growth"]
        plain = abs(g["trend"]) <= g["spread"]
        tol = GROWTH_TOL * r["median_radius_settled"]
        assert g["bounded"] == plain == (abs(g["trend"]) <= max(g["spread"], tol)), r["case"]
