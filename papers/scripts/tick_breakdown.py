"""Where one tick of 15 drones x 1 run goes: the stages of the loop
(:func:`analysis.studies.scaling.stage_times`) with the agent step, the rollout and the sensor
and world functions they call wrapped in clocks; microseconds of process CPU time per tick,
medians of 5 runs of 20 s (plus 1 s hover).

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/tick_breakdown.py``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import analysis.engine.stages as stages
from analysis.studies.scaling import flock_config, stage_times

WRAPPED = ("agent_step", "rollout", "range_measure", "range_advance", "true_ranges",
           "apply_ground")  # fmt: skip


def _clocked(fn: Callable[..., Any], acc: dict[str, float], name: str) -> Callable[..., Any]:
    def run(*args: Any, **kwargs: Any) -> Any:
        t0 = time.process_time()
        out = fn(*args, **kwargs)
        acc[name] += time.process_time() - t0
        return out

    return run


def main() -> None:
    cfg = flock_config(15, local=False, duration=20.0)
    ticks = round((cfg.timing.duration + cfg.timing.hover_time) / (cfg.timing.substeps
                                                                   / cfg.timing.physics_hz))
    stage_times(cfg)  # compile and warm up
    acc = dict.fromkeys(WRAPPED, 0.0)
    for name in WRAPPED:
        setattr(stages, name, _clocked(getattr(stages, name), acc, name))
    rows = []
    for _ in range(5):
        for name in acc:
            acc[name] = 0.0
        spent, _ = stage_times(cfg)
        rows.append({**spent, **acc})
    for key in rows[0]:
        print(f"{key:14s} {statistics.median(r[key] for r in rows) * 1e6 / ticks:7.1f} us/tick")


if __name__ == "__main__":
    main()
