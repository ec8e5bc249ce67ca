"""The graded shield with each neighbour's class inferred from the shared range.

:func:`neighbour_classes` bounds the class a neighbour can be using from this agent's reading
of it; :func:`shield_inferred` charges each neighbour that class's stop length instead of the
top one. :func:`class_bound`, :func:`inferred_window`, :func:`check_seen` and
:func:`check_ahead` are shared with :mod:`ephemeral.shield.escape` (helpers of this package,
not exported by it).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ephemeral.errors import ShapeError
from ephemeral.shield import _kernel
from ephemeral.shield._fastpath import use_kernel
from ephemeral.shield.graded import check_graded_inputs, graded_go
from ephemeral.shield.params import ShieldParams

__all__ = ["neighbour_classes", "shield_inferred"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]


def neighbour_classes(ranges: FloatArray, params: ShieldParams) -> IntArray:
    """The highest class each neighbour can be using, from this agent's reading of it.

    With ``x`` a reading and ``N(y)`` the number of classes c >= 1 with ``L_c <= y``, let
    ``K(x)`` be the smallest k in 0 .. n with ``N(x - e - dist_thr - L_k) <= k``. ``K`` does
    not decrease with x. The rule of :func:`shield_inferred` charges a neighbour read at x
    at least ``L_(K(x + 2e))`` and so goes with a class of at most
    ``N(x - e - dist_thr - L_(K(x))) <= K(x)`` (the definition of K). The two readings of a
    pair differ by at most ``2 e`` (assumption A1), so a neighbour that this agent reads at
    ``r~`` reads it at most at ``r~ + 2e`` and uses a class of at most ``K(r~ + 2e)``, the
    value returned. Both agents of every pair run the same rule with the same parameters.

    Parameters
    ----------
    ranges : (B, H) float
        Measured neighbour ranges, m (NaN: missing, no bound: class n).
    params : ShieldParams
        Graded, with ``rest_length``.

    Returns
    -------
    (B, H) int
        0 .. n.

    Examples
    --------
    >>> p = ShieldParams(dist_thr=0.3, range_error=0.0, caps=(0.05, 0.2),
    ...                  stop_lengths=(0.1, 0.3), memory=2, infer=True, rest_length=0.05)
    >>> neighbour_classes(np.array([[0.44, 0.45, 0.69, 0.71, np.nan]]), p).tolist()
    [[0, 1, 1, 2, 2]]
    """
    r = np.asarray(ranges, dtype=np.float64)
    return class_bound(r + 2.0 * params.range_error, params)


def class_bound(x: FloatArray, params: ShieldParams) -> IntArray:
    """``K(x)`` of :func:`neighbour_classes` (no shift), n where x is NaN."""
    # K(x) >= k + 1 iff N(x - e - dist_thr - L_j) > j for every j <= k, and N(. - L_j) > j
    # iff x >= dist_thr + e + L_(j+1) + L_j (the thresholds grow with c): the breaks; NaN
    # sorts last, so a missing reading gets n
    return np.searchsorted(params.class_breaks, x, side="right").astype(np.intp)


def shield_inferred(
    ranges: FloatArray, setpoint: FloatArray, recent: IntArray, seen: IntArray,
    params: ShieldParams, ahead: BoolArray | None = None,
) -> tuple[FloatArray, BoolArray, IntArray, IntArray]:  # fmt: skip
    """The graded shield with each neighbour's class inferred from the shared range.

    As :func:`shield_graded`, but a neighbour's stop path is not charged at the top class.
    Per neighbour h, with reading ``x_h`` (NaN: missing):

    * ``c_h`` = :func:`neighbour_classes` of ``x_h`` (``K(x_h + 2e)``), the highest class
      the neighbour can be using this tick; with ``give_way``, 0 for a neighbour that gives
      way to this agent (``ahead`` False) while ``x_h + 2e < give_way_range``;
    * ``hat_h = L_(w_h)``, ``w_h`` the highest ``c_h`` of the last ``memory`` ticks (this one
      included; -1 in the record, an unknown neighbour, counts as n).

    The agent goes with the largest own class c' such that every reading is present,
    ``x_h - e >= dist_thr + L_c' + hat_h`` and ``c' <= K(x_h)``; with ``give_way`` it stops
    while a neighbour it gives way to (``ahead`` True) is read below ``give_way_range``.

    Why it is safe (assumptions A1, A2g with class 0 (``rest_length``), A3, A4 of
    :func:`shield_graded`). *Inference*: a neighbour j's own class at a tick is at most
    ``K`` of its reading of this agent i, ``y <= x + 2e`` (A1), and K does not decrease, so
    it is at most ``K(x + 2e)``; with ``give_way``, if j gives way to i and
    ``x + 2e < give_way_range``, then ``y < give_way_range`` and j has stopped. So each of
    j's set-points of ticks ``k - m + 1 .. k`` has a class <= w_h, and by A2g its path from
    ``t_k`` on, if it stops, is at most ``hat_h``. *Separation*: let k be the last tick up to
    t at which i or j went, say i with own class c'. Then
    ``r_ij(t_k) >= dist_thr + L_c' + hat_j``; from ``t_k`` on i flies at most ``L_c'`` and j
    at most ``hat_j``, so ``r_ij(t) >= dist_thr``.
    :func:`analysis.formal.shield_proofs.inferred_separation` checks the induction with z3.

    What it frees: every ``hat_h <= L_n`` and ``K(x_h)`` is never below the class
    :func:`shield_graded` affords, so no agent that rule lets go is stopped (without
    ``give_way``'s stops, which that rule makes too). ``K`` is the least k with
    ``N(x - e - dist_thr - L_k) <= k``, so without ``give_way`` the cap ``c' <= K(x_h)`` never
    binds, and an agent whose readings stay at x goes with class ``K(x) - 1`` or ``K(x)``:
    class c needs about ``dist_thr + e + 2 L_c`` (``shield_graded``: ``dist_thr + e + L_c +
    L_n``). Below ``give_way_range`` both agents of a pair stop for each other; with
    ``give_way`` the one that does not give way moves again once it has read the other in
    that band for ``memory`` ticks, from ``dist_thr + e + L_0 + L_1`` on (with ``e = 0``).

    With numba installed the validated call runs as one compiled pass
    (:mod:`ephemeral.shield._kernel`) with the same bits as the array form.

    Parameters
    ----------
    ranges, setpoint, recent, params
        As :func:`shield_graded` (``params`` with ``infer`` and ``rest_length``).
    seen : (B, memory - 1, H) int
        The ``c_h`` of the last ``memory - 1`` ticks, oldest first (zeros at the switch-on:
        every drone at rest, assumption A3; -1 where the neighbour is unknown, e.g. a channel
        that changed neighbour).
    ahead : (B, H) bool or None
        With ``give_way``: True for the neighbours this agent gives way to (a lower flock
        index). Unused without ``give_way``.

    Returns
    -------
    setpoint, stopped, recent
        As :func:`shield_graded`, but every agent whose set-point is zero counts as stopped
        (its controller then treats the tick as a stop, e.g. ``reset_on_stop``; the stop
        lengths of a class-0 window, ``rest_length``, assume that).
    seen : (B, memory - 1, H) int
        The record for the next tick.

    Raises
    ------
    ShapeError
        As :func:`shield_graded`, ``seen`` not (B, memory - 1, H) or ``ahead`` not (B, H)
        bool.
    ValueError
        ``params`` without ``infer``, classes outside 0 .. n (-1 .. n in ``seen``), or
        ``give_way`` without ``ahead``.

    Examples
    --------
    >>> p = ShieldParams(dist_thr=0.3, range_error=0.0, caps=(0.05, 0.2),
    ...                  stop_lengths=(0.1, 0.3), memory=2, infer=True, rest_length=0.05)
    >>> q, stopped, rec, seen = shield_inferred(np.array([[0.46], [0.5], [0.9]]),
    ...     np.full((3, 3), 0.2), np.zeros((3, 1), int), np.zeros((3, 1, 1), int), p)
    >>> np.round(np.linalg.norm(q, axis=1), 3).tolist(), seen.ravel().tolist()
    ([0.0, 0.05, 0.2], [1, 1, 2])
    """
    if not params.infer:
        raise ValueError("shield_inferred needs ShieldParams with infer=True")
    r, q, rec, _ = check_graded_inputs(ranges, setpoint, recent, params)
    old = np.asarray(seen)
    check_seen(old, r.shape, params)
    if params.give_way:
        check_ahead(ahead, r.shape)
    if use_kernel(r.shape[0]):
        return _inferred_compiled(r, q, rec, old, params, ahead)
    return _inferred_numpy(r, q, rec, old, params, ahead)



def _inferred_compiled(
    r: FloatArray, q: FloatArray, rec: IntArray, old: IntArray, params: ShieldParams,
    ahead: BoolArray | None,
) -> tuple[FloatArray, BoolArray, IntArray, IntArray]:  # fmt: skip
    """:func:`_inferred_numpy` by the compiled pass, on validated inputs (the same bits)."""
    b, h = r.shape
    m1 = params.memory - 1
    a = np.asarray(ahead) if params.give_way else np.zeros((b, h), dtype=np.bool_)
    out = (
        np.empty((b, 3)), np.empty(b, dtype=np.bool_), np.empty((b, m1), dtype=np.intp),
        np.empty((b, m1, h), dtype=np.intp),
    )  # fmt: skip
    tables = (params.class_breaks, params.class_thresholds, np.asarray(params.caps, dtype=float))
    flags = np.array([params.give_way, params.escape_wait is not None], dtype=np.intp)
    scalars = np.array([params.range_error, params.give_way_range])
    kernel, _ = _kernel.get_kernels()
    kernel(
        np.ascontiguousarray(r), np.ascontiguousarray(q), np.linalg.norm(q, axis=1),
        np.ascontiguousarray(rec, dtype=np.intp), np.ascontiguousarray(old, dtype=np.intp),
        np.ascontiguousarray(a), tables, flags, scalars, out,
    )  # fmt: skip
    return out



def _inferred_numpy(
    r: FloatArray, q: FloatArray, rec: IntArray, old: IntArray, params: ShieldParams,
    ahead: BoolArray | None,
) -> tuple[FloatArray, BoolArray, IntArray, IntArray]:  # fmt: skip
    """The array form of :func:`shield_inferred` on validated inputs (the reference)."""
    caps = np.asarray(params.caps, dtype=np.float64)
    now, window, n_free = inferred_window(r, old, params, ahead)
    # r >= dist_thr + e + L_c' + hat, summed in the order of ShieldParams.free_ranges (so
    # that with hat = L_n the thresholds are shield_graded's to the bit); NaN affords nothing
    need = params.class_thresholds[window]  # (B, H, n)
    afford = np.sum(r[..., None] >= need, axis=2).min(axis=1, initial=caps.size)
    n_free = np.minimum(n_free, afford).astype(np.intp)
    q_out, stopped, new_rec = graded_go(n_free, q, rec, caps)
    stopped = stopped | ~np.any(q_out != 0.0, axis=1)  # a zero set-point is a stop (A2g, reset)
    new_seen = np.concatenate([old[:, 1:], now[:, None, :]], axis=1) if old.shape[1] else old
    return q_out, stopped, new_rec, np.asarray(new_seen, dtype=np.intp)


def inferred_window(
    r: FloatArray, old: IntArray, params: ShieldParams, ahead: BoolArray | None
) -> tuple[IntArray, IntArray, IntArray]:
    """This tick's recorded class bound per neighbour (B, H), the window's (B, H), and the
    highest own class each agent may use (B,): K of its readings, 0 when it must give way."""
    n = len(params.class_lengths) - 1
    now = neighbour_classes(r, params)
    # an agent's own class never exceeds K of its readings: its neighbours' inference holds
    n_free = class_bound(r, params).min(axis=1, initial=n)
    if params.give_way:
        band = r + 2.0 * params.range_error < params.give_way_range  # NaN compares False
        yields = ~check_ahead(ahead, r.shape)
        now = np.where(yields & band, 0, now)  # such a neighbour stops (the rule below)
        held = ~yields & ~(r >= params.give_way_range)
        n_free = np.where(np.any(held, axis=1), 0, n_free)
        if params.escape_wait is not None:  # a neighbour this agent stops for may escape
            now = np.where(held, np.maximum(now, 1), now)
    top = np.where(old < 0, n, old).max(axis=1, initial=0)  # -1: unknown, class n
    return now, np.maximum(now, top), n_free


def check_seen(old: IntArray, shape: tuple[int, ...], params: ShieldParams) -> None:
    """``seen`` must be integer (B, memory - 1, H) with classes in -1 .. n."""
    b, h = shape
    if old.shape != (b, params.memory - 1, h) or not np.issubdtype(old.dtype, np.integer):
        raise ShapeError(
            f"seen must be integer with shape ({b}, {params.memory - 1}, {h}), found "
            f"{old.dtype} {old.shape}"
        )
    n = len(params.caps or ())
    if old.size and (old.min() < -1 or old.max() > n):
        raise ValueError(f"seen classes must lie in -1 .. {n} (-1: unknown)")


def check_ahead(ahead: BoolArray | None, shape: tuple[int, ...]) -> BoolArray:
    if ahead is None:
        raise ValueError("give_way needs ahead, the neighbours each agent gives way to")
    a = np.asarray(ahead)
    if a.shape != shape or a.dtype != np.bool_:
        raise ShapeError(f"ahead must be bool with shape {shape}, found {a.dtype} {a.shape}")
    return a
