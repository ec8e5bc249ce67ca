"""The shield on local channels in the large flocks (``python -m analysis shield-local``).

Parts:

``large``  ``large-200`` (200 drones, a channel per other drone) on seeds 1-10 and
           ``large-1000-metric`` (1000 drones, 16 channels within 4 m, the drone on each
           channel carried to the shield, :mod:`ephemeral.shield.links`) on seeds 1-3, 60 s
           after the switch, each flown with the shield on (``shield.enabled = true``, the
           default shield) and off (the scenarios' files) on the same seeds, each run alone:
           per run its crashes, contacts, closest pair, radius_ok, the shield's stop share
           (:func:`analysis.engine.results.run_summary`) and the process's CPU seconds; per
           scene and shield the means over the seeds, their 95 % bootstrap intervals and the
           worst seed: ``shield_local_large.json``, ``shield_local_large.md``.

``--quick``: seed 1 of each scene, 5 s.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any, Final

import numpy as np

from analysis.engine.claims import bootstrap_ci
from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import run_summary
from analysis.studies.parts import PartPlan, PartStudy, json_text
from analysis.studies.study import Case, CaseContext

__all__ = ["KEYS", "SCENES", "STUDY", "ShieldLocal", "local_row"]

#: The ``large`` part: (scenario, seeds).
SCENES: Final = (("large-200", tuple(range(1, 11))), ("large-1000-metric", (1, 2, 3)))
#: The figures of a run (keys of :func:`analysis.engine.results.run_summary`).
KEYS: Final = ("n_crashed", "n_contacts", "min_distance", "radius_ok_fraction",
               "shield_stop_fraction", "max_radius_settled", "centroid_target_error",
               "explore_fraction", "dist_ok_fraction")  # fmt: skip
_SHIELD: Final = {"on": True, "off": False}
#: Figures whose lowest seed is the worst.
_LOW_WORSE: Final = ("min_distance", "radius_ok_fraction", "dist_ok_fraction")


def local_row(scenario: str, shield: bool, duration: float, seed: int) -> dict[str, Any]:
    """One run of ``scenario`` with the shield on or off for ``duration`` s on ``seed``
    alone: the figures of :data:`KEYS` and the CPU seconds of the run (this process)."""
    cfg = apply_overrides(load_scenario(scenario),
                          {"shield.enabled": shield, "timing.duration": duration})  # fmt: skip
    start = time.process_time()
    run = simulate(cfg, seeds=[seed])
    cpu = time.process_time() - start
    s = run_summary(run, 0, settle_window=cfg.metrics.settle_window)
    return {"seed": seed, **{k: s[k] for k in KEYS}, "cpu_s": cpu,
            "first_crash_s": s["crash_times"][0][1] if s["crash_times"] else None}  # fmt: skip


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per figure of :data:`KEYS`: the mean over the seeds, its 95 % bootstrap interval
    (:func:`analysis.engine.claims.bootstrap_ci`) and the worst seed (the lowest for the
    closest pair and the shares that should be high, else the highest)."""
    rng = np.random.default_rng(20261225)  # bootstrap resampling only
    out: dict[str, Any] = {}
    for key in KEYS:
        vals = [(r["seed"], r[key]) for r in rows if r[key] is not None]
        if not vals:
            continue
        x = np.array([v for _, v in vals], dtype=float)
        k = int(np.argmin(x) if key in _LOW_WORSE else np.argmax(x))
        out[key] = {"mean": float(x.mean()), "ci95": [float(c) for c in bootstrap_ci(x, rng)],
                    "worst": float(x[k]), "worst_seed": int(vals[k][0])}  # fmt: skip
    return out


def _markdown(doc: dict[str, Any]) -> str:
    keys = ("n_crashed", "n_contacts", "min_distance", "radius_ok_fraction",
            "shield_stop_fraction")  # fmt: skip
    lines = [
        "# The shield on local channels in the large flocks",
        "",
        f"Command: `{doc['command']}`. Means over the seeds [95 % bootstrap interval], worst "
        "seed.",
        "",
        "| scene | shield | seeds | " + " | ".join(keys) + " |",
        "|---|---|---|" + "---|" * len(keys),
    ]
    for scenario, by_shield in doc["scenes"].items():
        for shield, scene in by_shield.items():
            cells = []
            for k in keys:
                f = scene["summary"].get(k)
                cells.append("-" if f is None else
                             f"{f['mean']:.3f} [{f['ci95'][0]:.3f}, {f['ci95'][1]:.3f}], "
                             f"seed {f['worst_seed']}: {f['worst']:.3f}")  # fmt: skip
            seeds = ", ".join(str(r["seed"]) for r in scene["rows"])
            lines.append(f"| {scenario} | {shield} | {seeds} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


class ShieldLocal(PartStudy):
    """The shield on local channels (module docstring); ``STUDY`` is its instance."""

    name = "shield-local"
    help = "the shield on in the large flocks (local channels): crashes, contacts, stop share"
    workers = 1
    parts: Mapping[str, str] = {"large": "large-200 and large-1000-metric, shield on and off"}

    def part_cases(self, plan: PartPlan) -> list[Case]:
        duration = plan.duration or (5.0 if plan.quick else 60.0)
        cases = []
        for scenario, scene_seeds in SCENES:
            seeds = plan.seeds or (scene_seeds[:1] if plan.quick else scene_seeds)
            for shield in _SHIELD:
                cases += [Case(f"{scenario}/{shield}/seed{s}",
                               {"scenario": scenario, "shield": shield, "duration": duration},
                               (s,)) for s in seeds]  # fmt: skip
        return cases

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        p = case.params
        return local_row(str(p["scenario"]), _SHIELD[str(p["shield"])], float(p["duration"]),
                         case.seeds[0])  # fmt: skip

    def outputs(self, plan: PartPlan) -> list[str]:
        return ["shield_local_large.json", "shield_local_large.md"]

    def files(self, plan: PartPlan, results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
        scenes: dict[str, dict[str, Any]] = {}
        for c in (c for c in self.cases(plan, {}) if c.label in results):
            by_shield = scenes.setdefault(str(c.params["scenario"]), {})
            scene = by_shield.setdefault(str(c.params["shield"]),
                                         {"duration": c.params["duration"], "rows": []})
            scene["rows"].append(results[c.label])
        for by_shield in scenes.values():
            for scene in by_shield.values():
                scene["summary"] = _summary(scene["rows"])
        doc = {"command": plan.command, "scenes": scenes}
        return {"shield_local_large.json": json_text(doc),
                "shield_local_large.md": _markdown(doc)}  # fmt: skip


STUDY: Final = ShieldLocal()
