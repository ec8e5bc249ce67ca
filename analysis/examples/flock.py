"""A small closed-loop flight through the library API (no command line).

Three simulated Crazyflies of the ``aerial-a`` scenario fly the closed-loop method for 8 s
around a static target: :func:`analysis.engine.config.load_scenario`,
:func:`analysis.engine.config.apply_overrides`, then :func:`analysis.engine.loop.simulate`
with the numpy physics backend (no compile). It prints the closest approach between two
drones against the collision threshold, the flock's final distance to the target, and how
many drones have a ready basis.

Run: ``python -m analysis.examples.flock``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate

__all__ = ["OVERRIDES", "main"]

#: The config keys this example changes from the ``aerial-a`` scenario.
OVERRIDES = {"flock.n_drones": 3, "timing.duration": 8.0}


def main(seed: int = 0) -> dict[str, Any]:
    """Fly, print and return the headline figures.

    Returns
    -------
    dict
        ``min_distance`` (m, over the flight), ``dist_thr`` (m), ``final_target_distance``
        (m, centroid to target at the end), ``ready`` (drones with a ready basis at the end),
        ``n_drones``, ``duration`` (s) and the :class:`~analysis.engine.results.FlockRun`.
    """
    cfg = apply_overrides(load_scenario("aerial-a"), OVERRIDES)
    run = simulate(cfg, seeds=[seed], progress=False, backend="numpy")
    centroid = run.positions[0, -1].mean(axis=0)
    result = {
        "min_distance": float(np.min(run.min_distance[0])),
        "dist_thr": float(run.dist_thr),
        "final_target_distance": float(np.linalg.norm(centroid - run.targets[-1])),
        "ready": int(run.ready[0, -1].sum()),
        "n_drones": int(run.positions.shape[2]),
        "duration": float(run.times[-1]),
        "run": run,
    }
    print(f"{result['n_drones']} drones, scenario aerial-a, {result['duration']:.1f} s after "
          f"the switch-on, seed {seed}")
    print(f"closest approach {result['min_distance']:.2f} m (collision threshold "
          f"{result['dist_thr']:.2f} m)")
    print(f"centroid to target at the end {result['final_target_distance']:.2f} m; "
          f"{result['ready']} of {result['n_drones']} drones have a ready basis")
    return result


if __name__ == "__main__":
    main()
