"""The flock of 1000 (``large-1000``, or the scenario named last) around a target 3 m or 20 m
above the ground, seed by seed: one JSON line per run with its crashes, contacts, fragments
and radius.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/large_flock_heights.py HEIGHT DURATION SEEDS
[SCENARIO]`` (e.g. ``3 60 1-10``); ``HEIGHT`` sets ``flock.spawn_height`` and the target's z (m).
"""

from __future__ import annotations

import json
import sys

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import run_summary

KEYS = ("n_crashed", "n_contacts", "min_distance", "n_fragments", "max_fragments",
        "largest_fragment", "max_radius_settled", "radius_thr", "centroid_target_error",
        "explore_fraction", "dist_ok_fraction")  # fmt: skip


def main() -> None:
    height, duration = float(sys.argv[1]), float(sys.argv[2])
    first, last = (int(x) for x in sys.argv[3].split("-"))
    over = {"timing.duration": duration, "flock.spawn_height": height,
            "flock.target": [0.0, 0.0, height]}  # fmt: skip
    name = sys.argv[4] if len(sys.argv) > 4 else "large-1000"
    cfg = apply_overrides(load_scenario(name), over)
    for seed in range(first, last + 1):
        run = simulate(cfg, seeds=[seed])
        s = run_summary(run, 0, settle_window=cfg.metrics.settle_window)
        z = run.positions[0, -1, :, 2]
        row = {"scenario": name, "height": height, "duration": duration, "seed": seed,
               **{k: s[k] for k in KEYS},
               "fragment_radii": s["fragment_radii"][:4], "final_z_min": float(z.min()),
               "final_z_max": float(z.max()),
               "first_crash_s": s["crash_times"][0][1] if s["crash_times"] else None}  # fmt: skip
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
