"""Internal: array kernels that the cost terms (:mod:`ephemeral.decision.costs`), the
selection's back end (:mod:`ephemeral.decision._selection`) and the packing study share. Not
part of the API.

The names are public within the toolkit and may change without notice; no module imports
another module's ``_name`` (``tests/ephemeral/test_internal_imports.py``). The channel order
of :func:`sum_channels` is the one the compiled selection
(:mod:`ephemeral.decision._select_kernel`) repeats, so the two back ends give the same bits.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from ephemeral.decision.costs import CostWeights

__all__ = ["barrier", "sum_channels"]

FloatArray = NDArray[np.float64]


def sum_channels(x: FloatArray) -> FloatArray:
    """Sum over the last axis in channel order (a fixed order, shared with the numba kernel).

    ``x`` is (..., K); the result is (...), zeros for K = 0.
    """
    if x.shape[-1] == 0:
        return np.zeros(x.shape[:-1])
    total = x[..., 0].copy()
    for j in range(1, x.shape[-1]):
        total += x[..., j]
    return total


def barrier(gap: FloatArray, w: CostWeights) -> FloatArray:
    """Per-channel barrier ``1 / x^2`` (Eq. 17) with the floor of ``w.separation_floor``; in
    place.

    ``gap`` (..., K), m, is consumed (overwritten) and returned, 1/m^2. ``+inf`` gives 0
    (masked channels).
    """
    x0, value, slope = w.floor_constants
    if w.separation_floor == "ramp":
        below = gap <= x0
        ramp = value + slope * (x0 - gap[below]) if below.any() else None
    np.maximum(gap, x0, out=gap)
    np.reciprocal(gap, out=gap)
    np.multiply(gap, gap, out=gap)
    if w.separation_floor == "ramp" and ramp is not None:
        gap[below] = ramp
    return gap
