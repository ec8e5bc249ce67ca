"""The flock packed by exact predictions: minimum of the global-neighbourhood potential.

With a global neighbourhood and exact range predictions, every agent's cost (Eqs. 15-18, AERIAL-A)
is, up to terms that do not depend on its own position, the potential

``Phi(X) = 1 / (N - 1) * sum_{i < j} (w_coh d_ij^2 + w_sep f(d_ij - 2 r_drone - chi_sep))
+ w_tar * sum_i |x_i - target|``

so the flock's equilibria are the stationary points of Phi (``papers/decision_findings.md``). Its
minimum is the flock that a perfect estimator would settle into: the yardstick for the
compactness threshold radius_thr (Eq. 25). Positions in metres, world frame, target at the
origin.

``python -m analysis packing --out papers/figures/packing`` (:data:`STUDY`) writes the packed
flocks that ``papers/decision_findings.md`` quotes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq, minimize

from analysis.engine.io import atomic_write_text, dumps_json
from analysis.studies.study import Case, CaseContext, CaseResult, require_ok
from ephemeral.decision._kernels import barrier
from ephemeral.decision.costs import CostWeights, equilibrium_distance
from ephemeral.metrics import (
    RADIUS_FORMS,
    RadiusForm,
    flock_radius,
    min_distance,
    radius_threshold,
)

__all__ = ["STUDY", "THRESHOLD_MARGIN", "PackedFlock", "PackingPlan", "PackingStudy",
           "opposed_pair_distance", "packed_flock"]


@dataclass(frozen=True)
class PackedFlock:
    """The best local minimum found.

    Attributes
    ----------
    positions : ndarray, shape (N, 3)
        Agent positions, m (target at the origin).
    radius : float
        Eq. 24, m.
    min_distance : float
        Eq. 22, m.
    potential : float
        Phi at the minimum (cost units).
    """

    positions: NDArray[np.float64]
    radius: float
    min_distance: float
    potential: float


def _potential(
    flat: NDArray[np.float64], n: int, w: CostWeights
) -> tuple[float, NDArray[np.float64]]:
    """Phi and its gradient for the flattened positions (3 N,)."""
    x = flat.reshape(n, 3)
    diff = x[:, None, :] - x[None, :, :]
    d = np.sqrt(np.sum(diff * diff, axis=-1) + np.eye(n))  # 1 on the diagonal, unused
    iu = np.triu_indices(n, 1)
    x0, _, slope = w.floor_constants
    gap = d - w.sep_offset
    f = barrier(gap.copy(), w)  # Eq. 17 with its floor, as the cost terms use it
    inside = gap <= x0
    outside_slope = -2.0 / np.where(inside, 1.0, gap) ** 3
    floor_slope = -slope if w.separation_floor == "ramp" else 0.0
    df = np.where(inside, floor_slope, outside_slope)
    pair = w.w_coh * d * d + w.w_sep * f
    dpair = 2.0 * w.w_coh * d + w.w_sep * df
    np.fill_diagonal(dpair, 0.0)
    scale = 1.0 / max(n - 1, 1)
    lengths = np.linalg.norm(x, axis=1)
    phi = scale * float(np.sum(pair[iu])) + w.w_tar * float(np.sum(lengths))
    unit = diff / d[..., None]
    grad = scale * np.einsum("ij,ijk->ik", dpair, unit)
    grad += w.w_tar * x / np.maximum(lengths, 1e-12)[:, None]
    return phi, grad.ravel()


def packed_flock(
    n: int, weights: CostWeights, rng: np.random.Generator, *, n_starts: int = 32
) -> PackedFlock:
    """Minimise the potential from ``n_starts`` random starts; return the lowest minimum.

    Parameters
    ----------
    n : int
        Flock size |D|, >= 2.
    weights : CostWeights
        Cost weights (AERIAL-A terms).
    rng : numpy.random.Generator
        Source of the random starts (uniform in a cube of side 2 n^(1/3) m at the target).
    n_starts : int
        Number of starts, >= 1.

    Raises
    ------
    ValueError
        If ``n < 2`` or ``n_starts < 1``.

    Examples
    --------
    >>> p = packed_flock(2, CostWeights(w_tar=0.0), np.random.default_rng(0), n_starts=2)
    >>> round(p.min_distance, 2)  # d_eq of the pair potential
    2.58
    """
    if n < 2:
        raise ValueError(f"n must be >= 2 drones, got {n}")
    if n_starts < 1:
        raise ValueError(f"n_starts must be >= 1, got {n_starts}")
    best: PackedFlock | None = None
    half = float(np.cbrt(n))
    for _ in range(n_starts):
        start = rng.uniform(-half, half, size=(n, 3))
        res = minimize(_potential, start.ravel(), args=(n, weights), jac=True, method="L-BFGS-B",
                       options={"maxiter": 5000, "gtol": 1e-9})
        pos = res.x.reshape(n, 3)
        if best is None or res.fun < best.potential:
            best = PackedFlock(pos, float(flock_radius(pos)), float(min_distance(pos)),
                               float(res.fun))
    assert best is not None
    return best


@dataclass(frozen=True)
class PackingPlan:
    """What the packing study minimises.

    Attributes
    ----------
    sizes : tuple of int
        Flock sizes |D|, each >= 2.
    w_tars : tuple of float
        Target weights w_tar (per m, >= 0; 0: no target term, which must be one of them),
        with the other weights the authors' (:class:`~ephemeral.decision.costs.CostWeights`).
    n_starts : int
        Random starts per minimisation, >= 1.
    few_starts : int
        The starts of the check of the 5-drone case at w_tar 6000 with fewer starts, >= 1.
    seed : int
        Seed of every minimisation's generator, >= 0.
    """

    sizes: tuple[int, ...] = (5, 9, 15)
    w_tars: tuple[float, ...] = (0.0, 6000.0, 12000.0)
    n_starts: int = 32
    few_starts: int = 8
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.sizes or any(int(n) != n or n < 2 for n in self.sizes):
            raise ValueError(f"sizes must be integers >= 2 drones, got {self.sizes}")
        if 0.0 not in self.w_tars or any(not w >= 0 for w in self.w_tars):
            raise ValueError(f"w_tars must be >= 0 per m and hold 0 (no target: the flock "
                             f"radius_thr is fitted to), got {self.w_tars}")
        for name in ("n_starts", "few_starts"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")


def opposed_pair_distance(weights: CostWeights) -> float:
    """Distance of two agents on opposite sides of the target at rest, m: the root of
    ``2 w_sep / (d - a)^3 = w_tar + 2 w_coh d`` on ``d > a`` (separation against the target
    and cohesion pulls; ``a = 2 r_drone + chi_sep``), which is unique since the left side
    falls and the right side rises in d.

    Examples
    --------
    >>> round(opposed_pair_distance(CostWeights()), 2)
    1.81
    """
    a = 2.0 * weights.r_drone + weights.chi_sep

    def balance(d: float) -> float:
        return 2.0 * weights.w_sep / (d - a) ** 3 - weights.w_tar - 2.0 * weights.w_coh * d

    hi = a + 1.0
    while balance(hi) > 0.0:
        hi = a + 2.0 * (hi - a)
    return float(brentq(balance, a + 1e-9, hi, xtol=1e-12))


#: The packed radius the compactness threshold is fitted to: this many times the smallest
#: flock's packed radius without a target (``papers/decision_findings.md``, Eq. 25).
THRESHOLD_MARGIN = 1.25


class PackingStudy:
    """The packed flocks (module docstring) on the study protocol: one cached case per flock
    size and target weight; ``packing.json`` holds the rows (with each closest pair's margin
    above the separation offset), the two-agent equilibrium ``d_eq``, the offset, the
    distance of a pair held apart across the target (:func:`opposed_pair_distance`) and the
    factor F of each form of radius_thr (Eq. 25) that
    puts it at :data:`THRESHOLD_MARGIN` times the smallest flock's packed radius."""

    name = "packing"
    help = ("the flock packed by exact predictions (the minimum of its potential): radius, "
            "spacing, the forms of radius_thr")
    quick_help = "5 and 9 drones, 8 starts (about a minute on 2 cores)"
    workers: int | None = None

    def configure(self, parser: Any) -> None:
        """``--seed``."""
        parser.add_argument("--seed", type=int, default=0,
                            help="seed of the random starts (default 0)")  # fmt: skip

    def plan(self, args: Any) -> PackingPlan:
        """The plan of ``--quick`` and ``--seed``; :class:`ValueError` for a negative seed."""
        if args.quick:
            return PackingPlan(sizes=(5, 9), n_starts=8, few_starts=4, seed=args.seed)
        return PackingPlan(seed=args.seed)

    def outputs(self, plan: PackingPlan) -> list[str]:
        """``packing.json``."""
        del plan
        return ["packing.json"]

    def cases(self, plan: PackingPlan, done: Mapping[str, CaseResult]) -> list[Case]:
        """One case per size and target weight, then the few-starts check."""
        del done
        cases = [Case(f"n{n}_wtar{w:g}", {"n": n, "w_tar": w, "n_starts": plan.n_starts},
                      (plan.seed,)) for n in plan.sizes for w in plan.w_tars]  # fmt: skip
        n, w = min(plan.sizes), 6000.0
        few = {"n": n, "w_tar": w, "n_starts": plan.few_starts}
        cases.append(Case(f"n{n}_wtar{w:g}_starts{plan.few_starts}", few, (plan.seed,)))
        return cases

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        """:func:`packed_flock` of the case: radius, min. distance, potential."""
        del ctx
        p = case.params
        rng = np.random.default_rng(case.seeds[0])
        best = packed_flock(int(p["n"]), CostWeights(w_tar=float(p["w_tar"])), rng,
                            n_starts=int(p["n_starts"]))  # fmt: skip
        return {"n": int(p["n"]), "w_tar": float(p["w_tar"]), "n_starts": int(p["n_starts"]),
                "seed": case.seeds[0], "radius": best.radius,
                "min_distance": best.min_distance, "potential": best.potential}  # fmt: skip

    def aggregate(self, plan: PackingPlan, results: Sequence[CaseResult]) -> dict[str, Any]:
        """The rows, ``d_eq``, the offset and the threshold forms."""
        require_ok(results, "packing case")
        rows = [r.result for r in results if r.result is not None]
        untargeted = {r["n"]: r for r in rows
                      if r["w_tar"] == 0.0 and r["n_starts"] == plan.n_starts}  # fmt: skip
        weights = CostWeights()
        smallest = min(plan.sizes)
        target = THRESHOLD_MARGIN * untargeted[smallest]["radius"]
        factors: dict[RadiusForm, float] = {
            form: target / radius_threshold(weights.r_drone, smallest, 1.0, form=form)
            for form in RADIUS_FORMS}
        forms = [{"n": n, "packed_radius": untargeted[n]["radius"],
                  **{form: radius_threshold(weights.r_drone, n, f, form=form)
                     for form, f in factors.items()}}
                 for n in plan.sizes]  # fmt: skip
        offset = 2.0 * weights.r_drone + weights.chi_sep
        rows = [{**r, "above_offset": r["min_distance"] - offset} for r in rows]
        return {"rows": rows, "d_eq": equilibrium_distance(weights), "sep_offset": offset,
                "opposed_pair": opposed_pair_distance(weights),
                "threshold": {"margin": THRESHOLD_MARGIN, "radius": target, "factor": factors,
                              "rows": forms},
                "plan": {"sizes": list(plan.sizes), "w_tars": list(plan.w_tars),
                         "n_starts": plan.n_starts, "few_starts": plan.few_starts,
                         "seed": plan.seed}}  # fmt: skip

    def render(self, plan: PackingPlan, summary: dict[str, Any], stage: Path) -> None:
        """``packing.json``."""
        del plan
        atomic_write_text(stage / "packing.json", dumps_json(summary))

    def describe(self, plan: PackingPlan, summary: dict[str, Any], out: Path) -> list[str]:
        """One line per packed flock, and where the file is."""
        del plan
        lines = [f"n={r['n']:<3d} w_tar={r['w_tar']:<7g} starts={r['n_starts']:<3d} "
                 f"radius={r['radius']:.3f} m min_distance={r['min_distance']:.3f} m"
                 for r in summary["rows"]]  # fmt: skip
        return [*lines, f"d_eq={summary['d_eq']:.4f} m; wrote {out / 'packing.json'}"]


#: The packing study (:class:`PackingStudy`).
STUDY = PackingStudy()
