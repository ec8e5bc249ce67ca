"""The M/P basis estimator alone, on range readings of your own (Sec. 2, Eqs. 4-11).

One agent among three static beacons. It holds each exploration move (Eqs. 6-9) until the
estimator writes a row, then, once the basis is ready, predicts the range change of a few
candidate displacements (Eq. 11) and compares them with the exact change of the geometry.

Run: ``python -m analysis.examples.estimator``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ephemeral.estimator import BasisEstimator

__all__ = ["BEACONS", "CANDIDATES", "main"]

#: Beacon positions, m (world frame; the agent starts at the origin).
BEACONS = np.array([[4.0, 0.0, 0.0], [0.0, 5.0, 0.0], [3.0, 3.0, 4.0]])
#: Candidate displacements from the agent's final position, m.
CANDIDATES = np.array([[0.2, 0.0, 0.0], [0.0, -0.2, 0.0], [0.1, 0.1, 0.1]])
_TICK = 1 / 17  # s, the seed's 17 Hz decision rate


def _ranges(p: np.ndarray) -> np.ndarray:
    out: np.ndarray = np.linalg.norm(BEACONS - p, axis=1)
    return out


def main(seed: int = 0) -> dict[str, Any]:
    """Explore until ready, predict, print and return the result.

    Returns
    -------
    dict
        ``ticks`` to ready, ``position`` (3,) m, ``predicted`` and ``exact`` (3 candidates, 3
        beacons) range changes in m, ``max_error`` m.
    """
    rng = np.random.default_rng(seed)
    est, p, t, ticks = BasisEstimator(n_channels=len(BEACONS)), np.zeros(3), 0.0, 0
    est.observe(t, _ranges(p), np.zeros(3))
    while not est.ready:
        move = est.exploration_action(rng)  # hold it: one draw per move
        assert move is not None
        written = False
        while not written:
            du = 0.25 * move  # a quarter of the move per tick
            p, t, ticks = p + du, t + _TICK, ticks + 1
            written = est.observe(t, _ranges(p), du)
    predicted = est.predict(CANDIDATES)  # (3 candidates, 3 beacons), m
    exact = np.stack([_ranges(p + u) - _ranges(p) for u in CANDIDATES])
    error = float(np.abs(predicted - exact).max())
    print(f"ready after {ticks} ticks ({ticks * _TICK:.2f} s), at {np.round(p, 2).tolist()} m")
    print("candidate (m)       predicted dr (m)          exact dr (m)")
    for u, a, b in zip(CANDIDATES, predicted, exact, strict=True):
        print(f"{np.round(u, 2).tolist()!s:18}  {np.round(a, 4).tolist()!s:24}  "
              f"{np.round(b, 4).tolist()}")
    print(f"largest |predicted - exact|: {error:.4f} m (first-order model, Eq. 11)")
    return {"ticks": ticks, "position": p, "predicted": predicted, "exact": exact,
            "max_error": error}


if __name__ == "__main__":
    main()
