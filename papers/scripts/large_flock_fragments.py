"""Fragments of the flock of 1000 over time: every 5 s after the switch, the number of
fragments, their sizes and, when it splits, where the smallest fragment and the rest lie
(distance from the flock's centroid, height).

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/large_flock_fragments.py DURATION [SEED]``.
"""

from __future__ import annotations

import sys

import numpy as np

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from ephemeral.metrics import fragments, neighbourhood_graph


def main() -> None:
    duration = float(sys.argv[1])
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    cfg = apply_overrides(load_scenario("large-1000"), {"timing.duration": duration})
    run = simulate(cfg, seeds=[seed])
    f = cfg.flock
    for t in np.arange(0.0, duration + 1e-9, 5.0):
        p = run.positions[0, int(np.argmin(np.abs(run.times - t)))]
        graph = neighbourhood_graph(p, f.neighbourhood, r_h=f.r_h, k=f.k, channels=f.channels,
                                    max_range=cfg.range.max_range)  # fmt: skip
        n, labels = fragments(graph)
        sizes = np.bincount(labels)
        line = f"t = {t:5.1f} s: {n} fragment(s), sizes {sorted(sizes.tolist(), reverse=True)}"
        if n > 1:
            centre = p.mean(axis=0)
            small = labels == np.argmin(sizes)
            for name, sel in (("smallest", small), ("rest", ~small)):
                r = np.linalg.norm(p[sel] - centre, axis=1)
                line += (f"; {name}: {r.min():.1f}-{r.max():.1f} m from the centroid, "
                         f"z {p[sel, 2].min():.1f}-{p[sel, 2].max():.1f} m")  # fmt: skip
        print(line)


if __name__ == "__main__":
    main()
