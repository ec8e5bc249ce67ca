"""What a switch of the vehicle set does to the closed-loop flock (the default's shield on).

Flies scenario ``aerial-a`` with N drones for 60 s after the switch-on (settle window 20 s),
seeds 0-9, on each named vehicle set (``vehicle.preset``; each with the shield derived for it,
:data:`ephemeral.presets.VEHICLE_SHIELDS`). Prints per set and seed the closest approach (m),
the share of samples at or above dist_thr, radius_ok and the contact count; then per fitted
set the paired difference to ``cf21`` (mean and 95 % Student-t interval over the seeds) and
the worst seed.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/vehicle_flock.py N [SPACING]`` (e.g. ``15``;
SPACING, m, sets ``flock.spacing``, the spawn grid, e.g. ``0.4`` for a start the shield acts
on).
"""

from __future__ import annotations

import sys

import numpy as np

from analysis.engine.claims import t_interval
from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import run_summary
from dynamics.params import VEHICLE_NAMES

SEEDS = list(range(10))
WINDOW = 20.0  # s


def main() -> None:
    n = int(sys.argv[1])
    over: dict[str, object] = {"flock.n_drones": n, "timing.duration": 60.0,
                               "metrics.settle_window": WINDOW}  # fmt: skip
    if len(sys.argv) > 2:
        over["flock.spacing"] = float(sys.argv[2])
    base = apply_overrides(load_scenario("aerial-a"), over)
    figures: dict[str, dict[str, np.ndarray]] = {}
    for name in VEHICLE_NAMES:
        run = simulate(apply_overrides(base, {"vehicle.preset": name}), seeds=SEEDS)
        after = run.times >= 0.0
        rows: dict[str, list[float]] = {k: [] for k in ("closest", "dist_ok", "radius_ok",
                                                       "contacts")}
        for r, seed in enumerate(SEEDS):
            s = run_summary(run, r, settle_window=WINDOW)
            rows["closest"].append(float(run.min_distance[r][after].min()))
            rows["dist_ok"].append(float(s["dist_ok_fraction"]))
            rows["radius_ok"].append(float(s["radius_ok_fraction"]))
            rows["contacts"].append(float(s["n_contacts"]))
            print(f"{name} seed {seed}: closest {rows['closest'][-1]:.3f} m, dist_ok "
                  f"{rows['dist_ok'][-1]:.4f}, radius_ok {rows['radius_ok'][-1]:.3f}, "
                  f"contacts {s['n_contacts']}")  # fmt: skip
        figures[name] = {k: np.asarray(v) for k, v in rows.items()}
    for name in VEHICLE_NAMES[1:]:
        for key in ("closest", "dist_ok", "radius_ok", "contacts"):
            d = figures[name][key] - figures["cf21"][key]
            lo, hi = t_interval(d)
            worst = int(np.argmin(figures[name][key] if key != "contacts" else -d))
            print(f"{name} - cf21, {key}: mean {d.mean():+.4f} [{lo:+.4f}, {hi:+.4f}]; "
                  f"{name} mean {figures[name][key].mean():.4f}, cf21 mean "
                  f"{figures['cf21'][key].mean():.4f}; worst seed {SEEDS[worst]} "
                  f"({figures[name][key][worst]:.4f})")  # fmt: skip


if __name__ == "__main__":
    main()
