"""The flock under range noise fitted to a real UWB flight, against white noise of the same std.

``python -m analysis realdata-flock --out DIR [--quick]`` flies ``aerial-a-uwb`` (the default
method with its shield, ``range.noise = "uwb"``) with 5, 9 and 15 drones over seeds 1-10 for
120 s (the reproduction's full mode, :func:`analysis.studies.reproduce.default_cases`), and
its white twin: the same scenario, seeds and shield bound with white noise of the uwb model's
std (:attr:`dynamics.sensors.RangeSensorParams.noise_std`). Keeping the bound
(``shield.range_error``, 3 times the uwb core's std) equal in both arms isolates what the
noise's shape does; the white twin's own default bound would be three times larger.

Writes ``flock.json`` (per run, per arm and size the medians, worst seeds and the paired
differences uwb minus white per seed with their 95 % Student-t intervals over the 10 seeds)
and ``flock.md``. ``a1_violation`` is the share of readings whose error exceeds the shield's
bound (its assumption A1), under each arm's noise model, from the model's distribution.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from analysis.engine.claims import t_interval
from analysis.engine.config import SIGMAS_PER_BOUND, SimConfig, apply_overrides
from analysis.engine.io import dumps_json
from analysis.engine.loop import simulate
from analysis.studies.reproduce import Case, default_cases, summary_rows
from analysis.studies.study import Case as StudyCase
from analysis.studies.study import CaseContext, CaseResult, QuickFlagStudy, require_ok, run_study
from dynamics.range_noise import noise_cdf

__all__ = ["FLOCK_FILES", "METRICS", "STUDY", "RealdataFlockStudy", "arms", "paired",
           "run_flock_study", "uwb_cases"]

#: The per-run figures compared (keys of ``summary.json``).
METRICS = ("radius_ok_fraction", "dist_ok_fraction", "min_distance", "n_contacts", "n_crashed")


def uwb_cases(quick: bool = False) -> list[Case]:
    """The ``aerial-a-uwb`` rows of the reproduction (full mode unless ``quick``: then one
    seed of 40 s per size, for tests)."""
    if quick:
        return [Case("aerial-a-uwb", n, (1,), 40.0) for n in (5, 9, 15)]
    return [c for c in default_cases(quick=False) if c.scenario == "aerial-a-uwb"]


def arms(cfg: SimConfig) -> dict[str, SimConfig]:
    """The two arms of one case: ``uwb`` as configured, ``white`` of the same std and bound."""
    r = cfg.range
    bound = (
        SIGMAS_PER_BOUND * r.noise_scale
        if cfg.shield.range_error is None
        else cfg.shield.range_error
    )
    white = apply_overrides(
        cfg,
        {"range.noise": "white", "range.sigma": r.noise_std, "shield.range_error": bound},
    )
    uwb = apply_overrides(cfg, {"shield.range_error": bound})
    return {"uwb": uwb, "white": white}


def _a1_violation(cfg: SimConfig) -> float:
    """P(|error| > shield bound) of one reading under the config's range noise."""
    r, e = cfg.range, float(cfg.shield.range_error or 0.0)
    if r.noise == "uwb":
        p = {
            "core_mean": r.uwb_core_mean, "core_std": r.uwb_core_std,
            "tail_prob": r.uwb_tail_prob, "tail_mean": r.uwb_tail_mean,
            "tail_std": r.uwb_tail_std, "link_bias_std": r.uwb_link_bias_std,
        }  # fmt: skip
        below = noise_cdf("mixture-link-bias", p, [-e, e])
    else:
        below = noise_cdf("white", {"bias": r.bias, "sigma": max(r.sigma, 1e-12)}, [-e, e])
    return float(below[0] + 1.0 - below[1])


def paired(uwb: list[dict[str, Any]], white: list[dict[str, Any]]) -> dict[str, Any]:
    """Per metric: uwb minus white per seed, its mean and 95 % t-interval, and the seed of
    the largest loss (most negative difference; for contacts and crashes the largest)."""
    out: dict[str, Any] = {}
    for key in METRICS:
        a = np.array([float(row[key] if row[key] is not None else np.nan) for row in uwb])
        b = np.array([float(row[key] if row[key] is not None else np.nan) for row in white])
        d = a - b
        ok = np.isfinite(d)
        if not ok.any():
            out[key] = {"diff": d.tolist(), "mean": None, "ci95": [None, None]}
            continue
        lo, hi = t_interval(d[ok])
        worst_i = int(np.nanargmax(d) if key in ("n_contacts", "n_crashed") else np.nanargmin(d))
        out[key] = {
            "diff": d.tolist(), "mean": float(np.mean(d[ok])), "ci95": [lo, hi],
            "worst_seed": int(uwb[worst_i]["seed"]), "worst_diff": float(d[worst_i]),
        }  # fmt: skip
    return out


def _stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    r_ok = [row["radius_ok_fraction"] for row in rows]
    worst = min(rows, key=lambda row: (row["radius_ok_fraction"] or 0.0, row["dist_ok_fraction"]))
    return {
        "median_radius_ok": float(np.median([v if v is not None else np.nan for v in r_ok])),
        "min_radius_ok": float(np.min([v if v is not None else np.nan for v in r_ok])),
        "median_dist_ok": float(np.median([row["dist_ok_fraction"] for row in rows])),
        "min_dist_ok": float(np.min([row["dist_ok_fraction"] for row in rows])),
        "min_distance": float(np.min([row["min_distance"] for row in rows])),
        "contacts": int(sum(row["n_contacts"] for row in rows)),
        "runs_with_contacts": int(sum(row["n_contacts"] > 0 for row in rows)),
        "crashed": int(sum(row["n_crashed"] for row in rows)),
        "runs_with_crashes": int(sum(row["n_crashed"] > 0 for row in rows)),
        "worst_seed": int(worst["seed"]),
        "worst_radius_ok": worst["radius_ok_fraction"],
        "worst_dist_ok": worst["dist_ok_fraction"],
    }


def _keep(row: dict[str, Any]) -> dict[str, Any]:
    keys = ("seed", "n_drones", *METRICS, "max_radius_settled", "radius_thr", "dist_thr",
            "explore_fraction", "longest_violation")  # fmt: skip
    return {k: row.get(k) for k in keys}


def _markdown(result: dict[str, Any]) -> str:
    lines = [
        "# aerial-a-uwb against white noise of the same std (same seeds, same shield bound)",
        "",
        "| drones | arm | median radius_ok | min radius_ok | median dist_ok | min dist [m] | "
        "contacts (runs) | crashed (runs) | worst seed | P(abs error > bound) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for entry in result["cases"]:
        for arm in ("uwb", "white"):
            s = entry[arm]
            lines.append(
                f"| {entry['n_drones']} | {arm} | {s['median_radius_ok']:.3f} | "
                f"{s['min_radius_ok']:.3f} | {s['median_dist_ok']:.3f} | {s['min_distance']:.3f} | "
                f"{s['contacts']} ({s['runs_with_contacts']}) | {s['crashed']} "
                f"({s['runs_with_crashes']}) | {s['worst_seed']} | {s['a1_violation']:.3f} |"
            )
    lines += ["", "Paired differences uwb - white (mean, 95 % t-interval over seeds):", ""]
    for entry in result["cases"]:
        for key, d in entry["paired_uwb_minus_white"].items():
            if d["mean"] is None:
                continue
            lines.append(
                f"- n={entry['n_drones']} {key}: {d['mean']:+.4f} "
                f"[{d['ci95'][0]:+.4f}, {d['ci95'][1]:+.4f}], worst seed {d['worst_seed']} "
                f"({d['worst_diff']:+.4f})"
            )
    return "\n".join(lines) + "\n"


#: The files the study writes.
FLOCK_FILES = ("flock.json", "flock.md")


class RealdataFlockStudy(QuickFlagStudy):
    """The uwb-against-white flock study (:mod:`analysis.studies.study`); ``STUDY`` is its
    instance. One case per (size, arm); the summary is ``flock.json``."""

    name = "realdata-flock"
    help = "the flock under the uwb noise fitted to a real flight against white noise of its std"
    quick_help = "one seed of 40 s per size"

    def outputs(self, plan: bool) -> list[str]:
        return list(FLOCK_FILES)

    def cases(self, plan: bool, done: Mapping[str, CaseResult]) -> list[StudyCase]:
        del done
        return [
            StudyCase(f"{arm} n{c.n_drones}",
                      {"scenario": c.scenario, "n_drones": c.n_drones, "duration": c.duration,
                       "overrides": dict(c.overrides), "arm": arm}, c.seeds)
            for c in uwb_cases(plan) for arm in ("uwb", "white")
        ]  # fmt: skip

    def run_case(self, case: StudyCase, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        p = case.params
        row_case = Case(p["scenario"], p["n_drones"], case.seeds, p["duration"],
                        tuple(p["overrides"].items()))  # fmt: skip
        cfg = arms(row_case.config())[p["arm"]]
        run = simulate(cfg, seeds=case.seeds)
        rows = [_keep(r) for r in summary_rows(row_case.scenario, run, cfg)]
        return {"noise": cfg.range.noise, "noise_std": cfg.range.noise_std,
                "range_error": cfg.shield.range_error, "a1_violation": _a1_violation(cfg),
                **_stats(rows), "runs": rows}  # fmt: skip

    def aggregate(self, plan: bool, results: Sequence[CaseResult]) -> dict[str, Any]:
        require_ok(results, "case")
        by_label = {r.case.label: r.result or {} for r in results}
        cases = []
        for c in uwb_cases(plan):
            entry: dict[str, Any] = {"n_drones": c.n_drones, "seeds": list(c.seeds),
                                     "duration": c.duration}  # fmt: skip
            for arm in ("uwb", "white"):
                entry[arm] = by_label[f"{arm} n{c.n_drones}"]
            entry["paired_uwb_minus_white"] = paired(entry["uwb"]["runs"], entry["white"]["runs"])
            cases.append(entry)
        return {"cases": cases}

    def render(self, plan: bool, summary: dict[str, Any], stage: Path) -> None:
        (stage / "flock.json").write_text(dumps_json(summary) + "\n")
        (stage / "flock.md").write_text(_markdown(summary))

    def describe(self, plan: bool, summary: dict[str, Any], out: Path) -> list[str]:
        return [f"wrote {out / 'flock.json'} and {out / 'flock.md'}"]


#: The study, as registered (``python -m analysis realdata-flock``).
STUDY = RealdataFlockStudy()


def run_flock_study(
    out_dir: Path, *, quick: bool = False, progress: bool = True, force: bool = False
) -> dict[str, Any]:
    """Fly both arms of every case; write ``flock.json`` and ``flock.md`` atomically
    (:func:`analysis.studies.study.run_study` of :data:`STUDY`, in this process)."""
    return run_study(STUDY, out_dir, quick, executor="serial", progress=progress, force=force)
