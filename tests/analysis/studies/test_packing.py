"""The flock packed by exact predictions (analysis.studies.packing)."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.engine.config import SimConfig
from analysis.studies.packing import _potential, packed_flock
from ephemeral.decision.costs import CostWeights, equilibrium_distance
from ephemeral.metrics import radius_threshold


def test_gradient_matches_finite_differences() -> None:
    rng = np.random.default_rng(3)
    x = rng.uniform(-2.0, 2.0, size=12)
    w = SimConfig().cost
    _, grad = _potential(x, 4, w)
    step = 1e-6
    numeric = np.array([
        (_potential(x + step * e, 4, w)[0] - _potential(x - step * e, 4, w)[0]) / (2 * step)
        for e in np.eye(12)
    ])  # fmt: skip
    assert np.allclose(grad, numeric, rtol=1e-5, atol=1e-3)


def test_a_pair_without_target_settles_at_the_equilibrium_distance() -> None:
    w = CostWeights(w_tar=0.0)
    p = packed_flock(2, w, np.random.default_rng(0), n_starts=3)
    assert p.min_distance == pytest.approx(equilibrium_distance(w), abs=1e-4)


@pytest.mark.slow
@pytest.mark.parametrize("n", [5, 9, 15])
def test_radius_threshold_is_1_7_to_1_8_packed_radii(n: int) -> None:
    """radius_thr (cube-root form, F = 20) against the packed flock of the closed-loop weights:
    loose enough for a noisy flock, tight enough that a flock twice as spread fails."""
    cfg = SimConfig()
    p = packed_flock(n, cfg.cost, np.random.default_rng(0))
    thr = radius_threshold(cfg.cost.r_drone, n, cfg.metrics.radius_factor, form="cube-root")
    assert 1.7 <= thr / p.radius <= 1.8


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="n must be"):
        packed_flock(1, CostWeights(), np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_starts"):
        packed_flock(3, CostWeights(), np.random.default_rng(0), n_starts=0)


def test_the_study_fits_both_threshold_forms_to_the_smallest_packed_flock() -> None:
    """radius_thr's two forms, F fitted so that both give 1.25 times the 5-drone radius: by
    hand, the seed form at n is that radius times (5 / n)^(1/3), the cube-root form times
    (n / 5)^(1/3)."""
    from analysis.studies.packing import STUDY, THRESHOLD_MARGIN, PackingPlan
    from analysis.studies.study import Case, CaseResult

    plan = PackingPlan(sizes=(5, 9, 15), w_tars=(0.0,), n_starts=2)
    radii = {5: 2.0, 9: 2.4, 15: 2.7}
    results = [CaseResult(Case(f"n{n}", {"n": n}), {"n": n, "w_tar": 0.0, "n_starts": 2,
                                                   "radius": r, "min_distance": 1.0})
               for n, r in radii.items()]  # fmt: skip
    summary = STUDY.aggregate(plan, results)
    target = THRESHOLD_MARGIN * radii[5]
    assert summary["threshold"]["radius"] == pytest.approx(target)
    for row in summary["threshold"]["rows"]:
        n = row["n"]
        assert row["packed_radius"] == radii[n]
        assert row["seed"] == pytest.approx(target * (5 / n) ** (1 / 3))
        assert row["cube-root"] == pytest.approx(target * (n / 5) ** (1 / 3))
    assert summary["d_eq"] == pytest.approx(equilibrium_distance(CostWeights()))


def test_the_studys_case_is_the_packed_flock_and_its_plan_is_checked() -> None:
    from analysis.studies.packing import STUDY, PackingPlan
    from analysis.studies.study import Case, CaseContext

    case = Case("n2", {"n": 2, "w_tar": 0.0, "n_starts": 2}, (0,))
    out = STUDY.run_case(case, CaseContext())
    assert out["min_distance"] == pytest.approx(equilibrium_distance(CostWeights(w_tar=0.0)),
                                                abs=1e-4)  # fmt: skip
    labels = [c.label for c in STUDY.cases(PackingPlan(sizes=(5, 9)), {})]
    assert labels == ["n5_wtar0", "n5_wtar6000", "n5_wtar12000", "n9_wtar0", "n9_wtar6000",
                      "n9_wtar12000", "n5_wtar6000_starts8"]  # fmt: skip
    with pytest.raises(ValueError, match="hold 0"):
        PackingPlan(w_tars=(6000.0,))
    with pytest.raises(ValueError, match="sizes must be"):
        PackingPlan(sizes=(1,))


def test_a_pair_across_the_target_settles_where_separation_balances_the_pulls() -> None:
    """The root of the force balance, against the minimum of the two-drone potential with the
    target (each drone at d / 2 from it: d/dd of w_coh d^2 + w_sep f(d - a) + w_tar d)."""
    from analysis.studies.packing import opposed_pair_distance

    w = CostWeights()
    d = opposed_pair_distance(w)
    a = 2 * w.r_drone + w.chi_sep
    assert (d - a) ** 3 * (w.w_tar + 2 * w.w_coh * d) == pytest.approx(2 * w.w_sep, rel=1e-9)
    p = packed_flock(2, w, np.random.default_rng(0), n_starts=3)
    assert p.min_distance == pytest.approx(d, abs=1e-4)
