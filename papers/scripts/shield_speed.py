"""CPU time of a flight with and without the shield, as ratios measured in one process.

A 30 s flight of 15 drones on AERIAL-A (noiseless, ``shield.range_error`` 0) with the variants
``off``, ``graded12`` and ``inferred42`` of :data:`analysis.studies.shield_cost.VARIANTS`,
seed 1, after one warm-up flight each (numba compilation); ROUNDS rounds, each flying the
variants in turn (so that load changes hit every variant alike). Prints the median process
CPU time per variant and its ratio to ``off``.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/shield_speed.py [ROUNDS]`` (default 5).
"""

from __future__ import annotations

import statistics
import sys
import time

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.studies.shield_cost import VARIANTS

NAMES = ("off", "graded12", "inferred42")


def main() -> None:
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    base = apply_overrides(load_scenario("aerial-a"), {
        "flock.n_drones": 15, "timing.duration": 30.0, "shield.range_error": 0.0})  # fmt: skip
    cfgs = {name: apply_overrides(base, dict(VARIANTS[name])) for name in NAMES}
    for cfg in cfgs.values():
        simulate(cfg, seeds=[1])  # warm-up
    cpu: dict[str, list[float]] = {name: [] for name in NAMES}
    for _ in range(rounds):
        for name, cfg in cfgs.items():
            start = time.process_time()
            simulate(cfg, seeds=[1])
            cpu[name].append(time.process_time() - start)
    ref = statistics.median(cpu["off"])
    for name in NAMES:
        med = statistics.median(cpu[name])
        print(f"{name}: median CPU {med:.3f} s over {rounds} rounds, ratio to off {med / ref:.2f}")


if __name__ == "__main__":
    main()
