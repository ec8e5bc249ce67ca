"""Tables, data files, ranking and figure of the mitigation study.

The study itself is described in :mod:`analysis.studies.mitigations`.

Every file is written to a temporary name and renamed, so an interrupted call leaves the old
file or the new one, never half of one.
"""

from __future__ import annotations

import csv
import io
import subprocess
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from analysis.engine.io import atomic_write_text, dumps_json
from analysis.engine.sweep import provenance
from analysis.studies.mitigations.plan import NOISES, VARIANT_SCENARIO, VARIANTS, StudyPlan

__all__ = [
    "CSV_COLUMNS",
    "TABLE_COLUMNS",
    "aggregate",
    "best_per_condition",
    "csv_text",
    "markdown_table",
    "mitigations_figure",
    "plot_mitigations",
    "rank_variants",
    "write_outputs",
]

#: Variants that cannot be deployed (they use the true geometry): shown, never ranked "best".
REFERENCE_VARIANTS = ("oracle",)

#: Columns of ``mitigations.csv`` (one row per run).
CSV_COLUMNS = (
    "variant", "n_drones", "noise", "seed", "dist_thr", "radius_thr", "dist_ok_fraction",
    "min_distance", "longest_violation", "radius_ok_fraction", "max_radius_settled",
    "radius_ratio", "settle_time", "centroid_target_error", "explore_fraction",
    "att_n_violation", "att_explore_share", "att_explore_baseline", "att_explore_recent_share",
    "att_explore_recent_baseline", "att_collapse_share", "att_zone_time_median",
    "att_zone_pair_fraction", "stl_safety", "stl_bounded_violation",
    "stl_bounded_violation_time", "stl_compactness", "stl_target_holding",
)

#: Columns of the table in ``mitigations.md``.
TABLE_COLUMNS = (
    "variant", "drones", "noise", "dist_ok median [min-max]", "min dist [m]",
    "longest violation [s]", "radius_ok median [min-max]", "max radius settled / radius_thr",
    "centroid err [m]", "explore", "violating samples", "exploring now (chance)",
    "exploring in last 1 s (chance)", "collapse share", "zone time [s]", "STL safety [m]",
    "STL bounded viol. [s]",
)


def _values(rows: Iterable[dict[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in rows if r.get(key) is not None]


def _stat(values: Sequence[float], how: str) -> float | None:
    """``how`` in median / min / max / mean of ``values``; None for no values."""
    if not values:
        return None
    arr = np.asarray(values, dtype=float)
    if how == "median":
        return float(np.median(arr))
    if how == "mean":
        return float(np.mean(arr))
    return float(np.min(arr) if how == "min" else np.max(arr))


def _pooled(runs: list[dict[str, Any]], count: str) -> float | None:
    total = sum(int(r["attribution"]["n_violation"]) for r in runs)
    if total == 0:
        return None
    return sum(int(r["attribution"][count]) for r in runs) / total


def aggregate(points: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One group per (variant, drones, noise): statistics over its seeds.

    Parameters
    ----------
    points
        Point records of :func:`analysis.studies.mitigations.run_plan`.

    Returns
    -------
    list of dict
        Per group: ``variant``, ``n_drones``, ``noise``, ``n_seeds``; ``dist_ok`` and
        ``radius_ok`` as ``{"median", "mean", "min", "max"}`` over the seeds; ``min_distance`` (min
        over the seeds, m), ``min_distance_median`` (m), ``longest_violation`` (max, s),
        ``radius_ratio`` (median of max radius settled / radius_thr), ``centroid_error``
        and ``explore_fraction`` (medians); ``n_violation`` (violating samples, all seeds),
        ``explore_share``, ``explore_recent_share``, ``collapse_share`` (pooled over the
        seeds' violating samples, None without any), ``explore_baseline``,
        ``explore_recent_baseline``, ``zone_time_median`` (s) and ``zone_pair_fraction``
        (medians over the seeds); ``stl_safety`` and ``stl_bounded_violation_time``
        (min over the seeds), ``stl_compactness`` and ``stl_target_holding`` (medians);
        ``dropped_keys``.

    Examples
    --------
    >>> run = {"dist_ok_fraction": 1.0, "radius_ok_fraction": 1.0, "min_distance": 1.5,
    ...        "longest_violation": 0.0, "radius_ratio": 0.5, "centroid_target_error": 0.1,
    ...        "explore_fraction": 0.2, "stl": {}, "attribution": {"n_violation": 0}}
    >>> g = aggregate([{"variant": "oracle", "n_drones": 5, "noise": "noiseless",
    ...                 "dropped_keys": [], "runs": [run]}])[0]
    >>> g["dist_ok"]["median"], g["explore_share"]
    (1.0, None)
    """
    groups = []
    for p in points:
        runs = list(p["runs"])
        stl = [r["stl"] for r in runs]
        att = [r["attribution"] for r in runs]
        g: dict[str, Any] = {
            "variant": p["variant"],
            "n_drones": int(p["n_drones"]),
            "noise": p["noise"],
            "n_seeds": len(runs),
            "dropped_keys": list(p.get("dropped_keys", [])),
        }
        for name, key in (("dist_ok", "dist_ok_fraction"), ("radius_ok", "radius_ok_fraction")):
            vals = _values(runs, key)
            g[name] = {how: _stat(vals, how) for how in ("median", "mean", "min", "max")}
        g["min_distance"] = _stat(_values(runs, "min_distance"), "min")
        g["min_distance_median"] = _stat(_values(runs, "min_distance"), "median")
        g["longest_violation"] = _stat(_values(runs, "longest_violation"), "max")
        g["radius_ratio"] = _stat(_values(runs, "radius_ratio"), "median")
        g["centroid_error"] = _stat(_values(runs, "centroid_target_error"), "median")
        g["explore_fraction"] = _stat(_values(runs, "explore_fraction"), "median")
        g["n_violation"] = sum(int(a["n_violation"]) for a in att)
        for share in ("explore", "explore_recent", "collapse"):
            g[f"{share}_share"] = _pooled(runs, f"n_{share}")
        g["explore_baseline"] = _stat(_values(att, "explore_baseline"), "median")
        g["explore_recent_baseline"] = _stat(_values(att, "explore_recent_baseline"), "median")
        g["zone_time_median"] = _stat(_values(att, "zone_time_median"), "median")
        g["zone_pair_fraction"] = _stat(_values(att, "zone_pair_fraction"), "median")
        g["stl_safety"] = _stat(_values(stl, "safety"), "min")
        g["stl_bounded_violation_time"] = _stat(_values(stl, "bounded_violation_time"), "min")
        g["stl_compactness"] = _stat(_values(stl, "compactness"), "median")
        g["stl_target_holding"] = _stat(_values(stl, "target_holding"), "median")
        groups.append(g)
    return groups


def _sort_key(g: dict[str, Any]) -> tuple[float, float, float]:
    """Larger is better: mean dist_ok, then mean radius_ok, then min distance (exact values)."""
    def num(x: float | None) -> float:
        return -np.inf if x is None else float(x)
    return (num(g["dist_ok"]["mean"]), num(g["radius_ok"]["mean"]), num(g["min_distance"]))


def rank_variants(groups: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Variants ranked over all conditions, best first.

    The claim must hold in every condition, so each variant is scored by its worst condition:
    first the lowest dist_ok (mean over the seeds, i.e. the pooled share of samples), then
    the lowest radius_ok (mean over the seeds), then the lowest min distance, compared
    exactly (a single violating sample loses against none). Reference variants (``oracle``)
    are listed with ``reference = True`` and not counted as candidates.

    Returns
    -------
    list of dict
        ``variant``, ``rank`` (1 = best candidate, None for references), ``worst_dist_ok``,
        ``mean_dist_ok``, ``worst_radius_ok``, ``mean_radius_ok``, ``worst_min_distance``
        (m), ``conditions``, ``reference``.
    """
    by_variant: dict[str, list[dict[str, Any]]] = {}
    for g in groups:
        by_variant.setdefault(g["variant"], []).append(g)
    scored = []
    for name, gs in by_variant.items():
        d_ok = [g["dist_ok"]["mean"] for g in gs if g["dist_ok"]["mean"] is not None]
        r_ok = [g["radius_ok"]["mean"] for g in gs if g["radius_ok"]["mean"] is not None]
        dmin = [g["min_distance"] for g in gs if g["min_distance"] is not None]
        scored.append({
            "variant": name,
            "worst_dist_ok": _stat(d_ok, "min"),
            "mean_dist_ok": _stat(d_ok, "mean"),
            "worst_radius_ok": _stat(r_ok, "min"),
            "mean_radius_ok": _stat(r_ok, "mean"),
            "worst_min_distance": _stat(dmin, "min"),
            "conditions": len(gs),
            "reference": name in REFERENCE_VARIANTS,
        })
    scored.sort(key=lambda s: _sort_key({
        "dist_ok": {"mean": s["worst_dist_ok"]}, "radius_ok": {"mean": s["worst_radius_ok"]},
        "min_distance": s["worst_min_distance"]}), reverse=True)
    rank = 0
    for s in scored:
        if s["reference"]:
            s["rank"] = None
        else:
            rank += 1
            s["rank"] = rank
    return scored


def best_per_condition(groups: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """For each (drones, noise): the best non-reference variant by :func:`rank_variants`' order.

    Returns
    -------
    list of dict
        ``n_drones``, ``noise``, ``best`` (variant name), ``dist_ok``, ``radius_ok``
        (means over the seeds), ``min_distance`` (m), and ``tied`` (other variants with the
        same key).
    """
    conds: dict[tuple[int, str], list[dict[str, Any]]] = {}
    for g in groups:
        if g["variant"] not in REFERENCE_VARIANTS:
            conds.setdefault((g["n_drones"], g["noise"]), []).append(g)
    out = []
    for (n, noise), gs in conds.items():
        ordered = sorted(gs, key=_sort_key, reverse=True)
        top = ordered[0]
        out.append({
            "n_drones": n,
            "noise": noise,
            "best": top["variant"],
            "dist_ok": top["dist_ok"]["mean"],
            "radius_ok": top["radius_ok"]["mean"],
            "min_distance": top["min_distance"],
            "tied": [g["variant"] for g in ordered[1:] if _sort_key(g) == _sort_key(top)],
        })
    return out


def _f(x: Any, spec: str = ".2f") -> str:
    return "-" if x is None else format(float(x), spec)


def _spread(s: dict[str, float | None]) -> str:
    if s["median"] is None:
        return "-"
    return f"{_f(s['median'], '.3f')} [{_f(s['min'], '.2f')}-{_f(s['max'], '.2f')}]"


def markdown_table(groups: list[dict[str, Any]]) -> str:
    """The study table (columns :data:`TABLE_COLUMNS`), rows grouped by condition, as markdown.

    Examples
    --------
    >>> markdown_table([]).splitlines()[0].startswith("| variant | drones | noise |")
    True
    """
    lines = ["| " + " | ".join(TABLE_COLUMNS) + " |", "|" + "---|" * len(TABLE_COLUMNS)]
    order = sorted(range(len(groups)), key=lambda i: (groups[i]["n_drones"], groups[i]["noise"]))
    for i in order:
        g = groups[i]
        def chance(share: str, base: str, g: dict[str, Any] = g) -> str:
            return "-" if g[share] is None else f"{_f(g[share])} ({_f(g[base])})"

        cells = [
            g["variant"], str(g["n_drones"]), g["noise"], _spread(g["dist_ok"]),
            _f(g["min_distance"]), _f(g["longest_violation"], ".1f"), _spread(g["radius_ok"]),
            _f(g["radius_ratio"]), _f(g["centroid_error"]), _f(g["explore_fraction"]),
            str(g["n_violation"]), chance("explore_share", "explore_baseline"),
            chance("explore_recent_share", "explore_recent_baseline"), _f(g["collapse_share"]),
            _f(g["zone_time_median"], ".1f"), _f(g["stl_safety"]),
            _f(g["stl_bounded_violation_time"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _csv_row(point: dict[str, Any], run: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {"variant": point["variant"], "noise": point["noise"], **run}
    row["n_drones"] = point["n_drones"]
    for k, v in run["attribution"].items():
        row[f"att_{k}"] = v
    for k, v in run["stl"].items():
        row[f"stl_{k}"] = v
    return {c: ("" if row.get(c) is None else row[c]) for c in CSV_COLUMNS}


def csv_text(points: list[dict[str, Any]]) -> str:
    """``mitigations.csv``: one row per run, columns :data:`CSV_COLUMNS`."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(CSV_COLUMNS), lineterminator="\n")
    writer.writeheader()
    for p in points:
        for run in p["runs"]:
            writer.writerow(_csv_row(p, run))
    return buf.getvalue()


def _panel(ax: Any, xs: list[float], gs: list[dict[str, Any]], stat: str,
           style: dict[str, Any]) -> None:
    """Median marker with a bar over the seeds' range, for a ``{median, min, max}`` stat."""
    med = np.array([g[stat]["median"] for g in gs], dtype=float)
    lo = np.array([g[stat]["min"] for g in gs], dtype=float)
    hi = np.array([g[stat]["max"] for g in gs], dtype=float)
    ax.errorbar(xs, med, yerr=[med - lo, hi - med], **style)


def mitigations_figure(groups: list[dict[str, Any]]) -> Any:
    """dist_ok, min distance and radius_ok per variant; one marker per (drones, noise).

    Markers are the median over the seeds, bars the range over the seeds (for the min
    distance: down to the smallest); the dashed line is dist_thr. Colour per flock size,
    marker shape per noise, in the style of :mod:`analysis.report.style`.

    Returns
    -------
    matplotlib.figure.Figure
        Styled, ready for :func:`analysis.report.style.save_figure`.
    """
    from analysis.report.style import finish_figure, new_figure, series_colour, threshold_style

    variants = list(dict.fromkeys(g["variant"] for g in groups))
    conds = sorted({(g["n_drones"], g["noise"]) for g in groups})
    fig, (ax1, ax2, ax3) = new_figure("tall", 3, 1, sharex=True)
    width = 0.8 / max(len(conds), 1)
    markers = {"noiseless": "o", "white-0.1": "s"}
    sizes = sorted({c[0] for c in conds})
    for k, (n, noise) in enumerate(conds):
        sel = {g["variant"]: g for g in groups if (g["n_drones"], g["noise"]) == (n, noise)}
        xs = [i - 0.4 + (k + 0.5) * width for i, v in enumerate(variants) if v in sel]
        gs = [sel[v] for v in variants if v in sel]
        style = {"marker": markers.get(noise, "^"), "color": series_colour(sizes.index(n)),
                 "ls": "none", "ms": 5, "capsize": 2}
        _panel(ax1, xs, gs, "dist_ok", {**style, "label": f"{n} drones, {noise}"})
        dmed = np.array([g["min_distance_median"] for g in gs], dtype=float)
        dlo = np.array([g["min_distance"] for g in gs], dtype=float)
        ax2.errorbar(xs, dmed, yerr=[dmed - dlo, np.zeros_like(dmed)], **style)
        _panel(ax3, xs, gs, "radius_ok", style)
    thr = next((g.get("dist_thr") for g in groups if g.get("dist_thr")), 0.28)
    ax2.axhline(thr, **threshold_style(), label=f"dist_thr = {thr:.2f} m")
    ax2.legend()  # the threshold alone: finish_figure places it
    ax1.set_ylabel("dist_ok fraction [-]")
    ax2.set_ylabel("min distance [m]")
    ax3.set_ylabel("radius_ok fraction\nafter settling [-]")
    for ax in (ax1, ax3):
        ax.set_ylim(-0.05, 1.05)
    ax3.set_xticks(range(len(variants)), variants, rotation=20)
    fig.suptitle("Seed claim per variant: separation (dist_ok, min distance) and compactness "
                 "(radius_ok)")
    ax1.set_title("marker: median over the seeds; bar: range over the seeds "
                  "(min distance: down to the smallest)")
    return finish_figure(fig)


def plot_mitigations(groups: list[dict[str, Any]], path: Path) -> Path:
    """Write :func:`mitigations_figure` to ``path`` (PNG) through a temporary file and a rename."""
    from analysis.report.style import save_figure

    return save_figure(mitigations_figure(groups), path, finished=True)


def _git_dirty() -> bool | None:
    """Whether tracked files differ from the commit (None when git cannot tell)."""
    try:
        res = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=Path(__file__).resolve().parent, capture_output=True, text=True, timeout=120,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return bool(res.stdout.strip()) if res.returncode == 0 else None


def write_outputs(points: list[dict[str, Any]], plan: StudyPlan, out: Path) -> dict[str, Any]:
    """Write ``mitigations.{csv,md,json,png}`` into ``out``; returns the JSON document.

    The JSON holds ``plan``, ``variants`` (name -> overrides and base scenario), ``groups``
    (:func:`aggregate`), ``ranking`` (:func:`rank_variants`), ``best_per_condition``,
    ``runs`` (every run's summary, attribution and STL robustness) and ``provenance``.
    """

    groups = aggregate(points)
    thr = [r["dist_thr"] for p in points for r in p["runs"]]
    for g in groups:
        g["dist_thr"] = thr[0] if thr else None
    ranking = rank_variants(groups)
    best = best_per_condition(groups)
    runs = [{"n_drones": p["n_drones"], **r} for p in points for r in p["runs"]]
    doc = {
        "plan": {
            "variants": list(plan.variants), "drones": list(plan.drones),
            "noises": list(plan.noises), "seeds": plan.seeds, "duration": plan.duration,
        },
        "variants": {
            v: {"scenario": VARIANT_SCENARIO.get(v, "aerial-a"), "overrides": VARIANTS[v]}
            for v in plan.variants
        },
        "noises": {k: NOISES[k] for k in plan.noises},
        "groups": groups,
        "ranking": ranking,
        "best_per_condition": best,
        "runs": runs,
        "wall_seconds": sum(float(p["wall_seconds"]) for p in points),
        "provenance": {**provenance(), "git_dirty": _git_dirty()},
    }
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "mitigations.json", dumps_json(doc, indent=1))
    atomic_write_text(out / "mitigations.csv", csv_text(points))
    head = [
        "# Mitigation study: the seed's claim per variant",
        "",
        f"Seeds {plan.seeds}, {plan.duration:g} s after the switch-on, AERIAL-A, global "
        "neighbourhood. dist_ok: share of samples with min distance >= dist_thr "
        f"({_f(groups[0]['dist_thr'] if groups else None)} m). Exploring now / in last 1 s: "
        "share of the violating samples (all seeds pooled) with one of the closest pair "
        "exploring at that sample / at any sample of the second before (in brackets: the same "
        "shares over all samples, i.e. chance). Collapse share: violating samples whose "
        "closest pair stays inside 2 r_drone + chi_sep (1.49 m) for more than 1 s in all. "
        "Zone time: how long the closest pair has been inside that offset at a violating "
        "sample (median).",
        "",
    ]
    ranks = ["", "Ranking by the worst condition: dist_ok (mean over seeds), then radius_ok "
             "(mean over seeds), then min distance, compared exactly:", ""]
    ranks += [
        f"{s['rank'] if s['rank'] is not None else 'ref'}. {s['variant']}: worst dist_ok "
        f"{_f(s['worst_dist_ok'], '.4f')}, worst radius_ok {_f(s['worst_radius_ok'], '.3f')}, "
        f"worst min distance {_f(s['worst_min_distance'])} m"
        for s in ranking
    ]
    ranks += ["", "Best per condition (oracle excluded):", ""]
    ranks += [
        f"- {b['n_drones']} drones, {b['noise']}: {b['best']} (dist_ok {_f(b['dist_ok'], '.4f')}"
        f", radius_ok {_f(b['radius_ok'], '.3f')}, min distance {_f(b['min_distance'])} m)"
        for b in best
    ]
    atomic_write_text(out / "mitigations.md", "\n".join(head) + "\n" + markdown_table(groups)
                      + "\n".join(ranks) + "\n")
    plot_mitigations(groups, out / "mitigations.png")
    return doc
