"""Where the closed loop's time goes, measured in one process
(``python -m analysis speed-diagnostics --part PART``).

Parts (process CPU time throughout, ``NUMBA_NUM_THREADS=1`` recommended; every timing is a
median over alternating rounds after a warm-up, so that load changes hit every form alike):

``shield``      the default's shield against none: the bench cases 15 x 64 (20 s) and
                200 x 1 (10 s, topological k = 10) with and without it (``--rounds`` rounds,
                default 3); a 30 s flight of 15 drones with the variants ``off``,
                ``graded12`` and ``inferred42`` (noiseless); and ``agent_step`` replayed on
                the recorded ticks of that flight with ``inferred42`` and with the same
                policy without its shield: ``speed_shield.json``, ``.md``;
``ticks``       one tick of 15 drones x 1 run (no shield) stage by stage
                (:func:`analysis.studies.scaling.stage_times`), with the agent step, the
                rollout and the sensor and world functions wrapped in clocks, us per tick,
                medians of 5 runs of 20 s: ``speed_ticks.json``, ``.md``;
``neighbours``  the k nearest within a range for a layer of drones (1.5 m mean spacing, 1 m
                thick, as ``large-1000``'s spawn) by scipy's k-d tree and by a uniform grid in
                numba (:func:`grid_neighbours`), whether both give the same neighbour sets and
                the CPU ms per call: ``speed_neighbours.json``, ``.md``;
``explore``     the share of agent-ticks spent exploring after the switch (AERIAL-A, 15
                drones, 20 s, the bench's 15 x 1 case), seeds 1-10 each flown alone; not a
                timing: an exploring tick costs more, so a seed's time depends on it:
                ``speed_explore.json``, ``.md``;
``large-run``   one 120 s run of ``large-1000`` and of ``large-1000-metric`` (seed 1) with the
                default logging: CPU and wall time, real-time factors, the process's peak
                resident memory and the run's summary: ``speed_large_run.json``, ``.md``.

Timings are not cached (a timing belongs to the machine and its load, not to the code alone):
those cases run in this process every time; ``explore`` is cached.
"""

from __future__ import annotations

import dataclasses
import resource
import statistics
import time
from collections.abc import Callable, Mapping
from typing import Any, Final

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

import analysis.engine.stages as stages
from analysis.engine.config import NO_SHIELD, SimConfig, apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import run_summary
from analysis.studies.parts import PartPlan, PartStudy, json_text
from analysis.studies.scaling import flock_config, stage_times
from analysis.studies.shield_cost import VARIANTS
from analysis.studies.study import Case, CaseContext
from ephemeral.agent import agent_step

__all__ = [
    "STUDY",
    "SpeedDiagnostics",
    "explore_share",
    "grid_neighbours",
    "kdtree_neighbours",
    "large_run",
    "neighbour_search",
    "shield_bench",
    "shield_speed",
    "shield_step",
    "tick_breakdown",
]

IntArray = NDArray[np.int64]
_FILES: Final = {"shield": "speed_shield", "ticks": "speed_ticks",
                 "neighbours": "speed_neighbours", "explore": "speed_explore",
                 "large-run": "speed_large_run"}  # fmt: skip
_WRAPPED: Final = ("agent_step", "rollout", "range_measure", "range_advance", "true_ranges",
                   "apply_ground")  # fmt: skip
_LARGE_KEYS: Final = ("min_distance", "n_contacts", "n_crashed", "n_fragments",
                      "max_fragments", "largest_fragment", "max_radius_settled", "radius_thr",
                      "centroid_target_error", "explore_fraction", "dist_ok_fraction")  # fmt: skip


def _median_alternating(forms: Mapping[str, Callable[[], object]], rounds: int,
                        ) -> dict[str, float]:  # fmt: skip
    """Median process CPU time (s) of each form over ``rounds`` rounds after one warm-up
    call each; odd rounds run the forms in reverse order."""
    for fn in forms.values():
        fn()
    cpu: dict[str, list[float]] = {name: [] for name in forms}
    for r in range(rounds):
        names = list(forms) if r % 2 == 0 else list(reversed(list(forms)))
        for name in names:
            t0 = time.process_time()
            forms[name]()
            cpu[name].append(time.process_time() - t0)
    return {name: statistics.median(v) for name, v in cpu.items()}


def _bench_config(n: int, duration: float) -> SimConfig:
    over: dict[str, object] = {"timing.duration": duration, "timing.hover_time": 1.0,
                               "flock.n_drones": n}  # fmt: skip
    if n >= 200:
        over.update({"flock.neighbourhood": "topological", "flock.k": 10})
    return apply_overrides(load_scenario("aerial-a"), over)


def shield_bench(n: int, runs: int, duration: float, rounds: int) -> dict[str, Any]:
    """A bench case with the default's shield and without it: median CPU s and the ratio."""
    cfg = _bench_config(n, duration)
    seeds = list(range(1, runs + 1))
    cfgs = {"shield": cfg, "no shield": apply_overrides(cfg, NO_SHIELD)}
    med = _median_alternating({k: (lambda c=c: simulate(c, seeds=seeds)) for k, c in cfgs.items()},
                              rounds)  # fmt: skip
    return {"n_drones": n, "runs": runs, "duration": duration, "rounds": rounds,
            "cpu_s": med, "ratio": med["shield"] / med["no shield"]}  # fmt: skip


def _flight(duration: float, variant: str) -> SimConfig:
    base = apply_overrides(
        load_scenario("aerial-a"),
        {"flock.n_drones": 15, "timing.duration": duration, "shield.range_error": 0.0},
    )
    return apply_overrides(base, dict(VARIANTS[variant]))  # fmt: skip


def shield_speed(duration: float, rounds: int) -> dict[str, Any]:
    """A flight of 15 drones with ``off``, ``graded12`` and ``inferred42``: median CPU s and
    the ratio of each to ``off``."""
    cfgs = {name: _flight(duration, name) for name in ("off", "graded12", "inferred42")}
    med = _median_alternating({k: (lambda c=c: simulate(c, seeds=[1])) for k, c in cfgs.items()},
                              rounds)  # fmt: skip
    return {"duration": duration, "rounds": rounds, "cpu_s": med,
            "ratio_to_off": {k: v / med["off"] for k, v in med.items()}}  # fmt: skip


def shield_step(duration: float, rounds: int) -> dict[str, Any]:
    """``agent_step`` replayed on the recorded ticks of the ``inferred42`` flight, with the
    policy and with the same policy without its shield: median CPU us per tick, the ratio."""
    calls: list[tuple[Any, ...]] = []
    real = agent_step

    def spy(state: Any, obs: Any, policy: Any, rng: Any, prediction: Any = None) -> Any:
        calls.append((state, obs, policy, rng.bit_generator.state, prediction))
        return real(state, obs, policy, rng, prediction)

    stages.agent_step = spy  # type: ignore[attr-defined]  # the loop's own name for the step
    try:
        simulate(_flight(duration, "inferred42"), seeds=[1])
    finally:
        stages.agent_step = real  # type: ignore[attr-defined]
    policy = calls[0][2]
    off = dataclasses.replace(policy, shield=None)
    rngs = [np.random.default_rng() for _ in calls]

    def replay(pol: Any) -> None:
        for (state, obs, _, st, pred), rng in zip(calls, rngs, strict=True):
            rng.bit_generator.state = st
            real(state, obs, pol, rng, pred)

    med = _median_alternating({"step": lambda: replay(policy), "step_off": lambda: replay(off)},
                              rounds)  # fmt: skip
    per_tick = {k: v / len(calls) * 1e6 for k, v in med.items()}
    return {"ticks": len(calls), "rounds": rounds, "us_per_tick": per_tick,
            "ratio": per_tick["step"] / per_tick["step_off"]}  # fmt: skip


def tick_breakdown(duration: float, repeats: int) -> dict[str, float]:
    """us of process CPU per tick of each stage and wrapped function (15 x 1, no shield),
    medians of ``repeats`` runs after a warm-up."""
    cfg = flock_config(15, local=False, duration=duration)
    ticks = round((cfg.timing.duration + cfg.timing.hover_time)
                  / (cfg.timing.substeps / cfg.timing.physics_hz))  # fmt: skip
    stage_times(cfg)  # compile and warm up
    acc = dict.fromkeys(_WRAPPED, 0.0)
    saved = {name: getattr(stages, name) for name in _WRAPPED}

    def clocked(fn: Callable[..., Any], name: str) -> Callable[..., Any]:
        def run(*args: Any, **kwargs: Any) -> Any:
            t0 = time.process_time()
            out = fn(*args, **kwargs)
            acc[name] += time.process_time() - t0
            return out

        return run

    rows = []
    try:
        for name, fn in saved.items():
            setattr(stages, name, clocked(fn, name))
        for _ in range(repeats):
            for name in acc:
                acc[name] = 0.0
            spent, _ = stage_times(cfg)
            rows.append({**spent, **acc})
    finally:
        for name, fn in saved.items():
            setattr(stages, name, fn)
    return {k: statistics.median(r[k] for r in rows) * 1e6 / ticks for k in rows[0]}


def kdtree_neighbours(pos: NDArray[np.float64], k: int, rmax: float) -> IntArray:
    """(N, k) the k nearest other drones within ``rmax`` m by a k-d tree, -1 padded."""
    _, idx = cKDTree(pos).query(pos, k=k + 1, distance_upper_bound=rmax)
    idx = idx[:, 1:]
    return np.where(idx < pos.shape[0], idx, -1).astype(np.int64)


@numba.njit(cache=True)
def _grid(pos, k, rmax, cx, dims):  # type: ignore[no-untyped-def]  # pragma: no cover
    n = pos.shape[0]
    key = (cx[:, 0] * dims[1] + cx[:, 1]) * dims[2] + cx[:, 2]
    order = np.argsort(key)
    start = np.zeros(dims[0] * dims[1] * dims[2] + 1, np.int64)
    for i in range(n):
        start[key[i] + 1] += 1
    for c in range(start.size - 1):
        start[c + 1] += start[c]
    out = np.full((n, k), -1, np.int64)
    best = np.full(k, np.inf)
    r2 = rmax * rmax
    for i in range(n):  # compiled: one drone's 27 cells at a time
        best[:] = np.inf
        for dx in range(-1, 2):
            x = cx[i, 0] + dx
            if x < 0 or x >= dims[0]:
                continue
            for dy in range(-1, 2):
                y = cx[i, 1] + dy
                if y < 0 or y >= dims[1]:
                    continue
                for dz in range(-1, 2):
                    z = cx[i, 2] + dz
                    if z < 0 or z >= dims[2]:
                        continue
                    c = (x * dims[1] + y) * dims[2] + z
                    for t in range(start[c], start[c + 1]):
                        j = order[t]
                        if j == i:
                            continue
                        d = 0.0
                        for a in range(3):
                            e = pos[j, a] - pos[i, a]
                            d += e * e
                        if d > r2 or d >= best[k - 1]:
                            continue
                        p = k - 1
                        while p > 0 and best[p - 1] > d:
                            best[p] = best[p - 1]
                            out[i, p] = out[i, p - 1]
                            p -= 1
                        best[p] = d
                        out[i, p] = j
    return out


def grid_neighbours(pos: NDArray[np.float64], k: int, rmax: float) -> IntArray:
    """(N, k) the k nearest other drones within ``rmax`` m, nearest first, -1 padded, from
    cells of side ``rmax`` (the 27 cells around a drone's own are searched)."""
    cx = ((pos - pos.min(axis=0)) / rmax).astype(np.int64)
    out: IntArray = _grid(pos, k, rmax, cx, cx.max(axis=0) + 1)
    return out


def neighbour_search(n: int, blocks: int, calls: int, seed: int = 0) -> dict[str, Any]:
    """The two searches on one random layer of ``n`` drones (k = 10 within 4 m)."""
    rng = np.random.default_rng(seed)
    side = 1.5 * np.sqrt(n)
    pos = np.column_stack([rng.uniform(0, side, (n, 2)), rng.uniform(2.5, 3.5, n)])
    a, b = kdtree_neighbours(pos, 10, 4.0), grid_neighbours(pos, 10, 4.0)
    same = float(np.mean([set(x) == set(y) for x, y in zip(a, b, strict=True)]))
    forms = {"kdtree": kdtree_neighbours, "grid": grid_neighbours}

    def block(fn: Callable[..., Any]) -> Callable[[], None]:
        def run() -> None:
            for _ in range(calls):
                fn(pos, 10, 4.0)

        return run

    med = _median_alternating({k: block(fn) for k, fn in forms.items()}, blocks)
    return {"n": n, "same_neighbour_sets": same,
            "ms_per_call": {k: v / calls * 1e3 for k, v in med.items()}}  # fmt: skip


def explore_share(seed: int, duration: float) -> float:
    """Share of agent-ticks after the switch spent exploring: AERIAL-A, 15 drones."""
    over = {"timing.duration": duration, "timing.hover_time": 1.0, "flock.n_drones": 15}
    run = simulate(apply_overrides(load_scenario("aerial-a"), over), seeds=[seed])
    return float(run.explored[0][run.times >= 0.0].mean())


def large_run(scenario: str, duration: float, seed: int) -> dict[str, Any]:
    """One run with the default logging: CPU and wall s, real-time factors, peak resident
    memory of the process (MiB) and the run's summary; a short run first compiles."""
    cfg = apply_overrides(load_scenario(scenario), {"timing.duration": duration})
    simulate(apply_overrides(cfg, {"timing.duration": 0.5, "timing.hover_time": 0.2}),
             seeds=[seed])  # fmt: skip
    c0, w0 = time.process_time(), time.perf_counter()
    run = simulate(cfg, seeds=[seed])
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    s = run_summary(run, 0, settle_window=cfg.metrics.settle_window)
    sim = cfg.timing.duration + cfg.timing.hover_time
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    return {"scenario": scenario, "seed": seed, "sim_s": sim, "cpu_s": cpu, "wall_s": wall,
            "rtf_cpu": sim / cpu, "rtf_wall": sim / wall, "peak_rss_mib": peak,
            **{k: s[k] for k in _LARGE_KEYS},
            "fragment_radii": s["fragment_radii"][:8]}  # fmt: skip


def _line(label: str, r: Mapping[str, Any]) -> str:
    """One result in words (markdown list item)."""
    if "ratio" in r and "cpu_s" in r:  # a bench case with and without the shield
        return (
            f"- {label}: {r['cpu_s']['shield']:.3f} s with the shield, "
            f"{r['cpu_s']['no shield']:.3f} s without, ratio {r['ratio']:.3f}"
        )
    if "ratio_to_off" in r:
        return f"- {label}: " + ", ".join(
            f"{k} {r['cpu_s'][k]:.3f} s (x{v:.2f} off)" for k, v in r["ratio_to_off"].items()
        )
    if "us_per_tick" in r and "ratio" in r:
        t = r["us_per_tick"]
        return (
            f"- {label}: agent_step {t['step']:.1f} us per tick with the shield, "
            f"{t['step_off']:.1f} us without, ratio {r['ratio']:.3f} ({r['ticks']} ticks)"
        )
    if "us_per_tick" in r:
        return f"- {label}: " + ", ".join(f"{k} {v:.1f} us" for k, v in r["us_per_tick"].items())
    if "ms_per_call" in r:
        ms = r["ms_per_call"]
        return (
            f"- {label}: same neighbour sets {r['same_neighbour_sets']:.3f}; k-d tree "
            f"{ms['kdtree']:.3f} ms, grid {ms['grid']:.3f} ms per call"
        )
    if "share" in r:
        return f"- {label}: exploring {r['share']:.3f} of the agent-ticks"
    return (f"- {label}: {r['cpu_s']:.1f} s CPU (rtf {r['rtf_cpu']:.2f}), {r['wall_s']:.1f} s "
            f"wall (rtf {r['rtf_wall']:.2f}), peak {r['peak_rss_mib']:.0f} MiB; crashed "
            f"{r['n_crashed']}, contacts {r['n_contacts']}")  # fmt: skip


class SpeedDiagnostics(PartStudy):
    """Speed diagnostics (module docstring); ``STUDY`` is its instance."""

    name = "speed-diagnostics"
    help = "where the closed loop's time goes: the shield's share, stages, neighbour search"
    parts: Mapping[str, str] = {
        "shield": "the shield's cost in CPU time", "ticks": "one tick stage by stage",
        "neighbours": "k-d tree against a numba grid", "explore": "exploring share per seed",
        "large-run": "one 120 s run of the flocks of 1000",
    }  # fmt: skip

    def part_cases(self, plan: PartPlan) -> list[Case]:
        q = plan.quick
        if plan.part == "shield":
            rounds = 1 if q else 3
            bench = ((15, 4, 2.0), (200, 1, 1.0)) if q else ((15, 64, 20.0), (200, 1, 10.0))
            return [
                *(Case(f"bench/{n}x{runs}", {"kind": "bench", "n": n, "runs": runs,
                                              "duration": plan.duration or d, "rounds": rounds},
                       cached=False) for n, runs, d in bench),
                Case("flight", {"kind": "flight", "duration": plan.duration or (3.0 if q else 30.0),
                                "rounds": rounds if q else 5}, cached=False),
                Case("step", {"kind": "step", "duration": plan.duration or (3.0 if q else 30.0),
                              "rounds": rounds if q else 7}, cached=False),
            ]  # fmt: skip
        if plan.part == "ticks":
            duration = plan.duration or (3.0 if q else 20.0)
            return [Case("15x1", {"kind": "ticks", "duration": duration,
                                  "repeats": 1 if q else 5}, cached=False)]  # fmt: skip
        if plan.part == "neighbours":
            return [Case(f"n{n}", {"kind": "neighbours", "n": n, "blocks": 3 if q else 7,
                                   "calls": 5 if q else 50}, cached=False)
                    for n in (200, 1000)]  # fmt: skip
        if plan.part == "explore":
            seeds = plan.seeds or ((1, 2) if q else tuple(range(1, 11)))
            return [Case(f"seed{s}", {"kind": "explore", "duration": plan.duration or
                                      (5.0 if q else 20.0)}, (s,)) for s in seeds]  # fmt: skip
        scenarios = ("large-1000",) if q else ("large-1000", "large-1000-metric")
        return [Case(s, {"kind": "large-run", "scenario": s,
                         "duration": plan.duration or (3.0 if q else 120.0)}, cached=False)
                for s in scenarios]  # fmt: skip

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        p = case.params
        kind = p["kind"]
        if kind == "bench":
            return shield_bench(int(p["n"]), int(p["runs"]), float(p["duration"]),
                                int(p["rounds"]))  # fmt: skip
        if kind == "flight":
            return shield_speed(float(p["duration"]), int(p["rounds"]))
        if kind == "step":
            return shield_step(float(p["duration"]), int(p["rounds"]))
        if kind == "ticks":
            return {"us_per_tick": tick_breakdown(float(p["duration"]), int(p["repeats"]))}
        if kind == "neighbours":
            return neighbour_search(int(p["n"]), int(p["blocks"]), int(p["calls"]))
        if kind == "explore":
            return {"share": explore_share(case.seeds[0], float(p["duration"]))}
        return large_run(str(p["scenario"]), float(p["duration"]), 1)

    def outputs(self, plan: PartPlan) -> list[str]:
        stem = _FILES[plan.part]
        return [f"{stem}.json", f"{stem}.md"]

    def files(self, plan: PartPlan, results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
        stem = _FILES[plan.part]
        doc: dict[str, Any] = {"command": plan.command, "part": plan.part, "cases": dict(results)}
        if plan.part == "explore":
            shares = [r["share"] for r in results.values()]
            doc["mean"] = float(np.mean(shares))
        lines = [
            f"# Speed diagnostics: {self.parts[plan.part]}",
            "",
            f"Command: `{plan.command}`. Process CPU time unless named wall.",
            "",
        ]
        lines += [_line(label, r) for label, r in results.items()]
        if "mean" in doc:
            lines.append(f"- mean over the seeds: {doc['mean']:.3f}")
        return {f"{stem}.json": json_text(doc), f"{stem}.md": "\n".join(lines) + "\n"}  # fmt: skip


STUDY: Final = SpeedDiagnostics()
