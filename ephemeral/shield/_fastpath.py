"""Internal: the shield's pre-checked fast paths. Not part of the API.

Callers must have validated every shape, dtype and class range themselves: nothing here
checks its inputs. :func:`use_kernel` says whether the compiled pass
(:mod:`ephemeral.shield._kernel`) serves a batch; :func:`inferred_tick` is the closed loop's
one compiled pass (:func:`ephemeral.shield.tick.shield_tick`, on records the agent built
itself), with the same bits as the validated array form.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ephemeral.shield import _kernel
from ephemeral.shield.params import ShieldParams

__all__ = ["KERNEL_FROM", "inferred_tick", "tick_tables", "use_kernel"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

#: Smallest batch B that the compiled pass serves (when numba is installed); smaller ones
#: take the array form.
KERNEL_FROM = 1


def use_kernel(b: int) -> bool:
    """Whether the compiled pass (:mod:`ephemeral.shield._kernel`) serves B agents."""
    return _kernel.NUMBA_AVAILABLE and b >= KERNEL_FROM


@lru_cache(maxsize=64)
def tick_tables(
    params: ShieldParams,
) -> tuple[tuple[FloatArray, FloatArray, FloatArray, FloatArray], IntArray, FloatArray]:
    """:func:`ephemeral.shield._kernel.tick_py`'s tables, flags and scalars (m, m/m,
    ticks), read-only, cached per (frozen) parameter record: the shield runs every tick."""
    assert params.caps is not None
    caps = np.asarray(params.caps, dtype=np.float64)
    caps.flags.writeable = False
    tables = (params.class_breaks, params.class_thresholds, caps, params.class_lengths)
    flags = np.array([params.give_way, params.escape_wait is not None], dtype=np.intp)
    scalars = np.array([
        params.range_error, params.give_way_range, params.dist_thr,
        float(params.escape_rest or 0.0), float(params.escape_gain or 1.0),
        float(params.escape_wait or 0),
    ], dtype=np.float64)  # fmt: skip
    for a in (flags, scalars):
        a.flags.writeable = False
    return tables, flags, scalars


#: The last parameter record :func:`inferred_tick` served and its :func:`tick_tables`.
_LAST_TABLES: list[tuple[Any, Any]] = [(None, None)]

#: (1, 3, 0) stand-in for the slopes when there are none (the kernel does not read it).
_NO_SLOPES = np.empty((1, 3, 0))
_NO_SLOPES.flags.writeable = False


def inferred_tick(
    params: ShieldParams, ranges: FloatArray, chosen: FloatArray,
    records: tuple[IntArray, IntArray, IntArray, IntArray, FloatArray], ahead: BoolArray,
    slopes: FloatArray | None,
) -> tuple[FloatArray, BoolArray, IntArray, IntArray, IntArray, IntArray, FloatArray]:  # fmt: skip
    """:func:`shield_inferred`, and with ``escape_wait`` the escape of the closed loop, in one
    compiled pass on inputs an agent built itself (no validation; the same bits).

    Parameters
    ----------
    params : ShieldParams
        With ``infer``.
    ranges : (B, H) float
        Neighbour readings, m (NaN: missing).
    chosen : (B, 3) float
        The set-points before the shield, m, odometry frame.
    records : (recent (B, m - 1), seen (B, m - 1, K), quiet (B,), band (B, K), probe (B, 4))
        The agent state's shield records, K >= H (channels H.. are kept as they are).
    ahead : (B, H) bool
        The neighbours each agent gives way to (:func:`ephemeral.shield.tick.gives_way_to`).
    slopes : (B, 3, >= H) float or None
        M/P range change per metre along the odometry axes, m/m (NaN: no basis).

    Returns
    -------
    setpoint (B, 3), stopped (B,), recent, seen, quiet, band, probe
        As ``records``, for the next tick; without ``escape_wait`` quiet, band and probe
        are the given arrays.
    """
    recent, seen, quiet, band, probe = records
    hit = _LAST_TABLES[0]  # one (params, tables) pair, replaced whole: safe across threads
    if hit[0] is not params:  # one record per flight: skip the dataclass hash
        hit = (params, tick_tables(params))
        _LAST_TABLES[0] = hit
    tables, flags, scalars = hit[1]
    b = ranges.shape[0]
    out = (
        np.empty((b, 3)), np.empty(b, dtype=np.bool_), np.empty(recent.shape, dtype=np.intp),
        np.empty(seen.shape, dtype=np.intp), np.empty(b, dtype=np.intp),
        np.empty(band.shape, dtype=np.intp), np.empty((b, 4)),
    )  # fmt: skip
    _kernel.get_tick_kernel()(
        np.ascontiguousarray(ranges, dtype=np.float64),  # a view's copy is the faster pass
        np.ascontiguousarray(chosen, dtype=np.float64),
        (recent, seen, quiet, band),  # built by this pass or init_agent_state (intp)
        np.ascontiguousarray(probe, dtype=np.float64), np.ascontiguousarray(ahead, dtype=np.bool_),
        _NO_SLOPES if slopes is None else np.ascontiguousarray(slopes, dtype=np.float64),
        slopes is not None, tables, flags, scalars, out,
    )  # fmt: skip
    if params.escape_wait is None:
        return out[0], out[1], out[2], out[3], quiet, band, probe
    return out
