"""Speed of the closed loop (``python -m analysis bench``).

Cases: 15 drones x 1 run, 15 drones x 64 runs, 200 drones x 1 run with a topological
neighbourhood of k = 10, 1000 drones x 1 run of the ``large-1000`` scenario (each drone
hears its 10 nearest within 10 m, ``flock.channels``), and the same with the shield on
(``1000x1-shield``, :mod:`ephemeral.shield.links`; its ``rtf_vs_no_shield`` is its rtf over
``1000x1``'s of the same invocation). Each case is timed ``repeats`` times
after one warm-up run (which also compiles the numba kernels); the median counts. The hover
phase is excluded from the timed simulated seconds and included in the wall time, so the
figures are slightly pessimistic.

A study of the common shape (:data:`STUDY`, :mod:`analysis.studies.study`) that writes no
files: one uncached case per bench case (a timing is measured each time, never cached), the
result printed as JSON (:func:`analysis.studies.study.run_printed`).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from analysis.engine.config import SimConfig, apply_overrides, load_scenario
from analysis.engine.io import dumps_json
from analysis.engine.loop import simulate
from analysis.studies import study

__all__ = ["STUDY", "BenchPlan", "BenchStudy", "bench_case", "bench_cases", "run_bench"]


def bench_case(cfg: SimConfig, n_runs: int, repeats: int) -> dict[str, Any]:
    """Median wall time of ``simulate`` for one config and ``n_runs`` seeds."""
    seeds = list(range(1, n_runs + 1))
    warm = apply_overrides(cfg, {"timing.duration": 1.0, "timing.hover_time": 0.2})
    simulate(warm, seeds=seeds)
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(cfg, seeds=seeds)
        walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    sim_s = cfg.timing.duration + cfg.timing.hover_time
    n = cfg.flock.n_drones
    return {
        "n_drones": n,
        "n_runs": n_runs,
        "physics_hz": cfg.timing.physics_hz,
        "sim_seconds": sim_s,
        "wall_seconds": wall,
        "wall_seconds_all": walls,
        "rtf": sim_s / wall,
        "drone_seconds_per_second": sim_s * n * n_runs / wall,
    }


def bench_cases(quick: bool) -> list[tuple[str, SimConfig, int, dict[str, float]]]:
    """The bench cases in order: name, config, runs, target (``quick``: 5 s instead of 20 s)."""
    duration = 5.0 if quick else 20.0
    base = apply_overrides(
        load_scenario("aerial-a"), {"timing.duration": duration, "timing.hover_time": 1.0}
    )
    cases = [
        ("15x1", apply_overrides(base, {"flock.n_drones": 15}), 1, {"rtf": 100.0}),
        (
            "15x64",
            apply_overrides(base, {"flock.n_drones": 15}),
            64,
            {"drone_seconds_per_second": 10_000.0},
        ),
        (
            "200x1",
            apply_overrides(
                base, {"flock.n_drones": 200, "flock.neighbourhood": "topological", "flock.k": 10}
            ),
            1,
            {"rtf": 5.0},
        ),
        (
            "1000x1",
            apply_overrides(
                load_scenario("large-1000"),
                {"timing.duration": duration, "timing.hover_time": 1.0},
            ),
            1,
            {"rtf": 1.0},
        ),
        (
            "1000x1-shield",
            apply_overrides(
                load_scenario("large-1000"),
                {"timing.duration": duration, "timing.hover_time": 1.0, "shield.enabled": True},
            ),
            1,
            {"rtf": 1.0},
        ),
    ]
    return cases


@dataclass(frozen=True)
class BenchPlan:
    """What the bench times.

    Attributes
    ----------
    quick : bool
        5 s cases instead of 20 s.
    repeats : int
        Timed repeats per case (>= 1); the median counts.
    """

    quick: bool = False
    repeats: int = 3

    def __post_init__(self) -> None:
        r = self.repeats
        if isinstance(r, bool) or not isinstance(r, int) or r < 1:
            raise ValueError(f"repeats must be an integer >= 1, got {r!r}")


class BenchStudy:
    """The bench on the study protocol: one uncached case per :func:`bench_cases` entry, no
    files (printed as JSON); progress lines on ``stream`` (None: stderr)."""

    name = "bench"
    help = "closed-loop speed, printed as JSON (writes nothing)"
    workers: int | None = None

    def __init__(self, stream: IO[str] | None = None) -> None:
        self.stream = stream

    def configure(self, parser: argparse.ArgumentParser) -> None:
        """``--quick``, ``--repeats``, ``--no-progress``."""
        parser.add_argument("--quick", action="store_true", help="shorter cases")
        parser.add_argument("--repeats", type=int, default=3,
                            help="repeats per case; the median counts")  # fmt: skip
        parser.add_argument("--no-progress", action="store_true",
                            help="no progress lines on stderr")  # fmt: skip

    def plan(self, args: argparse.Namespace) -> BenchPlan:
        """The plan of ``--quick`` and ``--repeats``; :class:`ValueError` for repeats < 1."""
        if args.repeats < 1:
            raise ValueError(f"--repeats must be an integer >= 1, got {args.repeats}")
        return BenchPlan(quick=bool(args.quick), repeats=int(args.repeats))

    def outputs(self, plan: BenchPlan) -> list[str]:
        """None: the result is printed."""
        del plan
        return []

    def cases(self, plan: BenchPlan, done: Mapping[str, study.CaseResult]) -> list[study.Case]:
        """One uncached case per bench case, in order."""
        del done
        names = [name for name, *_ in bench_cases(plan.quick)]
        return [study.Case(name, {"quick": plan.quick, "repeats": plan.repeats,
                                  "index": i, "of": len(names)}, cached=False)
                for i, name in enumerate(names, 1)]  # fmt: skip

    def run_case(self, case: study.Case, ctx: study.CaseContext) -> dict[str, Any]:
        """Time the case (:func:`bench_case`) and compare it with its target."""
        p = case.params
        name, cfg, n_runs, target = next(c for c in bench_cases(bool(p["quick"]))
                                         if c[0] == case.label)  # fmt: skip
        if ctx.progress:
            print(
                f"bench case {p['index']}/{p['of']}: {name} ({cfg.flock.n_drones} drones x "
                f"{n_runs} runs, warm-up + {p['repeats']} timed)",
                file=self.stream if self.stream is not None else sys.stderr,
                flush=True,
            )
        res = bench_case(cfg, n_runs, int(p["repeats"]))
        res["case"] = name
        res["target"] = target
        res["meets_target"] = all(res[k] >= v for k, v in target.items())
        return res

    def aggregate(self, plan: BenchPlan, results: Sequence[study.CaseResult]) -> dict[str, Any]:
        """``{"cases": [...]}`` in case order."""
        del plan
        study.require_ok(results)
        out: dict[str, Any] = {"cases": [r.result for r in results]}
        rtf = {c["case"]: c["rtf"] for c in out["cases"]}
        if "1000x1-shield" in rtf and "1000x1" in rtf:  # the shield's cost, same invocation
            out["cases"][-1]["rtf_vs_no_shield"] = rtf["1000x1-shield"] / rtf["1000x1"]
        return out

    def render(self, plan: BenchPlan, summary: dict[str, Any], stage: Path) -> None:
        """Nothing: the bench writes no files."""
        del plan, summary, stage

    def describe(self, plan: BenchPlan, summary: dict[str, Any], out: Path) -> list[str]:
        """The summary as JSON, the command's stdout."""
        del plan, out
        return [dumps_json(summary)]


#: The bench (:class:`BenchStudy`, progress on stderr).
STUDY = BenchStudy()


def run_bench(
    *, quick: bool = False, repeats: int = 3, progress: bool = True, stream: IO[str] | None = None
) -> dict[str, Any]:
    """All the cases of :func:`bench_cases` with their targets; returns a JSON-able dict
    (:class:`BenchStudy` through :func:`analysis.studies.study.run_printed`).

    Parameters
    ----------
    quick, repeats
        The plan (:class:`BenchPlan`: 5 s cases instead of 20 s; timed repeats per case).
    progress : bool
        One line per case on ``stream`` (default stderr) before it starts, so a run of
        several minutes shows what it is doing; stdout stays the JSON alone.
    stream : file, optional
        Where the progress lines go (default ``sys.stderr``).

    Raises
    ------
    ValueError
        ``repeats`` is not an integer >= 1.
    """
    plan = BenchPlan(quick=quick, repeats=repeats)
    return study.run_printed(BenchStudy(stream), plan, progress=progress)
