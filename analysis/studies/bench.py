"""Speed of the closed loop (``python -m analysis bench``).

Cases: 15 drones x 1 run, 15 drones x 64 runs, 200 drones x 1 run with a topological
neighbourhood of k = 10, 1000 drones x 1 run of the ``large-1000`` scenario (each drone
hears its 10 nearest within 10 m, ``flock.channels``), and the same with the shield on
(``1000x1-shield``, :mod:`ephemeral.shield.links`; its ``rtf_vs_no_shield`` is its rtf over
``1000x1``'s of the same invocation). Each case is timed ``repeats`` times
after one warm-up run (which also compiles the numba kernels); the median counts. The hover
phase is excluded from the timed simulated seconds and included in the wall time, so the
figures are slightly pessimistic.
"""

from __future__ import annotations

import statistics
import sys
import time
from typing import IO, Any

from analysis.engine.config import SimConfig, apply_overrides, load_scenario
from analysis.engine.loop import simulate

__all__ = ["bench_case", "run_bench"]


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


def run_bench(
    *, quick: bool = False, repeats: int = 3, progress: bool = True, stream: IO[str] | None = None
) -> dict[str, Any]:
    """All five cases with their targets; returns a JSON-able dict.

    Parameters
    ----------
    quick : bool
        5 s cases instead of 20 s.
    repeats : int
        Timed repeats per case (>= 1); the median counts.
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
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"repeats must be an integer >= 1, got {repeats!r}")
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
    out: dict[str, Any] = {"cases": []}
    for i, (name, cfg, n_runs, target) in enumerate(cases, 1):
        if progress:
            print(
                f"bench case {i}/{len(cases)}: {name} ({cfg.flock.n_drones} drones x {n_runs} "
                f"runs, warm-up + {repeats} timed)",
                file=stream if stream is not None else sys.stderr,
                flush=True,
            )
        res = bench_case(cfg, n_runs, repeats)
        res["case"] = name
        res["target"] = target
        res["meets_target"] = all(res[k] >= v for k, v in target.items())
        out["cases"].append(res)
    rtf = {c["case"]: c["rtf"] for c in out["cases"]}
    out["cases"][-1]["rtf_vs_no_shield"] = rtf["1000x1-shield"] / rtf["1000x1"]
    return out
