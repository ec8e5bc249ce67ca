"""Per-tick process time of ``motion-filter`` against ``mp-lsq`` in the same run.

A 15-drone flock's worth of agents (B = 15, K = 15 channels), the same synthetic readings
(neighbours at 2 m, each agent on a smooth path, 0.1 m white noise) fed to both predictors at
17 Hz for ``TICKS`` ticks, each tick ``observe`` and ``predict`` of the 157 candidates;
alternating between the two predictors tick by tick so that the machine's load hits both
alike. Prints the median process time per tick of each and their ratio.

Run: ``python papers/scripts/motion_filter_cost.py [TICKS]``.
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np

from analysis.engine.openloop_sim import candidate_grid
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors import make_predictor


def main() -> None:
    ticks = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    B, K, dt = 15, 15, 1.0 / 17.0
    rng = np.random.default_rng(0)
    homes = rng.normal(size=(B, K, 3))
    homes *= 2.0 / np.linalg.norm(homes, axis=-1, keepdims=True)
    U = candidate_grid()
    preds = {n: make_predictor(n, B, K, estimator=EstimatorParams(), sigma_range=0.1)
             for n in ("mp-lsq", "motion-filter")}  # fmt: skip
    times: dict[str, list[float]] = {n: [] for n in preds}
    pos = np.zeros((B, 3))
    for i in range(ticks):
        du = 0.5 * dt * np.stack([np.cos(i / 7 + np.arange(B)), np.sin(i / 11 + np.arange(B)),
                                  np.sin(i / 5 + 2 * np.arange(B))], axis=1)  # fmt: skip
        pos = pos + du
        r = np.linalg.norm(homes - pos[:, None, :], axis=-1) + 0.1 * rng.normal(size=(B, K))
        for name, p in preds.items():
            t0 = time.process_time()
            p.observe(i * dt, r, du)
            p.predict(U)
            times[name].append(time.process_time() - t0)
    med = {n: statistics.median(v[ticks // 2:]) for n, v in times.items()}
    print({**{f"{n}_s_per_tick": m for n, m in med.items()},
           "ratio": med["motion-filter"] / med["mp-lsq"], "ticks": ticks})  # fmt: skip


if __name__ == "__main__":
    main()
