"""Compiled (numba) form of :func:`ephemeral.decision.candidates.select`: one pass, no temporaries.

The kernel evaluates the same cost terms as the numpy path of ``select`` (seed Eqs. 16-21
and 28-30, the obstacle term and the veto layer) with the same floating-point operations in
the same order: channel sums run in channel order (as
:func:`ephemeral.decision._kernels.sum_channels`),
each term is formed as in :mod:`ephemeral.decision.costs`, and the terms are added in the order
cohesion, separation, elevation, target, calm, obstacle, floor. No fast-math (and no fused
multiply-add), so the two paths give the same costs and the same argmin (tested in
``tests/ephemeral/decision/test_select_kernel.py``).

numba is optional: this module imports it only inside :func:`get_kernel`.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

__all__ = ["NUMBA_AVAILABLE", "PARAM_INDEX", "get_kernel", "select_py"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

#: True when numba can be imported.
NUMBA_AVAILABLE: Final = importlib.util.find_spec("numba") is not None

#: Positions of the scalars in the kernel's parameter vector.
PARAM_INDEX: Final = {
    name: i
    for i, name in enumerate(
        (
            "w_coh", "w_sep", "w_tar", "w_elev", "w_obs", "sep_offset", "r_obs", "r_drone",
            "zeta_elev", "x0", "floor_value", "floor_slope", "ramp", "z_sign", "has_z",
            "ground", "use_obs", "veto", "has_veto", "w_floor", "z_floor", "use_floor",
        )
    )
}  # fmt: skip

_KERNEL: Any = None
_prange: Any = range  # numba.prange once compiled (see get_kernel)


def select_py(
    q: FloatArray,
    change: FloatArray,
    gradient: FloatArray,
    linear: bool,
    ranges: FloatArray,
    member: BoolArray,
    z: FloatArray,
    calm_c: FloatArray,
    n_nb: int,
    n_t: int,
    wp: FloatArray,
    index_out: IntArray,
    cost_out: FloatArray,
) -> int:
    """Scalar loop over agents, channels and candidates; fills ``index_out``, ``cost_out`` (B,).

    Parameters
    ----------
    q : (C, 3) candidate displacements, m.
    change : (B, C, K) predicted range changes, m (NaN allowed); read unless ``linear``.
    gradient : (B, 3, K) range gradients ``M^-1 P`` (Eq. 11); read if ``linear``, when the
        change of channel k for candidate c is ``(q_c0 g_0k + q_c1 g_1k) + q_c2 g_2k``.
    linear : which of the two predictions to use.
    ranges : (B, K) current ranges, m (NaN = unknown).
    member : (B, H) neighbourhood mask.
    z : (B,) altitude or depth, m (ignored unless ``has_z``).
    calm_c : (C,) calm cost of each candidate (zeros when the term is off).
    n_nb, n_t : numbers of neighbour and target channels; the rest are obstacles.
    wp : parameter vector, order :data:`PARAM_INDEX`.

    Returns
    -------
    int
        0 on success; 1 if a predicted change is infinite (outputs then undefined).
    """
    b_n = ranges.shape[0]
    # blocks of agents, one per thread in the compiled kernel (results do not depend on the
    # split: every agent is computed alone, in the same order of operations)
    n_blocks = 1 if b_n < 64 else 8
    flags = np.zeros(n_blocks, dtype=np.int64)
    for blk in _prange(n_blocks):
        lo = (blk * b_n) // n_blocks
        hi = ((blk + 1) * b_n) // n_blocks
        flags[blk] = _select_block(
            lo, hi, q, change, gradient, linear, ranges, member, z, calm_c, n_nb, n_t, wp,
            index_out, cost_out,
        )  # fmt: skip
    return 1 if flags.sum() > 0 else 0


def _select_block_py(
    lo: int,
    hi: int,
    q: FloatArray,
    change: FloatArray,
    gradient: FloatArray,
    linear: bool,
    ranges: FloatArray,
    member: BoolArray,
    z: FloatArray,
    calm_c: FloatArray,
    n_nb: int,
    n_t: int,
    wp: FloatArray,
    index_out: IntArray,
    cost_out: FloatArray,
) -> int:
    """:func:`select_py` for the agents ``lo <= b < hi`` (one thread's share)."""
    k_n = ranges.shape[1]
    c_n = q.shape[0]
    w_coh, w_sep, w_tar, w_elev, w_obs = wp[0], wp[1], wp[2], wp[3], wp[4]
    a_sep, r_obs, r_drone, zeta = wp[5], wp[6], wp[7], wp[8]
    x0, value, slope = wp[9], wp[10], wp[11]
    ramp = wp[12] != 0.0
    z_sign = wp[13]
    has_z = wp[14] != 0.0
    ground = wp[15] != 0.0
    use_obs = wp[16] != 0.0
    veto = wp[17]
    has_veto = wp[18] != 0.0
    w_floor, z_floor = wp[19], wp[20]
    use_floor = wp[21] != 0.0
    inf = math.inf
    # per-candidate buffers of one agent; each loop over candidates is independent across c
    # (every sum runs over channels, in channel order), so it vectorises without reordering
    q0 = np.ascontiguousarray(q[:, 0])
    q1 = np.ascontiguousarray(q[:, 1])
    q2 = np.ascontiguousarray(q[:, 2])
    dj = np.empty(c_n)
    coh = np.empty(c_n)
    sep = np.empty(c_n)
    tar = np.empty(c_n)
    obs = np.empty(c_n)
    nearest = np.empty(c_n)
    cost = np.empty(c_n)
    zh = np.zeros(c_n)
    bad = False
    for b in range(lo, hi):
        coh[:] = 0.0
        sep[:] = 0.0
        tar[:] = 0.0
        obs[:] = 0.0
        nearest[:] = inf
        if has_z:
            for c in range(c_n):
                zh[c] = z[b] + z_sign * q2[c]
        count = 0
        for j in range(k_n):
            rj = ranges[b, j]
            known = not math.isnan(rj)
            is_nb = j < n_nb
            is_obs = j >= n_nb + n_t
            if is_nb:
                known = known and member[b, j]
            if is_obs:
                known = known and use_obs
            # predicted ranges of channel j (Eqs. 29-30); NaN change = no change
            if linear:
                g0 = gradient[b, 0, j]
                g1 = gradient[b, 1, j]
                g2 = gradient[b, 2, j]
                for c in range(c_n):
                    ch = (q0[c] * g0 + q1[c] * g1) + q2[c] * g2
                    bad |= math.isinf(ch)
                    dj[c] = rj + (0.0 if math.isnan(ch) else ch)
            else:
                for c in range(c_n):
                    ch = change[b, c, j]
                    bad |= math.isinf(ch)
                    dj[c] = rj + (0.0 if math.isnan(ch) else ch)
            if not known:
                continue
            if is_nb:
                count += 1
                for c in range(c_n):
                    d = dj[c]
                    coh[c] += d * d
                    gap = d - a_sep
                    low = gap <= x0
                    inv = 1.0 / (x0 if low else gap)
                    term = inv * inv
                    if ramp and low:
                        term = value + slope * (x0 - gap)
                    sep[c] += term
                    nearest[c] = d if d < nearest[c] else nearest[c]
            elif is_obs:
                for c in range(c_n):
                    gap = dj[c] - r_obs - r_drone
                    low = gap <= x0
                    inv = 1.0 / (x0 if low else gap)
                    term = inv * inv
                    if ramp and low:
                        term = value + slope * (x0 - gap)
                    obs[c] += term
            elif ground:
                for c in range(c_n):
                    lh = dj[c]
                    horiz = lh * lh - zh[c] * zh[c]
                    tar[c] += w_tar * math.sqrt(horiz if horiz > 0.0 else 0.0)
            else:
                for c in range(c_n):
                    tar[c] += w_tar * dj[c]
        denom = max(float(count), 1.0)
        for c in range(c_n):
            total = (w_coh * coh[c]) / denom + (w_sep * sep[c]) / denom
            if has_z and ground:
                diff = zeta - zh[c]
                total += w_elev * (diff * diff)
            if n_t > 0:
                total += tar[c]
            total += calm_c[c]
            if use_obs and k_n > n_nb + n_t:
                total += w_obs * obs[c]
            if use_floor and has_z:
                gap = zh[c] - z_floor
                low = gap <= x0
                inv = 1.0 / (x0 if low else gap)
                term = inv * inv
                if ramp and low:
                    term = value + slope * (x0 - gap)
                total += w_floor * term
            cost[c] = total
        best = inf
        best_i = -1
        far = -inf
        far_i = -1
        for c in range(c_n):
            v = cost[c]
            if has_veto:
                if nearest[c] < veto:
                    v = inf
                if nearest[c] >= far:
                    far = nearest[c]
                    far_i = c
            if v <= best:
                best = v
                best_i = c
        if has_veto and far < veto:
            # every candidate vetoed: the largest predicted minimum range, last among ties
            best_i = far_i
        index_out[b] = best_i
        cost_out[b] = best
    return 1 if bad else 0


_select_block: Any = _select_block_py  # the compiled form once get_kernel has run


def get_kernel() -> Callable[..., int]:
    """Compile (once per process, cached on disk) and return the numba form of :func:`select_py`.

    Raises
    ------
    ImportError
        If numba is not installed.
    """
    global _KERNEL
    if _KERNEL is None:
        import numba

        # error_model="numpy": IEEE division without a zero check (the divisors here are
        # > 0: a gap above x0 > 0, x0 itself, or a member count >= 1), which lets the loops
        # over candidates vectorise; results are unchanged
        global _prange, _select_block
        _prange = numba.prange
        block = numba.njit(cache=True, error_model="numpy")(_select_block_py)
        _select_block = block
        threaded = numba.njit(cache=True, error_model="numpy", parallel=True)(select_py)

        def dispatch(*args: Any) -> int:
            # few agents: the serial block kernel, without waking numba's threads
            b_n = args[4].shape[0]
            if b_n < 64:
                return int(block(0, b_n, *args))
            return int(threaded(*args))

        _KERNEL = dispatch
    kernel: Callable[..., int] = _KERNEL
    return kernel
