"""What the default's shield does to a noisy flock: the share of stopped agent-ticks.

Flies the cell of the curve ``closed_loop_shield_vs_range_noise`` (``python -m analysis
curves``) with N drones and white range noise SIGMA m: scenario ``aerial-a``, 60 s after the
switch-on, settle window 20 s, seeds 0-9, with the default's shield (bound 3 sigma) and
without it. Prints per seed and variant: radius_ok, the share of agent-ticks after the
switch-on whose set-point is zero (a stop), the share spent exploring, the largest number of
fragments, the flock radius at 20 s and at the end (m) and radius_thr (m); then the means of
the stop and exploration shares per variant.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/shield_freeze.py N SIGMA``
(e.g. ``15 0.2``).
"""

from __future__ import annotations

import sys

import numpy as np

from analysis.engine.config import NO_SHIELD, apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import fragment_summary, run_summary

SEEDS = list(range(10))
WINDOW = 20.0  # s, the curves' settle window


def main() -> None:
    n, sigma = int(sys.argv[1]), float(sys.argv[2])
    over = {"flock.n_drones": n, "range.noise": "white", "range.sigma": sigma,
            "timing.duration": 60.0, "metrics.settle_window": WINDOW}  # fmt: skip
    base = apply_overrides(load_scenario("aerial-a"), over)
    for name, cfg in (("on", base), ("off", apply_overrides(base, NO_SHIELD))):
        run = simulate(cfg, seeds=SEEDS)
        after = run.times >= 0.0
        times = run.times[after]
        at_window = int(np.searchsorted(times, WINDOW))
        stops, explores = [], []
        for r, seed in enumerate(SEEDS):
            s = run_summary(run, r, settle_window=WINDOW)
            stop = float(np.mean(np.all(run.setpoints[r][after] == 0.0, axis=-1)))
            radius = run.radius[r][after]
            stops.append(stop)
            explores.append(float(s["explore_fraction"]))
            print(f"{name} seed {seed}: radius_ok {s['radius_ok_fraction']:.3f}, stopped "
                  f"{stop:.2f}, exploring {s['explore_fraction']:.2f}, fragments "
                  f"{fragment_summary(run, r)['max_fragments']}, radius at {WINDOW:g} s "
                  f"{radius[at_window]:.2f} m, at the end {radius[-1]:.2f} m, radius_thr "
                  f"{s['radius_thr']:.2f} m")  # fmt: skip
        print(f"{name}: mean stopped {np.mean(stops):.2f} (range {min(stops):.2f}-"
              f"{max(stops):.2f}), mean exploring {np.mean(explores):.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
