"""Process CPU time of a bench case with the default's shield and without it, in one process.

The case as ``python -m analysis bench`` and ``papers/scripts/bench_old_new.py`` build it:
AERIAL-A with N drones (topological k = 10 from 200 drones), RUNS runs (seeds 1..RUNS) in one
batch, DURATION s after a 1 s hover. After a 1 s warm-up of each (numba compilation), ROUNDS
rounds fly the two configs in alternating order. Prints the median CPU time of each and the
ratio with / without.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/shield_bench.py N RUNS DURATION ROUNDS``
(e.g. ``15 64 20 3``, ``200 1 10 3``).
"""

from __future__ import annotations

import statistics
import sys
import time

from analysis.engine.config import NO_SHIELD, SimConfig, apply_overrides, load_scenario
from analysis.engine.loop import simulate


def _configs(n: int, duration: float) -> dict[str, SimConfig]:
    over: dict[str, object] = {"timing.duration": duration, "timing.hover_time": 1.0,
                               "flock.n_drones": n}  # fmt: skip
    if n >= 200:
        over.update({"flock.neighbourhood": "topological", "flock.k": 10})
    base = apply_overrides(load_scenario("aerial-a"), over)
    return {"shield": base, "no shield": apply_overrides(base, NO_SHIELD)}


def main() -> None:
    n, runs, duration, rounds = (int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]),
                                 int(sys.argv[4]))  # fmt: skip
    cfgs = _configs(n, duration)
    seeds = list(range(1, runs + 1))
    for cfg in cfgs.values():
        simulate(apply_overrides(cfg, {"timing.duration": 1.0}), seeds=seeds)
    times: dict[str, list[float]] = {name: [] for name in cfgs}
    for r in range(rounds):
        order = list(cfgs) if r % 2 == 0 else list(reversed(list(cfgs)))
        for name in order:
            t0 = time.process_time()
            simulate(cfgs[name], seeds=seeds)
            times[name].append(time.process_time() - t0)
    med = {name: statistics.median(v) for name, v in times.items()}
    print(f"{n} drones x {runs} runs, {duration} s, {rounds} rounds: "
          + ", ".join(f"{k} {v:.3f} s" for k, v in med.items())
          + f"; with / without {med['shield'] / med['no shield']:.3f}")  # fmt: skip


if __name__ == "__main__":
    main()
