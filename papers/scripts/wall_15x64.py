"""Wall and CPU time of ``simulate`` for 15 drones x 64 runs (AERIAL-A, 10 s after a 1 s hover)
with the machine's default numba threads, in whichever checkout is on ``PYTHONPATH``; warms up
with a 1 s run, then prints the median of three timed runs.

Run, alternating checkouts: ``PYTHONPATH=OLD python papers/scripts/wall_15x64.py old`` and
``PYTHONPATH=. python papers/scripts/wall_15x64.py new``.
"""

from __future__ import annotations

import sys
import time

try:
    from analysis.engine.config import apply_overrides, load_scenario
    from analysis.engine.loop import simulate
except ImportError:  # the layout before analysis.engine
    from analysis.config import apply_overrides, load_scenario  # type: ignore[no-redef]
    from analysis.simulate import simulate  # type: ignore[no-redef]

cfg = apply_overrides(load_scenario("aerial-a"),
                      {"flock.n_drones": 15, "timing.duration": 10.0, "timing.hover_time": 1.0})
simulate(apply_overrides(cfg, {"timing.duration": 1.0}), seeds=list(range(64)))
walls, cpus = [], []
for _ in range(3):
    t0, c0 = time.perf_counter(), time.process_time()
    simulate(cfg, seeds=list(range(64)))
    walls.append(time.perf_counter() - t0)
    cpus.append(time.process_time() - c0)
print(sys.argv[1] if len(sys.argv) > 1 else "", "wall", sorted(walls)[1], "cpu", sorted(cpus)[1])
