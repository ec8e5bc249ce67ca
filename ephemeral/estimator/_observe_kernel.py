"""Compiled (numba) forms of :func:`ephemeral.estimator.observe` and of
:func:`ephemeral.estimator.explore.exploration_moves`: one pass per agent, no temporaries.

The observe kernel performs the data-accumulation step of the seed's Section 2.1 (ageing,
window sums, row write by :func:`ephemeral.estimator.explore.choose_row`, snapshots) and the
readiness test of Section 2.2; the exploration kernel the moves of Eqs. 6-9. Both use the
same floating-point operations in the same order as the numpy paths: ``|u|`` is
``sqrt((u0 u0 + u1 u1) + u2 u2)``, dot products and ``det M`` are summed left to right as in
:func:`ephemeral.estimator.explore.basis_geometry`, cross products are formed as
``ephemeral.estimator.explore._cross``, and every P entry, weight and variance as in
``estimator._row_from_window``. No fast-math, so both paths give bit-identical results
(tested in ``tests/ephemeral/estimator/test_observe_kernel.py``). The random draw of an
exploration call is made by the caller, so the generator advances exactly as on the numpy
path.

numba is optional: this module imports it only inside :func:`get_kernel` and
:func:`get_exploration_kernel`.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "NUMBA_AVAILABLE",
    "RULE_CODE",
    "SLOPE_CODE",
    "exploration_py",
    "get_exploration_kernel",
    "get_kernel",
    "observe_py",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: True when numba can be imported.
NUMBA_AVAILABLE: Final = importlib.util.find_spec("numba") is not None

#: Integer code of each replacement rule in the kernel.
RULE_CODE: Final = {"paper": 0, "weighted": 1, "pair": 2, "fresh": 3}

#: Integer code of each slope rule in the kernel.
SLOPE_CODE: Final = {"difference": 0, "lsq": 1, "lsq-index": 2}

_KERNEL: Any = None


def _geometry_py(
    M: FloatArray, order: IntArray, b: int
) -> tuple[float, int, int, int, int, int, int, float]:
    """Geometry of agent b's rows, as :func:`ephemeral.estimator.explore.basis_geometry`.

    Returns (max similarity, older row, newer row and third row of the most similar pair,
    the two rows of the least similar pair and the row outside it, ``|det M|``). Pairs in
    the order (0, 1), (0, 2), (1, 2); ties go to the first pair, as numpy's argmax / argmin.
    """
    best = -1.0
    worst = math.inf
    most = 0
    least = 0
    for p in range(3):
        i = 0 if p < 2 else 1
        j = 1 if p == 0 else 2
        s = abs((M[b, i, 0] * M[b, j, 0] + M[b, i, 1] * M[b, j, 1]) + M[b, i, 2] * M[b, j, 2])
        if s > best:
            best = s
            most = p
        if s < worst:
            worst = s
            least = p
    a = 0 if most < 2 else 1
    c = 1 if most == 0 else 2
    a_older = order[b, a] < order[b, c]
    old = a if a_older else c
    new = c if a_older else a
    least_a = 0 if least < 2 else 1
    least_b = 1 if least == 0 else 2
    c0 = M[b, 1, 1] * M[b, 2, 2] - M[b, 1, 2] * M[b, 2, 1]
    c1 = M[b, 1, 2] * M[b, 2, 0] - M[b, 1, 0] * M[b, 2, 2]
    c2 = M[b, 1, 0] * M[b, 2, 1] - M[b, 1, 1] * M[b, 2, 0]
    det = (M[b, 0, 0] * c0 + M[b, 0, 1] * c1) + M[b, 0, 2] * c2
    return best, old, new, 2 - most, least_a, least_b, 2 - least, abs(det)


_geometry = _geometry_py


def _oldest_usable_py(
    M: FloatArray,
    order: IntArray,
    b: int,
    h0: float,
    h1: float,
    h2: float,
    kappa: float,
    det_min: float,
) -> int:
    """The ``"fresh"`` rule for agent b's full basis and the unit move ``h``, as
    :func:`ephemeral.estimator.explore.replacement_geometry` and ``_oldest_usable_row``."""
    best_det = -1.0
    by_det = 0
    oldest = -1
    for i in range(3):
        j = 1 if i == 0 else 0
        m = 1 if i == 2 else 2
        cx = M[b, j, 1] * M[b, m, 2] - M[b, j, 2] * M[b, m, 1]
        cy = M[b, j, 2] * M[b, m, 0] - M[b, j, 0] * M[b, m, 2]
        cz = M[b, j, 0] * M[b, m, 1] - M[b, j, 1] * M[b, m, 0]
        det = abs((h0 * cx + h1 * cy) + h2 * cz)
        s_j = abs((h0 * M[b, j, 0] + h1 * M[b, j, 1]) + h2 * M[b, j, 2])
        s_m = abs((h0 * M[b, m, 0] + h1 * M[b, m, 1]) + h2 * M[b, m, 2])
        s_jm = abs((M[b, j, 0] * M[b, m, 0] + M[b, j, 1] * M[b, m, 1]) + M[b, j, 2] * M[b, m, 2])
        if det > best_det:
            best_det = det
            by_det = i
        usable = not det < det_min and not max(max(s_j, s_m), s_jm) > kappa
        if usable and (oldest < 0 or order[b, i] < order[b, oldest]):
            oldest = i
    return oldest if oldest >= 0 else by_det


_oldest_usable = _oldest_usable_py


def observe_py(
    M: FloatArray,
    P: FloatArray,
    row_time: FloatArray,
    row_len: FloatArray,
    row_start: IntArray,
    row_end: IntArray,
    w_start: FloatArray,
    w_end: FloatArray,
    w_var: FloatArray,
    t0: FloatArray,
    d0: FloatArray,
    u: FloatArray,
    snap_idx: IntArray,
    t_last: FloatArray,
    n_obs: IntArray,
    ready: BoolArray,
    ref: FloatArray,
    acc_n: FloatArray,
    acc_s: FloatArray,
    acc_s2: FloatArray,
    acc_y: FloatArray,
    acc_sy: FloatArray,
    t: FloatArray,
    r: FloatArray,
    du: FloatArray,
    wp: FloatArray,
    rule: int,
    slope: int,
    span_rule: bool,
    written: BoolArray,
) -> None:
    """Advance B estimators by one observation, in place.

    Parameters
    ----------
    M, P, ..., acc_sy : arrays of an :class:`ephemeral.estimator.EstimatorState` (copies;
        overwritten with the new state, ``ready`` included).
    t : (B,) times (s). r : (B, K) ranges (m, NaN = missing). du : (B, 3) moves (m).
    wp : ``[s_thr, t_thr, kappa_thr, det_min, max_age, span_min]`` (max_age NaN = rows
        never age).
    rule : :data:`RULE_CODE` of the replacement rule. slope : :data:`SLOPE_CODE` of the
    slope rule. span_rule : the ``"similarity-span"`` readiness if True.
    written : (B,) output, whether the agent wrote a row.
    """
    s_thr, t_thr, kappa, det_min, max_age = wp[0], wp[1], wp[2], wp[3], wp[4]
    span_min = wp[5]
    lsq = slope == 1
    by_index = slope == 2
    ageing = not math.isnan(max_age)
    n_agents, n_ch = r.shape
    for b in range(n_agents):
        tb = t[b]
        idx = n_obs[b]
        # (1) ageing
        if ageing:
            for i in range(3):
                if not math.isnan(row_time[b, i]) and tb - row_time[b, i] > max_age:
                    for j in range(3):
                        M[b, i, j] = 0.0
                    for c in range(n_ch):
                        P[b, i, c] = math.nan
                        w_start[b, i, c] = 0.0
                        w_end[b, i, c] = 0.0
                        w_var[b, i, c] = math.nan
                    row_time[b, i] = math.nan
                    row_len[b, i] = math.nan
                    row_start[b, i] = -1
                    row_end[b, i] = -1
        # (2)-(3) accumulate the window
        has_snap = not math.isnan(t0[b])
        u0 = u[b, 0] + du[b, 0] if has_snap else 0.0
        u1 = u[b, 1] + du[b, 1] if has_snap else 0.0
        u2 = u[b, 2] + du[b, 2] if has_snap else 0.0
        norm = math.sqrt((u0 * u0 + u1 * u1) + u2 * u2)
        wrote = has_snap and norm > s_thr
        timeout = has_snap and not wrote and tb - t0[b] > t_thr
        snap = not has_snap or wrote or timeout
        if wrote:
            h0, h1, h2 = u0 / norm, u1 / norm, u2 / norm
            k = -1
            for i in range(3):
                if math.isnan(row_time[b, i]):
                    k = i
                    break
            if k < 0:
                if rule == 2:
                    max_sim, old, _, _, _, _, least_third, abs_det = _geometry(M, row_end, b)
                    if max_sim > kappa:
                        k = old
                    elif abs_det < det_min:
                        k = least_third
                elif rule == 3:
                    k = _oldest_usable(M, row_end, b, h0, h1, h2, kappa, det_min)
                if k < 0:
                    best = -1.0
                    for i in range(3):
                        d = abs((M[b, i, 0] * h0 + M[b, i, 1] * h1) + M[b, i, 2] * h2)
                        if rule == 1:
                            red = 0.0
                            for m in range(3):
                                g = (M[b, i, 0] * M[b, m, 0] + M[b, i, 1] * M[b, m, 1]) + (
                                    M[b, i, 2] * M[b, m, 2]
                                )
                                red = red + abs(g)
                            gii = (M[b, i, 0] * M[b, i, 0] + M[b, i, 1] * M[b, i, 1]) + (
                                M[b, i, 2] * M[b, i, 2]
                            )
                            d = d * (red - abs(gii))
                        if d > best:
                            best = d
                            k = i
            M[b, k, 0] = h0
            M[b, k, 1] = h1
            M[b, k, 2] = h2
            row_time[b, k] = tb
            row_len[b, k] = norm
            row_start[b, k] = snap_idx[b]
            row_end[b, k] = idx
        s_inv = 1.0 / norm if wrote else 1.0
        s_row = norm if wrote else 1.0
        steps = float(idx - snap_idx[b])  # this reading's index in the window
        s_val = steps if by_index else norm
        for c in range(n_ch):
            rc = r[b, c]
            r_ok = not math.isnan(rc)
            valid = r_ok and has_snap
            ref_c = rc if (math.isnan(ref[b, c]) and valid) else ref[b, c]
            y = rc - ref_c if valid else 0.0
            s = s_val if valid else 0.0
            n_c = acc_n[b, c] + (1.0 if valid else 0.0)
            s1 = acc_s[b, c] + s
            s2 = acc_s2[b, c] + s * s
            y1 = acc_y[b, c] + y
            sy = acc_sy[b, c] + s * y
            if wrote:
                d0c = d0[b, c]
                start_ok = not math.isnan(d0c)
                both = start_ok and r_ok
                p = (rc - d0c) / s_row
                ws = -1.0 / s_row if both else 0.0
                we = s_inv if both else 0.0
                var = 2.0 / (s_row * s_row) if both else math.nan
                if lsq and n_c >= 3.0:
                    mean_s = s1 / n_c
                    sxx = s2 - s1 * mean_s
                    if sxx > 1e-12 * (s_row * s_row):
                        p = (sy - mean_s * y1) / sxx
                        ws = -mean_s / sxx if start_ok else 0.0
                        we = (s_row - mean_s) / sxx if r_ok else 0.0
                        var = 1.0 / sxx
                if by_index and acc_n[b, c] >= 2.0:
                    n_old = acc_n[b, c]
                    mean_j = acc_s[b, c] / n_old
                    sxx = acc_s2[b, c] - acc_s[b, c] * mean_j
                    if sxx > 0.0:
                        scale = steps / s_row
                        p = (acc_sy[b, c] - mean_j * acc_y[b, c]) / sxx * scale
                        ws = -mean_j / sxx * scale if start_ok else 0.0
                        we = 0.0
                        var = scale * scale / sxx
                P[b, k, c] = p
                w_start[b, k, c] = ws
                w_end[b, k, c] = we
                w_var[b, k, c] = var
            # (2), (3), (4) snapshots
            if snap:
                d0[b, c] = rc
                ref[b, c] = rc
                acc_n[b, c] = 1.0 if r_ok else 0.0
                acc_s[b, c] = 0.0
                acc_s2[b, c] = 0.0
                acc_y[b, c] = 0.0
                acc_sy[b, c] = 0.0
            else:
                ref[b, c] = ref_c
                acc_n[b, c] = n_c
                acc_s[b, c] = s1
                acc_s2[b, c] = s2
                acc_y[b, c] = y1
                acc_sy[b, c] = sy
        if snap:
            t0[b] = tb
            u[b, 0] = 0.0
            u[b, 1] = 0.0
            u[b, 2] = 0.0
            snap_idx[b] = idx
        else:
            u[b, 0] = u0
            u[b, 1] = u1
            u[b, 2] = u2
        t_last[b] = tb
        n_obs[b] = idx + 1
        written[b] = wrote
        # readiness of the new basis (Sec. 2.2 step 4b)
        full = not (
            math.isnan(row_time[b, 0]) or math.isnan(row_time[b, 1]) or math.isnan(row_time[b, 2])
        )
        ok = full
        if full:
            max_sim, _, _, _, _, _, _, abs_det = _geometry(M, row_end, b)
            ok = (max_sim < kappa and _span_ok(M, b, span_min)) if span_rule else (
                not max_sim > kappa
            )
            if ok and rule >= 2:
                ok = not abs_det < det_min
        ready[b] = ok


def _span_ok_py(M: FloatArray, b: int, span_min: float) -> bool:
    """As :func:`ephemeral.estimator.explore.span_ok` for agent b."""
    for j in range(3):
        hi = max(max(M[b, 0, j], M[b, 1, j]), M[b, 2, j])
        lo = min(min(M[b, 0, j], M[b, 1, j]), M[b, 2, j])
        if not hi - lo > span_min:
            return False
    return True


_span_ok = _span_ok_py

_TINY = 1e-9  # as ephemeral.estimator.explore._TINY
_DISSIMILAR = 0.5  # as ephemeral.estimator.explore.DISSIMILAR
_PARALLEL = 0.99  # as ephemeral.estimator.explore.PARALLEL


def _cross_py(
    a0: float, a1: float, a2: float, b0: float, b1: float, b2: float
) -> tuple[float, float, float]:
    """``a x b`` with the products and differences of ``ephemeral.estimator.explore._cross``."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


def _unit_py(v0: float, v1: float, v2: float) -> tuple[float, float, float]:
    """``v / |v|`` (``v`` unchanged if ``|v| = 0``), as ``ephemeral.estimator.explore._unit``."""
    n = math.sqrt((v0 * v0 + v1 * v1) + v2 * v2)
    d = n if n > 0.0 else 1.0
    return v0 / d, v1 / d, v2 / d


def _normal_py(
    a0: float,
    a1: float,
    a2: float,
    b0: float,
    b1: float,
    b2: float,
    r0: float,
    r1: float,
    r2: float,
) -> tuple[float, float, float]:
    """Unit ``a x b``, else unit ``a x r``, else ``a`` crossed with its least aligned axis."""
    c0, c1, c2 = _cross(a0, a1, a2, b0, b1, b2)
    if math.sqrt((c0 * c0 + c1 * c1) + c2 * c2) >= _TINY:
        return _unit(c0, c1, c2)
    c0, c1, c2 = _cross(a0, a1, a2, r0, r1, r2)
    if math.sqrt((c0 * c0 + c1 * c1) + c2 * c2) < _TINY:
        j = 0
        if abs(a1) < abs(a0):
            j = 1
        if abs(a2) < abs(a1 if j == 1 else a0):
            j = 2
        e0 = 1.0 if j == 0 else 0.0
        e1 = 1.0 if j == 1 else 0.0
        e2 = 1.0 if j == 2 else 0.0
        c0, c1, c2 = _cross(a0, a1, a2, e0, e1, e2)
    return _unit(c0, c1, c2)


_cross = _cross_py
_unit = _unit_py
_normal = _normal_py


def exploration_py(
    M: FloatArray,
    row_time: FloatArray,
    row_end: IntArray,
    r: FloatArray,
    wp: FloatArray,
    pair: bool,
    span_rule: bool,
    first_dissimilar: bool,
    out: FloatArray,
) -> None:
    """Exploration moves (Eqs. 6-9) as :func:`ephemeral.estimator.explore.exploration_moves`.

    Parameters
    ----------
    M, row_time, row_end : arrays of the state (read only).
    r : (B, 3) the standard-normal draw of the call.
    wp : ``[w_expl, kappa_thr, det_min, span_min]``. pair : True for the geometric rules.
    span_rule : the ``"similarity-span"`` readiness. first_dissimilar : the
    ``"first-dissimilar"`` exploration rule.
    out : (B, 3) output, moves in m; NaN rows where the agent is ready.
    """
    w_expl, kappa, det_min, span_min = wp[0], wp[1], wp[2], wp[3]
    for b in range(M.shape[0]):
        f0 = -1
        f1 = -1
        n_filled = 0
        for i in range(3):
            if not math.isnan(row_time[b, i]):
                n_filled += 1
                if f0 < 0:
                    f0 = i
                elif f1 < 0:
                    f1 = i
        r0, r1, r2 = r[b, 0], r[b, 1], r[b, 2]
        ready = False
        if n_filled == 0:
            q0, q1, q2 = _unit(r0, r1, r2)
        else:
            first, second = f0, f0
            if n_filled == 2:
                second = f1
            elif n_filled == 3:
                max_sim, old, new, third, least_a, least_b, _, abs_det = _geometry(M, row_end, b)
                if span_rule:
                    similar = not max_sim < kappa
                    unusable = not similar and not _span_ok(M, b, span_min)
                else:
                    similar = max_sim > kappa
                    unusable = False
                if pair:
                    g = (M[b, new, 0] * M[b, third, 0] + M[b, new, 1] * M[b, third, 1]) + (
                        M[b, new, 2] * M[b, third, 2]
                    )
                    first = new if similar else least_a
                    second = (new if abs(g) > kappa else third) if similar else least_b
                    unusable = unusable or (not similar and abs_det < det_min)
                else:
                    first, second = old, new
                ready = not similar and not unusable
                if first_dissimilar:
                    pick = -1
                    for thr in (_DISSIMILAR, kappa):
                        for p in range(3):
                            a = p
                            c = 0 if p == 2 else p + 1
                            d = abs(
                                (M[b, a, 0] * M[b, c, 0] + M[b, a, 1] * M[b, c, 1])
                                + M[b, a, 2] * M[b, c, 2]
                            )
                            if pick < 0 and d < thr:
                                pick = p
                    if pick < 0:
                        pick = 0
                    first = pick
                    second = 0 if pick == 2 else pick + 1
            s0, s1, s2 = M[b, second, 0], M[b, second, 1], M[b, second, 2]
            if first_dissimilar and n_filled == 2:
                g2 = (M[b, first, 0] * s0 + M[b, first, 1] * s1) + M[b, first, 2] * s2
                if abs(g2) > _PARALLEL:
                    s0, s1, s2 = s0 + r0, s1 + r1, s2 + r2
            q0, q1, q2 = _normal(
                M[b, first, 0], M[b, first, 1], M[b, first, 2], s0, s1, s2, r0, r1, r2
            )
        if ready:
            out[b, 0] = math.nan
            out[b, 1] = math.nan
            out[b, 2] = math.nan
        else:
            out[b, 0] = w_expl * q0
            out[b, 1] = w_expl * q1
            out[b, 2] = w_expl * q2


_EXPLORATION: Any = None


def get_exploration_kernel() -> Callable[..., None]:
    """Compile (once per process, cached on disk) and return the numba form of
    :func:`exploration_py`.

    Raises
    ------
    ImportError
        If numba is not installed.
    """
    global _EXPLORATION
    if _EXPLORATION is None:
        import numba

        _compile_helpers(numba)
        _EXPLORATION = numba.njit(cache=True)(exploration_py)
    kernel: Callable[..., None] = _EXPLORATION
    return kernel


def _compile_helpers(numba: Any) -> None:
    """Replace the helper functions by their compiled forms (callees before callers)."""
    global _geometry, _oldest_usable, _cross, _unit, _normal, _span_ok
    if _geometry is _geometry_py:
        _geometry = numba.njit(cache=True)(_geometry_py)
        _span_ok = numba.njit(cache=True)(_span_ok_py)
        _oldest_usable = numba.njit(cache=True)(_oldest_usable_py)
        _cross = numba.njit(cache=True)(_cross_py)
        _unit = numba.njit(cache=True)(_unit_py)
        _normal = numba.njit(cache=True)(_normal_py)


def get_kernel() -> Callable[..., None]:
    """Compile (once per process, cached on disk) and return the numba form of :func:`observe_py`.

    Raises
    ------
    ImportError
        If numba is not installed.
    """
    global _KERNEL
    if _KERNEL is None:
        import numba

        _compile_helpers(numba)
        _KERNEL = numba.njit(cache=True)(observe_py)
    kernel: Callable[..., None] = _KERNEL
    return kernel
