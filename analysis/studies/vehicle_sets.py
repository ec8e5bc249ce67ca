"""What changes with the vehicle set (``python -m analysis vehicle-sets --part PART``).

Parts:

``bounds``  per named set (:data:`dynamics.params.VEHICLE_PRESETS`) at the default LLC and the
            closed loop's 17 Hz tick: hover thrust and command, the largest thrust per
            weight, the linear closed loop's poles and margins per channel
            (:func:`dynamics.control_design.closed_loop_report`), the graded shield's bounds
            derived for the closed-loop shield's rule
            (:func:`analysis.engine.shield_bounds.derive_bounds`) beside those shipped
            (:data:`ephemeral.presets.VEHICLE_SHIELDS`), and whether the default's bounds hold
            on the set: ``vehicle_bounds.json``, ``vehicle_bounds.md``;
``flock``   ``aerial-a`` with 15 drones for 60 s after the switch-on (settle window 20 s),
            seeds 0-9, on each set with its own shield: per seed the closest approach, dist_ok,
            radius_ok and contacts, and per fitted set the paired difference to ``cf21`` (95 %
            t-interval) and the worst seed: ``vehicle_flock.json``, ``vehicle_flock.md``;
``flock-spacing``  the same from a 0.4 m spawn grid (``flock.spacing``), a start the shield
            acts on: ``vehicle_flock_spacing0.4.json``, ``.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Final

import numpy as np

from analysis.engine.claims import t_interval
from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import run_summary
from analysis.engine.shield_bounds import REFERENCE_DT, REFERENCE_SUBSTEPS, derive_bounds
from analysis.studies.parts import PartPlan, PartStudy, json_text
from analysis.studies.study import Case, CaseContext
from dynamics.control_design import closed_loop_report
from dynamics.params import VEHICLE_NAMES, VEHICLE_PRESETS, LLCParams
from ephemeral.presets import CLOSED_LOOP_SHIELD, VEHICLE_SHIELDS

__all__ = ["STUDY", "VehicleSets", "bounds_row", "flock_rows", "paired_to_reference"]

_WINDOW: Final = 20.0  # s, settle window of the flock part
_FLOCK_KEYS: Final = ("closest", "dist_ok", "radius_ok", "contacts")
_FILES: Final = {"bounds": "vehicle_bounds", "flock": "vehicle_flock",
                 "flock-spacing": "vehicle_flock_spacing0.4"}  # fmt: skip


def bounds_row(name: str) -> dict[str, Any]:
    """Hover, margins and shield bounds of the vehicle set ``name`` (module docstring)."""
    p, llc, s = VEHICLE_PRESETS[name], LLCParams(), CLOSED_LOOP_SHIELD
    assert s.caps is not None and s.stop_lengths is not None
    row: dict[str, Any] = {
        "name": name, "mass": p.mass, "cmd_f_coef": p.cmd_f_coef, "thrust_tau": p.thrust_tau,
        "hover_thrust": p.hover_thrust, "hover_command": p.hover_command,
        "max_thrust": p.max_thrust, "thrust_per_weight": p.max_thrust / p.hover_thrust,
    }  # fmt: skip
    for axis in ("x", "z"):
        r = closed_loop_report(p, llc, axis)
        row[axis] = {
            "poles": [[float(z.real), float(z.imag)] for z in r.poles],
            "rise_time": r.rise_time, "settling_time": r.settling_time,
            "overshoot": r.overshoot, "gain_margin": r.gain_margin,
            "gain_margin_low": r.gain_margin_low, "phase_margin": r.phase_margin,
            "crossover": r.crossover, "inner_gain_margin": r.inner_gain_margin,
            "inner_phase_margin": r.inner_phase_margin,
        }  # fmt: skip
    tick = REFERENCE_SUBSTEPS * REFERENCE_DT
    b = derive_bounds(p, llc, tuple(s.caps), s.memory, s.reset_on_stop, s.escape_wait, tick,
                      REFERENCE_DT)  # fmt: skip
    shipped = VEHICLE_SHIELDS[name]
    row["derived"] = {"stop_lengths": list(b.stop_lengths), "rest_length": b.rest_length,
                      "escape_rest": b.escape_rest, "escape_gain": b.escape_gain}  # fmt: skip
    row["shipped"] = {"stop_lengths": list(shipped.stop_lengths or ()),
                      "rest_length": shipped.rest_length, "escape_rest": shipped.escape_rest,
                      "escape_gain": shipped.escape_gain}  # fmt: skip
    row["default_holds"] = bool(
        all(a >= w for a, w in zip(s.stop_lengths, b.stop_lengths, strict=True))
        and (s.rest_length or 0.0) >= b.rest_length
        and (s.escape_rest or 0.0) >= (b.escape_rest or 0.0)
        and (s.escape_gain or 0.0) >= (b.escape_gain or 0.0)
    )
    return row


def flock_rows(name: str, seeds: list[int], duration: float,
               spacing: float | None) -> list[dict[str, float]]:  # fmt: skip
    """Per seed, ``aerial-a`` with 15 drones on the vehicle set ``name``: the closest approach
    after the switch-on (m), dist_ok and radius_ok (settle window 20 s) and the contacts."""
    over: dict[str, object] = {
        "flock.n_drones": 15, "timing.duration": duration, "metrics.settle_window": _WINDOW,
        "vehicle.preset": name,
    }  # fmt: skip
    if spacing is not None:
        over["flock.spacing"] = spacing
    run = simulate(apply_overrides(load_scenario("aerial-a"), over), seeds=seeds)
    after = run.times >= 0.0
    rows = []
    for r, seed in enumerate(seeds):
        s = run_summary(run, r, settle_window=_WINDOW)
        rows.append({"seed": seed, "closest": float(run.min_distance[r][after].min()),
                     "dist_ok": float(s["dist_ok_fraction"]),
                     "radius_ok": float(s["radius_ok_fraction"]),
                     "contacts": float(s["n_contacts"])})  # fmt: skip
    return rows


def paired_to_reference(rows: Mapping[str, list[dict[str, float]]],
                        reference: str = "cf21") -> dict[str, dict[str, Any]]:  # fmt: skip
    """Per set other than ``reference`` and figure: the paired difference to ``reference``
    (mean, 95 % t-interval), both means and the worst seed (lowest figure; most contacts)."""
    ref = rows[reference]
    out: dict[str, dict[str, Any]] = {}
    for name, mine in rows.items():
        if name == reference:
            continue
        out[name] = {}
        for key in _FLOCK_KEYS:
            x = np.array([r[key] for r in mine])
            d = x - np.array([r[key] for r in ref])
            k = int(np.argmax(x) if key == "contacts" else np.argmin(x))
            out[name][key] = {"paired_diff": float(d.mean()), "ci95": list(t_interval(d)),
                              "mean": float(x.mean()),
                              "reference_mean": float(np.mean([r[key] for r in ref])),
                              "worst": float(x[k]), "worst_seed": int(mine[k]["seed"])}  # fmt: skip
    return out


def _bounds_markdown(rows: list[dict[str, Any]], command: str) -> str:
    lines = ["# What changes with the vehicle set", "", f"Command: `{command}`.", "",
             "| set | hover thrust [N] | hover command [N] | max thrust [N] (per weight) "
             "| shield L_0; L_1..L_n derived [m] | escape R [m], g derived | default holds |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        d = r["derived"]
        lengths = " / ".join(f"{v:.2f}" for v in d["stop_lengths"])
        lines.append(f"| {r['name']} | {r['hover_thrust']:.4f} | {r['hover_command']:.4f} | "
                     f"{r['max_thrust']:.4f} (x{r['thrust_per_weight']:.3f}) | "
                     f"{d['rest_length']:.2f}; {lengths} | {d['escape_rest']:.3f}, "
                     f"{d['escape_gain']:.3f} | {r['default_holds']} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def _flock_markdown(doc: dict[str, Any]) -> str:
    lines = ["# The closed-loop flock on each vehicle set", "", f"Command: `{doc['command']}`.",
             "", "| set - cf21 | figure | paired mean [95 % CI] | set mean | cf21 mean "
             "| worst seed (value) |", "|---|---|---|---|---|---|"]  # fmt: skip
    for name, figs in doc["paired"].items():
        for key, f in figs.items():
            lo, hi = f["ci95"]
            lines.append(f"| {name} | {key} | {f['paired_diff']:+.4f} [{lo:+.4f}, {hi:+.4f}] | "
                         f"{f['mean']:.4f} | {f['reference_mean']:.4f} | "
                         f"{f['worst_seed']} ({f['worst']:.4f}) |")  # fmt: skip
    return "\n".join(lines) + "\n"


class VehicleSets(PartStudy):
    """The vehicle sets (module docstring); ``STUDY`` is its instance."""

    name = "vehicle-sets"
    help = "what changes with the vehicle set: margins, shield bounds, the flock on each set"
    parts: Mapping[str, str] = {"bounds": "hover, margins and shield bounds per set",
                                "flock": "the 15-drone flock on each set",
                                "flock-spacing": "the same from a 0.4 m spawn grid"}  # fmt: skip

    def part_cases(self, plan: PartPlan) -> list[Case]:
        if plan.part == "bounds":
            return [Case(name, {"kind": "bounds", "name": name}) for name in VEHICLE_NAMES]
        seeds = plan.seeds or ((0, 1) if plan.quick else tuple(range(10)))
        duration = plan.duration or (25.0 if plan.quick else 60.0)
        spacing = 0.4 if plan.part == "flock-spacing" else None
        return [Case(name, {"kind": "flock", "name": name, "duration": duration,
                            "spacing": spacing}, seeds) for name in VEHICLE_NAMES]  # fmt: skip

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        p = case.params
        if p["kind"] == "bounds":
            return bounds_row(str(p["name"]))
        return {"rows": flock_rows(str(p["name"]), list(case.seeds), float(p["duration"]),
                                   p["spacing"])}  # fmt: skip

    def outputs(self, plan: PartPlan) -> list[str]:
        stem = _FILES[plan.part]
        return [f"{stem}.json", f"{stem}.md"]

    def files(self, plan: PartPlan, results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
        stem = _FILES[plan.part]
        if plan.part == "bounds":
            sets = list(results.values())
            return {f"{stem}.json": json_text({"command": plan.command, "rows": sets}),
                    f"{stem}.md": _bounds_markdown(sets, plan.command)}  # fmt: skip
        rows = {name: r["rows"] for name, r in results.items()}
        doc = {"command": plan.command, "rows": rows,
               "paired": paired_to_reference(rows) if "cf21" in rows else {}}  # fmt: skip
        return {f"{stem}.json": json_text(doc), f"{stem}.md": _flock_markdown(doc)}


STUDY: Final = VehicleSets()
