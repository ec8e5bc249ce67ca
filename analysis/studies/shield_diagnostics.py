"""What the range-only shield's variants cost, and what the default's shield does in flight
(``python -m analysis shield-diagnostics --part PART``).

Parts, each a list of cases (one per scene, seed set and variant, the seeds of a case flown
in one batch) and the files they make:

``brake``     the binary shield whose stop brakes (``brake15/20/25``) against ``off`` and
              ``graded12``: ``shield_brake_<stem>.json``;
``reset``     the graded shield with the integrator reset on stop (``graded12r``,
              ``graded16r``): ``shield_reset_<stem>.json``;
``caponly``   the caps without a shield in effect (one class, stop length 0: no guarantee)
              on the moving target: ``shield_reset_caponly_<stem>.json``;
``inferred``  the inferred-class shield (:data:`analysis.studies.shield_cost.INFERRED`),
              noiseless and with 0.1 m white range noise: ``shield_inferred_<stem>.json``;
``default``   the closed-loop default (its shield on) against ``NO_SHIELD`` on the
              reproduction's scenarios, 15 drones, 120 s: ``shield_default_<tag>_seeds<A-B>.json``
              with the paired differences of crashed runs and of radius_ok;
``freeze``    the share of stopped and of exploring agent-ticks with the default's shield
              and without it under white range noise: ``shield_freeze.json`` and ``.md``.

A trial file holds what :func:`analysis.studies.shield_cost.write_trial` writes (per-seed
rows of :func:`analysis.studies.shield_cost.shield_cost` and their summary with paired
differences against ``off`` and ``graded12``); the rows are those of the batch the variant
flies, so a file of this study and one of ``write_trial`` on the same code hold the same rows.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Mapping
from typing import Any, Final

import numpy as np

from analysis.engine.claims import t_interval
from analysis.engine.config import NO_SHIELD, SimConfig, apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import fragment_summary, run_summary
from analysis.studies.parts import PartPlan, PartStudy, json_text
from analysis.studies.reproduce import summary_rows
from analysis.studies.shield_cost import (
    INFERRED,
    LIBRARY_BASE,
    TRIAL_RUNS,
    VARIANTS,
    TrialRun,
    shield_cost,
    summarise,
)
from analysis.studies.study import Case, CaseContext

__all__ = [
    "DEFAULT_SETS",
    "EXTRA_VARIANTS",
    "FREEZE_CELLS",
    "STUDY",
    "TRIALS",
    "ShieldDiagnostics",
    "paired",
]


def _cap_only(cap: float) -> dict[str, Any]:
    """A cap of ``cap`` m without a shield in effect: one class, stop length 0."""
    return {**LIBRARY_BASE, "shield.enabled": True, "shield.caps": (cap,),
            "shield.stop_lengths": (0.0,), "shield.memory": 1}  # fmt: skip


#: Variants of the trial parts beyond :data:`analysis.studies.shield_cost.VARIANTS`.
EXTRA_VARIANTS: Final[dict[str, dict[str, Any]]] = {
    "caponly12": _cap_only(0.12), "caponly16": _cap_only(0.16)}  # fmt: skip
_ALL: Final = {**VARIANTS, **EXTRA_VARIANTS}

#: One trial file: (file prefix, run (stem, scene, drones, duration s or None, seeds),
#: the shield's range_error m, variant names).
Trial = tuple[str, TrialRun, float, tuple[str, ...]]
_INFERRED_NAMES: Final = ("off", "graded12", *(spec[0] for spec in INFERRED))
_INFERRED_RUNS: Final[tuple[TrialRun, ...]] = (
    ("moving_seeds0-29", "moving-target", 9, None, range(30)),
    ("moving_seeds50-79", "moving-target", 9, None, range(50, 80)),
    ("moving_seeds80-109", "moving-target", 9, None, range(80, 110)),
    ("aerial9_seeds0-9", "aerial-a", 9, 60.0, range(10)),
    ("aerial15_seeds0-9", "aerial-a", 15, 60.0, range(10)),
)
#: The trial parts' files, as the committed ``papers/figures/shield_{brake,reset,inferred}_*``.
TRIALS: Final[dict[str, tuple[Trial, ...]]] = {
    "brake": tuple(("shield_brake", run, 0.0, ("off", "graded12", "brake15", "brake20",
                                                "brake25")) for run in TRIAL_RUNS),
    "reset": tuple(("shield_reset", run, 0.0, ("off", "graded12", "graded12r", "graded16r"))
                   for run in TRIAL_RUNS),
    "caponly": tuple(("shield_reset", (f"caponly_{run[0]}", *run[1:]), 0.0,
                      ("off", "graded12", "caponly12", "caponly16")) for run in TRIAL_RUNS[:2]),
    "inferred": (
        *(("shield_inferred", run, 0.0, _INFERRED_NAMES) for run in _INFERRED_RUNS),
        ("shield_inferred", ("white9_seeds0-9", "aerial-a-white", 9, 60.0, range(10)), 0.3,
         _INFERRED_NAMES),
        *(("shield_inferred", (f"movingwhite_e{err}_seeds80-99", "moving-target-white", 9, None,
                               range(80, 100)), err, ("off", "graded12", "inferred42"))
          for err in (0.3, 0.1)),
    ),
}  # fmt: skip

#: The ``default`` part: (file tag, scenario, drones, seeds); 120 s, batches of 10 seeds.
DEFAULT_SETS: Final[tuple[tuple[str, str, int, range], ...]] = (
    ("flow15", "aerial-a-flow", 15, range(1, 41)),
    ("white15", "aerial-a-white", 15, range(1, 41)),
    ("local-metric15", "local-metric", 15, range(1, 21)),
    ("local-topological15", "local-topological", 15, range(1, 21)),
    ("aerial-a-pink15", "aerial-a-pink", 15, range(1, 21)),
)
_DEFAULT_KEYS: Final = ("seed", "n_crashed", "crash_times", "n_contacts", "radius_ok_fraction",
                        "min_altitude", "min_distance")  # fmt: skip
_BATCH: Final = 10
#: The ``freeze`` part's cells (drones, white range noise sigma m) of the curve
#: ``closed_loop_shield_vs_range_noise``: aerial-a, 60 s, settle window 20 s, seeds 0-9.
FREEZE_CELLS: Final = tuple((n, s) for n in (9, 15) for s in (0.0, 0.05, 0.1, 0.2, 0.3))
_FREEZE_WINDOW: Final = 20.0  # s, the curves' settle window


def _quick(plan: PartPlan, seeds: range | tuple[int, ...], duration: float | None,
           ) -> tuple[tuple[int, ...], float | None]:  # fmt: skip
    """The seeds and duration of a case under the plan (``--quick``: 2 seeds, 25 s, just past
    the 20 s settle window that radius_ok needs)."""
    s = tuple(seeds)[:2] if plan.quick else tuple(seeds)
    d = 25.0 if plan.quick else duration
    return (plan.seeds or s), (plan.duration or d)


def paired(rows: list[dict[str, Any]], f: Callable[[dict[str, Any]], float]) -> dict[str, Any]:
    """Means of ``f`` without the shield (``off``) and with it (``shield``) over the seeds,
    and their paired difference (shield - off) with its 95 % t-interval."""
    by = {(r["variant"], r["seed"]): r for r in rows}
    seeds = sorted({r["seed"] for r in rows})
    d = [f(by["shield", s]) - f(by["off", s]) for s in seeds]
    lo, hi = t_interval(d)
    return {"off": statistics.mean(f(by["off", s]) for s in seeds),
            "shield": statistics.mean(f(by["shield", s]) for s in seeds),
            "paired_diff": statistics.mean(d), "paired_diff_ci95": [lo, hi]}  # fmt: skip


def _failed(r: dict[str, Any]) -> bool:
    return bool(r["n_crashed"] > 0 or r["n_contacts"] > 0)


def _default_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for variant in ("shield", "off"):
        mine = [r for r in rows if r["variant"] == variant]
        out[variant] = {
            "runs": len(mine),
            "crashed_seeds": [r["seed"] for r in mine if r["n_crashed"] > 0],
            "contact_seeds": [r["seed"] for r in mine if r["n_contacts"] > 0],
        }
    out["crashed"] = paired(rows, lambda r: float(r["n_crashed"] > 0))
    out["radius_ok_raw"] = paired(rows, lambda r: float(r["radius_ok_fraction"]))
    out["radius_ok_failed_zero"] = paired(
        rows, lambda r: 0.0 if _failed(r) else float(r["radius_ok_fraction"])
    )
    return out  # fmt: skip


def _freeze_rows(cfg: SimConfig, seeds: list[int]) -> list[dict[str, float]]:
    """Per seed: radius_ok, the stopped and exploring shares after the switch-on, the most
    fragments, the radius at the settle window and at the end (m) and radius_thr (m)."""
    run = simulate(cfg, seeds=seeds)
    after = run.times >= 0.0
    at_window = int(np.searchsorted(run.times[after], _FREEZE_WINDOW))
    rows = []
    for r, seed in enumerate(seeds):
        s = run_summary(run, r, settle_window=_FREEZE_WINDOW)
        radius = run.radius[r][after]
        rows.append({
            "seed": seed, "radius_ok": float(s["radius_ok_fraction"]),
            "stopped": float(np.mean(np.all(run.setpoints[r][after] == 0.0, axis=-1))),
            "exploring": float(s["explore_fraction"]),
            "max_fragments": int(fragment_summary(run, r)["max_fragments"]),
            "radius_at_window": float(radius[min(at_window, radius.size - 1)]),
            "radius_end": float(radius[-1]), "radius_thr": float(s["radius_thr"]),
        })  # fmt: skip
    return rows


def _freeze_markdown(cells: list[dict[str, Any]], command: str) -> str:
    lines = [
        "# What the default's shield does to a noisy flock",
        "",
        f"Command: `{command}`. Means over the seeds of the share of agent-ticks after the "
        "switch-on with a zero set-point (stopped) and exploring, with the shield "
        "(without it).",
        "",
        "| drones | sigma (m) | stopped | exploring | radius_ok |",
        "|---|---|---|---|---|",
    ]
    for c in cells:
        on, off = c["on"], c["off"]
        lines.append(
            f"| {c['n_drones']} | {c['sigma']:g} | {on['stopped']:.2f} "
            f"({off['stopped']:.2f}) | {on['exploring']:.2f} ({off['exploring']:.2f}) "
            f"| {on['radius_ok']:.3f} ({off['radius_ok']:.3f}) |"
        )
    return "\n".join(lines) + "\n"  # fmt: skip


class ShieldDiagnostics(PartStudy):
    """The shield's diagnostics (module docstring); ``STUDY`` is its instance."""

    name = "shield-diagnostics"
    help = "shield variants against off and graded12, the default's shield on and off"
    parts: Mapping[str, str] = {
        "brake": "the braking stop's variants", "reset": "the reset-on-stop variants",
        "caponly": "the caps alone", "inferred": "the inferred-class shield",
        "default": "the default's shield on and off, 120 s",
        "freeze": "stopped and exploring shares under range noise",
    }  # fmt: skip

    def _trials(self, plan: PartPlan) -> tuple[Trial, ...]:
        return TRIALS[plan.part]

    def part_cases(self, plan: PartPlan) -> list[Case]:
        cases = []
        if plan.part in TRIALS:
            for prefix, (stem, scene, n, duration, seeds), err, names in self._trials(plan):
                s, d = _quick(plan, seeds, duration)
                for name in names:
                    params = {"kind": "trial", "file": f"{prefix}_{stem}.json", "scene": scene,
                              "n_drones": n, "duration": d, "range_error": err,
                              "variant": name}  # fmt: skip
                    cases.append(Case(f"{prefix}_{stem}/{name}", params, s))
        elif plan.part == "default":
            for tag, scenario, n, seeds in DEFAULT_SETS:
                s, d = _quick(plan, seeds, 120.0)
                for variant in ("shield", "off"):
                    for i in range(0, len(s), _BATCH):
                        batch = s[i : i + _BATCH]
                        params = {"kind": "default", "tag": tag, "scenario": scenario,
                                  "n_drones": n, "duration": d, "variant": variant}  # fmt: skip
                        label = f"{tag}/{variant}/seeds{batch[0]}-{batch[-1]}"
                        cases.append(Case(label, params, batch))
        else:
            for n, sigma in FREEZE_CELLS:
                s, d = _quick(plan, range(10), 60.0)
                if plan.quick and (n, sigma) not in ((9, 0.0), (9, 0.2)):
                    continue
                for variant in ("on", "off"):
                    params = {"kind": "freeze", "n_drones": n, "sigma": sigma, "duration": d,
                              "variant": variant}  # fmt: skip
                    cases.append(Case(f"{n}/{sigma:g}/{variant}", params, s))
        return cases

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        p, seeds = case.params, list(case.seeds)
        if p["kind"] == "trial":
            trial = shield_cost(p["scene"], seeds, n_drones=p["n_drones"],
                                duration=p["duration"], range_error=p["range_error"],
                                variants={p["variant"]: _ALL[p["variant"]]})  # fmt: skip
            return {"rows": trial[p["variant"]]}
        if p["kind"] == "default":
            cfg = apply_overrides(
                load_scenario(p["scenario"]),
                {"flock.n_drones": p["n_drones"], "timing.duration": p["duration"]},
            )
            if p["variant"] == "off":
                cfg = apply_overrides(cfg, NO_SHIELD)
            rows = summary_rows(p["scenario"], simulate(cfg, seeds=seeds), cfg)
            return {"rows": [{"variant": p["variant"], **{k: row[k] for k in _DEFAULT_KEYS}}
                             for row in rows]}  # fmt: skip
        cfg = apply_overrides(
            load_scenario("aerial-a"),
            {
                "flock.n_drones": p["n_drones"],
                "range.noise": "white",
                "range.sigma": p["sigma"],
                "timing.duration": p["duration"],
                "metrics.settle_window": _FREEZE_WINDOW,
            },
        )
        if p["variant"] == "off":
            cfg = apply_overrides(cfg, NO_SHIELD)
        return {"rows": _freeze_rows(cfg, seeds)}  # fmt: skip

    def outputs(self, plan: PartPlan) -> list[str]:
        names: list[str] = []
        for case in self.cases(plan, {}):
            p = case.params
            if p["kind"] == "trial":
                name = str(p["file"])
            elif p["kind"] == "default":
                name = self._default_file(plan, str(p["tag"]))
            else:
                name = "shield_freeze.json"
            if name not in names:
                names.append(name)
        return names + (["shield_freeze.md"] if plan.part == "freeze" else [])

    def _default_file(self, plan: PartPlan, tag: str) -> str:
        seeds = [s for c in self.cases(plan, {}) if c.params.get("tag") == tag for s in c.seeds]
        return f"shield_default_{tag}_seeds{min(seeds)}-{max(seeds)}.json"

    def files(self, plan: PartPlan, results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
        cases = [c for c in self.cases(plan, {}) if c.label in results]
        out: dict[str, Any] = {}
        if plan.part in TRIALS:
            for case in cases:
                p = case.params
                doc = out.setdefault(p["file"], {
                    "command": plan.command, "range_error": p["range_error"],
                    "scene": p["scene"], "n_drones": p["n_drones"], "duration": p["duration"],
                    "seeds": list(case.seeds), "summary": {}, "rows": {}})  # fmt: skip
                doc["rows"][p["variant"]] = results[case.label]["rows"]
            for doc in out.values():
                doc["summary"] = summarise(doc["rows"], also=("graded12",))
            return out  # written as write_trial writes them (json.dumps, indent 1)
        if plan.part == "default":
            for case in cases:
                name = self._default_file(plan, str(case.params["tag"]))
                doc = out.setdefault(
                    name, {"command": plan.command, "scenario": case.params["scenario"], "rows": []}
                )
                doc["rows"] += results[case.label]["rows"]
            for doc in out.values():
                doc["summary"] = _default_summary(doc["rows"])
            return {name: json_text(doc) for name, doc in out.items()}
        cells: dict[tuple[int, float], dict[str, Any]] = {}
        for case in cases:
            p = case.params
            cell = cells.setdefault(
                (p["n_drones"], p["sigma"]), {"n_drones": p["n_drones"], "sigma": p["sigma"]}
            )
            rows = results[case.label]["rows"]
            cell[p["variant"]] = {
                "rows": rows,
                **{k: float(np.mean([r[k] for r in rows]))
                   for k in ("stopped", "exploring", "radius_ok")},
                "stopped_range": [min(r["stopped"] for r in rows),
                                  max(r["stopped"] for r in rows)],
            }  # fmt: skip
        done = [c for c in cells.values() if "on" in c and "off" in c]
        return {"shield_freeze.json": json_text({"command": plan.command, "cells": done}),
                "shield_freeze.md": _freeze_markdown(done, plan.command)}  # fmt: skip


STUDY: Final = ShieldDiagnostics()
