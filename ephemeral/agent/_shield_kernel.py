"""Compiled (numba) forms of :func:`ephemeral.agent.shield.shield_inferred` and
:func:`ephemeral.agent.shield.shield_escape`: one scalar pass over agents and neighbours.

:func:`inferred_py` and :func:`escape_py` are plain Python loops that make the same
comparisons and the same floating-point operations, in the same order, as the array code of
:mod:`ephemeral.agent.shield` (``_inferred_numpy``, ``_escape_numpy``): the shifted reading
``r + 2e`` with ``2e`` formed first, ``K`` as the number of class breaks at or below the
reading (``numpy.searchsorted(..., side="right")``, NaN: n), the cap scaling
``q * min(1, cap / max(norm, tiny))`` with NaN propagated as ``numpy.minimum`` and
``numpy.maximum`` do, and the escape margin ``(((r - e) - dist_thr) - hat) - R``. The
set-point norms are not formed here: the caller passes ``numpy.linalg.norm``'s, so the two
paths share them to the bit whatever order numpy sums the squares in. No fast-math (and no
fused multiply-add), so both paths give the same bits; ``tests/ephemeral/agent/
test_shield_kernel.py`` compares them.

numba is optional: this module imports it only inside :func:`get_kernels`.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

__all__ = ["NUMBA_AVAILABLE", "escape_py", "get_kernels", "inferred_py"]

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


def _window_class_py(old: IntArray, b: int, h: int, n: int, now: int) -> int:
    """The highest class of ``now`` and agent b's record of neighbour h (``old[b, :, h]``;
    -1, an unknown neighbour, counts as n)."""
    top = now
    for j in range(old.shape[1]):
        c = old[b, j, h]
        if c < 0:
            c = n
        if c > top:
            top = c
    return top


_class_count: Any = _class_count_py  # the compiled forms once compiled (see get_kernels)
_scale: Any = _scale_py
_window_class: Any = _window_class_py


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
    breaks, need, caps = tables
    q_out, stopped, new_rec, new_seen = out
    n = caps.shape[0]
    two_e = 2.0 * scalars[0]
    gwr = scalars[1]
    give_way, escape = flags[0] != 0, flags[1] != 0
    b_n, h_n = r.shape
    m1 = rec.shape[1]
    for b in range(b_n):
        n_free = n
        afford = n
        held_any = False
        for h in range(h_n):
            x = r[b, h]
            now = _class_count(breaks, x + two_e)
            k_own = _class_count(breaks, x)
            if k_own < n_free:
                n_free = k_own
            if give_way:
                yields = not ahead[b, h]
                if yields and x + two_e < gwr:
                    now = 0
                held = (not yields) and not (x >= gwr)
                if held:
                    held_any = True
                    if escape and now < 1:
                        now = 1
            window = _window_class(old, b, h, n, now)
            cnt = 0
            for c in range(n):
                if x >= need[window, c]:
                    cnt += 1
            if cnt < afford:
                afford = cnt
            for j in range(m1 - 1):
                new_seen[b, j, h] = old[b, j + 1, h]
            if m1 > 0:
                new_seen[b, m1 - 1, h] = now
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
    breaks, lengths, caps = tables
    q_s, stopped, rec = shielded
    quiet, band = counts
    q_out, new_stopped, new_rec, new_quiet, new_band = out
    n = caps.shape[0]
    e, thr, dist_thr, rest, gain = scalars[0], scalars[1], scalars[2], scalars[3], scalars[4]
    w = int(scalars[5])
    two_e = 2.0 * e
    b_n, h_n = r.shape
    m1 = rec.shape[1]
    for b in range(b_n):
        room = math.inf
        ok = True
        held_any = False
        for h in range(h_n):
            x = r[b, h]
            yields = not ahead[b, h]
            in_band = yields and (x + two_e < thr)
            run = band[b, h] + 1 if in_band else 0
            new_band[b, h] = run if run <= w else w
            now = _class_count(breaks, x + two_e)
            if yields and in_band:
                now = 0
            held = (not yields) and not (x >= thr)
            if held:
                held_any = True
                if now < 1:
                    now = 1
            window = _window_class(old, b, h, n, now)
            hat = rest if run >= w else lengths[window]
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


def get_kernels() -> tuple[Callable[..., None], Callable[..., None]]:
    """Compile (once per process, cached on disk) and return the numba forms of
    :func:`inferred_py` and :func:`escape_py`.

    Raises
    ------
    ImportError
        If numba is not installed.
    """
    global _KERNELS, _class_count, _scale, _window_class
    if _KERNELS is None:
        import numba

        _class_count = numba.njit(cache=True)(_class_count_py)
        _scale = numba.njit(cache=True)(_scale_py)
        _window_class = numba.njit(cache=True)(_window_class_py)
        _KERNELS = (numba.njit(cache=True)(inferred_py), numba.njit(cache=True)(escape_py))
    kernels: tuple[Callable[..., None], Callable[..., None]] = _KERNELS
    return kernels
