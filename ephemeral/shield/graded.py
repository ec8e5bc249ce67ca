"""The graded shield: the largest set-point class each agent can afford (A2g).

:func:`shield_graded` is the rule; :func:`check_graded_inputs` and :func:`graded_go` are the
validation and the go step that the inferred rule and the escape share (helpers of this
package, not exported by it). The safety argument is in :mod:`ephemeral.shield`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ephemeral.errors import ShapeError
from ephemeral.shield.params import ShieldParams

__all__ = ["shield_graded"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]


def shield_graded(
    ranges: FloatArray, setpoint: FloatArray, recent: IntArray, params: ShieldParams
) -> tuple[FloatArray, BoolArray, IntArray]:
    """The graded shield: the largest cap each agent can afford, zero if none (A2g).

    Parameters
    ----------
    ranges : (B, H) float
        Measured neighbour ranges, m (NaN: missing, which stops the agent).
    setpoint : (B, 3) float
        The chosen displacement set-points, m, odometry frame.
    recent : (B, memory - 1) int
        Classes (0 .. n; 0 the zero set-point) of each agent's last ``memory - 1`` set-points,
        oldest first (zeros at the switch-on: at rest, assumption A3).
    params : ShieldParams
        With ``caps`` and ``stop_lengths``.

    Returns
    -------
    setpoint : (B, 3) float
        m, odometry frame; a new array.
    stopped : (B,) bool
        Agents that could afford no class and command zero.
    recent : (B, memory - 1) int
        The record for the next tick (this tick's class appended, the oldest dropped).

    Raises
    ------
    ShapeError
        ``ranges`` not (B, H), ``setpoint`` not (B, 3) or ``recent`` not (B, memory - 1).
    ValueError
        ``params`` without the graded rule, or classes in ``recent`` outside 0 .. n.

    Examples
    --------
    >>> p = ShieldParams(dist_thr=0.3, range_error=0.0, caps=(0.05, 0.2),
    ...                  stop_lengths=(0.1, 0.3), memory=2)
    >>> q, stopped, rec = shield_graded(np.array([[0.95], [0.75], [0.5]]),
    ...                                 np.full((3, 3), 0.2), np.zeros((3, 1), int), p)
    >>> np.round(np.linalg.norm(q, axis=1), 3).tolist(), stopped.tolist(), rec.ravel().tolist()
    ([0.2, 0.05, 0.0], [False, False, True], [2, 1, 0])
    """
    if params.caps is None:
        raise ValueError("shield_graded needs ShieldParams with caps and stop_lengths")
    r, q, rec, caps = check_graded_inputs(ranges, setpoint, recent, params)
    # NaN compares False: a missing reading affords no class
    n_free = np.sum(r[:, :, None] >= params.free_ranges, axis=2).min(axis=1, initial=caps.size)
    return graded_go(n_free, q, rec, caps)


def check_graded_inputs(
    ranges: FloatArray, setpoint: FloatArray, recent: IntArray, params: ShieldParams
) -> tuple[FloatArray, FloatArray, IntArray, FloatArray]:
    """Validated ``ranges`` (B, H), ``setpoint`` (B, 3), ``recent`` (B, m - 1) and caps."""
    if params.caps is None:
        raise ValueError("the graded shield needs ShieldParams with caps and stop_lengths")
    r = np.asarray(ranges, dtype=np.float64)
    if r.ndim != 2:
        raise ShapeError(f"ranges must have shape (B, H), found {r.shape}")
    b, caps = r.shape[0], np.asarray(params.caps, dtype=np.float64)
    q = np.asarray(setpoint, dtype=np.float64)
    if q.shape != (b, 3):
        raise ShapeError(f"setpoint must have shape ({b}, 3), found {q.shape}")
    rec = np.asarray(recent)
    if rec.shape != (b, params.memory - 1) or not np.issubdtype(rec.dtype, np.integer):
        raise ShapeError(
            f"recent must be integer with shape ({b}, {params.memory - 1}), found "
            f"{rec.dtype} {rec.shape}"
        )
    if rec.size and (rec.min() < 0 or rec.max() > caps.size):
        raise ValueError(f"recent classes must lie in 0 .. {caps.size}")
    return r, q, rec, caps


def graded_go(
    n_free: IntArray, q: FloatArray, rec: IntArray, caps: FloatArray
) -> tuple[FloatArray, BoolArray, IntArray]:
    """Go with the largest affordable class ``n_free`` (B,) if the own record allows it."""
    held = rec.max(axis=1, initial=0)  # own class before this tick's set-point
    go = n_free >= np.maximum(held, 1)
    norm = np.linalg.norm(q, axis=1)
    cap = caps[np.maximum(n_free, 1) - 1]
    q = q * np.minimum(1.0, cap / np.maximum(norm, np.finfo(float).tiny))[:, None]
    q = np.where(go[:, None], q, 0.0)
    length = np.minimum(norm, cap)
    cls = np.where(go & (norm > 0.0), np.searchsorted(caps, length, side="left") + 1, 0)
    new_rec = np.concatenate([rec[:, 1:], cls[:, None]], axis=1) if rec.shape[1] else rec
    return q, ~go, np.asarray(new_rec, dtype=np.intp)
