"""Share of agent-ticks spent exploring after the switch, per seed: AERIAL-A, 15 drones, 20 s
(the bench's 15 x 1 case), seeds 1-10, each flown alone. Works in the layout before and after
``analysis.engine``, so two checkouts can be compared.

Run: ``NUMBA_NUM_THREADS=1 PYTHONPATH=CHECKOUT python papers/scripts/explore_share.py``.
"""

from __future__ import annotations

import numpy as np

try:
    from analysis.engine.config import apply_overrides, load_scenario
    from analysis.engine.loop import simulate
except ImportError:  # the layout before analysis.engine
    from analysis.config import apply_overrides, load_scenario  # type: ignore[no-redef]
    from analysis.simulate import simulate  # type: ignore[no-redef]


def main() -> None:
    over = {"timing.duration": 20.0, "timing.hover_time": 1.0, "flock.n_drones": 15}
    cfg = apply_overrides(load_scenario("aerial-a"), over)
    shares = []
    for seed in range(1, 11):
        run = simulate(cfg, seeds=[seed])
        shares.append(float(run.explored[0][run.times >= 0.0].mean()))
    print("per seed:", [round(x, 3) for x in shares], f"mean {np.mean(shares):.3f}")


if __name__ == "__main__":
    main()
