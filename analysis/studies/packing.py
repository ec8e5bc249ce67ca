"""The flock packed by exact predictions: minimum of the global-neighbourhood potential.

With a global neighbourhood and exact range predictions, every agent's cost (Eqs. 15-18, AERIAL-A)
is, up to terms that do not depend on its own position, the potential

``Phi(X) = 1 / (N - 1) * sum_{i < j} (w_coh d_ij^2 + w_sep f(d_ij - 2 r_drone - chi_sep))
+ w_tar * sum_i |x_i - target|``

so the flock's equilibria are the stationary points of Phi (``papers/decision_findings.md``). Its
minimum is the flock that a perfect estimator would settle into: the yardstick for the
compactness threshold radius_thr (Eq. 25). Positions in metres, world frame, target at the
origin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from ephemeral.decision._kernels import barrier
from ephemeral.decision.costs import CostWeights
from ephemeral.metrics import flock_radius, min_distance

__all__ = ["PackedFlock", "packed_flock"]


@dataclass(frozen=True)
class PackedFlock:
    """The best local minimum found.

    Attributes
    ----------
    positions : ndarray, shape (N, 3)
        Agent positions, m (target at the origin).
    radius : float
        Eq. 24, m.
    min_distance : float
        Eq. 22, m.
    potential : float
        Phi at the minimum (cost units).
    """

    positions: NDArray[np.float64]
    radius: float
    min_distance: float
    potential: float


def _potential(
    flat: NDArray[np.float64], n: int, w: CostWeights
) -> tuple[float, NDArray[np.float64]]:
    """Phi and its gradient for the flattened positions (3 N,)."""
    x = flat.reshape(n, 3)
    diff = x[:, None, :] - x[None, :, :]
    d = np.sqrt(np.sum(diff * diff, axis=-1) + np.eye(n))  # 1 on the diagonal, unused
    iu = np.triu_indices(n, 1)
    x0, _, slope = w.floor_constants
    gap = d - w.sep_offset
    f = barrier(gap.copy(), w)  # Eq. 17 with its floor, as the cost terms use it
    inside = gap <= x0
    outside_slope = -2.0 / np.where(inside, 1.0, gap) ** 3
    floor_slope = -slope if w.separation_floor == "ramp" else 0.0
    df = np.where(inside, floor_slope, outside_slope)
    pair = w.w_coh * d * d + w.w_sep * f
    dpair = 2.0 * w.w_coh * d + w.w_sep * df
    np.fill_diagonal(dpair, 0.0)
    scale = 1.0 / max(n - 1, 1)
    lengths = np.linalg.norm(x, axis=1)
    phi = scale * float(np.sum(pair[iu])) + w.w_tar * float(np.sum(lengths))
    unit = diff / d[..., None]
    grad = scale * np.einsum("ij,ijk->ik", dpair, unit)
    grad += w.w_tar * x / np.maximum(lengths, 1e-12)[:, None]
    return phi, grad.ravel()


def packed_flock(
    n: int, weights: CostWeights, rng: np.random.Generator, *, n_starts: int = 32
) -> PackedFlock:
    """Minimise the potential from ``n_starts`` random starts; return the lowest minimum.

    Parameters
    ----------
    n : int
        Flock size |D|, >= 2.
    weights : CostWeights
        Cost weights (AERIAL-A terms).
    rng : numpy.random.Generator
        Source of the random starts (uniform in a cube of side 2 n^(1/3) m at the target).
    n_starts : int
        Number of starts, >= 1.

    Raises
    ------
    ValueError
        If ``n < 2`` or ``n_starts < 1``.

    Examples
    --------
    >>> p = packed_flock(2, CostWeights(w_tar=0.0), np.random.default_rng(0), n_starts=2)
    >>> round(p.min_distance, 2)  # d_eq of the pair potential
    2.58
    """
    if n < 2:
        raise ValueError(f"n must be >= 2 drones, got {n}")
    if n_starts < 1:
        raise ValueError(f"n_starts must be >= 1, got {n_starts}")
    best: PackedFlock | None = None
    half = float(np.cbrt(n))
    for _ in range(n_starts):
        start = rng.uniform(-half, half, size=(n, 3))
        res = minimize(_potential, start.ravel(), args=(n, weights), jac=True, method="L-BFGS-B",
                       options={"maxiter": 5000, "gtol": 1e-9})
        pos = res.x.reshape(n, 3)
        if best is None or res.fun < best.potential:
            best = PackedFlock(pos, float(flock_radius(pos)), float(min_distance(pos)),
                               float(res.fun))
    assert best is not None
    return best
