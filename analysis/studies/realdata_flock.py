"""The flock under range noise fitted to a real UWB flight, against white noise of the same std.

``python -m analysis.studies.realdata_flock --out DIR`` flies ``aerial-a-uwb`` (the default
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

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from analysis.engine.claims import t_interval
from analysis.engine.config import SIGMAS_PER_BOUND, SimConfig, apply_overrides
from analysis.engine.io import OutputDir, dumps_json
from analysis.engine.loop import simulate
from analysis.studies.reproduce import Case, default_cases, summary_rows
from dynamics.range_noise import noise_cdf

__all__ = ["METRICS", "arms", "paired", "run_flock_study", "uwb_cases"]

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


def run_flock_study(
    out_dir: Path, *, quick: bool = False, progress: bool = True, force: bool = False
) -> dict[str, Any]:
    """Fly both arms of every case; write ``flock.json`` and ``flock.md`` atomically."""
    out = OutputDir(out_dir, command="realdata-flock", force=force,
                    planned=["flock.json", "flock.md"])  # fmt: skip
    result: dict[str, Any] = {"cases": []}
    for case in uwb_cases(quick):
        entry: dict[str, Any] = {"n_drones": case.n_drones, "seeds": list(case.seeds),
                                 "duration": case.duration}  # fmt: skip
        rows: dict[str, list[dict[str, Any]]] = {}
        for arm, cfg in arms(case.config()).items():
            print(f"realdata-flock: {arm} n={case.n_drones}, {len(case.seeds)} seeds", flush=True)
            run = simulate(cfg, seeds=case.seeds, progress=progress)
            rows[arm] = [_keep(r) for r in summary_rows(case.scenario, run, cfg)]
            entry[arm] = {
                "noise": cfg.range.noise, "noise_std": cfg.range.noise_std,
                "range_error": cfg.shield.range_error, "a1_violation": _a1_violation(cfg),
                **_stats(rows[arm]), "runs": rows[arm],
            }  # fmt: skip
        entry["paired_uwb_minus_white"] = paired(rows["uwb"], rows["white"])
        result["cases"].append(entry)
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
    with out.staging() as stage:
        (stage / "flock.json").write_text(dumps_json(result) + "\n")
        (stage / "flock.md").write_text("\n".join(lines) + "\n")
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m analysis.studies.realdata_flock --out DIR [--quick]``."""
    p = argparse.ArgumentParser(prog="python -m analysis.studies.realdata_flock")
    p.add_argument("--out", required=True)
    p.add_argument("--quick", action="store_true", help="one seed of 40 s per size")
    p.add_argument("--force", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    run_flock_study(Path(a.out), quick=a.quick, progress=not a.no_progress, force=a.force)
    print(f"wrote {Path(a.out) / 'flock.json'} and {Path(a.out) / 'flock.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
