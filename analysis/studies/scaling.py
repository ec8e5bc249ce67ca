"""Cost of the closed loop against the flock size, stage by stage (``python -m analysis scaling``).

For each flock size N the closed loop runs one flock with local neighbourhoods (topological,
k = 10, each drone hearing its 10 nearest within 10 m: the ``large-1000`` recipe) and, up to
``dense_up_to`` drones, the same flock with a channel for every other drone (the seed's
layout, ``flock.channels`` unset). Each run is timed as process CPU time per simulated second,
the median of ``repeats`` runs; one further run times every stage of the tick (sense, odometry,
decide, act, physics, log) and the log's end (the per-sample metrics), which names the stage
that dominates at that N. Writes ``scaling.json`` and ``scaling.png``.

A study of the common shape (:data:`STUDY`, :mod:`analysis.studies.study`): one uncached case
per size and layout (timings are never cached), the rows and the figure once every case is
done; ``--replot`` plans no case and redraws the figure from the folder's ``scaling.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from analysis.engine.config import NO_SHIELD, SimConfig, apply_overrides, load_scenario
from analysis.engine.io import OutputDir, atomic_write_text, dumps_json
from analysis.engine.logger import FlockLogger
from analysis.engine.loop import initial_state, loop_context, simulate
from analysis.engine.results import FlockRun, log_samples, provenance
from analysis.engine.stages import (
    act,
    decide,
    hover_command,
    odometry,
    physics,
    sense,
    switch_on,
)
from analysis.engine.world import target_at
from analysis.studies import study

__all__ = [
    "PLANNED",
    "STUDY",
    "ScalingPlan",
    "ScalingStudy",
    "flock_config",
    "replot_scaling",
    "run_scaling",
    "stage_times",
]

PLANNED = ("scaling.json", "scaling.png")
STAGES = ("sense", "odometry", "decide", "act", "physics", "log", "finish")


def flock_config(n: int, *, local: bool, duration: float) -> SimConfig:
    """The flock of ``n`` drones timed at that size (``local``: the ``large-1000`` recipe),
    without the shield (``NO_SHIELD``)."""
    base = load_scenario("large-1000") if local else load_scenario("aerial-a")
    over: dict[str, Any] = {**NO_SHIELD, "flock.n_drones": n, "timing.duration": duration,
                            "timing.hover_time": 1.0}  # fmt: skip
    if local:
        over["flock.channels"] = min(10, n - 1)
    return apply_overrides(base, over)


def stage_times(cfg: SimConfig, seed: int = 1) -> tuple[dict[str, float], FlockRun]:
    """Process CPU time (s) of each stage over one run of ``cfg``, and the run: the loop of
    :func:`analysis.engine.loop.simulate`, with a clock around every stage (the same flight)."""
    ctx = loop_context(cfg, [seed])
    n_hover = round(cfg.timing.hover_time / ctx.dt_tick)
    n_ticks = round(cfg.timing.duration / ctx.dt_tick)
    every = cfg.timing.log_every
    times = ((np.arange(log_samples(cfg)) * every - n_hover) * ctx.dt_tick).astype(np.float64)
    ls = initial_state(ctx)
    hover_pos = ls.quad.pos.copy()
    log = FlockLogger(times, 1, ctx.n_drones)
    log.record(0, ls.quad, target_at(cfg, float(times[0])), None)
    spent = dict.fromkeys(STAGES, 0.0)
    clock = time.process_time
    for i in range(1, n_hover + n_ticks + 1):
        t = (i - 1 - n_hover) * ctx.dt_tick
        hovering = i - 1 < n_hover
        if hovering:
            command = hover_command(ctx, hover_pos)
        else:
            if i - 1 == n_hover:
                ls = switch_on(ctx, ls)
            c0 = clock()
            reading, ls = sense(ctx, ls, t)
            c1 = clock()
            du, ls = odometry(ctx, ls)
            c2 = clock()
            decision, ls = decide(ctx, ls, reading, du)
            c3 = clock()
            command = act(ctx, ls, decision)
            c4 = clock()
            for name, dt in zip(STAGES[:4], (c1 - c0, c2 - c1, c3 - c2, c4 - c3), strict=True):
                spent[name] += dt
        c0 = clock()
        ls = physics(ctx, ls, command, hovering, t)
        c1 = clock()
        log.accumulate(command)
        if i % every == 0:
            log.record(i // every, ls.quad, target_at(cfg, float(times[i // every])), command)
        c2 = clock()
        spent["physics"] += c1 - c0
        spent["log"] += c2 - c1
    c0 = clock()
    run = log.finish(cfg, [seed])
    spent["finish"] = clock() - c0
    return spent, run


def _cpu_per_second(cfg: SimConfig, repeats: int) -> list[float]:
    sim_s = cfg.timing.duration + cfg.timing.hover_time
    out = []
    for _ in range(repeats):
        c0 = time.process_time()
        simulate(cfg, seeds=[1])
        out.append((time.process_time() - c0) / sim_s)
    return out


def _measure(n: int, local: bool, duration: float, repeats: int) -> dict[str, Any]:
    cfg = flock_config(n, local=local, duration=duration)
    simulate(apply_overrides(cfg, {"timing.duration": 0.5, "timing.hover_time": 0.2}), seeds=[1])
    costs = _cpu_per_second(cfg, repeats)
    stages, _ = stage_times(cfg)
    sim_s = cfg.timing.duration + cfg.timing.hover_time
    per_s = {k: v / sim_s for k, v in stages.items()}
    dominant = max(per_s, key=lambda k: per_s[k])
    return {
        "n_drones": n,
        "layout": "local" if local else "dense",
        "cpu_per_sim_second": statistics.median(costs),
        "cpu_per_sim_second_all": costs,
        "rtf_cpu": 1.0 / statistics.median(costs),
        "stage_cpu_per_sim_second": per_s,
        "dominant_stage": dominant,
        "dominant_share": per_s[dominant] / sum(per_s.values()),
    }


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    """Left: CPU time per simulated second of both layouts, the dominant stage at each point.
    Right: each stage's share of the local layout."""
    from analysis.report.style import colour, new_figure, save_figure, series_colour

    fig, (ax, ax_st) = new_figure("wide", 1, 2)
    for i, layout in enumerate(("local", "dense")):
        sel = [r for r in rows if r["layout"] == layout]
        if not sel:
            continue
        label = ("10 channels within 10 m" if layout == "local"
                 else "a channel per drone (seed)")  # fmt: skip
        ax.plot([r["n_drones"] for r in sel], [r["cpu_per_sim_second"] for r in sel],
                marker="o", color=series_colour(i), label=label)  # fmt: skip
        for r in sel:
            ax.annotate(f"{r['dominant_stage']} {100 * r['dominant_share']:.0f}%",
                        (r["n_drones"], r["cpu_per_sim_second"]), textcoords="offset points",
                        xytext=(4, 6 if layout == "local" else -11), fontsize=7)  # fmt: skip
    ax.axhline(1.0, color=colour("threshold"), ls="--", label="real time (rtf 1)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("drones N [-]")
    ax.set_ylabel("CPU time per simulated second [s/s]")
    ax.legend()
    local = [r for r in rows if r["layout"] == "local"]
    ns = [r["n_drones"] for r in local]
    bottom = np.zeros(len(local))
    for j, stage in enumerate(STAGES):
        per = [r["stage_cpu_per_sim_second"] for r in local]
        share = np.array([100 * p[stage] / sum(p.values()) for p in per])
        ax_st.bar([str(n) for n in ns], share, bottom=bottom, color=series_colour(j),
                  label=stage)  # fmt: skip
        bottom += share
    ax_st.set_xlabel("drones N, 10 channels within 10 m [-]")
    ax_st.set_ylabel("share of the CPU time [%]")
    ax_st.set_ylim(0, 100)
    ax_st.legend()
    save_figure(fig, path)


@dataclass(frozen=True)
class ScalingPlan:
    """What ``scaling`` times.

    Attributes
    ----------
    sizes : tuple of int
        Flock sizes (>= 2 each).
    dense_up_to : int
        Largest N also timed with a channel per drone.
    duration : float
        Simulated seconds after the switch per run (plus 1 s hover), s, > 0.
    repeats : int
        Timed runs per point (>= 1); the median counts.
    source : str or None
        Redraw ``scaling.png`` from this ``scaling.json`` instead (no simulation).

    Raises
    ------
    ValueError
        A size below 2, ``repeats`` below 1 or a non-positive duration.
    """

    sizes: tuple[int, ...] = (15, 50, 200, 500, 1000)
    dense_up_to: int = 1000
    duration: float = 10.0
    repeats: int = 3
    source: str | None = None

    def __post_init__(self) -> None:
        if any(n < 2 for n in self.sizes) or self.repeats < 1 or not self.duration > 0:
            raise ValueError(
                f"need sizes >= 2, repeats >= 1 and duration > 0, got {list(self.sizes)}, "
                f"{self.repeats}, {self.duration}"
            )


class ScalingStudy:
    """The scaling measurement on the study protocol (:mod:`analysis.studies.study`)."""

    name = "scaling"
    help = "cost per simulated second against flock size, by stage (JSON + PNG)"
    quick_help = "sizes 15 and 50, one timed run per point (unless --sizes / --repeats say)"
    workers: int | None = None

    def configure(self, parser: argparse.ArgumentParser) -> None:
        """``--sizes``, ``--dense-up-to``, ``--duration``, ``--repeats``, ``--replot``."""
        parser.add_argument("--sizes", default=None,
                            help="flock sizes, comma-separated (default 15,50,200,500,1000; "
                            "--quick: 15,50)")  # fmt: skip
        parser.add_argument("--dense-up-to", type=int, default=1000,
                            help="largest size also timed with a channel per drone "
                            "(default 1000)")  # fmt: skip
        parser.add_argument("--duration", type=float, default=10.0,
                            help="seconds per run (default 10)")  # fmt: skip
        parser.add_argument("--repeats", type=int, default=None,
                            help="timed runs per point; median counts (default 3; --quick: 1)")
        parser.add_argument("--replot", action="store_true",
                            help="only redraw scaling.png from the scaling.json in --out")

    def plan(self, args: argparse.Namespace) -> ScalingPlan:
        """The plan of the options; :class:`ValueError` for bad sizes, repeats or duration."""
        if args.replot:
            return ScalingPlan(source=str(Path(args.out) / "scaling.json"))
        text = args.sizes or ("15,50" if args.quick else "15,50,200,500,1000")
        try:
            sizes = tuple(int(x) for x in text.split(","))
        except ValueError as exc:
            raise ValueError(f"--sizes must be comma-separated integers, got {text!r}") from exc
        repeats = args.repeats if args.repeats is not None else (1 if args.quick else 3)
        return ScalingPlan(sizes, args.dense_up_to, args.duration, repeats)

    def outputs(self, plan: ScalingPlan) -> list[str]:
        """``scaling.json`` and ``scaling.png``; only the figure when redrawing."""
        return ["scaling.png"] if plan.source else list(PLANNED)

    def cases(self, plan: ScalingPlan, done: Mapping[str, study.CaseResult]) -> list[study.Case]:
        """One uncached case per size and layout (local, then dense up to ``dense_up_to``)."""
        del done
        if plan.source:
            return []
        return [study.Case(f"{n} drones, {'local' if local else 'dense'}",
                           {"n": n, "local": local, "duration": plan.duration,
                            "repeats": plan.repeats}, cached=False)
                for n in plan.sizes for local in (True, False)
                if local or n <= plan.dense_up_to]  # fmt: skip

    def run_case(self, case: study.Case, ctx: study.CaseContext) -> dict[str, Any]:
        """The timings of one size and layout (a row of ``scaling.json``)."""
        del ctx
        p = case.params
        return _measure(int(p["n"]), bool(p["local"]), float(p["duration"]), int(p["repeats"]))

    def aggregate(self, plan: ScalingPlan, results: Sequence[study.CaseResult]) -> dict[str, Any]:
        """``scaling.json``'s content (read back from ``plan.source`` when redrawing)."""
        if plan.source:
            rows = json.loads(Path(plan.source).read_text())["rows"]
            return {"rows": rows}
        study.require_ok(results)
        return {"rows": [r.result for r in results], "duration": plan.duration,
                "repeats": plan.repeats, "provenance": provenance()}  # fmt: skip

    def render(self, plan: ScalingPlan, summary: dict[str, Any], stage: Path) -> None:
        """``scaling.json`` (unless redrawing) and ``scaling.png``."""
        if not plan.source:
            atomic_write_text(stage / "scaling.json", dumps_json(summary))
        _plot(summary["rows"], stage / "scaling.png")

    def describe(self, plan: ScalingPlan, summary: dict[str, Any], out: Path) -> list[str]:
        """One line per row and where the files are."""
        if plan.source:
            return [f"wrote {out / 'scaling.png'}"]
        lines = [f"{row['n_drones']:5d} {row['layout']:5s} {row['cpu_per_sim_second']:.4f} s/s "
                 f"(rtf {row['rtf_cpu']:.2f}), dominant: {row['dominant_stage']} "
                 f"{100 * row['dominant_share']:.0f}%" for row in summary["rows"]]  # fmt: skip
        return [*lines, f"wrote {out / 'scaling.json'} and {out / 'scaling.png'}"]


#: The scaling measurement as a registered study (``python -m analysis scaling``).
STUDY = ScalingStudy()


def replot_scaling(out_dir: Path | OutputDir, *, force: bool = False) -> Path:
    """Redraw ``scaling.png`` from the ``scaling.json`` in ``out_dir`` (no simulation)."""
    if isinstance(out_dir, OutputDir):
        src = out_dir.root / out_dir.prefix / "scaling.json"
    else:
        src = Path(out_dir) / "scaling.json"
    study.run_study(STUDY, out_dir, ScalingPlan(source=str(src)), progress=False, force=force)
    return src.with_name("scaling.png")


def run_scaling(
    out_dir: Path | OutputDir,
    *,
    sizes: Sequence[int] = (15, 50, 200, 500, 1000),
    dense_up_to: int = 1000,
    duration: float = 10.0,
    repeats: int = 3,
    force: bool = False,
) -> dict[str, Any]:
    """Time every size (both layouts up to ``dense_up_to``), write the JSON and the figure.

    :func:`analysis.studies.study.run_study` of :data:`STUDY` with a :class:`ScalingPlan`.

    Parameters
    ----------
    out_dir : Path or OutputDir
        Where ``scaling.json`` and ``scaling.png`` go (nothing else is written).
    sizes, dense_up_to, duration, repeats
        The plan (:class:`ScalingPlan`).
    force : bool
        Overwrite files at those paths that the toolkit did not write.

    Progress lines (``scaling: <case>``) go to stderr.

    Raises
    ------
    ValueError
        A size below 2, ``repeats`` below 1 or a non-positive duration (before any file).
    """
    plan = ScalingPlan(tuple(sizes), dense_up_to, duration, repeats)
    return study.run_study(STUDY, out_dir, plan, force=force)
