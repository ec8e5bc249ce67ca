"""How far a stopped drone flies: the braking stop against the position hold on the nonlinear
model, and four ways to stop on the linear model (``python -m analysis stop-paths``).

Parts:

``brake``     per speed 0.3-1.0 m/s, over the 26 directions of
              :func:`dynamics.brake.directions26`, 120 s: the longest braking path (velocity
              set-point zero) from steady flight and from the level state with zero
              integrators (the linear model's start), the longest position-hold path (every
              tick the set-point is the drone's position) from the same two states, and the
              longest path from steady flight with one last go tick of 0.2 m along the flight
              before the brake (``papers/formal_notes.md`` 5.1): ``stop_brake.json``, ``.md``;
``variants``  the linear stop path per metre of set-point (:func:`per_step`) of the stops
              ``plain`` (zero displacement, re-anchored every tick), ``reset`` (that with the
              velocity integrator zeroed at every stopped tick), ``anchored`` (hold the
              position of the first stopped tick) and ``anchored_reset``, per axis and
              combined as ``hypot(P_x, P_z)``: the sum over d < D, the part beyond d = 10 and
              P[0], m/m: ``stop_variants.json``, ``.md``.

``--duration`` sets the horizon (s; default 120, quick 20); the variants' D is 1000 ticks
(quick 100).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, Final

import control
import numpy as np
from numpy.typing import NDArray

from analysis.studies.parts import PartPlan, PartStudy, json_text
from analysis.studies.study import Case, CaseContext
from dynamics.brake import brake_paths, directions26, steady_flight
from dynamics.control_design import hold_statespace
from dynamics.llc import LLCState, init_llc_state
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import QuadState, hover_state
from dynamics.rollout import rollout

__all__ = ["SPEEDS", "STUDY", "VARIANTS", "StopPaths", "hold_path", "per_step"]

FloatArray = NDArray[np.float64]
_P, _LP, _DT, _SUB = CrazyflieParams(), LLCParams(), 0.002, 29
#: Speeds of the ``brake`` part, m/s (quick: 0.4 and 0.8).
SPEEDS: Final = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
#: The linear stops: name -> (anchored, reset).
VARIANTS: Final = {"plain": (False, False), "reset": (False, True),
                   "anchored": (True, False), "anchored_reset": (True, True)}  # fmt: skip


def hold_path(q: QuadState, llc: LLCState, horizon: float) -> FloatArray:
    """(D,) path, m, of each drone under the position-hold stop for ``horizon`` s: every tick
    (29 steps of 2 ms) the position set-point is where the drone is."""
    path = np.zeros(q.shape[0])
    for _ in range(round(horizon / (_SUB * _DT))):
        q_next, llc, rec = rollout(q, llc, q.pos.copy(), None, _SUB, _DT, _P, _LP)
        full = np.concatenate([q.pos[None], rec.pos_W])
        path += np.linalg.norm(np.diff(full, axis=0), axis=-1).sum(axis=0)
        q = q_next
    return path


def _brake_row(speed: float, horizon: float) -> dict[str, float]:
    d = directions26()
    v = speed * d
    level = dataclasses.replace(hover_state(np.zeros_like(v), _P), vel=v.copy())
    return {
        "speed": speed,
        "brake_steady": float(brake_paths(v, seconds=horizon)[0].max()),
        "brake_level": float(brake_paths(v, seconds=horizon, steady=False)[0].max()),
        "hold_steady": float(hold_path(*steady_flight(v, _P, _LP), horizon).max()),
        "hold_level": float(hold_path(level, init_llc_state(level), horizon).max()),
        "go_brake_steady": float(brake_paths(v, go_W=0.2 * d, seconds=horizon)[0].max()),
    }


def per_step(axis: str, anchored: bool, reset: bool, n_d: int, horizon: float) -> FloatArray:
    """(n_d,) per-step paths of a stop on the linear model, m/m; entry d simulated tick by tick.

    From rest a unit set-point at tick 0, moves of zero length on ticks 1 .. d, stops from
    tick d + 1 on; entry d is the path from tick d on until ``horizon`` s (the per-step paths
    P[d] of :func:`dynamics.control_design.stop_path_per_step` for the plain stop).
    ``anchored``: a stopped drone holds the position of its first stopped tick; ``reset``: the
    velocity integrator is zeroed at every stopped tick.
    """
    sysd = control.c2d(hold_statespace(_P, _LP, axis), _DT, method="zoh")
    phi, gam = np.asarray(sysd.A), np.asarray(sysd.B)[:, 0]
    d = np.arange(n_d)
    x = np.zeros((phi.shape[0], n_d))
    anchor = np.zeros(n_d)
    path = np.zeros(n_d)
    for j in range(round(horizon / (_SUB * _DT))):  # ticks; the n_d histories side by side
        stopped = j > d
        if reset:
            x[-1] = np.where(stopped, 0.0, x[-1])
        anchor = np.where(j == d + 1, x[0], anchor)
        x_sp = np.where(stopped & anchored, anchor, x[0]) + (j == 0)
        for _ in range(_SUB):
            v0 = np.abs(x[1])
            x = phi @ x + np.outer(gam, x_sp)
            path += np.where(j >= d, 0.5 * (v0 + np.abs(x[1])) * _DT, 0.0)
    return np.asarray(path, dtype=np.float64)


def _variant_rows(name: str, n_d: int, horizon: float) -> dict[str, Any]:
    anchored, reset = VARIANTS[name]
    px = per_step("x", anchored, reset, n_d, horizon)
    pz = per_step("z", anchored, False, n_d, horizon)  # z keeps its integrator
    pzr = per_step("z", anchored, reset, n_d, horizon)
    out: dict[str, Any] = {"variant": name, "n_d": n_d, "horizon": horizon, "per_axis": {}}
    for label, p in (("x", px), ("z", pz), ("xz_z_kept", np.hypot(px, pz)),
                     ("xz_z_reset", np.hypot(px, pzr))):  # fmt: skip
        out["per_axis"][label] = {"sum": float(p.sum()), "beyond_d10": float(p[10:].sum()),
                                  "p0": float(p[0])}  # fmt: skip
    return out


class StopPaths(PartStudy):
    """The stop paths (module docstring); ``STUDY`` is its instance."""

    name = "stop-paths"
    help = "stop paths: braking against position hold (nonlinear), four linear stops"
    parts: Mapping[str, str] = {
        "brake": "braking against position hold per speed",
        "variants": "four linear stops per metre of set-point",
    }

    def part_cases(self, plan: PartPlan) -> list[Case]:
        horizon = plan.duration or (20.0 if plan.quick else 120.0)
        if plan.part == "brake":
            speeds = (0.4, 0.8) if plan.quick else SPEEDS
            return [Case(f"speed{s:.1f}", {"kind": "brake", "speed": s, "horizon": horizon})
                    for s in speeds]  # fmt: skip
        n_d = 100 if plan.quick else 1000
        return [Case(name, {"kind": "variant", "variant": name, "n_d": n_d, "horizon": horizon})
                for name in VARIANTS]  # fmt: skip

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        p = case.params
        if p["kind"] == "brake":
            return _brake_row(float(p["speed"]), float(p["horizon"]))
        return _variant_rows(str(p["variant"]), int(p["n_d"]), float(p["horizon"]))

    def outputs(self, plan: PartPlan) -> list[str]:
        stem = "stop_brake" if plan.part == "brake" else "stop_variants"
        return [f"{stem}.json", f"{stem}.md"]

    def files(self, plan: PartPlan, results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
        rows = list(results.values())
        head = f"Command: `{plan.command}`."
        if plan.part == "brake":
            lines = ["# Braking stop and position hold on the nonlinear model", "", head,
                     "Longest path over 26 directions, m.", "",
                     "| speed [m/s] | brake, steady | brake, level | position hold, steady "
                     "| position hold, level | 0.2 m go tick + brake, steady |",
                     "|---|---|---|---|---|---|"]  # fmt: skip
            lines += [f"| {r['speed']:.1f} | {r['brake_steady']:.4f} | {r['brake_level']:.4f} "
                      f"| {r['hold_steady']:.4f} | {r['hold_level']:.4f} "
                      f"| {r['go_brake_steady']:.4f} |" for r in rows]  # fmt: skip
            doc: dict[str, Any] = {"command": plan.command, "rows": rows}
            return {"stop_brake.json": json_text(doc), "stop_brake.md": "\n".join(lines)}
        lines = [
            "# Four ways to stop on the linear model",
            "",
            head,
            "Stop path per metre of set-point, m/m (sum over d < D, beyond d = 10, P[0]).",
            "",
            "| stop | axis | sum | beyond d = 10 | P[0] |",
            "|---|---|---|---|---|",
        ]
        for r in rows:
            for axis, v in r["per_axis"].items():
                lines.append(
                    f"| {r['variant']} | {axis} | {v['sum']:.3f} | "
                    f"{v['beyond_d10']:.3f} | {v['p0']:.4f} |"
                )
        doc = {"command": plan.command, "rows": rows}
        return {"stop_variants.json": json_text(doc), "stop_variants.md": "\n".join(lines)}


STUDY: Final = StopPaths()
