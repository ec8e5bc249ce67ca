"""Process CPU time of ``simulate`` on the bench cases, in two checkouts, alternating.

Each invocation is a fresh process in one checkout (``PYTHONPATH`` set to it) that warms the
numba kernels with a 1 s run, then times three runs of the case and reports their median;
invocations alternate between the checkouts (old first on even rounds, new first on odd ones).
Prints, per case, the median over the invocations of each checkout and their ratio.

Run: ``python papers/scripts/bench_old_new.py OLD_CHECKOUT NEW_CHECKOUT 15x1,15x64,200x1 ROUNDS
[FIRST-LAST]``.
Cases: 15 drones x 1 run and x 64 runs (AERIAL-A), 200 drones x 1 run (topological k = 10);
20 s (15x1) or 10 s after a 1 s hover.

Each checkout flies its own default. With ``BENCH_SHIELD=off`` in the environment a checkout
whose config has a shield flies without it: the same method as a checkout from before the
shield, so that the ratio is the code's speed alone.

With ``FIRST-LAST`` (e.g. ``1-10``) each invocation times every seed of the range as its own
run (once each) and reports their sum instead: the run of a seed is not the same flight in
two checkouts whose random streams differ, so one seed's time mixes the code's speed with
what that flight does (how long it explores); the sum over seeds averages that out.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys

CASE = r"""
import json, os, statistics, sys, time
try:
    from analysis.engine.config import apply_overrides, load_scenario
    from analysis.engine.loop import simulate
except ImportError:  # the layout before analysis.engine
    from analysis.config import apply_overrides, load_scenario
    from analysis.simulate import simulate
case, dur = sys.argv[1], float(sys.argv[2])
base = apply_overrides(load_scenario("aerial-a"),
                       {"timing.duration": dur, "timing.hover_time": 1.0})
n, runs = {"15x1": (15, 1), "15x64": (15, 64), "200x1": (200, 1)}[case]
over = {"flock.n_drones": n}
if n >= 200:
    over.update({"flock.neighbourhood": "topological", "flock.k": 10})
cfg = apply_overrides(base, over)
if os.environ.get("BENCH_SHIELD") == "off" and hasattr(cfg, "shield"):
    cfg = apply_overrides(cfg, {"shield.enabled": False})  # the old code's method
seeds = list(range(1, runs + 1))
simulate(apply_overrides(cfg, {"timing.duration": 1.0, "timing.hover_time": 0.2}), seeds=seeds)
if len(sys.argv) > 3:
    first, last = (int(x) for x in sys.argv[3].split("-"))
    total = 0.0
    for s in range(first, last + 1):
        t0 = time.process_time()
        simulate(cfg, seeds=[s + j for j in range(runs)])
        total += time.process_time() - t0
    print(json.dumps({"case": case, "cpu": total}))
    sys.exit(0)
cpus = []
for _ in range(3):
    t0 = time.process_time()
    simulate(cfg, seeds=seeds)
    cpus.append(time.process_time() - t0)
print(json.dumps({"case": case, "cpu": statistics.median(cpus)}))
"""
DURATION = {"15x1": "20", "15x64": "10", "200x1": "10"}


def main() -> None:
    old, new, cases, rounds = sys.argv[1], sys.argv[2], sys.argv[3].split(","), int(sys.argv[4])
    extra = sys.argv[5:6]  # the seed range, if any
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    res: dict[str, dict[str, list[float]]] = {c: {"old": [], "new": []} for c in cases}
    for r in range(rounds):
        order = (("old", old), ("new", new)) if r % 2 == 0 else (("new", new), ("old", old))
        for case in cases:
            for tag, path in order:
                out = subprocess.run(
                    [sys.executable, "-c", CASE, case, DURATION[case], *extra], cwd=path,
                    env=dict(env, PYTHONPATH=path), capture_output=True, text=True, check=True,
                )  # fmt: skip
                res[case][tag].append(json.loads(out.stdout.strip().splitlines()[-1])["cpu"])
    for case in cases:
        o, n = statistics.median(res[case]["old"]), statistics.median(res[case]["new"])
        print(f"{case}: old {o:.3f} s, new {n:.3f} s, new/old {n / o:.3f}; "
              f"old {res[case]['old']}, new {res[case]['new']}")


if __name__ == "__main__":
    main()
