"""``field`` tuned on its own memory and flown: the cases of the ``field-tuning`` and
``field-flights`` parts of :mod:`analysis.studies.predictor_honesty`.

Tuning: every candidate of :data:`analysis.studies.predictor_study.TUNING` for ``"field"`` on
each of the study's tuning seeds in its tuning condition (shield off, 9 drones, white 0.1 m,
60 s), one seed per case, through :func:`analysis.studies.predictor_study.study_point` (the
study's own runs); the kept value is :func:`analysis.studies.predictor_study.best_candidate`.

Flights: ``simulate --scenario aerial-a-white --drones 9 --set search.predictor=field``
(registry defaults; with the shield, and with ``shield.enabled=false``), one seed per case;
each row is the command's ``summary.json`` row plus ``ready_fraction`` (share of agent-ticks
after the first third at which ``field`` was ready, so that it and not the M/P fallback
decided) and ``wall_seconds``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any, Final

import numpy as np

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.io import strict_json
from analysis.engine.loop import simulate
from analysis.studies.parts import PartPlan, json_text
from analysis.studies.predictor_study import (
    TUNING,
    best_candidate,
    full_plan,
    recording,
    study_point,
)
from analysis.studies.reproduce import summary_rows
from analysis.studies.study import Case

__all__ = [
    "CONDITIONS",
    "FLIGHT_SEEDS",
    "field_flight_cases",
    "field_tuning_cases",
    "flight_files",
    "run_flight_case",
]

#: Seeds of the flights (the study's tuning seeds are 101-103).
FLIGHT_SEEDS: Final = tuple(range(1, 11))
#: Condition -> overrides of ``aerial-a-white`` besides the flock size and the predictor.
CONDITIONS: Final[dict[str, dict[str, Any]]] = {
    "shield": {},
    "no-shield": {"shield.enabled": False},
}


def field_tuning_cases(plan: PartPlan) -> list[Case]:
    """One case per (candidate of ``field``'s tuned knob, tuning seed of the full plan)."""
    study = full_plan()
    key, values = TUNING["field"]
    seeds = plan.seeds or study.tuning_seeds
    duration = plan.duration or study.duration
    base = {"search.predictor": "field", "timing.duration": duration, **study.tuning_condition}
    return [Case(f"tune/{key}={v:g}/seed{s}", {**base, key: v}, (s,))
            for v in sorted(set(values)) for s in seeds]


def field_flight_cases(plan: PartPlan) -> list[Case]:
    """One case per (condition, seed); ``--quick``: seed 1, 25 s."""
    seeds = plan.seeds or ((1,) if plan.quick else FLIGHT_SEEDS)
    duration = plan.duration or (25.0 if plan.quick else None)
    extra = {} if duration is None else {"timing.duration": duration}
    base = {"flock.n_drones": 9, "search.predictor": "field", **extra}
    return [Case(f"fly/{cond}/seed{s}", {**base, **over}, (s,))
            for cond, over in CONDITIONS.items() for s in seeds]


def run_flight_case(case: Case) -> dict[str, Any]:
    """One case's result: the tuning run (:func:`study_point`) or the flight's summary row."""
    t0 = time.perf_counter()
    if case.label.startswith("tune/"):
        out = study_point({**case.params, "n_seeds": 1}, case.seeds[0])
        return dict(strict_json({"row": out["runs"][0], "wall_seconds": out["wall_seconds"]}))
    cfg = apply_overrides(load_scenario("aerial-a-white"), dict(case.params))
    with recording("field") as made:
        run = simulate(cfg, seeds=list(case.seeds))
    row = summary_rows("aerial-a-white", run, cfg)[0]
    log = np.asarray(made[0].ready_log, dtype=float) if made else np.zeros((1, 1))
    row["ready_fraction"] = float(np.mean(log[len(log) // 3:]))
    row["wall_seconds"] = time.perf_counter() - t0
    return dict(strict_json({"row": row}))


def _tuning_summary(results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
    key, _ = TUNING["field"]
    by_value: dict[float, list[dict[str, Any]]] = {}
    for label, res in results.items():
        by_value.setdefault(float(label.split("=")[1].split("/")[0]), []).append(res["row"])
    scored = []
    for v, rows in sorted(by_value.items()):
        scored.append({
            "value": v, "default": False,
            "score": float(np.mean([r["dist_ok_fraction"] + (r["radius_ok_fraction"] or 0.0)
                                    for r in rows])),
            "min_distance": float(np.mean([r["min_distance"] for r in rows])),
            "ready": float(np.mean([r["ready_fraction"] for r in rows])),
            "crashes": int(sum(r["crash"] for r in rows)), "n_runs": len(rows),
            "radius_ok": [r["radius_ok_fraction"] for r in rows],
            "seeds": [r["seed"] for r in rows],
        })  # fmt: skip
    return {"parameter": key, "candidates": scored,
            "best": best_candidate(scored) if scored else None}  # fmt: skip


def _flight_summary(results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for cond in CONDITIONS:
        rows = [res["row"] for label, res in sorted(results.items())
                if label.startswith(f"fly/{cond}/")]  # fmt: skip
        if not rows:
            continue
        rok = [r["radius_ok_fraction"] or 0.0 for r in rows]
        out[cond] = {
            "n_runs": len(rows), "seeds": [r["seed"] for r in rows],
            "radius_ok_median": float(np.median(rok)), "radius_ok_min": float(min(rok)),
            "worst_seed": rows[int(np.argmin(rok))]["seed"],
            "runs_with_crash": int(sum(bool(r["crashed"]) for r in rows)),
            "runs_with_contact": int(sum(bool(r["contact"]) for r in rows)),
            "min_distance_min": float(min(r["min_distance"] for r in rows)),
            "ready_fraction_mean": float(np.mean([r["ready_fraction"] for r in rows])),
            "wall_seconds_median": float(np.median([r["wall_seconds"] for r in rows])),
            "radius_ok": rok,
        }  # fmt: skip
    return out


def flight_files(plan: PartPlan, results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
    """``field_tuning.json`` / ``.md`` or ``field_flights.json`` / ``.md``."""
    if plan.part == "field-tuning":
        doc = {"command": plan.command, **_tuning_summary(results)}
        lines = [f"# field tuned on {doc['parameter']}", "", f"`{plan.command}`", "",
                 "| value | mean dist_ok + radius_ok | mean min distance [m] | ready | "
                 "crashes |", "|---|---|---|---|---|"]  # fmt: skip
        lines += [f"| {c['value']:g} | {c['score']:.3f} | {c['min_distance']:.3f} | "
                  f"{c['ready']:.3f} | {c['crashes']} / {c['n_runs']} |"
                  for c in doc["candidates"]]  # fmt: skip
        lines += ["", f"Kept: {doc['best']}."]
        return {"field_tuning.json": json_text(doc), "field_tuning.md": "\n".join(lines)}
    doc = {"command": plan.command, "conditions": _flight_summary(results),
           "runs": {label: res["row"] for label, res in sorted(results.items())}}  # fmt: skip
    lines = ["# field at 9 drones (aerial-a-white)", "", f"`{plan.command}`", "",
             "| condition | runs | radius_ok median | worst (seed) | crashes | contacts | "
             "ready | wall s per run |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for cond, c in doc["conditions"].items():
        lines.append(f"| {cond} | {c['n_runs']} | {c['radius_ok_median']:.3f} | "
                     f"{c['radius_ok_min']:.3f} ({c['worst_seed']}) | {c['runs_with_crash']} | "
                     f"{c['runs_with_contact']} | {c['ready_fraction_mean']:.3f} | "
                     f"{c['wall_seconds_median']:.0f} |")  # fmt: skip
    return {"field_flights.json": json_text(doc), "field_flights.md": "\n".join(lines)}
