"""Cost of the closed loop against the flock size, stage by stage (``python -m analysis scaling``).

For each flock size N the closed loop runs one flock with local neighbourhoods (topological,
k = 10, each drone hearing its 10 nearest within 10 m: the ``large-1000`` recipe) and, up to
``dense_up_to`` drones, the same flock with a channel for every other drone (the seed's
layout, ``flock.channels`` unset). Each run is timed as process CPU time per simulated second,
the median of ``repeats`` runs; one further run times every stage of the tick (sense, odometry,
decide, act, physics, log) and the log's end (the per-sample metrics), which names the stage
that dominates at that N. Writes ``scaling.json`` and ``scaling.png``.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from analysis.engine.config import NO_SHIELD, SimConfig, apply_overrides, load_scenario
from analysis.engine.io import OutputDir, atomic_write_text, dumps_json, output_dir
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

__all__ = ["PLANNED", "flock_config", "replot_scaling", "run_scaling", "stage_times"]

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


def replot_scaling(out_dir: Path | OutputDir, *, force: bool = False) -> Path:
    """Redraw ``scaling.png`` from the ``scaling.json`` in ``out_dir`` (no simulation)."""
    if isinstance(out_dir, OutputDir):
        src = out_dir.root / out_dir.prefix / "scaling.json"
    else:
        src = Path(out_dir) / "scaling.json"
    rows = json.loads(src.read_text())["rows"]
    out = output_dir(out_dir, command="scaling", force=force, planned=["scaling.png"])
    with out.staging() as stage:
        _plot(rows, stage / "scaling.png")
    return src.with_name("scaling.png")


def run_scaling(
    out_dir: Path | OutputDir,
    *,
    sizes: Sequence[int] = (15, 50, 200, 500, 1000),
    dense_up_to: int = 1000,
    duration: float = 10.0,
    repeats: int = 3,
    force: bool = False,
    stream: IO[str] | None = None,
) -> dict[str, Any]:
    """Time every size (both layouts up to ``dense_up_to``), write the JSON and the figure.

    Parameters
    ----------
    out_dir : Path or OutputDir
        Where ``scaling.json`` and ``scaling.png`` go (nothing else is written).
    sizes : sequence of int
        Flock sizes (>= 2 each).
    dense_up_to : int
        Largest N also timed with a channel per drone.
    duration : float
        Simulated seconds after the switch per run (plus 1 s hover), s.
    repeats : int
        Timed runs per point (>= 1); the median counts.
    force : bool
        Overwrite files at those paths that the toolkit did not write.
    stream : file, optional
        Progress lines (default stderr).

    Raises
    ------
    ValueError
        A size below 2, ``repeats`` below 1 or a non-positive duration.
    """
    if any(n < 2 for n in sizes) or repeats < 1 or not duration > 0:
        raise ValueError(
            f"need sizes >= 2, repeats >= 1 and duration > 0, got {list(sizes)}, {repeats}, "
            f"{duration}"
        )
    out = output_dir(out_dir, command="scaling", force=force, planned=list(PLANNED))
    rows = []
    for n in sizes:
        for local in (True, False):
            if not local and n > dense_up_to:
                continue
            print(f"scaling: {n} drones, {'local' if local else 'dense'}",
                  file=stream if stream is not None else sys.stderr, flush=True)  # fmt: skip
            rows.append(_measure(n, local, duration, repeats))
    result = {"rows": rows, "duration": duration, "repeats": repeats,
              "provenance": provenance()}  # fmt: skip
    with out.staging() as stage:
        atomic_write_text(stage / "scaling.json", dumps_json(result))
        _plot(rows, stage / "scaling.png")
    return result
