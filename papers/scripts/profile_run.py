"""cProfile of one closed-loop run of AERIAL-A with N drones (topological k = 10 above 15
drones), any config key overridable: the functions by cumulative time.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/profile_run.py N DURATION [KEY=VALUE ...]``
(e.g. ``1000 3`` for the dense layout, ``1000 10 flock.channels=10 range.max_range=10.0``).
"""

from __future__ import annotations

import cProfile
import json
import pstats
import sys
import time

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate


def main() -> None:
    n, duration = int(sys.argv[1]), float(sys.argv[2])
    over: dict[str, object] = {"timing.duration": duration, "timing.hover_time": 1.0,
                               "flock.n_drones": n}  # fmt: skip
    if n > 15:
        over.update({"flock.neighbourhood": "topological", "flock.k": 10})
    for item in sys.argv[3:]:
        key, value = item.split("=", 1)
        over[key] = json.loads(value)
    cfg = apply_overrides(load_scenario("aerial-a"), over)
    simulate(apply_overrides(cfg, {"timing.duration": 0.5, "timing.hover_time": 0.2}), seeds=[1])
    prof = cProfile.Profile()
    c0 = time.process_time()
    prof.enable()
    simulate(cfg, seeds=[1])
    prof.disable()
    cpu = time.process_time() - c0
    print(f"N={n}: {cpu:.2f} s CPU (profiled) for {duration + 1.0:g} simulated s")
    pstats.Stats(prof).sort_stats("cumulative").print_stats(30)


if __name__ == "__main__":
    main()
