"""Neighbour channels that change over time: which neighbour each range channel carries.

In a large flock an agent hears only a few neighbours (a sensing range, a radio that keeps
a bounded number of links). Its neighbour channels are then ``c`` slots, each carrying one
neighbour's identity or none (-1). :func:`assign_channels` keeps a neighbour in its slot for
as long as it stays among the heard ones (so what the estimator learned about it stays
valid) and puts newly heard neighbours into the free slots; a slot whose identity changes
must be forgotten by the estimator (:func:`ephemeral.estimator.forget_channels`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import ShapeError

__all__ = ["assign_channels"]

IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


def _ids(name: str, value: ArrayLike) -> IntArray:
    arr = np.asarray(value)
    if arr.ndim != 2:
        raise ShapeError(f"{name} must have shape (B, c), found {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{name} must hold integer identities (-1 = none), found {arr.dtype}")
    if np.any(arr < -1):
        raise ValueError(f"{name} must hold identities >= 0 or -1 (none)")
    return arr.astype(np.intp, copy=False)


def assign_channels(current: ArrayLike, heard: ArrayLike) -> tuple[IntArray, BoolArray]:
    """Slots of the neighbours heard now, keeping each known neighbour in its slot.

    Parameters
    ----------
    current : (B, c) array_like of int
        Identity carried by each agent's slot before this reading; -1 = empty.
    heard : (B, m) array_like of int
        The neighbours heard now, in order of preference (nearest first), -1 padded at the
        end; ``m <= c`` and no identity twice in a row.

    Returns
    -------
    slots : (B, c) ndarray of int
        A heard neighbour that was in a slot stays in it; the others fill the free slots in
        slot order, in their order of preference; a slot whose neighbour is no longer heard
        and that no new neighbour takes becomes -1.
    changed : (B, c) ndarray of bool
        Slots whose identity changed (joined, left or replaced): the channels to forget.

    Raises
    ------
    ShapeError
        If the arrays are not 2-D, their batch sizes differ, or ``m > c``.
    ValueError
        Non-integer or negative (other than -1) identities, or an identity heard twice.

    Examples
    --------
    >>> slots, changed = assign_channels([[7, 3, -1]], [[3, 5, -1]])
    >>> slots.tolist(), changed.tolist()
    ([[5, 3, -1]], [[True, False, False]])
    """
    cur, new = _ids("current", current), _ids("heard", heard)
    b, c = cur.shape
    if new.shape[0] != b or new.shape[1] > c:
        raise ShapeError(f"heard must have shape ({b}, m) with m <= {c}, found {new.shape}")
    present = new >= 0
    same = (new[:, :, None] == new[:, None, :]) & present[:, :, None]
    if np.any(same.sum(axis=2) > 1):
        raise ValueError("heard must not name a neighbour twice for one agent")
    # (B, m, c): heard neighbour j is the one in slot s
    in_slot = (new[:, :, None] == cur[:, None, :]) & present[:, :, None]
    kept = in_slot.any(axis=1)  # (B, c) slots whose neighbour is still heard
    joining = present & ~in_slot.any(axis=2)  # (B, m) heard but in no slot
    free = ~kept
    # the r-th joining neighbour takes the r-th free slot (stable orders)
    free_order = np.argsort(~free, axis=1, kind="stable")
    join_order = np.argsort(~joining, axis=1, kind="stable")
    n_join = joining.sum(axis=1)
    slots = np.where(kept, cur, -1)
    rows = np.arange(b)[:, None]
    rank = np.arange(new.shape[1])[None, :]
    take = rank < n_join[:, None]  # n_join <= number of free slots since m <= c
    target = free_order[:, : new.shape[1]]
    slots[rows, target] = np.where(
        take, new[rows, join_order], slots[rows, target]
    )
    return slots, slots != cur
