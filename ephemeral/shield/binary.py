"""The binary shield: stop unless every neighbour is beyond ``free_range`` (A1-A4).

The rule and its safety argument are in :mod:`ephemeral.shield`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ephemeral.errors import ShapeError
from ephemeral.shield.params import ShieldParams

__all__ = ["shield_free", "shield_setpoint"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def shield_free(ranges: FloatArray, params: ShieldParams) -> BoolArray:
    """Which agents may move: every neighbour range present and at least ``free_range``.

    Parameters
    ----------
    ranges : (B, H) float
        Measured neighbour ranges, m; NaN where a reading is missing (the worst case: the
        neighbour may be anywhere, so the agent is not free).
    params : ShieldParams

    Returns
    -------
    (B,) bool

    Raises
    ------
    ShapeError
        ``ranges`` is not two-dimensional.

    Examples
    --------
    >>> p = ShieldParams(range_error=0.0, braking_distance=0.0, speed_limit=1.0, tick=0.1)
    >>> shield_free(np.array([[0.49, 3.0], [0.49, np.nan], [0.47, 3.0]]), p).tolist()
    [True, False, False]
    """
    r = np.asarray(ranges, dtype=np.float64)
    if r.ndim != 2:
        raise ShapeError(f"ranges must have shape (B, H), found {r.shape}")
    # NaN compares False: a missing reading never frees an agent
    return np.asarray(np.all(r >= params.free_range, axis=1), dtype=np.bool_)


def shield_setpoint(
    ranges: FloatArray, setpoint: FloatArray, params: ShieldParams
) -> tuple[FloatArray, BoolArray]:
    """The shielded set-point: capped at ``max_step``, zero unless the agent is free.

    Parameters
    ----------
    ranges : (B, H) float
        Measured neighbour ranges, m (NaN: missing); not the target or obstacle channels.
    setpoint : (B, 3) float
        The chosen displacement set-points, m, odometry frame.
    params : ShieldParams

    Returns
    -------
    setpoint : (B, 3) float
        m, odometry frame; a new array.
    stopped : (B,) bool
        Agents the shield stopped.

    Raises
    ------
    ShapeError
        ``setpoint`` is not (B, 3) for the B rows of ``ranges``.

    Examples
    --------
    >>> p = ShieldParams(range_error=0.0, braking_distance=0.0, speed_limit=1.0, tick=0.1,
    ...                  max_step=0.1)
    >>> q, stopped = shield_setpoint(np.array([[3.0], [0.3]]), np.full((2, 3), 0.2), p)
    >>> np.round(np.linalg.norm(q, axis=1), 3).tolist(), stopped.tolist()
    ([0.1, 0.0], [False, True])
    """
    free = shield_free(ranges, params)
    q = np.asarray(setpoint, dtype=np.float64)
    if q.shape != (free.shape[0], 3):
        raise ShapeError(f"setpoint must have shape ({free.shape[0]}, 3), found {q.shape}")
    if params.max_step is not None:
        norm = np.linalg.norm(q, axis=1, keepdims=True)
        scale = np.minimum(1.0, params.max_step / np.maximum(norm, np.finfo(float).tiny))
        q = q * scale
    return np.where(free[:, None], q, 0.0), ~free
