"""Compiled (numba) forms of :func:`ephemeral.shield.shield_inferred` and
:func:`ephemeral.shield.shield_escape`: one scalar pass over agents and neighbours.

:func:`inferred_py` and :func:`escape_py` are plain Python loops that make the same
comparisons and the same floating-point operations, in the same order, as the array code of
:mod:`ephemeral.shield.inferred` and :mod:`ephemeral.shield.escape` (``_inferred_numpy``,
``_escape_numpy``): the shifted reading
``r + 2e`` with ``2e`` formed first, ``K`` as the number of class breaks at or below the
reading (``numpy.searchsorted(..., side="right")``, NaN: n), the cap scaling
``q * min(1, cap / max(norm, tiny))`` with NaN propagated as ``numpy.minimum`` and
``numpy.maximum`` do, and the escape margin ``(((r - e) - dist_thr) - hat) - R``. The
set-point norms are not formed here: the caller passes ``numpy.linalg.norm``'s, so the two
paths share them to the bit whatever order numpy sums the squares in. No fast-math (and no
fused multiply-add), so both paths give the same bits; ``tests/ephemeral/shield/
test_shield_kernel.py`` compares them.

:func:`tick_py` is the closed loop's form (``ephemeral.shield.tick._shield_inferred``): the
inferred rule, and with ``escape_wait`` the escape's band, nearest reading and direction
(``tick._escape_direction`` and ``tick._away``, worked out only for agents that may escape),
the escape and the probe update, in one pass on the agent state's records. It forms the
norms itself, as numpy does for these layouts (:func:`_norm3_py`: the squares summed left to
right), and the sum of the unit gradients in numpy's pairwise order (:func:`_pairwise_py`);
the tests compare both with numpy and the whole pass with the array form, bit for bit.

The neighbour record (B, m - 1, K) is the large input (for 200 drones 9 x 200 channels an
agent): the pass goes agent by agent and walks each agent's rows with the channels inside
(:func:`_windows_py`: the window's maxima of all channels and the shift in one read of each
row), and the escape reuses the inferred row's window classes. The class counts stop early
for a reading at or above every break or threshold (:func:`_top_py`), and ``K(r + 2e)`` is
``K(r)`` when 2e = 0; neither changes a result.

numba is optional: this module imports it only inside :func:`get_kernels`. Internal: the
callers (:mod:`ephemeral.shield._fastpath`, the rules' validated calls) check the inputs.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "NUMBA_AVAILABLE", "escape_py", "get_kernels", "get_tick_kernel", "inferred_py", "tick_py",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

#: True when numba can be imported.
NUMBA_AVAILABLE: Final = importlib.util.find_spec("numba") is not None

_TINY: Final = float(np.finfo(float).tiny)

_KERNELS: Any = None


def _class_count_py(breaks: FloatArray, x: float) -> int:
    """``numpy.searchsorted(breaks, x, side="right")`` for sorted ``breaks``; NaN: n."""
    if math.isnan(x):
        return int(breaks.shape[0])
    k = 0
    for i in range(breaks.shape[0]):
        if breaks[i] <= x:
            k += 1
    return k


def _scale_py(length: float, norm: float) -> float:
    """``numpy.minimum(1, length / numpy.maximum(norm, tiny))`` with numpy's NaN rules."""
    den = norm if (math.isnan(norm) or norm >= _TINY) else _TINY
    s = length / den
    if math.isnan(s):
        return s
    return 1.0 if 1.0 <= s else s


def _top_py(a: FloatArray) -> float:
    """The largest entry of ``a`` (-inf if empty; NaN if any is NaN): a reading ``x`` with
    ``x >= top`` is at or above every entry, so counts over ``a`` can stop early."""
    top = -math.inf
    for i in range(a.shape[0]):
        if math.isnan(a[i]):
            return math.nan
        if a[i] > top:
            top = a[i]
    return top


def _tops_py(breaks: FloatArray, need: FloatArray) -> FloatArray:
    """(n + 2,): :func:`_top_py` of ``breaks``, then of each row of ``need`` (n + 1, n)."""
    tops = np.empty(need.shape[0] + 1)
    tops[0] = _top(breaks)
    for w in range(need.shape[0]):
        tops[w + 1] = _top(need[w])
    return tops


_class_count: Any = _class_count_py  # the compiled forms once compiled (see get_kernels)
_scale: Any = _scale_py
_top: Any = _top_py
_tops: Any = _tops_py


def _now_py(
    breaks: FloatArray, top: float, x: float, k_own: int, ahead: bool, two_e: float,
    gwr: float, rule: tuple[bool, bool],
) -> tuple[int, bool]:  # fmt: skip
    """The class of this tick's reading ``x`` of one neighbour, ``K(x + 2e)`` (``k_own``:
    ``K(x)``, its value for 2e = 0; ``top``: :func:`_top_py` of ``breaks``; 0 for a
    neighbour that gives way in the band, at least 1 for a held one with the escape), and
    whether the neighbour holds the agent (``ahead``, read with ``give_way`` only).
    ``rule``: ``give_way``, ``escape_wait is not None``."""
    x_e = x + two_e
    if two_e == 0.0:  # x + 0.0 compares as x
        now = k_own
    else:
        now = breaks.shape[0] if x_e >= top else _class_count(breaks, x_e)
    held = False
    if rule[0]:
        if (not ahead) and x_e < gwr:
            now = 0
        held = ahead and not (x >= gwr)
        if held and rule[1] and now < 1:
            now = 1
    return now, held


def _windows_py(
    old: IntArray, b: int, h_n: int, n: int, win: IntArray, new_seen: IntArray, shift: bool
) -> None:
    """The window's class of each of the first ``h_n`` channels into ``win`` (h_n,), which
    holds this tick's classes on entry: the highest of them and agent b's record
    ``old[b, :, h]`` (-1, an unknown neighbour, counts as n); with ``shift`` the record's
    rows 1.. also move up one in ``new_seen`` (its last row is not written). Row by row, so
    that the inner loops run over contiguous memory, each row read once."""
    for j in range(old.shape[1]):
        if shift and j > 0:
            for h in range(h_n):
                c = old[b, j, h]
                new_seen[b, j - 1, h] = c
                c = n if c < 0 else c
                win[h] = c if c > win[h] else win[h]
        else:
            for h in range(h_n):
                c = old[b, j, h]
                c = n if c < 0 else c
                win[h] = c if c > win[h] else win[h]


def _escape_windows_py(
    r: FloatArray, old: IntArray, ahead: BoolArray, b: int,
    tables: tuple[FloatArray, FloatArray, FloatArray], scalars: FloatArray, win: IntArray,
) -> None:  # fmt: skip
    """The escape's window classes of agent b (``shield_escape``'s: the rule with
    ``give_way`` and ``escape_wait``) on the first ``win.shape[0]`` channels of ``r``, the
    record ``old`` and ``ahead`` into ``win``; ``tables``: ``class_breaks``,
    ``class_lengths``, caps; ``scalars``: ``range_error``, ``give_way_range``, m."""
    breaks, rule = tables[0], (True, True)
    two_e, top = 2.0 * scalars[0], _top(breaks)
    for h in range(win.shape[0]):
        x = r[b, h]
        k_own = _class_count(breaks, x)
        win[h] = _now(breaks, top, x, k_own, ahead[b, h], two_e, scalars[1], rule)[0]
    no_shift = np.empty((0, 0, 0), dtype=np.intp)  # not written (a record may be read-only)
    _windows(old, b, win.shape[0], tables[2].shape[0], win, no_shift, False)


_now: Any = _now_py
_windows: Any = _windows_py
_escape_windows: Any = _escape_windows_py


def _inferred_row_py(
    r: FloatArray, h_n: int, q: FloatArray, norm: FloatArray, rec: IntArray, old: IntArray,
    ahead: BoolArray, tables: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    flags: IntArray, scalars: FloatArray,
    out: tuple[FloatArray, BoolArray, IntArray, IntArray], b: int, win: IntArray,
) -> None:  # fmt: skip
    """Row b of :func:`inferred_py` on the first ``h_n`` channels of ``r``, ``old`` and
    ``ahead`` (the others are not read or written); ``tables``: breaks, thresholds, caps and
    their :func:`_tops_py`. Leaves the window's classes (:func:`_windows_py`) in ``win``
    (>= h_n,)."""
    breaks, need, caps, tops = tables
    q_out, stopped, new_rec, new_seen = out
    n = caps.shape[0]
    m1 = rec.shape[1]
    n_free = n
    held_any = False
    two_e, gwr, rule = 2.0 * scalars[0], scalars[1], (flags[0] != 0, flags[1] != 0)
    for h in range(h_n):
        x = r[b, h]
        k_own = n if x >= tops[0] else _class_count(breaks, x)
        now, held = _now(breaks, tops[0], x, k_own, ahead[b, h], two_e, gwr, rule)
        win[h] = now
        if k_own < n_free:
            n_free = k_own
        if held:
            held_any = True
    if m1 > 0:  # this tick's classes (in win) go last in the record, the others move up
        for h in range(h_n):
            new_seen[b, m1 - 1, h] = win[h]
    _windows(old, b, h_n, n, win, new_seen, True)
    afford = n
    for h in range(h_n):
        if afford == 0:  # the least count cannot fall further
            break
        x = r[b, h]
        if x >= tops[win[h] + 1]:  # every count: cannot lower afford
            continue
        cnt = 0
        for c in range(n):
            if x >= need[win[h], c]:
                cnt += 1
        if cnt < afford:
            afford = cnt
    if held_any:
        n_free = 0
    if afford < n_free:
        n_free = afford
    own = 0
    for j in range(m1):
        if rec[b, j] > own:
            own = rec[b, j]
    go = n_free >= (own if own >= 1 else 1)
    cap = caps[(n_free if n_free >= 1 else 1) - 1]
    s = _scale(cap, norm[b])
    moving = False
    for i in range(3):
        v = q[b, i] * s if go else 0.0
        q_out[b, i] = v
        if v != 0.0:
            moving = True
    stopped[b] = (not go) or not moving
    nb = norm[b]
    length = nb if (math.isnan(nb) or nb <= cap) else cap
    cls = 0
    if go and nb > 0.0:
        cls = 1
        for c in range(n):
            if caps[c] < length:
                cls += 1
    for j in range(m1 - 1):
        new_rec[b, j] = rec[b, j + 1]
    if m1 > 0:
        new_rec[b, m1 - 1] = cls


def inferred_py(
    r: FloatArray, q: FloatArray, norm: FloatArray, rec: IntArray, old: IntArray,
    ahead: BoolArray, tables: tuple[FloatArray, FloatArray, FloatArray], flags: IntArray,
    scalars: FloatArray, out: tuple[FloatArray, BoolArray, IntArray, IntArray],
) -> None:  # fmt: skip
    """Scalar form of ``shield_inferred`` after its validation; fills ``out``.

    Parameters
    ----------
    r : (B, H) readings, m (NaN: missing).
    q : (B, 3) set-points, m; ``norm`` (B,) their ``numpy.linalg.norm``, m.
    rec : (B, m - 1) own classes; ``old`` (B, m - 1, H) neighbour classes (-1: unknown).
    ahead : (B, H) bool, read with ``give_way`` only.
    tables : ``class_breaks`` (n,), ``class_thresholds`` (n + 1, n), caps (n,), m.
    flags : (2,) ``give_way``, ``escape_wait is not None`` (0 or 1).
    scalars : (2,) ``range_error``, ``give_way_range``, m.
    out : setpoint (B, 3), stopped (B,), recent (B, m - 1), seen (B, m - 1, H).
    """
    win = np.empty(r.shape[1], dtype=np.intp)
    rows = (tables[0], tables[1], tables[2], _tops(tables[0], tables[1]))
    for b in range(r.shape[0]):
        _inferred_row(r, r.shape[1], q, norm, rec, old, ahead, rows, flags, scalars, out, b,
                      win)  # fmt: skip


def _escape_row_py(
    r: FloatArray, h_n: int, q: FloatArray, norm: FloatArray,
    shielded: tuple[FloatArray, BoolArray, IntArray],
    counts: tuple[IntArray, IntArray], ahead: BoolArray,
    tables: tuple[FloatArray, FloatArray, FloatArray], scalars: FloatArray,
    out: tuple[FloatArray, BoolArray, IntArray, IntArray, IntArray], b: int, win: IntArray,
) -> None:  # fmt: skip
    """Row b of :func:`escape_py` on the first ``h_n`` channels of ``r``, ``counts[1]``,
    ``ahead`` and ``out[4]`` (the others are not read or written), with the window's classes
    ``win`` (>= h_n,) of the record that ``shield_inferred`` was given
    (:func:`_now_py`, :func:`_windows_py`)."""
    breaks, lengths, caps = tables
    q_s, stopped, rec = shielded
    quiet, band = counts
    q_out, new_stopped, new_rec, new_quiet, new_band = out
    e, thr, dist_thr, rest, gain = scalars[0], scalars[1], scalars[2], scalars[3], scalars[4]
    w = int(scalars[5])
    two_e = 2.0 * e
    m1 = rec.shape[1]
    room = math.inf
    ok = True
    held_any = False
    for h in range(h_n):
        x = r[b, h]
        yields = not ahead[b, h]
        in_band = yields and (x + two_e < thr)
        run = band[b, h] + 1 if in_band else 0
        new_band[b, h] = run if run <= w else w
        if (not yields) and not (x >= thr):  # held
            held_any = True
        hat = rest if run >= w else lengths[win[h]]
        margin = x - e - dist_thr - hat - rest
        if math.isnan(margin):
            margin = -math.inf
        if margin < room:
            room = margin
        if not (in_band or _class_count(breaks, x) >= 1):
            ok = False
    room = room / gain
    length = caps[0] if caps[0] <= room else room
    nb = norm[b]
    esc = stopped[b] and quiet[b] >= w and not held_any and ok and length > 0.0 and nb > 0.0
    s = _scale(length, nb)
    for i in range(3):
        q_out[b, i] = q[b, i] * s if esc else q_s[b, i]
    new_stopped[b] = stopped[b] and not esc
    for j in range(m1):
        new_rec[b, j] = rec[b, j]
    if m1 > 0 and esc:
        new_rec[b, m1 - 1] = 1
    if stopped[b] and not esc:
        nq = quiet[b] + 1
        new_quiet[b] = nq if nq <= w else w
    else:
        new_quiet[b] = 0


def _no_escape_row_py(
    h_n: int, shielded: tuple[FloatArray, BoolArray, IntArray],
    counts: tuple[IntArray, IntArray], in_band: BoolArray, w: int,
    out: tuple[FloatArray, BoolArray, IntArray, IntArray, IntArray], b: int,
) -> None:  # fmt: skip
    """Row b of :func:`escape_py` for an agent that cannot escape (not stopped, or still for
    fewer than W ticks): the shielded set-point, stop and record, and the counts."""
    q_s, stopped, rec = shielded
    quiet, band = counts
    q_out, new_stopped, new_rec, new_quiet, new_band = out
    for i in range(3):
        q_out[b, i] = q_s[b, i]
    new_stopped[b] = stopped[b]
    for j in range(rec.shape[1]):
        new_rec[b, j] = rec[b, j]
    for h in range(h_n):
        run = band[b, h] + 1 if in_band[b, h] else 0
        new_band[b, h] = run if run <= w else w
    nq = quiet[b] + 1
    new_quiet[b] = (nq if nq <= w else w) if stopped[b] else 0


def escape_py(
    r: FloatArray, q: FloatArray, norm: FloatArray,
    shielded: tuple[FloatArray, BoolArray, IntArray], old: IntArray,
    counts: tuple[IntArray, IntArray], ahead: BoolArray,
    tables: tuple[FloatArray, FloatArray, FloatArray], scalars: FloatArray,
    out: tuple[FloatArray, BoolArray, IntArray, IntArray, IntArray],
) -> None:  # fmt: skip
    """Scalar form of ``shield_escape`` after its validation; fills ``out``.

    Parameters
    ----------
    r : (B, H) readings, m (NaN: missing).
    q : (B, 3) chosen set-points, m; ``norm`` (B,) their ``numpy.linalg.norm``, m.
    shielded : ``shield_inferred``'s setpoint (B, 3), stopped (B,), recent (B, m - 1).
    old : (B, W', H) the record ``shield_inferred`` was given (-1: unknown).
    counts : quiet (B,), band (B, H) ticks.
    ahead : (B, H) bool.
    tables : ``class_breaks`` (n,), ``class_lengths`` (n + 1,), caps (n,), m.
    scalars : (6,) ``range_error``, ``give_way_range``, ``dist_thr``, R (m), g (m/m), W
        (ticks); the rule has ``give_way`` and ``escape_wait`` (``ShieldParams`` checks it).
    out : setpoint (B, 3), stopped (B,), recent (B, m - 1), quiet (B,), band (B, H).
    """
    h_n = r.shape[1]
    win = np.empty(h_n, dtype=np.intp)
    for b in range(r.shape[0]):
        _escape_windows(r, old, ahead, b, tables, scalars, win)
        _escape_row(r, h_n, q, norm, shielded, counts, ahead, tables, scalars, out, b, win)


def _norm3_py(x0: float, x1: float, x2: float) -> float:
    """``numpy.linalg.norm`` of one 3-vector as numpy forms it along the last axis of a
    (B, 3) array or the middle axis of a (B, 3, H) one: the squares summed left to right."""
    return math.sqrt((x0 * x0 + x1 * x1) + x2 * x2)


def _block_sum_py(a: FloatArray, lo: int, n: int) -> float:
    """numpy's pairwise sum of ``a[lo:lo + n]`` for ``n <= 128`` (one block): below 8 terms
    left to right from -0.0, else eight interleaved partial sums, then the remainder."""
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        k = lo + i
        r0, r1, r2, r3 = r0 + a[k], r1 + a[k + 1], r2 + a[k + 2], r3 + a[k + 3]
        r4, r5, r6, r7 = r4 + a[k + 4], r5 + a[k + 5], r6 + a[k + 6], r7 + a[k + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return float(res)


def _pairwise_py(a: FloatArray, n: int) -> float:
    """``numpy.sum`` of the contiguous float64 ``a[:n]`` in numpy's pairwise order: blocks of
    at most 128 terms (:func:`_block_sum_py`), longer runs as the sum of their two halves
    (the first a multiple of 8 long). No recursion (numba's cache does not keep recursive
    functions): the halves are walked with an explicit stack."""
    if n <= 128:  # one block: no stack
        return float(_block_sum(a, 0, n))
    lo_s, n_s, stage = np.empty(64, np.intp), np.empty(64, np.intp), np.empty(64, np.intp)
    vals = np.empty(64)
    top, nv = 0, 0
    lo_s[0], n_s[0], stage[0] = 0, n, 0
    while top >= 0:
        lo, m = lo_s[top], n_s[top]
        half = m // 2 - (m // 2) % 8
        if m <= 128:
            vals[nv] = _block_sum(a, lo, m)
            nv += 1
            top -= 1
        elif stage[top] == 0:  # the first half next
            stage[top] = 1
            top += 1
            lo_s[top], n_s[top], stage[top] = lo, half, 0
        elif stage[top] == 1:  # then the second
            stage[top] = 2
            top += 1
            lo_s[top], n_s[top], stage[top] = lo + half, m - half, 0
        else:
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
            top -= 1
    return float(vals[0])


def _away_row_py(
    slopes: FloatArray, band: BoolArray, b: int, h_n: int, buf: FloatArray, way: FloatArray
) -> None:
    """Row b of ``tick._away`` into ``way`` (3,): the unit sum of the unit range gradients
    ``slopes[b, :, h] / |slopes[b, :, h]|`` over the ``band[b, h]`` neighbours (``buf``:
    (4, >= h_n) scratch, the units in rows 0..2); NaN where there is none, a zero or NaN
    slope among them, or a zero sum."""
    units, terms = buf[:3], buf[3]
    any_band = False
    for h in range(h_n):
        nrm = _norm3(slopes[b, 0, h], slopes[b, 1, h], slopes[b, 2, h])
        den = nrm if nrm > 0.0 else math.nan
        for i in range(3):
            units[i, h] = slopes[b, i, h] / den
        if band[b, h]:
            any_band = True
    for i in range(3):
        for h in range(h_n):
            terms[h] = units[i, h] if band[b, h] else 0.0
        way[i] = _pairwise(terms, h_n)
    size = _norm3(way[0], way[1], way[2])
    ok = any_band and size > 0.0
    for i in range(3):
        way[i] = way[i] / size if ok else math.nan


def _escape_move_py(
    r: FloatArray, h_n: int, q: FloatArray, probe: FloatArray, slopes: FloatArray,
    has_slopes: bool, band: BoolArray, b: int, buf: FloatArray, esc: FloatArray,
) -> float:
    """Row b of ``tick._escape_direction`` (and the chosen set-point where it is NaN) into
    ``esc[b]``; returns ``near``, the smallest reading of the ``band[b]`` neighbours (inf:
    none). ``buf``: (4, >= h_n) scratch, its row 3 from column h_n on the direction (3,)."""
    near = math.inf
    for h in range(h_n):
        if band[b, h] and r[b, h] < near:
            near = r[b, h]
    was = probe[b, 3]
    sign = 1.0 if near > was else (-1.0 if near < was else math.nan)
    way = buf[3, h_n:h_n + 3]
    finite = True
    for i in range(3):
        way[i] = sign * probe[b, i]
        if not math.isfinite(way[i]):
            finite = False
    if not finite:
        if has_slopes:
            _away_row(slopes, band, b, h_n, buf, way)
        else:
            way[:] = math.nan
    finite = math.isfinite(way[0]) and math.isfinite(way[1]) and math.isfinite(way[2])
    for i in range(3):
        esc[b, i] = way[i] if finite else q[b, i]
    return near


def _agent_inputs_py(
    q: FloatArray, old: IntArray, b: int, h_n: int, out: tuple[FloatArray, IntArray]
) -> None:
    """Agent b's set-point norm (:func:`_norm3_py`) into ``out[0]`` and its record's
    channels h_n.. as they are into ``out[1]`` (the seen record)."""
    norm, new_seen = out
    norm[b] = _norm3(q[b, 0], q[b, 1], q[b, 2])
    for j in range(old.shape[1]):
        for h in range(h_n, old.shape[2]):
            new_seen[b, j, h] = old[b, j, h]


def tick_py(
    r: FloatArray, q: FloatArray, records: tuple[IntArray, IntArray, IntArray, IntArray],
    probe: FloatArray, ahead: BoolArray, slopes: FloatArray, has_slopes: bool,
    tables: tuple[FloatArray, FloatArray, FloatArray, FloatArray], flags: IntArray,
    scalars: FloatArray,
    out: tuple[FloatArray, BoolArray, IntArray, IntArray, IntArray, IntArray, FloatArray],
) -> None:  # fmt: skip
    """``tick._shield_inferred`` in one pass: :func:`inferred_py`, and with ``escape_wait``
    the escape direction, :func:`escape_py` and the probe update; fills ``out``.

    Parameters
    ----------
    r : (B, H) neighbour readings, m (NaN: missing); ``q`` (B, 3) chosen set-points, m.
    records : the agent's shield records (:class:`ephemeral.shield.ShieldState`) ``recent``
        (B, m - 1), ``seen`` (B, m - 1, K), ``quiet`` (B,) and ``band`` (B, K), K >= H;
        channels H.. are copied.
    probe : (B, 4) the last escape's unit direction and nearest band reading, m.
    ahead : (B, H) bool, the neighbours each agent gives way to
        (:func:`ephemeral.shield.tick.gives_way_to`, or by the links' ids).
    slopes : (B, 3, >= H) M/P range slopes, m/m (NaN rows: no basis); read only with
        ``has_slopes``.
    tables : ``class_breaks`` (n,), ``class_thresholds`` (n + 1, n), caps (n,),
        ``class_lengths`` (n + 1,), m.
    flags : (2,) ``give_way``, ``escape_wait is not None``.
    scalars : (6,) ``range_error``, ``give_way_range``, ``dist_thr``, R (m), g (m/m), W
        (ticks); the last four read only with ``escape_wait``.
    out : setpoint (B, 3), stopped (B,), recent (B, m - 1), seen (B, m - 1, K), quiet (B,),
        band (B, K), probe (B, 4); the last three written only with ``escape_wait``.
    """
    rec, old, quiet, band = records
    breaks, need, caps, lengths = tables
    q_out, stopped, new_rec, new_seen, new_quiet, new_band, new_probe = out
    b_n, h_n = r.shape
    k_n = old.shape[2]
    norm = np.empty(b_n)
    win = np.empty(h_n, dtype=np.intp)  # agent b's window classes, for both rows
    rows = (breaks, need, caps, _tops(breaks, need))  # _inferred_row's tables
    # agent by agent, each agent's record read and written once (it is large: B x m x K)
    if flags[1] == 0:
        for b in range(b_n):
            _agent_inputs(q, old, b, h_n, (norm, new_seen))
            _inferred_row(r, h_n, q, norm, rec, old, ahead, rows, flags, scalars,
                          (q_out, stopped, new_rec, new_seen), b, win)  # fmt: skip
        return
    shielded = (np.empty((b_n, 3)), np.empty(b_n, dtype=np.bool_), np.empty_like(rec))
    esc, esc_norm, near = np.empty((b_n, 3)), np.empty(b_n), np.full(b_n, math.inf)
    in_band = np.empty((b_n, h_n), dtype=np.bool_)
    buf = np.empty((4, h_n + 3))
    two_e = 2.0 * scalars[0]
    w = int(scalars[5])
    for b in range(b_n):
        _agent_inputs(q, old, b, h_n, (norm, new_seen))
        _inferred_row(r, h_n, q, norm, rec, old, ahead, rows, flags, scalars,
                      (shielded[0], shielded[1], shielded[2], new_seen), b, win)  # fmt: skip
        for h in range(h_n):
            in_band[b, h] = (not ahead[b, h]) and r[b, h] + two_e < scalars[1]
        esc_out = (q_out, stopped, new_rec, new_quiet, new_band)
        # an escape, and so its direction, needs a stopped agent that was still for W ticks
        if shielded[1][b] and quiet[b] >= w:
            near[b] = _escape_move(r, h_n, q, probe, slopes, has_slopes, in_band, b, buf, esc)
            esc_norm[b] = _norm3(esc[b, 0], esc[b, 1], esc[b, 2])
            # the escape's window classes: the inferred row's with give_way (the same
            # classes; ShieldParams has no escape_wait without give_way), else its own
            if flags[0] == 0:
                _escape_windows(r, old, ahead, b, (breaks, lengths, caps), scalars, win)
            _escape_row(r, h_n, esc, esc_norm, shielded, (quiet, band), ahead,
                        (breaks, lengths, caps), scalars, esc_out, b, win)  # fmt: skip
        else:
            _no_escape_row(h_n, shielded, (quiet, band), in_band, w, esc_out, b)
        for h in range(h_n, k_n):
            new_band[b, h] = band[b, h]
        for i in range(4):
            new_probe[b, i] = probe[b, i]
        if shielded[1][b] and not stopped[b]:  # escaped: its direction and nearest reading
            size = _norm3(q_out[b, 0], q_out[b, 1], q_out[b, 2])
            den = size if size > 0.0 else 1.0
            for i in range(3):
                new_probe[b, i] = q_out[b, i] / den
            new_probe[b, 3] = near[b]


_inferred_row: Any = _inferred_row_py  # as _class_count: compiled by get_kernels
_escape_row: Any = _escape_row_py
_no_escape_row: Any = _no_escape_row_py
_norm3: Any = _norm3_py
_pairwise: Any = _pairwise_py
_block_sum: Any = _block_sum_py
_away_row: Any = _away_row_py
_escape_move: Any = _escape_move_py
_agent_inputs: Any = _agent_inputs_py


def get_kernels() -> tuple[Callable[..., None], Callable[..., None]]:
    """Compile (once per process, cached on disk) and return the numba forms of
    :func:`inferred_py` and :func:`escape_py`.

    Raises
    ------
    ImportError
        If numba is not installed.
    """
    global _KERNELS, _class_count, _scale, _now, _windows, _inferred_row, _escape_row, _top
    global _tops, _escape_windows
    global _norm3, _pairwise, _block_sum, _away_row, _escape_move, _no_escape_row, _agent_inputs
    if _KERNELS is None:
        import numba

        jit = numba.njit(cache=True)
        _class_count = numba.njit(cache=True, inline="always")(_class_count_py)
        _scale, _top, _tops = jit(_scale_py), jit(_top_py), jit(_tops_py)
        _now = numba.njit(cache=True, inline="always")(_now_py)
        _windows = jit(_windows_py)
        _inferred_row, _escape_row = jit(_inferred_row_py), jit(_escape_row_py)
        _no_escape_row = jit(_no_escape_row_py)
        _norm3, _block_sum = jit(_norm3_py), jit(_block_sum_py)
        _pairwise = jit(_pairwise_py)
        _away_row, _escape_move = jit(_away_row_py), jit(_escape_move_py)
        _agent_inputs, _escape_windows = jit(_agent_inputs_py), jit(_escape_windows_py)
        _KERNELS = (jit(inferred_py), jit(escape_py), jit(tick_py))
    kernels: tuple[Callable[..., None], Callable[..., None]] = _KERNELS[:2]
    return kernels


def get_tick_kernel() -> Callable[..., None]:
    """The numba form of :func:`tick_py` (compiled with :func:`get_kernels`).

    Raises
    ------
    ImportError
        If numba is not installed.
    """
    get_kernels()
    kernel: Callable[..., None] = _KERNELS[2]
    return kernel
