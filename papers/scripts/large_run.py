"""One run of a scenario with the default logging: process CPU time, wall time, real-time
factors, peak resident memory and the run's summary, as one JSON line.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/large_run.py SCENARIO DURATION [SEED]``
(e.g. ``large-1000 120``). A short run first compiles the numba kernels; it is not timed.
"""

from __future__ import annotations

import json
import resource
import sys
import time

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import run_summary

KEYS = ("min_distance", "n_contacts", "n_crashed", "n_fragments", "max_fragments",
        "largest_fragment", "max_radius_settled", "radius_thr", "centroid_target_error",
        "explore_fraction", "dist_ok_fraction")  # fmt: skip


def main() -> None:
    name, duration = sys.argv[1], float(sys.argv[2])
    seed = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    cfg = apply_overrides(load_scenario(name), {"timing.duration": duration})
    warm = apply_overrides(cfg, {"timing.duration": 0.5, "timing.hover_time": 0.2})
    simulate(warm, seeds=[seed])
    c0, w0 = time.process_time(), time.perf_counter()
    run = simulate(cfg, seeds=[seed])
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    s = run_summary(run, 0, settle_window=cfg.metrics.settle_window)
    sim = cfg.timing.duration + cfg.timing.hover_time
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    print(json.dumps({"scenario": name, "seed": seed, "sim_s": sim, "cpu_s": cpu, "wall_s": wall,
                      "rtf_cpu": sim / cpu, "rtf_wall": sim / wall, "peak_rss_mib": peak,
                      **{k: s[k] for k in KEYS}, "fragment_radii": s["fragment_radii"][:8]}))


if __name__ == "__main__":
    main()
