"""Claims over seeds: per-run figures read from true positions, and per-case verdicts.

Per run (:func:`run_rows`), from the logged true positions alone: ``dist_ok`` (share of
samples after the switch with min distance >= dist_thr), the minimum distance, ``contact``
(some pair closer than 2 r_drone) and ``crashed`` (some drone at or below the floor z = 0
after the switch), ``radius_ok`` at every F of :data:`F_GRID` (radius_thr = F r_drone
|D|^(1/3)), the median and maximum settled radius, and the radius's growth
(:func:`radius_growth`).

Per case (:func:`case_summary`): the mean of each figure with a percentile bootstrap CI over
the seeds (:func:`bootstrap_ci`; the seeds are independent runs), the worst seed, and claim
verdicts in which a crashed or contacted run fails every claim; the sensitivity of the
compactness verdict to F is the median ``radius_ok`` against F from 15 to 30.

Used by the reproduction's claims table (:mod:`analysis.studies.reproduce`) and the GPS-free
study (:mod:`analysis.studies.gps_free`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from analysis.engine.config import SimConfig
from analysis.engine.results import FlockRun, crash_summary
from ephemeral.metrics import radius_threshold

__all__ = [
    "DIST_OK_TARGET",
    "F_GRID",
    "GROWTH_TOL",
    "RADIUS_OK_TARGET",
    "bootstrap_ci",
    "case_summary",
    "radius_growth",
    "run_rows",
    "t_interval",
]

FloatArray = NDArray[np.float64]

#: Radius factors F of the sensitivity curves (radius_thr = F r_drone |D|^(1/3)).
F_GRID: tuple[float, ...] = tuple(float(f) for f in range(15, 31))
DIST_OK_TARGET = 0.99  #: dist_ok a run must reach in the worst seed
RADIUS_OK_TARGET = 0.95  #: median radius_ok a case must reach at F = 20
#: A radius trend smaller than this share of the median radius counts as bounded whatever its
#: spread (:func:`radius_growth`): 1 mm per metre of radius over the fitted window, far below
#: any length of the scene that matters (2 mm at a 2 m radius against a drone radius of 70 mm)
#: and far above rounding (1e-16 relative), so a still flock (trend and spread both rounding
#: noise) is bounded on every BLAS and numpy build. Chosen so small that no verdict of the
#: committed reproduction (239 runs) changes; 1 % would change two of them, 2.5 % four (large
#: flocks, whose radius is tens of metres).
GROWTH_TOL = 1e-3

def radius_growth(
    times: FloatArray, radius: FloatArray, t0: float, *, rel_tol: float = GROWTH_TOL
) -> dict[str, float]:
    """Least-squares growth of the radius after ``t0`` and whether it stays bounded.

    Parameters
    ----------
    times : (T,) float
        Sample times, s.
    radius : (T,) float
        Flock radius, m.
    t0 : float
        Start of the fit (the settling window), s.
    rel_tol : float
        Share of the median radius below which a trend counts as bounded whatever the spread
        (dimensionless, >= 0; default :data:`GROWTH_TOL`).

    Returns
    -------
    dict
        ``slope`` (m/s), ``trend`` (slope times the fitted span, m), ``spread`` (twice the
        std of the detrended radius, m), ``tolerance`` (``rel_tol`` times the median radius
        after ``t0``, m) and ``bounded`` (``abs(trend) <= max(spread, tolerance)``: the radius
        grows by less than its own fluctuation, or by less than a share of its size that no
        verdict resolves).

    Raises
    ------
    ValueError
        With fewer than three samples after ``t0``, or ``rel_tol`` negative or not finite.

    Examples
    --------
    >>> t = np.linspace(0.0, 100.0, 201)
    >>> radius_growth(t, 2.0 + 0.05 * t, 20.0)["bounded"]
    False
    >>> radius_growth(t, np.full(t.shape, 2.0), 20.0)["bounded"]  # a still flock
    True
    """
    if not (np.isfinite(rel_tol) and rel_tol >= 0.0):
        raise ValueError(f"rel_tol must be a finite number >= 0, got {rel_tol!r}")
    keep = times >= t0
    if np.count_nonzero(keep) < 3:
        raise ValueError(f"need at least three samples after t0 = {t0} s to fit a trend")
    t, r = times[keep], radius[keep]
    slope, icpt = np.polyfit(t, r, 1)
    resid = r - (slope * t + icpt)
    spread = 2.0 * float(np.std(resid))
    trend = float(slope) * float(t[-1] - t[0])
    tolerance = float(rel_tol) * float(np.median(r))
    return {
        "slope": float(slope),
        "trend": trend,
        "spread": spread,
        "tolerance": tolerance,
        "bounded": bool(abs(trend) <= max(spread, tolerance)),
    }


def run_rows(run: FlockRun, cfg: SimConfig, label: str) -> list[dict[str, Any]]:
    """One row of figures per seed of ``run`` (see the module docstring)."""
    after = run.times >= 0.0
    settle = cfg.metrics.settle_window
    settled = run.times >= settle
    r_drone = cfg.cost.r_drone
    n = run.n_drones
    deck = cfg.flowdeck
    rows = []
    for r in range(run.n_runs):
        dmin = run.min_distance[r][after]
        rad = run.radius[r]
        z = run.positions[r][after][..., 2]
        crash = crash_summary(run.times[after], run.positions[r][after])
        contact_idx = np.flatnonzero(dmin < 2.0 * r_drone)
        by_f = {
            f"{f:g}": float(
                np.mean(rad[settled] <= radius_threshold(r_drone, n, f, form="cube-root"))
            )
            for f in F_GRID
        }
        rows.append({
            "case": label,
            "scenario": cfg.name,
            "n_drones": n,
            "seed": int(run.seeds[r]),
            "odometry": cfg.odometry.source,
            "predictor": cfg.search.predictor,
            "dist_thr": run.dist_thr,
            "radius_thr": run.radius_thr,
            "dist_ok": float(np.mean(dmin >= run.dist_thr)),
            "min_distance": float(np.min(dmin)),
            "contact": bool(contact_idx.size),
            "first_contact_time": float(run.times[after][contact_idx[0]])
            if contact_idx.size else None,
            "crashed": crash["crashed"],
            "first_crash_time": crash["crash_times"][0][1] if crash["crashed"] else None,
            "radius_ok": by_f[f"{cfg.metrics.radius_factor:g}"]
            if f"{cfg.metrics.radius_factor:g}" in by_f else None,
            "radius_ok_by_F": by_f,
            "median_radius_settled": float(np.median(rad[settled])),
            "max_radius_settled": float(np.max(rad[settled])),
            "centroid_error_final": float(run.centroid_error[r, -1]),
            "min_altitude": float(np.min(z)),
            "max_altitude": float(np.max(z)),
            "deck_valid_fraction": float(np.mean((z >= deck.d_min) & (z <= deck.d_max))),
            "growth": radius_growth(run.times, rad, settle),
        })  # fmt: skip
    return rows


def bootstrap_ci(
    values: ArrayLike, rng: np.random.Generator, *, n_boot: int = 2000, level: float = 0.95
) -> tuple[float, float]:
    """Percentile bootstrap CI of the mean of ``values``.

    Raises
    ------
    ValueError
        For no values or a level outside (0, 1).

    Examples
    --------
    >>> lo, hi = bootstrap_ci([1.0, 2.0, 3.0, 4.0], np.random.default_rng(0))
    >>> bool(1.0 <= lo <= 2.5 <= hi <= 4.0)
    True
    """
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("bootstrap_ci needs at least one value")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    idx = rng.integers(0, x.size, size=(int(n_boot), x.size))
    means = x[idx].mean(axis=1)
    a = (1.0 - level) / 2.0
    return float(np.quantile(means, a)), float(np.quantile(means, 1.0 - a))


def t_interval(values: ArrayLike, level: float = 0.95) -> tuple[float, float]:
    """Student-t confidence interval of the mean of ``values`` (independent realisations).

    The mean twice when the interval cannot be estimated: one value, or all values equal.

    Raises
    ------
    ValueError
        For no values or a level outside (0, 1).

    Examples
    --------
    >>> lo, hi = t_interval([0.1, 0.2, 0.6])  # t quantile 4.303 for 2 degrees of freedom
    >>> round(lo, 3), round(hi, 3)
    (-0.357, 0.957)
    >>> t_interval([0.5, 0.5])
    (0.5, 0.5)
    """
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("t_interval needs at least one value")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    mean = float(x.mean())
    if x.size < 2 or np.all(x == x[0]):
        return mean, mean
    q = float(stats.t.ppf(0.5 + level / 2.0, x.size - 1))
    half = q * float(x.std(ddof=1)) / float(np.sqrt(x.size))
    return mean - half, mean + half


def case_summary(rows: list[dict[str, Any]], rng: np.random.Generator) -> dict[str, Any]:
    """Claims of one case over its seeds: means with bootstrap CIs, worst seeds, verdicts.

    A crashed or contacted run counts as failed for every claim (its ``dist_ok`` and
    ``radius_ok`` enter the verdicts as 0).
    """
    if not rows:
        raise ValueError("case_summary needs at least one run")
    failed = np.array([row["crashed"] or row["contact"] for row in rows])
    dist_ok = np.array([row["dist_ok"] for row in rows])
    dist_eff = np.where(failed, 0.0, dist_ok)
    seeds = [row["seed"] for row in rows]
    out: dict[str, Any] = {
        "case": rows[0]["case"],
        "scenario": rows[0]["scenario"],
        "n_drones": rows[0]["n_drones"],
        "odometry": rows[0]["odometry"],
        "predictor": rows[0]["predictor"],
        "n_seeds": len(rows),
        "radius_thr": rows[0]["radius_thr"],
        "n_crashed": int(sum(row["crashed"] for row in rows)),
        "n_contact": int(sum(row["contact"] for row in rows)),
        "dist_ok_mean": float(dist_ok.mean()),
        "dist_ok_ci": bootstrap_ci(dist_ok, rng),
        "dist_ok_worst": float(dist_eff.min()),
        "dist_ok_worst_seed": seeds[int(np.argmin(dist_eff))],
        "dist_claim": bool(dist_eff.min() >= DIST_OK_TARGET),
        "min_distance_worst": float(min(row["min_distance"] for row in rows)),
        "median_radius_mean": float(np.mean([row["median_radius_settled"] for row in rows])),
        "median_radius_ci": bootstrap_ci([row["median_radius_settled"] for row in rows], rng),
        "max_radius_worst": float(max(row["max_radius_settled"] for row in rows)),
        "slope_mean": float(np.mean([row["growth"]["slope"] for row in rows])),
        "slope_ci": bootstrap_ci([row["growth"]["slope"] for row in rows], rng),
        "n_bounded": int(sum(row["growth"]["bounded"] for row in rows)),
    }
    by_f: dict[str, dict[str, float]] = {}
    for f in F_GRID:
        key = f"{f:g}"
        ok = np.where(failed, 0.0, [row["radius_ok_by_F"][key] for row in rows])
        by_f[key] = {
            "median": float(np.median(ok)),
            "mean": float(ok.mean()),
            "pass_share": float(np.mean(ok >= RADIUS_OK_TARGET)),
            "worst": float(ok.min()),
            "worst_seed": seeds[int(np.argmin(ok))],
        }
    out["radius_ok_by_F"] = by_f
    f20 = by_f["20"]
    ok20 = np.where(failed, 0.0, [row["radius_ok_by_F"]["20"] for row in rows])
    out["radius_ok_ci_F20"] = bootstrap_ci(ok20, rng)
    out["compact_claim_F20"] = bool(f20["median"] >= RADIUS_OK_TARGET)
    flips = [f for f in F_GRID if by_f[f"{f:g}"]["median"] >= RADIUS_OK_TARGET]
    out["compact_from_F"] = min(flips) if flips else None
    return out
