"""Neighbourhoods H_i from measured ranges: metric (Eq. 14) and topological (k nearest).

Both take the measured neighbour ranges ``(..., H)`` (NaN = not measured, never a member)
and return a boolean mask of the same shape; they are recomputed every step.
"""

from __future__ import annotations

from typing import Final, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.choices import choices
from ephemeral.errors import ShapeError, as_float_array

__all__ = ["NEIGHBOURHOODS", "Neighbourhood", "metric_neighbourhood", "topological_neighbourhood"]

#: The neighbourhood rule H_i: every measured neighbour, those closer than r_H (Eq. 14) or
#: the k nearest (:class:`ephemeral.agent.AgentPolicy`, ``neighbourhood``).
Neighbourhood = Literal["global", "metric", "topological"]
NEIGHBOURHOODS: Final = choices(Neighbourhood)


def _ranges(ranges: ArrayLike) -> NDArray[np.float64]:
    r = as_float_array("ranges", ranges)
    if r.ndim < 1:
        raise ShapeError(f"ranges must have shape (..., H), found {r.shape}")
    return r


def metric_neighbourhood(ranges: ArrayLike, r_h: float = float("inf")) -> NDArray[np.bool_]:
    """Metric neighbourhood, Eq. 14: ``j in H_i`` when ``d_ij < r_H``.

    Parameters
    ----------
    ranges : array_like, shape (..., H)
        Measured ranges to the other agents, m; NaN = not measured.
    r_h : float
        Neighbourhood radius r_H, m (> 0); default ``inf`` (global neighbourhood, as in the
        seed's experiments).

    Returns
    -------
    ndarray of bool, shape (..., H)

    Raises
    ------
    ValueError
        If ``r_h`` is not positive (or NaN).

    Examples
    --------
    >>> metric_neighbourhood([1.0, 4.0, float("nan")], r_h=3.0).tolist()
    [True, False, False]
    """
    r = _ranges(ranges)
    if not r_h > 0.0:
        raise ValueError(f"r_h must be > 0, got {r_h}")
    with np.errstate(invalid="ignore"):
        return np.asarray(np.isfinite(r) & (r < r_h), dtype=np.bool_)


def topological_neighbourhood(ranges: ArrayLike, k: int) -> NDArray[np.bool_]:
    """Topological neighbourhood (after Ballerini et al. 2008): the k nearest by measured range.

    Ties are broken by channel order (lower index first). When fewer than k ranges are
    known, all known channels are members.

    Parameters
    ----------
    ranges : array_like, shape (..., H)
        Measured ranges, m; NaN = not measured.
    k : int
        Number of neighbours (>= 1).

    Returns
    -------
    ndarray of bool, shape (..., H)

    Raises
    ------
    ValueError
        If ``k < 1`` or not an integer.

    Examples
    --------
    >>> topological_neighbourhood([3.0, 1.0, 2.0, float("nan")], k=2).tolist()
    [False, True, True, False]
    """
    r = _ranges(ranges)
    if isinstance(k, bool) or int(k) != k or k < 1:
        raise ValueError(f"k must be an integer >= 1, got {k!r}")
    known = np.isfinite(r)
    order = np.argsort(np.where(known, r, np.inf), axis=-1, kind="stable")
    rank = np.empty_like(order)
    positions = np.broadcast_to(np.arange(r.shape[-1]), order.shape)
    np.put_along_axis(rank, order, positions, axis=-1)
    return np.asarray(known & (rank < int(k)), dtype=np.bool_)
