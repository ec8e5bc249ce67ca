"""Whether a flight stays on the ground of the shield's proof: the runtime monitors of its
assumptions under range noise (``python -m analysis shield-assumptions``).

The shield's separation proof assumes (A1) that every range reading is within
``range_error`` of the truth; the scenarios set ``range_error = 3 sigma``, which for Gaussian
noise is no bound. This study flies the default's shielded flock under range noise and reports,
per case, the monitors of :mod:`analysis.engine.monitors` (the share of readings and of ticks
where each assumption held, the readings beyond the bound by side, the longest burst of
consecutive violating ticks on one link), the share of agent-ticks the shield stopped, and the
flight's radius_ok, dist_ok and contacts; beside the measured count of readings beyond
``range_error`` the count a Gaussian model of the noise predicts,
``n_readings 2 (1 - Phi(range_error / std))`` (:func:`analysis.engine.monitors.gaussian_beyond`;
for pink noise with its stationary std, a marginal figure: the pink noise is correlated).

Parts:

``noise``  aerial-a (15 drones, 60 s) and the moving target (15 drones, its full 220 s), white
           range noise sigma 0, 0.1, 0.2, 0.3 m and pink 0.1 m, shield on (the default's),
           seeds 0-9 (``--quick``: 9 drones, 40 s, seeds 0-1): ``shield_assumptions.json``
           and ``.md``;
``count``  aerial-a, 9 drones, 40 s, white 0.2 m, seeds 0-9 (``--quick``: seeds 0-1): the
           readings beyond 3 sigma = 0.6 m per seed against the Gaussian count (on seed 1,
           131 of 49,680 against 134.1): ``shield_assumptions_count.json`` and ``.md``.
"""

from __future__ import annotations

import statistics
from collections.abc import Mapping
from typing import Any, Final

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.monitors import TraceRecorder, gaussian_beyond, monitor_summary
from analysis.engine.results import run_summary
from analysis.studies.parts import PartPlan, PartStudy, json_text
from analysis.studies.study import Case, CaseContext

__all__ = ["NOISES", "SCENES", "STUDY", "ShieldAssumptions"]

#: Range noises of the ``noise`` part: (label, ``range.noise``, ``range.sigma`` m).
NOISES: Final = (("white0", "white", 0.0), ("white0.1", "white", 0.1),
                 ("white0.2", "white", 0.2), ("white0.3", "white", 0.3),
                 ("pink0.1", "pink", 0.1))  # fmt: skip
#: Scenes of the ``noise`` part: (scenario, drones, duration s or None for the scenario's).
SCENES: Final = (("aerial-a", 15, 60.0), ("moving-target", 15, None))
_QUICK_SCENE: Final = (9, 40.0)
_BATCH: Final = 5


class ShieldAssumptions(PartStudy):
    """The shield's assumption monitors under range noise (module docstring)."""

    name = "shield-assumptions"
    help = "the shield's assumption monitors (A1 readings, stop paths, tick) under range noise"
    parts: Mapping[str, str] = {
        "noise": "aerial-a and the moving target under white and pink range noise",
        "count": "aerial-a, 9 drones, 40 s, white 0.2 m: readings beyond 3 sigma",
    }

    def part_cases(self, plan: PartPlan) -> list[Case]:
        seeds = plan.seeds or (tuple(range(2)) if plan.quick else tuple(range(10)))
        rows: list[tuple[str, int, float | None, str, str, float]]
        if plan.part == "count":
            rows = [("aerial-a", 9, 40.0, "white0.2", "white", 0.2)]
        else:
            rows = []
            for scene, n, duration in SCENES:
                if plan.quick:
                    n, duration = _QUICK_SCENE
                rows += [(scene, n, duration, *noise) for noise in NOISES]
        cases = []
        for scene, n, duration, label, noise, sigma in rows:
            d = plan.duration or duration
            for i in range(0, len(seeds), _BATCH):
                batch = seeds[i : i + _BATCH]
                params = {"scenario": scene, "n_drones": n, "duration": d, "noise": noise,
                          "sigma": sigma}  # fmt: skip
                cases.append(Case(f"{scene}/{label}/seeds{batch[0]}-{batch[-1]}", params, batch))
        return cases

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        p = case.params
        over: dict[str, Any] = {"flock.n_drones": p["n_drones"], "range.noise": p["noise"],
                                "range.sigma": p["sigma"]}  # fmt: skip
        if p["duration"] is not None:
            over["timing.duration"] = p["duration"]
        cfg = apply_overrides(load_scenario(p["scenario"]), over)
        rec = TraceRecorder()
        run = simulate(cfg, seeds=list(case.seeds), observer=rec)
        trace = rec.trace()
        m = cfg.metrics
        rows = []
        for r, seed in enumerate(case.seeds):
            s = run_summary(run, r, settle_window=m.settle_window, r_tar=m.r_tar,
                            t_hold=m.t_hold, tau=m.tau)  # fmt: skip
            mon = monitor_summary(trace, r)
            a1 = mon["a1_readings"]
            a1["predicted_beyond"] = gaussian_beyond(a1["n_readings"], cfg.range.noise_std,
                                                     a1["bound"])  # fmt: skip
            rows.append({"seed": int(seed), "radius_ok": s["radius_ok_fraction"],
                         "dist_ok": s["dist_ok_fraction"], "n_contacts": s["n_contacts"],
                         "min_distance": s["min_distance"], **mon})  # fmt: skip
        return {"rows": rows, "n_drones": cfg.flock.n_drones, "noise_std": cfg.range.noise_std,
                "duration": cfg.timing.duration}  # fmt: skip

    def outputs(self, plan: PartPlan) -> list[str]:
        stem = _stem(plan)
        return [f"{stem}.json", f"{stem}.md"]

    def files(self, plan: PartPlan, results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
        groups: dict[str, dict[str, Any]] = {}
        for label, res in results.items():
            scene, noise, _ = label.split("/")
            g = groups.setdefault(f"{scene}/{noise}", {"scenario": scene, "noise": noise,
                                                        "n_drones": res["n_drones"],
                                                        "noise_std": res["noise_std"],
                                                        "duration": res["duration"],
                                                        "rows": []})  # fmt: skip
            g["rows"] += res["rows"]
        cells = [_cell(g) for g in groups.values()]
        doc = {"command": plan.command, "cells": cells}
        stem = _stem(plan)
        return {f"{stem}.json": json_text(doc), f"{stem}.md": _markdown(plan.command, cells,
                                                            per_seed=plan.part == "count")}


def _stem(plan: PartPlan) -> str:
    return "shield_assumptions_count" if plan.part == "count" else "shield_assumptions"


def _held(rows: list[dict[str, Any]], key: str) -> float | None:
    vals = [r[key]["held"] for r in rows if r[key] is not None and r[key]["held"] is not None]
    return min(vals) if vals else None


def _cell(g: dict[str, Any]) -> dict[str, Any]:
    """One scenario and noise over its seeds: sums of the reading counts, the worst shares."""
    rows = g.pop("rows")
    a1 = [r["a1_readings"] for r in rows]
    ok = [r["radius_ok"] for r in rows if r["radius_ok"] is not None]
    return {
        **g,
        "seeds": [r["seed"] for r in rows],
        "range_error": a1[0]["bound"],
        "n_readings": sum(a["n_readings"] for a in a1),
        "n_beyond": sum(a["n_beyond"] for a in a1),
        "n_too_long": sum(a["n_too_long"] for a in a1),
        "n_too_short": sum(a["n_too_short"] for a in a1),
        "predicted_beyond": sum(a["predicted_beyond"] for a in a1),
        "beyond_per_seed": [a["n_beyond"] for a in a1],
        "readings_held_min": min(a["readings_held"] for a in a1),
        "ticks_held_min": min(a["ticks_held"] for a in a1),
        "ticks_held_median": statistics.median(a["ticks_held"] for a in a1),
        "longest_burst": max(a["longest_burst"] for a in a1),
        "stop_path_held_min": _held(rows, "a2_stop_path"),
        "stop_path_worst_excess": max(r["a2_stop_path"]["worst_excess"] for r in rows),
        "setpoint_cap_held_min": _held(rows, "setpoint_cap"),
        "tick_held_min": _held(rows, "tick"),
        "switch_on_held": all(r["a3_switch_on"]["held"] for r in rows),
        "stop_fraction_median": statistics.median(r["shield_stop_fraction"] for r in rows),
        "stop_fraction_max": max(r["shield_stop_fraction"] for r in rows),
        "radius_ok_median": statistics.median(ok) if ok else None,
        "radius_ok_min": min(ok) if ok else None,
        "dist_ok_min": min(r["dist_ok"] for r in rows),
        "contacts": sum(r["n_contacts"] for r in rows),
        "rows": rows,
    }


def _f(x: float | None, fmt: str = ".3f") -> str:
    return "-" if x is None else format(x, fmt)


def _markdown(command: str, cells: list[dict[str, Any]], per_seed: bool = False) -> str:
    lines = [
        "# The shield's assumptions in flight under range noise",
        "",
        f"Command: `{command}`. Shield on (the default's), range_error = 3 x the noise scale. "
        "Readings: present neighbour readings summed over the seeds; beyond: off by more than "
        "range_error (too long = the unsafe side / too short); predicted: the Gaussian count "
        "n 2 (1 - Phi(range_error / std)) (pink: its stationary std, a marginal figure). "
        "A1 ticks: share of ticks at which every reading of the flock was within range_error "
        "(worst seed); burst: most consecutive ticks one link was beyond it. Stopped: share of "
        "agent-ticks the shield stopped (median over seeds). A2 stop path, cap, tick: worst "
        "seed's share of agent-ticks (ticks) where it held. The white rows share their "
        "standard normal draws (one range-noise stream per run, whatever sigma), so with "
        "range_error = 3 sigma their reading counts are the same: one measurement of the "
        "3-sigma tail, flown at three noise levels.",
        "",
        "| scenario | drones | s | noise | seeds | range_error [m] | readings "
        "| beyond (long / short) "
        "| predicted | A1 ticks | burst | A2 stop path | cap | tick | A3 | stopped | "
        "radius_ok median (worst) | dist_ok worst | contacts |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cells:
        seeds = c["seeds"]
        lines.append(
            f"| {c['scenario']} | {c['n_drones']} | {c['duration']:g} | {c['noise']} "
            f"| {min(seeds)}-{max(seeds)} "
            f"| {c['range_error']:.2f} | {c['n_readings']:,} | {c['n_beyond']:,} "
            f"({c['n_too_long']:,} / {c['n_too_short']:,}) | {c['predicted_beyond']:.1f} "
            f"| {_f(c['ticks_held_min'])} | {c['longest_burst']} "
            f"| {_f(c['stop_path_held_min'])} | {_f(c['setpoint_cap_held_min'])} "
            f"| {_f(c['tick_held_min'])} | {'held' if c['switch_on_held'] else 'broken'} "
            f"| {c['stop_fraction_median']:.2f} | {_f(c['radius_ok_median'])} "
            f"({_f(c['radius_ok_min'])}) | {c['dist_ok_min']:.3f} | {c['contacts']} |"
        )
    if per_seed:
        lines += ["", "Per seed:", "",
                  "| scenario | noise | seed | readings | beyond (long / short) | predicted "
                  "| stopped | radius_ok |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for c in cells:
            for r in c["rows"]:
                a = r["a1_readings"]
                lines.append(
                    f"| {c['scenario']} | {c['noise']} | {r['seed']} | {a['n_readings']:,} "
                    f"| {a['n_beyond']:,} ({a['n_too_long']:,} / {a['n_too_short']:,}) "
                    f"| {a['predicted_beyond']:.1f} | {r['shield_stop_fraction']:.2f} "
                    f"| {_f(r['radius_ok'])} |"
                )
    return "\n".join(lines) + "\n"


STUDY: Final = ShieldAssumptions()
