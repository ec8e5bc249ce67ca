"""What a flock of 1000 does (``python -m analysis large-flock --part PART``).

Parts:

``heights``  ``large-1000`` around a target 3 m and 20 m up (``flock.spawn_height`` and the
             target's z), 60 s after the switch, seeds 1-10 each flown alone, and
             ``large-1000-metric`` 20 m up on seeds 1-3: per run its crashes, contacts,
             closest pair, fragments and radius (:func:`analysis.engine.results.run_summary`),
             the final height range, the first crash, and every 5 s after the switch the
             fragments of the neighbourhood graph with their sizes and, when it splits, where
             the smallest fragment and the rest lie (distance from the centroid, height);
             per scene the means over the seeds with 95 % bootstrap intervals and the worst
             seed: ``large_flock_heights.json``, ``large_flock_heights.md``;
``churn``    ``large-1000``, 60 s, seed 1, the loop of ``simulate`` stage by stage: after each
             tick the share of occupied neighbour channels that changed neighbour at that
             tick and the share whose column of P is known in all three rows (the channel is
             predicted), means over 10 s blocks after the switch: ``large_flock_churn.json``,
             ``.md``.

``targets`` ``large-200`` (seeds 11-20) and ``large-1000-metric`` (seeds 11-15), 90 s,
             noiseless and 0.1 m white range noise, shield off, each as its TOML flies it
             (the floor term, ``cost.w_floor``, and the layered spawn,
             ``flock.spawn_layers``) and seed-literal (:data:`LITERAL`: no floor, one
             sheet); per run the targets' figures (:data:`TARGET_KEYS`: crashes, contacts,
             fragments and radius after the settle window, order, algebraic connectivity),
             per scene their means with 95 % bootstrap intervals, the worst seed and how many
             seeds met each target: ``large_flock_targets.json``, ``.md``.

``--quick``: one seed of 5 s per scene (and of the churn).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Final

import numpy as np

from analysis.engine.claims import bootstrap_ci
from analysis.engine.config import SimConfig, apply_overrides, load_scenario
from analysis.engine.loop import initial_state, loop_context, simulate
from analysis.engine.results import FlockRun, run_summary
from analysis.engine.stages import act, decide, hover_command, odometry, physics, sense, switch_on
from analysis.studies.parts import PartPlan, PartStudy, json_text
from analysis.studies.study import Case, CaseContext
from ephemeral.metrics import fragments, neighbourhood_graph

__all__ = [
    "LITERAL",
    "SCENES",
    "STUDY",
    "TARGETS",
    "TARGET_KEYS",
    "LargeFlock",
    "channel_churn",
    "fragment_timeline",
    "height_config",
    "height_row",
    "scene_summary",
    "target_config",
    "target_row",
    "targets_met",
    "targets_table",
]

#: The ``heights`` part: (label, scenario, height m, seeds).
SCENES: Final = (
    ("large-1000 3 m", "large-1000", 3.0, tuple(range(1, 11))),
    ("large-1000 20 m", "large-1000", 20.0, tuple(range(1, 11))),
    ("large-1000-metric 20 m", "large-1000-metric", 20.0, (1, 2, 3)),
)
_KEYS: Final = ("n_crashed", "n_contacts", "min_distance", "n_fragments", "max_fragments",
                "largest_fragment", "max_radius_settled", "radius_thr", "centroid_target_error",
                "explore_fraction", "dist_ok_fraction")  # fmt: skip
#: Figures of the scene summary: lower is worse for these, higher for the rest.
_LOW_WORSE: Final = ("min_distance", "largest_fragment", "dist_ok_fraction", "min_altitude",
                     "one_fragment_fraction", "largest_fragment_settled_min",
                     "radius_ok_fraction", "order_settled", "lambda2_settled_min")  # fmt: skip
_EVERY: Final = 5.0  # s between fragment samples
_BLOCK: Final = 10.0  # s, churn blocks


#: The seed-literal form of a large scenario: no floor term, the authors' one-sheet spawn.
LITERAL: Final = {"cost.w_floor": 0.0, "flock.spawn_layers": 1}

#: The ``targets`` part: (scenario, seeds, spawn height of the literal form m or None for the
#: scenario's own); each flown as its TOML says and seed-literal, noiseless and 0.1 m white.
TARGETS: Final = (
    ("large-200", tuple(range(11, 21)), 3.0),
    ("large-1000-metric", tuple(range(11, 16)), 20.0),
)
_NOISES: Final[dict[str, dict[str, Any]]] = {"noiseless": {"range.sigma": 0.0},
                  "white 0.1 m": {"range.sigma": 0.1, "range.noise": "white"}}  # fmt: skip
#: Per run of the ``targets`` part: the summary's figures kept.
TARGET_KEYS: Final = ("n_crashed", "n_contacts", "min_distance", "min_altitude",
                      "fragments_settled_max", "one_fragment_fraction",
                      "largest_fragment_settled_min", "radius_ok_fraction",
                      "max_radius_settled", "radius_thr", "order_settled",
                      "lambda2_settled_min", "centroid_target_error")  # fmt: skip


def target_config(scenario: str, form: str, noise: str, duration: float,
                  literal_height: float | None = None) -> SimConfig:  # fmt: skip
    """``scenario`` as its TOML flies it (``form="toml"``) or seed-literal (``"literal"``:
    :data:`LITERAL`, spawned at ``literal_height`` m when given), with a noise of
    :data:`_NOISES`, ``duration`` s."""
    over: dict[str, Any] = {"timing.duration": duration}
    over.update(_NOISES[noise])
    if form == "literal":
        over.update(LITERAL)
        if literal_height is not None:
            over["flock.spawn_height"] = literal_height
    return apply_overrides(load_scenario(scenario), over)


def target_row(cfg: SimConfig, seed: int) -> dict[str, Any]:
    """One run of ``cfg`` on ``seed`` alone: the figures of the ``targets`` part."""
    run = simulate(cfg, seeds=[seed])
    s = run_summary(run, 0, settle_window=cfg.metrics.settle_window)
    return {"seed": seed, **{k: s[k] for k in TARGET_KEYS},
            "wall_seconds": float(run.wall_seconds)}  # fmt: skip


def targets_met(rows: list[dict[str, Any]]) -> dict[str, int]:
    """How many runs met each target: no crash, no contact, one fragment at every sample
    after the settle window, radius_ok >= 0.9, and all four.

    Examples
    --------
    >>> targets_met([{"n_crashed": 0, "n_contacts": 0, "fragments_settled_max": 1,
    ...               "radius_ok_fraction": 0.95}, {"n_crashed": 2, "n_contacts": 0,
    ...               "fragments_settled_max": 1, "radius_ok_fraction": 0.5}])
    {'no_crash': 1, 'no_contact': 2, 'one_fragment': 2, 'radius_ok': 1, 'all': 1, 'runs': 2}
    """
    def met(r: Mapping[str, Any]) -> dict[str, bool]:
        return {"no_crash": r["n_crashed"] == 0, "no_contact": r["n_contacts"] == 0,
                "one_fragment": r["fragments_settled_max"] == 1,
                "radius_ok": (r["radius_ok_fraction"] or 0.0) >= 0.9}  # fmt: skip

    flags = [met(r) for r in rows]
    out = {name: sum(f[name] for f in flags) for name in ("no_crash", "no_contact",
                                                          "one_fragment", "radius_ok")}
    out["all"] = sum(all(f.values()) for f in flags)
    out["runs"] = len(rows)
    return out


def height_config(scenario: str, height: float, duration: float) -> SimConfig:
    """``scenario`` around a target ``height`` m up, spawned at that height, seed-literal
    (:data:`LITERAL`: as the part was measured before the floor term)."""
    over = {"timing.duration": duration, "flock.spawn_height": height,
            "flock.target": [0.0, 0.0, height], **LITERAL}  # fmt: skip
    return apply_overrides(load_scenario(scenario), over)


def fragment_timeline(run: FlockRun, cfg: SimConfig, r: int = 0) -> list[dict[str, Any]]:
    """Every 5 s after the switch (the sample nearest in time): the fragments of run ``r``'s
    neighbourhood graph, their sizes (largest first) and, for two or more, the distance range
    from the centroid (m) and the height range (m) of the smallest fragment and of the rest."""
    f = cfg.flock
    out = []
    for t in np.arange(0.0, cfg.timing.duration + 1e-9, _EVERY):
        p = run.positions[r, int(np.argmin(np.abs(run.times - t)))]
        graph = neighbourhood_graph(p, f.neighbourhood, r_h=f.r_h, k=f.k, channels=f.channels,
                                    max_range=cfg.range.max_range)  # fmt: skip
        n, labels = fragments(graph)
        sizes = np.bincount(labels)
        row: dict[str, Any] = {"t": float(t), "n_fragments": int(n),
                               "sizes": sorted(sizes.tolist(), reverse=True)}  # fmt: skip
        if n > 1:
            centre = p.mean(axis=0)
            small = labels == np.argmin(sizes)
            for name, sel in (("smallest", small), ("rest", ~small)):
                d = np.linalg.norm(p[sel] - centre, axis=1)
                row[name] = {"r": [float(d.min()), float(d.max())],
                             "z": [float(p[sel, 2].min()), float(p[sel, 2].max())]}  # fmt: skip
        out.append(row)
    return out


def height_row(cfg: SimConfig, seed: int) -> dict[str, Any]:
    """One run of ``cfg`` on ``seed`` alone: the figures of the ``heights`` part."""
    run = simulate(cfg, seeds=[seed])
    s = run_summary(run, 0, settle_window=cfg.metrics.settle_window)
    z = run.positions[0, -1, :, 2]
    return {"seed": seed, **{k: s[k] for k in _KEYS},
            "fragment_radii": s["fragment_radii"][:4], "final_z_min": float(z.min()),
            "final_z_max": float(z.max()),
            "first_crash_s": s["crash_times"][0][1] if s["crash_times"] else None,
            "fragments_every_5s": fragment_timeline(run, cfg)}  # fmt: skip


def channel_churn(cfg: SimConfig, seed: int) -> list[dict[str, float]]:
    """Per 10 s block after the switch: the mean share of occupied neighbour channels that
    changed neighbour per tick, and the mean share whose column of P is known in all three
    rows (the loop of ``simulate`` stage by stage)."""
    ctx = loop_context(cfg, [seed])
    n_hover = round(cfg.timing.hover_time / ctx.dt_tick)
    n_ticks = round(cfg.timing.duration / ctx.dt_tick)
    ls = initial_state(ctx)
    hover_pos = ls.quad.pos.copy()
    blocks: dict[int, list[tuple[float, float]]] = {}
    for i in range(n_hover + n_ticks):  # ticks, not agents: the loop of simulate
        t = (i - n_hover) * ctx.dt_tick
        if i < n_hover:
            ls = physics(ctx, ls, hover_command(ctx, hover_pos), True, t)
            continue
        if i == n_hover:
            ls = switch_on(ctx, ls)
        reading, ls = sense(ctx, ls, t)
        du, ls = odometry(ctx, ls)
        decision, ls = decide(ctx, ls, reading, du)
        ls = physics(ctx, ls, act(ctx, ls, decision), False, t)
        if ls.slots is None or reading.changed is None:
            raise ValueError("channel churn needs local channels (flock.channels)")
        occupied = ls.slots.reshape(ctx.n_agents, -1) >= 0
        known = np.asarray(np.isfinite(ls.agents.estimator.P[:, :, :-1]).all(axis=1))
        changed = float(reading.changed[:, :-1][occupied].mean())
        blocks.setdefault(int(t // _BLOCK), []).append((changed, float(known[occupied].mean())))
    return [{"from_s": _BLOCK * b, "to_s": _BLOCK * (b + 1),
             "changed_per_tick": float(np.mean([c for c, _ in rows])),
             "predicted": float(np.mean([k for _, k in rows]))}
            for b, rows in sorted(blocks.items())]  # fmt: skip


def scene_summary(rows: list[dict[str, Any]], keys: tuple[str, ...] = _KEYS) -> dict[str, Any]:
    """Per figure of ``keys``: the mean over the seeds, its 95 % bootstrap interval and the
    worst seed."""
    rng = np.random.default_rng(20261225)  # bootstrap resampling only
    out: dict[str, Any] = {}
    for key in keys:
        vals = [(r["seed"], r[key]) for r in rows if r[key] is not None]
        if not vals:
            continue
        x = np.array([v for _, v in vals], dtype=float)
        k = int(np.argmin(x) if key in _LOW_WORSE else np.argmax(x))
        out[key] = {"mean": float(x.mean()), "ci95": list(bootstrap_ci(x, rng)),
                    "worst": float(x[k]), "worst_seed": int(vals[k][0])}  # fmt: skip
    return out


def _heights_markdown(doc: dict[str, Any]) -> str:
    keys = ("n_crashed", "n_contacts", "min_distance", "n_fragments", "largest_fragment",
            "max_radius_settled")  # fmt: skip
    lines = [
        "# What a flock of 1000 does",
        "",
        f"Command: `{doc['command']}`. Means over the seeds [95 % bootstrap interval], worst seed.",
        "",
        "| scene | seeds | " + " | ".join(keys) + " |",
        "|---|---|" + "---|" * len(keys),
    ]
    for label, scene in doc["scenes"].items():
        cells = []
        for k in keys:
            f = scene["summary"].get(k)
            cells.append(
                "-"
                if f is None
                else f"{f['mean']:.3f} [{f['ci95'][0]:.3f}, "
                f"{f['ci95'][1]:.3f}], seed {f['worst_seed']}: {f['worst']:.3f}"
            )
        seeds = [r["seed"] for r in scene["rows"]]
        lines.append(f"| {label} | {seeds[0]}-{seeds[-1]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"  # fmt: skip


_TARGET_COLUMNS: Final = ("n_crashed", "n_contacts", "min_distance", "min_altitude",
                          "fragments_settled_max", "radius_ok_fraction", "max_radius_settled",
                          "lambda2_settled_min")  # fmt: skip


def targets_table(doc: Mapping[str, Any]) -> list[str]:
    """The ``targets`` part's table (markdown lines) from its JSON document: per scene the
    seeds, the targets met and each figure's mean [95 % interval]; worst seed: value."""
    keys = _TARGET_COLUMNS
    lines = [
        "| scene | seeds | targets met | " + " | ".join(keys) + " |",
        "|---|---|---|" + "---|" * len(keys),
    ]
    for label, scene in doc["scenes"].items():
        cells = []
        for k in keys:
            f = scene["summary"].get(k)
            cells.append("-" if f is None else f"{f['mean']:.3g} [{f['ci95'][0]:.3g}, "
                         f"{f['ci95'][1]:.3g}]; {f['worst_seed']}: {f['worst']:.3g}")  # fmt: skip
        m = scene["met"]
        met = f"{m['no_crash']}/{m['no_contact']}/{m['one_fragment']}/{m['radius_ok']}/" \
              f"{m['all']} of {m['runs']}"  # fmt: skip
        seeds = [r["seed"] for r in scene["rows"]]
        lines.append(f"| {label} | {seeds[0]}-{seeds[-1]} | {met} | " + " | ".join(cells) + " |")
    return lines


def _targets_markdown(doc: dict[str, Any]) -> str:
    lines = [
        "# Large flocks against the targets (shield off)",
        "",
        f"Command: `{doc['command']}`. Means over the seeds [95 % bootstrap interval]; worst "
        "seed: value. Targets met: runs with no crash / no contact / one fragment after the "
        "settle window / radius_ok >= 0.9 / all four.",
        "",
        *targets_table(doc),
    ]
    return "\n".join(lines) + "\n"


def _target_cases(plan: PartPlan, duration: float) -> list[Case]:
    cases = []
    for scenario, own_seeds, height in TARGETS:
        seeds = plan.seeds or (own_seeds[:1] if plan.quick else own_seeds)
        for form in ("toml", "literal"):
            for noise in _NOISES:
                label = f"{scenario} {form} {noise}"
                params = {"kind": "target", "scene": label, "scenario": scenario,
                          "form": form, "noise": noise, "duration": duration,
                          "literal_height": height}  # fmt: skip
                cases += [Case(f"{label}/seed{s}", params, (s,)) for s in seeds]
    return cases


def _target_files(plan: PartPlan, cases: list[Case],
                  results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:  # fmt: skip
    scenes: dict[str, Any] = {}
    for c in cases:
        scene = scenes.setdefault(str(c.params["scene"]), {
            k: c.params[k] for k in ("scenario", "form", "noise", "duration")} | {"rows": []})
        scene["rows"].append(results[c.label])
    for scene in scenes.values():
        scene["summary"] = scene_summary(scene["rows"], TARGET_KEYS)
        scene["met"] = targets_met(scene["rows"])
    doc = {"command": plan.command, "scenes": scenes}
    return {"large_flock_targets.json": json_text(doc),
            "large_flock_targets.md": _targets_markdown(doc)}  # fmt: skip


class LargeFlock(PartStudy):
    """The large flock (module docstring); ``STUDY`` is its instance."""

    name = "large-flock"
    help = "a flock of 1000: crashes, contacts, fragments per target height; channel churn"
    parts: Mapping[str, str] = {
        "heights": "the flock of 1000 at 3 m and 20 m",
        "churn": "channels changing neighbour, channels predicted",
        "targets": "200 and 1000 drones against the targets, as flown and seed-literal",
    }

    def part_cases(self, plan: PartPlan) -> list[Case]:
        if plan.part == "targets":
            return _target_cases(plan, plan.duration or (5.0 if plan.quick else 90.0))
        duration = plan.duration or (5.0 if plan.quick else 60.0)
        if plan.part == "churn":
            seeds = plan.seeds or (1,)
            return [
                Case(
                    f"large-1000/seed{s}",
                    {"kind": "churn", "scenario": "large-1000", "duration": duration},
                    (s,),
                )
                for s in seeds
            ]
        cases = []
        for label, scenario, height, scene_seeds in SCENES:
            seeds = plan.seeds or (scene_seeds[:1] if plan.quick else scene_seeds)
            cases += [
                Case(
                    f"{label}/seed{s}",
                    {
                        "kind": "height",
                        "scene": label,
                        "scenario": scenario,
                        "height": height,
                        "duration": duration,
                    },
                    (s,),
                )
                for s in seeds
            ]
        return cases  # fmt: skip

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        p = case.params
        if p["kind"] == "target":
            cfg = target_config(p["scenario"], p["form"], p["noise"], float(p["duration"]),
                                p["literal_height"])  # fmt: skip
            return target_row(cfg, case.seeds[0])
        if p["kind"] == "churn":
            cfg = apply_overrides(load_scenario(p["scenario"]), {"timing.duration": p["duration"]})
            return {"blocks": channel_churn(cfg, case.seeds[0])}
        cfg = height_config(p["scenario"], float(p["height"]), float(p["duration"]))
        return height_row(cfg, case.seeds[0])

    def outputs(self, plan: PartPlan) -> list[str]:
        stem = {"churn": "large_flock_churn", "targets": "large_flock_targets"}.get(
            plan.part, "large_flock_heights")
        return [f"{stem}.json", f"{stem}.md"]

    def files(self, plan: PartPlan, results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
        cases = [c for c in self.cases(plan, {}) if c.label in results]
        if plan.part == "targets":
            return _target_files(plan, cases, results)
        if plan.part == "churn":
            runs = {c.label: results[c.label]["blocks"] for c in cases}
            lines = [
                "# Channels of the flock of 1000 changing neighbour",
                "",
                f"Command: `{plan.command}`.",
                "",
                "| run | block [s] | changed per tick | predicted |",
                "|---|---|---|---|",
            ]
            lines += [f"| {label} | {b['from_s']:g}-{b['to_s']:g} | "
                      f"{100 * b['changed_per_tick']:.2f} % | {100 * b['predicted']:.1f} % |"
                      for label, blocks in runs.items() for b in blocks]  # fmt: skip
            doc = {"command": plan.command, "runs": runs}
            return {"large_flock_churn.json": json_text(doc),
                    "large_flock_churn.md": "\n".join(lines) + "\n"}  # fmt: skip
        scenes: dict[str, Any] = {}
        for c in cases:
            scene = scenes.setdefault(str(c.params["scene"]), {
                "scenario": c.params["scenario"], "height": c.params["height"],
                "duration": c.params["duration"], "rows": []})  # fmt: skip
            scene["rows"].append(results[c.label])
        for scene in scenes.values():
            scene["summary"] = scene_summary(scene["rows"])
        doc = {"command": plan.command, "scenes": scenes}
        return {"large_flock_heights.json": json_text(doc),
                "large_flock_heights.md": _heights_markdown(doc)}  # fmt: skip


STUDY: Final = LargeFlock()
