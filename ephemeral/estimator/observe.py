"""Data accumulation of the seed's Sec. 2.1: windows, rows of M and P, forgetting."""

from __future__ import annotations

from dataclasses import fields, replace
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.choices import Backend, check_choice
from ephemeral.errors import ShapeError, as_float_array, check_finite, check_shape
from ephemeral.estimator import _observe_kernel
from ephemeral.estimator._kernels import EMPTY_ROW, STATE_FIELDS, trusted_state
from ephemeral.estimator.explore import (
    basis_geometry,
    row_to_replace,
    three_row_flags,
)
from ephemeral.estimator.state import EstimatorParams, EstimatorState, init_state

__all__ = ["forget_channels", "forget_rows", "observe"]

_Array = NDArray[np.float64]


def _validate_observation(
    state: EstimatorState, t: ArrayLike, ranges: ArrayLike, du: ArrayLike
) -> tuple[_Array, _Array, _Array]:
    b, k = state.n_agents, state.n_channels
    t_arr = as_float_array("t", t)
    if t_arr.ndim == 0:
        t_arr = np.full(b, float(t_arr))
    check_shape("t", t_arr, (b,))
    check_finite("t", t_arr)
    if (t_arr < state.t_last).any():
        raise ValueError("t must not decrease between observations of an agent")
    r = as_float_array("ranges", ranges)
    check_shape("ranges", r, (b, k))
    if np.isinf(r).any():
        raise ValueError("ranges must be finite or NaN (missing), found inf")
    if (r < 0.0).any():
        raise ValueError("ranges must be >= 0 (m) or NaN, found negative entries")
    d = as_float_array("du", du)
    check_shape("du", d, (b, 3))
    check_finite("du", d)
    return t_arr, r, d


def _row_from_window(
    d0: _Array,
    params: EstimatorParams,
    ranges: _Array,
    norm: _Array,
    acc: tuple[_Array, _Array, _Array, _Array, _Array],
) -> tuple[_Array, _Array, _Array, _Array]:
    """P row, start/end weights and variance factor of the window closing now, (N, K) each.

    ``d0``, ``ranges`` and the sums in ``acc`` are (N, K), ``norm`` (N,) > 0: the agents
    that write a row.
    """
    s = norm[:, None]
    start_ok, end_ok = np.isfinite(d0), np.isfinite(ranges)
    p_diff = (ranges - d0) / s
    both = start_ok & end_ok
    w_s = np.where(both, -1.0 / s, 0.0)
    w_e = np.where(both, 1.0 / s, 0.0)
    var = np.where(both, 2.0 / s**2, np.nan)
    if params.slope == "difference":
        return p_diff, w_s, w_e, var
    n, s1, s2, y1, sy = acc
    with np.errstate(divide="ignore", invalid="ignore"):
        mean_s = s1 / n
        sxx = s2 - s1 * mean_s
        use = (n >= 3) & (sxx > 1e-12 * s**2)
        slope = (sy - mean_s * y1) / sxx
        p = np.where(use, slope, p_diff)
        w_s = np.where(use, np.where(start_ok, -mean_s / sxx, 0.0), w_s)
        w_e = np.where(use, np.where(end_ok, (s - mean_s) / sxx, 0.0), w_e)
        var = np.where(use, 1.0 / sxx, var)
    return p, w_s, w_e, var


def _row_lsq_index(
    d0: _Array,
    ranges: _Array,
    norm: _Array,
    steps: _Array,
    acc: tuple[_Array, _Array, _Array, _Array, _Array],
) -> tuple[_Array, _Array, _Array, _Array]:
    """The ``"lsq-index"`` P row of the window closing now (the authors' code), (N, K) each.

    ``acc`` are the window's sums *before* the closing reading, over the reading index
    ``j = 0, 1, ...`` (0 = the snapshot); ``steps`` (N,) is the closing reading's index m. The
    row is the fitted slope per reading times m, over ``|u|``; the closing reading has weight
    0. Fewer than two earlier readings fall back to the difference of Eqs. 4-5.
    """
    s = norm[:, None]
    start_ok, end_ok = np.isfinite(d0), np.isfinite(ranges)
    both = start_ok & end_ok
    p_diff = (ranges - d0) / s
    w_s = np.where(both, -1.0 / s, 0.0)
    w_e = np.where(both, 1.0 / s, 0.0)
    var = np.where(both, 2.0 / s**2, np.nan)
    n, s1, s2, y1, sy = acc
    with np.errstate(divide="ignore", invalid="ignore"):
        mean_j = s1 / n
        sxx = s2 - s1 * mean_j
        use = (n >= 2) & (sxx > 0.0)
        scale = steps[:, None] / s
        p = np.where(use, (sy - mean_j * y1) / sxx * scale, p_diff)
        w_s = np.where(use, np.where(start_ok, -mean_j / sxx * scale, 0.0), w_s)
        w_e = np.where(use, 0.0, w_e)
        var = np.where(use, scale * scale / sxx, var)
    return p, w_s, w_e, var


def observe(
    state: EstimatorState,
    params: EstimatorParams,
    t: ArrayLike,
    ranges: ArrayLike,
    du: ArrayLike,
    backend: Backend = "auto",
) -> tuple[EstimatorState, NDArray[np.bool_]]:
    """One data-accumulation step for B agents (seed Section 2.1, Eqs. 1-5).

    Per agent: (1) rows older than ``max_age`` become empty; (2) without a snapshot, take
    one (``t0 = t``, ``d0 = ranges``, ``u = 0``; ``du`` is ignored); (3) otherwise
    ``u += du``, and if ``|u| > s_thr`` write ``M_k = u/|u|`` and ``P_k`` (Eqs. 4-5 divided by
    ``|u|``, or the lsq slope) into the row chosen by
    :func:`ephemeral.estimator.explore.choose_row`, then take a new snapshot; (4) else, if
    ``t - t0 > t_thr``, take a new snapshot (the window is discarded).

    Parameters
    ----------
    state : EstimatorState
    params : EstimatorParams
    t : float or (B,) array_like
        Time of the readings (s); finite, not decreasing per agent.
    ranges : (B, K) array_like
        Ranges (m), >= 0; NaN = not measured.
    du : (B, 3) array_like
        Own displacement since the previous call (m, odometry frame, Eq. 3); finite.
    backend : {"auto", "numba", "numpy"}
        ``"numpy"``: array expressions over the batch. ``"numba"``: one compiled pass per
        agent (:mod:`ephemeral.estimator._observe_kernel`, compiled on first use) with the same
        floating-point operations in the same order, hence a bit-identical state.
        ``"auto"``: numba if installed.

    Returns
    -------
    new_state : EstimatorState
    written : (B,) bool ndarray
        Which agents wrote a row.

    Raises
    ------
    ShapeError
        If ``t``, ``ranges`` or ``du`` has the wrong shape.
    ValueError
        For non-finite or decreasing ``t``, non-finite ``du``, negative or infinite ranges,
        or an unknown ``backend``.
    ImportError
        For ``backend="numba"`` when numba is not installed.

    Examples
    --------
    >>> import numpy as np
    >>> p = EstimatorParams()
    >>> s = init_state(1, 1)
    >>> s, w = observe(s, p, 0.0, [[2.0]], [[0.0, 0.0, 0.0]])
    >>> s, w = observe(s, p, 0.1, [[1.6]], [[0.4, 0.0, 0.0]])
    >>> bool(w[0]), s.M[0, 0].tolist(), round(float(s.P[0, 0, 0]), 6)
    (True, [1.0, 0.0, 0.0], -1.0)
    """
    check_choice("backend", backend, Backend)
    if backend == "numba" and not _observe_kernel.NUMBA_AVAILABLE:
        raise ImportError("backend='numba' needs numba, which is not installed")
    t_arr, r, du_arr = _validate_observation(state, t, ranges, du)
    if backend == "numba" or (backend == "auto" and _observe_kernel.NUMBA_AVAILABLE):
        return _observe_numba(state, params, t_arr, r, du_arr)
    return _observe_numpy(state, params, t_arr, r, du_arr)


@lru_cache(maxsize=64)
def _kernel_params(params: EstimatorParams) -> _Array:
    """The kernel's thresholds (s_thr, t_thr, kappa_thr, det_min, max_age or NaN, span_min);
    read-only, cached per (frozen) parameter record: observe runs every tick."""
    max_age = np.nan if params.max_age is None else params.max_age
    wp = np.array(
        [params.s_thr, params.t_thr, params.kappa_thr, params.det_min, max_age, params.span_min]
    )
    wp.flags.writeable = False
    return wp


def _observe_numba(
    state: EstimatorState, params: EstimatorParams, t: _Array, r: _Array, du: _Array
) -> tuple[EstimatorState, NDArray[np.bool_]]:
    """:func:`observe` by :func:`ephemeral.estimator._observe_kernel.observe_py`, compiled."""
    copies = [getattr(state, name).copy() for name in STATE_FIELDS]
    wp = _kernel_params(params)
    written = np.empty(state.n_agents, dtype=np.bool_)
    _observe_kernel.get_kernel()(
        *copies,
        np.ascontiguousarray(t),
        np.ascontiguousarray(r),
        np.ascontiguousarray(du),
        wp,
        _observe_kernel.RULE_CODE[params.replacement],
        _observe_kernel.SLOPE_CODE[params.slope],
        params.readiness == "similarity-span",
        written,
    )
    return trusted_state(dict(zip(STATE_FIELDS, copies, strict=True))), written


def _observe_numpy(
    state: EstimatorState, params: EstimatorParams, t_arr: _Array, r: _Array, du_arr: _Array
) -> tuple[EstimatorState, NDArray[np.bool_]]:
    """:func:`observe` as array expressions over the batch (the reference path)."""
    idx = state.n_obs
    arrays = {name: getattr(state, name) for name in STATE_FIELDS}  # read-only, shared

    _expire_rows(arrays, state, params, t_arr)  # (1) ageing

    # (2)-(3) accumulate the window
    has_snap = np.isfinite(state.t0)
    u = np.where(has_snap[:, None], state.u + du_arr, 0.0)
    norm = np.sqrt((u[:, 0] * u[:, 0] + u[:, 1] * u[:, 1]) + u[:, 2] * u[:, 2])  # as the kernel
    valid = np.isfinite(r) & has_snap[:, None]
    ref = np.where(np.isnan(state.ref) & valid, r, state.ref)
    y = np.where(valid, r - ref, 0.0)
    by_index = params.slope == "lsq-index"
    steps = (idx - state.snap_idx).astype(np.float64)  # this reading's index in the window
    s = np.where(valid, (steps if by_index else norm)[:, None], 0.0)
    acc = (
        state.acc_n + valid,
        state.acc_s + s,
        state.acc_s2 + s**2,
        state.acc_y + y,
        state.acc_sy + s * y,
    )
    written = has_snap & (norm > params.s_thr)
    if written.any():
        w = np.flatnonzero(written)
        u_hat = u[w] / norm[w, None]
        acc_w = (acc[0][w], acc[1][w], acc[2][w], acc[3][w], acc[4][w])
        if by_index:
            old = (state.acc_n, state.acc_s, state.acc_s2, state.acc_y, state.acc_sy)
            acc_old = (old[0][w], old[1][w], old[2][w], old[3][w], old[4][w])
            new_p, new_ws, new_we, new_var = _row_lsq_index(
                state.d0[w], r[w], norm[w], steps[w], acc_old
            )
        else:
            new_p, new_ws, new_we, new_var = _row_from_window(
                state.d0[w], params, r[w], norm[w], acc_w
            )
        k = row_to_replace(
            arrays["M"][w], arrays["row_time"][w], arrays["row_end"][w], params, u_hat
        )
        for name, value in (
            ("M", u_hat),
            ("P", new_p),
            ("w_start", new_ws),
            ("w_end", new_we),
            ("w_var", new_var),
            ("row_time", t_arr[w]),
            ("row_len", norm[w]),
            ("row_start", state.snap_idx[w]),
            ("row_end", idx[w]),
        ):
            out = arrays[name].copy()
            out[w, k] = value
            arrays[name] = out

    # (2), (3), (4) snapshots
    timeout = has_snap & ~written & (t_arr - state.t0 > params.t_thr)
    snap = ~has_snap | written | timeout
    arrays.update(_snapshot_fields(state, snap, t_arr, r, u, ref, acc))
    geo = basis_geometry(arrays["M"], arrays["row_end"])
    full, similar, unusable = three_row_flags(arrays["M"], arrays["row_time"], params, geo)
    arrays["ready"] = full & ~similar & ~unusable
    return trusted_state(arrays), written


def _expire_rows(
    arrays: dict[str, NDArray[np.generic]], state: EstimatorState, params: EstimatorParams,
    t_arr: _Array,
) -> None:
    """Empty, in ``arrays``, the rows older than ``params.max_age`` (step 0 of observe)."""
    if params.max_age is None:
        return
    expired = state.filled & (t_arr[:, None] - state.row_time > params.max_age)
    if expired.any():
        for name, empty in EMPTY_ROW.items():
            old = arrays[name]
            sel = expired.reshape(expired.shape + (1,) * (old.ndim - 2))
            arrays[name] = np.where(sel, empty, old)


def _snapshot_fields(
    state: EstimatorState, snap: NDArray[np.bool_], t_arr: _Array, r: _Array, u: _Array,
    ref: _Array, acc: tuple[_Array, _Array, _Array, _Array, _Array],
) -> dict[str, NDArray[np.generic]]:
    """The window fields after this reading: a new snapshot where ``snap``, else grown."""
    idx = state.n_obs
    snap_k = snap[:, None]
    return {
        "t0": np.where(snap, t_arr, state.t0),
        "d0": np.where(snap_k, r, state.d0),
        "u": np.where(snap_k, 0.0, u),
        "snap_idx": np.where(snap, idx, state.snap_idx),
        "t_last": t_arr.copy(),
        "n_obs": idx + 1,
        "ref": np.where(snap_k, r, ref),
        "acc_n": np.where(snap_k, np.isfinite(r).astype(np.float64), acc[0]),
        "acc_s": np.where(snap_k, 0.0, acc[1]),
        "acc_s2": np.where(snap_k, 0.0, acc[2]),
        "acc_y": np.where(snap_k, 0.0, acc[3]),
        "acc_sy": np.where(snap_k, 0.0, acc[4]),
    }


def _bool_mask(name: str, value: ArrayLike, shape: tuple[int, ...]) -> NDArray[np.bool_]:
    """``value`` as a boolean array of ``shape``; ShapeError / ValueError naming ``name``."""
    m = np.asarray(value)
    if m.shape != shape:
        shown = f"({shape[0]},)" if len(shape) == 1 else str(shape)
        raise ShapeError(f"{name} must have shape {shown}, found {m.shape}")
    if m.dtype != np.bool_:
        raise ValueError(f"{name} must be boolean, found dtype {m.dtype}")
    return m


def forget_rows(state: EstimatorState, mask: ArrayLike) -> EstimatorState:
    """Empty the estimators of the agents in ``mask`` so that they re-explore from scratch.

    For the selected agents every row of M and P and all per-row fields become empty, the
    snapshot and the least-squares sums are dropped and ``ready`` becomes False; their
    ``t_last`` and ``n_obs`` are kept, so time must still not decrease and observation
    indices keep counting. The next :func:`observe` of such an agent only takes a snapshot
    (Sec. 2.1 step 1) and :func:`exploration_moves` starts again from Eq. 6. Agents outside
    ``mask`` are returned bit for bit unchanged.

    Parameters
    ----------
    state : EstimatorState
        Batch of B agents.
    mask : (B,) array_like of bool
        True for the agents to reset.

    Returns
    -------
    EstimatorState

    Raises
    ------
    ShapeError
        If ``mask`` is not of shape (B,).
    ValueError
        If ``mask`` is not boolean.

    Examples
    --------
    >>> import numpy as np
    >>> p = EstimatorParams()
    >>> s = init_state(2, 1)
    >>> s, _ = observe(s, p, 0.0, [[5.0], [5.0]], np.zeros((2, 3)))
    >>> s, _ = observe(s, p, 0.1, [[4.6], [4.6]], [[0.4, 0, 0], [0.4, 0, 0]])
    >>> forget_rows(s, [True, False]).filled.tolist()
    [[False, False, False], [True, False, False]]
    """
    m = _bool_mask("mask", mask, (state.n_agents,))
    empty = init_state(state.n_agents, state.n_channels)
    kept = {"t_last", "n_obs"}
    changes = {}
    for f in fields(state):
        if f.name in kept:
            continue
        old = getattr(state, f.name)
        sel = m.reshape(m.shape + (1,) * (old.ndim - 1))
        changes[f.name] = np.where(sel, getattr(empty, f.name), old)
    return replace(state, **changes)


#: Per-channel fields of :class:`EstimatorState` and their value for a channel with no data.
_CHANNEL_EMPTY: dict[str, float] = {
    "P": np.nan,
    "w_start": 0.0,
    "w_end": 0.0,
    "w_var": np.nan,
    "d0": np.nan,
    "ref": np.nan,
    "acc_n": 0.0,
    "acc_s": 0.0,
    "acc_s2": 0.0,
    "acc_y": 0.0,
    "acc_sy": 0.0,
}


def forget_channels(state: EstimatorState, channels: ArrayLike) -> EstimatorState:
    """Drop what the estimators learned about chosen range channels (a channel changed source).

    A channel that starts to carry another neighbour (or none) must not mix that neighbour's
    ranges with the previous one's: for every selected ``(agent, channel)`` its column of P
    (all three rows) becomes unknown (NaN, with zero window weights and NaN variance), its
    snapshot range and its least-squares sums of the open window are dropped. The rows of M,
    the other channels and the agents' clocks are kept, so the basis stays ready and
    :func:`predict` returns NaN for the channel until new rows carry it (the decision then
    predicts no change for it, :func:`ephemeral.decision.select`). Entries outside
    ``channels`` are returned bit for bit unchanged, and the state itself when nothing is
    selected.

    Parameters
    ----------
    state : EstimatorState
        Batch of B agents, K channels.
    channels : (B, K) array_like of bool
        True for the channels to forget.

    Returns
    -------
    EstimatorState

    Raises
    ------
    ShapeError
        If ``channels`` is not of shape (B, K).
    ValueError
        If ``channels`` is not boolean.

    Examples
    --------
    >>> import numpy as np
    >>> p = EstimatorParams()
    >>> s = init_state(1, 2)
    >>> s, _ = observe(s, p, 0.0, [[5.0, 3.0]], np.zeros((1, 3)))
    >>> s, _ = observe(s, p, 0.1, [[4.6, 3.4]], [[0.4, 0, 0]])
    >>> np.round(forget_channels(s, [[False, True]]).P[0, 0], 6).tolist()
    [-1.0, nan]
    """
    m = _bool_mask("channels", channels, (state.n_agents, state.n_channels))
    if not m.any():
        return state
    arrays = {name: getattr(state, name) for name in STATE_FIELDS}
    per_row = m[:, None, :]
    for name, empty in _CHANNEL_EMPTY.items():
        old = arrays[name]
        arrays[name] = np.where(per_row if old.ndim == 3 else m, empty, old)
    return trusted_state(arrays)
