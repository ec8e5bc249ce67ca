"""``python -m analysis demo``: one agent learns a basis among static neighbours.

The agent starts with empty M and P, flies the estimator's exploration moves (seed Eqs. 6-9) in
small increments with exact odometry and noiseless ranges, and once M is a basis predicts the
range change of every candidate move (Eqs. 10-11, candidate set Eq. 26) and compares it with the
exact geometry.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ephemeral.decision.candidates import candidate_set
from ephemeral.estimator import BasisEstimator, EstimatorParams

__all__ = ["run_demo"]


def run_demo(seed: int = 0, *, n_neighbours: int = 4, increments: int = 10) -> dict[str, Any]:
    """Explore until ready, then report the prediction error over the candidate set.

    Returns
    -------
    dict
        Exploration moves flown, |det M|, cond(M), and the RMS / max error of the predicted
        range changes (m) against the exact ones for the 157 candidates of the authors' grid.
    """
    rng = np.random.default_rng(seed)
    params = EstimatorParams(w_expl=0.4)  # longer than s_thr, so an exact move writes a row
    directions = rng.standard_normal((n_neighbours + 1, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    sources = directions * rng.uniform(2.0, 4.0, (n_neighbours + 1, 1))  # neighbours + target, m

    def ranges(p: np.ndarray) -> np.ndarray:
        return np.asarray(np.linalg.norm(sources - p, axis=1), dtype=np.float64)

    est = BasisEstimator(n_channels=n_neighbours + 1, params=params)
    p, t = np.zeros(3), 0.0
    est.observe(t, ranges(p), np.zeros(3))
    moves = 0
    while not est.ready and moves < 20:
        move = est.exploration_action(rng)
        assert move is not None
        moves += 1
        for _ in range(increments):
            t += 0.02
            p = p + move / increments
            est.observe(t, ranges(p), move / increments)
    cands = candidate_set(0.07, 6)
    predicted = est.predict(cands)
    exact = np.linalg.norm(sources[None] - (p + cands)[:, None], axis=-1) - ranges(p)[None]
    err = predicted - exact
    m = est.M
    return {
        "seed": seed,
        "exploration_moves": moves,
        "ready": bool(est.ready),
        "abs_det_M": float(abs(np.linalg.det(m))),
        "cond_M": float(np.linalg.cond(m)),
        "n_candidates": int(cands.shape[0]),
        "rms_error_m": float(np.sqrt(np.mean(err**2))),
        "max_error_m": float(np.max(np.abs(err))),
        "note": "error is the curvature of the range field over moves up to 0.42 m (no noise)",
    }
