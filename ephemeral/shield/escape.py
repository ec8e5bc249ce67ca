"""The escape from a stop that no class can leave: one short move after W still ticks.

:func:`shield_escape` runs after :func:`ephemeral.shield.shield_inferred` with ``give_way``
and ``escape_wait``; its safety argument is in its docstring.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ephemeral.errors import ShapeError
from ephemeral.shield import _kernel
from ephemeral.shield._fastpath import use_kernel
from ephemeral.shield.graded import check_graded_inputs
from ephemeral.shield.inferred import check_ahead, check_seen, class_bound, inferred_window
from ephemeral.shield.params import ShieldParams

__all__ = ["shield_escape"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]


def shield_escape(
    ranges: FloatArray, chosen: FloatArray,
    shielded: tuple[FloatArray, BoolArray, IntArray], seen: IntArray,
    counts: tuple[IntArray, IntArray], params: ShieldParams, ahead: BoolArray,
) -> tuple[FloatArray, BoolArray, IntArray, tuple[IntArray, IntArray]]:  # fmt: skip
    """The escape from a stop no class can leave: one short move after W still ticks.

    Below ``dist_thr + e + L_0 + L_1`` no agent of a pair can move under
    :func:`shield_inferred`, even with ``give_way``. But an agent that has stood still for W
    ticks flies at most ``R`` from then on (``escape_rest``), and one that commands a
    set-point of length s after W still ticks at most ``g s + R`` (``escape_gain``;
    assumption A2g in its superposition form, :func:`dynamics.control_design.escape_bounds`).
    So an agent i that :func:`shield_inferred` stopped *escapes*, with its chosen move
    shortened to ``s = min(s_1, min_h (x_h - e - dist_thr - hat'_h - R) / g) > 0``, when:

    * its own set-points of the last W ticks were zero (``counts[0] >= W``);
    * no neighbour it gives way to is read below ``give_way_range`` (it is not held);
    * every reading is present, and each neighbour either gives way to i and has been read
      with ``x + 2e < give_way_range`` at this tick and the W - 1 before (so it has stood
      still for W ticks: ``hat' = R``), or is charged its ``hat`` of :func:`shield_inferred`
      and allows class 1 (``K(x_h) >= 1``, so its inference of i holds; a neighbour that
      gives way to i and reads i in the band records class 1 for it instead).

    Why it is safe: for each pair, at the escape tick ``r >= dist_thr + (g s + R) + hat'``
    and each side's bound holds from then on, as in :func:`shield_inferred`; a neighbour
    that escapes at the same tick is charged at least ``L_1`` (its record of class 1), which
    covers its escape since ``g s_1 + R <= L_1`` (checked by :class:`ShieldParams`). Escapes
    of one agent are at least W + 1 ticks apart.

    With numba installed the validated call runs as one compiled pass
    (:mod:`ephemeral.shield._kernel`) with the same bits as the array form.

    Parameters
    ----------
    ranges : (B, H) float
        Neighbour readings, m (NaN: missing).
    chosen : (B, 3) float
        The set-points before the shield, m, odometry frame.
    shielded : (setpoint (B, 3), stopped (B,), recent (B, memory - 1))
        :func:`shield_inferred`'s result for this tick.
    seen : (B, memory - 1, H) int
        The record :func:`shield_inferred` was given this tick (before its update).
    counts : (quiet (B,), band (B, H)) int
        Ticks before this one with a zero own set-point, and with that neighbour giving way
        in the band, in a row (both capped at W; zeros at the switch-on).
    params : ShieldParams
        With ``escape_wait``.
    ahead : (B, H) bool
        The neighbours each agent gives way to.

    Returns
    -------
    setpoint : (B, 3) float
    stopped : (B,) bool
        Stopped and not escaping.
    recent : (B, memory - 1) int
        With class 1 for this tick of the agents that escape.
    counts : (quiet (B,), band (B, H)) int
        For the next tick.

    Raises
    ------
    ValueError
        ``params`` without ``escape_wait``, or classes out of range in ``seen`` or the
        record of ``shielded``.
    ShapeError
        ``chosen``, ``shielded``, ``seen``, ``counts`` or ``ahead`` of the wrong shape.
    """
    w, rest, gain = params.escape_wait, params.escape_rest, params.escape_gain
    if w is None or rest is None or gain is None or params.caps is None:
        raise ValueError("shield_escape needs ShieldParams with escape_wait, rest and gain")
    q_s, stopped, rec = shielded
    r, _, rec, _ = check_graded_inputs(ranges, q_s, rec, params)
    check_seen(np.asarray(seen), r.shape, params)
    stopped = np.asarray(stopped)
    quiet, band = (np.asarray(c) for c in counts)
    q = np.asarray(chosen, dtype=np.float64)
    if q.shape != (r.shape[0], 3) or quiet.shape != r.shape[:1] or band.shape != r.shape:
        raise ShapeError(f"chosen, counts must be (B, 3), (B,), (B, H) for ranges {r.shape}")
    if stopped.shape != r.shape[:1] or stopped.dtype != np.bool_:
        raise ShapeError(f"stopped must be bool with shape {r.shape[:1]}, found {stopped.shape}")
    check_ahead(ahead, r.shape)
    old = np.asarray(seen)
    checked = (q_s, stopped, rec)
    if use_kernel(r.shape[0]) and _escape_fits(q_s, (quiet, band)):
        return _escape_compiled(r, q, checked, old, (quiet, band), params, ahead)
    return _escape_numpy(r, q, checked, old, (quiet, band), params, ahead)


def _escape_fits(q_s: FloatArray, counts: tuple[IntArray, IntArray]) -> bool:
    """Whether the compiled pass takes these validated arguments: a float64 set-point (as
    :func:`shield_inferred` returns) and integer counts; any other goes to the array form."""
    return np.asarray(q_s).dtype == np.float64 and all(c.dtype.kind in "iu" for c in counts)


def _escape_compiled(
    r: FloatArray, q: FloatArray, shielded: tuple[FloatArray, BoolArray, IntArray],
    old: IntArray, counts: tuple[IntArray, IntArray], params: ShieldParams, ahead: BoolArray,
) -> tuple[FloatArray, BoolArray, IntArray, tuple[IntArray, IntArray]]:  # fmt: skip
    """:func:`_escape_numpy` by the compiled pass, on validated inputs (the same bits)."""
    assert params.caps is not None and params.escape_wait is not None
    b, h = r.shape
    q_s, stopped, rec = (np.ascontiguousarray(x) for x in shielded)
    quiet, band = (np.ascontiguousarray(c, dtype=np.intp) for c in counts)
    out = (
        np.empty((b, 3)), np.empty(b, dtype=np.bool_), np.empty(rec.shape, dtype=np.intp),
        np.empty(b, dtype=np.intp), np.empty((b, h), dtype=np.intp),
    )  # fmt: skip
    tables = (params.class_breaks, params.class_lengths, np.asarray(params.caps, dtype=float))
    scalars = np.array([
        params.range_error, params.give_way_range, params.dist_thr, params.escape_rest,
        params.escape_gain, params.escape_wait,
    ], dtype=np.float64)  # fmt: skip
    _, kernel = _kernel.get_kernels()
    kernel(
        np.ascontiguousarray(r), np.ascontiguousarray(q), np.linalg.norm(q, axis=1),
        (q_s, stopped, np.ascontiguousarray(rec, dtype=np.intp)),
        np.ascontiguousarray(old, dtype=np.intp), (quiet, band),
        np.ascontiguousarray(ahead), tables, scalars, out,
    )  # fmt: skip
    return out[0], out[1], out[2], (out[3], out[4])


def _escape_numpy(
    r: FloatArray, q: FloatArray, shielded: tuple[FloatArray, BoolArray, IntArray],
    old: IntArray, counts: tuple[IntArray, IntArray], params: ShieldParams, ahead: BoolArray,
) -> tuple[FloatArray, BoolArray, IntArray, tuple[IntArray, IntArray]]:  # fmt: skip
    """The array form of :func:`shield_escape` on validated inputs (the reference)."""
    w, rest, gain = params.escape_wait, params.escape_rest, params.escape_gain
    assert w is not None and rest is not None and gain is not None and params.caps is not None
    q_s, stopped, rec = shielded
    quiet, band = counts
    yields = ~check_ahead(ahead, r.shape)
    _, window, _ = inferred_window(r, old, params, ahead)
    e, thr = params.range_error, params.give_way_range
    in_band = yields & (r + 2.0 * e < thr)
    run = np.where(in_band, band + 1, 0)
    hat = np.where(run >= w, rest, params.class_lengths[window])
    margin = r - e - params.dist_thr - hat - rest
    room = np.where(np.isnan(margin), -np.inf, margin).min(axis=1, initial=np.inf) / gain
    length = np.minimum(params.caps[0], room)
    norm = np.linalg.norm(q, axis=1)
    ok = np.all(in_band | (class_bound(r, params) >= 1), axis=1)
    held = np.any(~yields & ~(r >= thr), axis=1)
    esc = stopped & (quiet >= w) & ~held & ok & (length > 0.0) & (norm > 0.0)
    scale = np.minimum(1.0, length / np.maximum(norm, np.finfo(float).tiny))
    q_out = np.where(esc[:, None], q * scale[:, None], q_s)
    new_rec = np.array(rec, dtype=np.intp)
    if new_rec.shape[1]:
        new_rec[:, -1] = np.where(esc, 1, new_rec[:, -1])
    new_quiet = np.where(stopped & ~esc, np.minimum(quiet + 1, w), 0).astype(np.intp)
    return q_out, stopped & ~esc, new_rec, (new_quiet, np.minimum(run, w).astype(np.intp))

