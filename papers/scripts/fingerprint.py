"""Positions, set-points and metrics of short runs of six scenarios, saved to an ``.npz``, to
compare two checkouts bit for bit (run once in each with ``PYTHONPATH`` set to it, then compare
the arrays with ``numpy.array_equal``).

Run: ``NUMBA_NUM_THREADS=1 PYTHONPATH=CHECKOUT python papers/scripts/fingerprint.py OUT.npz``.
"""

from __future__ import annotations

import sys

import numpy as np

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate

CASES = [
    ("aerial-a", {"flock.n_drones": 15}, [1]),
    ("aerial-a-white", {"flock.n_drones": 9}, [1, 2, 3]),
    ("large-200", {"timing.duration": 3.0}, [1]),
    ("aerial-a-flow", {"flock.n_drones": 5}, [2]),
    ("local-metric", {}, [4]),
    ("authors-code", {"flock.n_drones": 5}, [1]),
]


def main() -> None:
    out = {}
    for name, over, seeds in CASES:
        short = {"timing.duration": 5.0, "timing.hover_time": 0.5, **over}
        cfg = apply_overrides(load_scenario(name), short)
        run = simulate(cfg, seeds=seeds)
        for field in ("positions", "setpoints", "min_distance", "radius", "explored"):
            out[f"{name}/{field}"] = getattr(run, field)
    np.savez(sys.argv[1], **out)


if __name__ == "__main__":
    main()
