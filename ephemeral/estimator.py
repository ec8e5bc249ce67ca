"""The M/P basis estimator of the seed's Section 2, batched over agents.

Each agent keeps M (3 x 3, rows: unit displacements in its odometry frame) and P (3 x K, row k:
change of each of K range channels per metre moved along ``M_k``), plus a snapshot of the
ranges taken when the current measurement window opened. :func:`observe` is the data
accumulation of Section 2.1, :func:`predict` the exploitation of Section 2.3 (Eqs. 10-11),
and :func:`predict_covariance` its first-order error; :func:`forget_rows` empties chosen
agents so that they re-explore. Exploration (Section 2.2) lives in
:mod:`ephemeral.exploration`. :class:`BasisEstimator` holds one agent for interactive use.

All functions are pure: they return new states and never modify their arguments.
:func:`observe` and :func:`exploration_moves` run compiled (numba, optional) or as numpy
array expressions, with bit-identical results (``backend`` argument).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral import _observe_kernel
from ephemeral.errors import NotReadyError, ShapeError, as_float_array, check_finite, check_shape
from ephemeral.exploration import (
    BACKENDS,
    GEOMETRIC_RULES,
    basis_geometry,
    exploration_moves,
    is_ready,
    row_to_replace,
)

__all__ = [
    "BasisEstimator",
    "EstimatorParams",
    "EstimatorState",
    "exploration_moves",
    "forget_rows",
    "init_state",
    "is_ready",
    "observe",
    "predict",
    "predict_covariance",
]

REPLACEMENT_RULES = ("paper", "weighted", "pair", "fresh")
SLOPE_RULES = ("difference", "lsq")
_Array = NDArray[np.float64]


@dataclass(frozen=True)
class EstimatorParams:
    """Parameters of the M/P estimator.

    Attributes
    ----------
    s_thr : float
        Movement threshold (m), > 0: a row is written once ``|u| > s_thr`` (Sec. 2.1 step 3).
    t_thr : float
        Window timeout (s), > 0: a window older than this without enough motion is discarded
        (step 3b).
    w_expl : float
        Exploration step length (m), > 0 (Eqs. 6-9).
    kappa_thr : float
        Similarity threshold on ``|M_k . M_m|`` (step 4a), in (0, 1).
    det_min : float
        Minimum ``|det M|`` for a usable basis under the ``"pair"`` and ``"fresh"`` rules,
        in [0, 1).
    replacement : str
        ``"paper"`` (the seed's most-similar rule), ``"weighted"`` (the authors' later code),
        ``"pair"`` (default) or ``"fresh"`` (the oldest row that keeps a usable basis); see
        :func:`ephemeral.exploration.choose_row`.
    max_age : float or None
        Rows older than this (s), > 0, become empty; None keeps rows forever.
    slope : str
        ``"difference"`` (Eqs. 4-5: end minus start reading over ``|u|``) or ``"lsq"``
        (least-squares slope of each channel's range against ``|u|`` over the window).
    """

    s_thr: float = 0.35
    t_thr: float = 0.5
    w_expl: float = 0.35
    kappa_thr: float = 0.9
    det_min: float = 0.2
    replacement: str = "pair"
    max_age: float | None = None
    slope: str = "difference"

    def __post_init__(self) -> None:
        for name in ("s_thr", "t_thr", "w_expl"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not 0.0 < self.kappa_thr < 1.0:
            raise ValueError(f"kappa_thr must lie in (0, 1), got {self.kappa_thr!r}")
        if not 0.0 <= self.det_min < 1.0:
            raise ValueError(f"det_min must lie in [0, 1), got {self.det_min!r}")
        if self.replacement not in REPLACEMENT_RULES:
            raise ValueError(
                f"replacement must be one of {REPLACEMENT_RULES}, got {self.replacement!r}"
            )
        if self.slope not in SLOPE_RULES:
            raise ValueError(f"slope must be one of {SLOPE_RULES}, got {self.slope!r}")
        if self.max_age is not None and not (np.isfinite(self.max_age) and self.max_age > 0.0):
            raise ValueError(f"max_age must be None or a finite number > 0, got {self.max_age!r}")


@dataclass(frozen=True)
class EstimatorState:
    """State of B estimators (leading axis: agents, or runs x agents flattened).

    Arrays are read-only. Row bookkeeping (one entry per row of M):

    Attributes
    ----------
    M : (B, 3, 3) ndarray
        Rows: unit displacements (odometry frame); zeros where empty.
    P : (B, 3, K) ndarray
        Range change per metre along each row (m/m); NaN where unknown or empty.
    row_time : (B, 3) ndarray
        Time the row was written (s); NaN = empty.
    row_len : (B, 3) ndarray
        Length ``|u|`` of the move that wrote the row (m); NaN = empty.
    row_start, row_end : (B, 3) int ndarray
        Observation index of the first and last reading of the row's window; -1 = empty.
    w_start, w_end : (B, 3, K) ndarray
        Weight (1/m) of the window's first and last reading in ``P_k`` (needed because
        consecutive windows share a reading); 0 where the reading was not used.
    w_var : (B, 3, K) ndarray
        Variance of ``P_k`` per unit range variance (1/m^2): ``2 / s^2`` for a difference,
        ``1 / S_xx`` for a least-squares slope; NaN where ``P`` is NaN.
    t0 : (B,) ndarray
        Snapshot time (s); NaN = no snapshot.
    d0 : (B, K) ndarray
        Ranges at the snapshot (m).
    u : (B, 3) ndarray
        Displacement accumulated since the snapshot (m, odometry frame).
    snap_idx : (B,) int ndarray
        Observation index of the snapshot.
    t_last : (B,) ndarray
        Time of the last observation (s); NaN before the first.
    n_obs : (B,) int ndarray
        Number of observations so far (the index of the next one).
    ready : (B,) bool ndarray
        :func:`is_ready` for the parameters of the last :func:`observe`; :func:`predict`
        returns NaN where False.
    ref : (B, K) ndarray
        First finite reading of each channel in the window (m): origin of the lsq sums.
    acc_n, acc_s, acc_s2, acc_y, acc_sy : (B, K) ndarray
        Running least-squares sums over the window's finite readings: count, sum of
        ``s = |u|`` (m), of ``s^2``, of ``y = range - ref`` (m) and of ``s y``.
    """

    M: _Array
    P: _Array
    row_time: _Array
    row_len: _Array
    row_start: NDArray[np.int64]
    row_end: NDArray[np.int64]
    w_start: _Array
    w_end: _Array
    w_var: _Array
    t0: _Array
    d0: _Array
    u: _Array
    snap_idx: NDArray[np.int64]
    t_last: _Array
    n_obs: NDArray[np.int64]
    ready: NDArray[np.bool_]
    ref: _Array
    acc_n: _Array
    acc_s: _Array
    acc_s2: _Array
    acc_y: _Array
    acc_sy: _Array

    def __post_init__(self) -> None:
        for f in fields(self):
            getattr(self, f.name).flags.writeable = False

    @property
    def filled(self) -> NDArray[np.bool_]:
        """(B, 3) bool: which rows of M hold a displacement."""
        return np.isfinite(self.row_time)

    @property
    def n_agents(self) -> int:
        """Batch size B."""
        return int(self.M.shape[0])

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return int(self.P.shape[2])


_FIELDS = tuple(f.name for f in fields(EstimatorState))

#: Value of each per-row field for an empty row.
_EMPTY_ROW: dict[str, float] = {
    "M": 0.0,
    "P": np.nan,
    "row_time": np.nan,
    "row_len": np.nan,
    "row_start": -1,
    "row_end": -1,
    "w_start": 0.0,
    "w_end": 0.0,
    "w_var": np.nan,
}


def _trusted_state(arrays: dict[str, NDArray[np.generic]]) -> EstimatorState:
    """An :class:`EstimatorState` from arrays this module built (right shapes and dtypes).

    Skips the dataclass machinery of the internal hot path: every array is made read-only,
    exactly as ``__post_init__`` does, and arrays may be shared with the previous state
    because no state array is ever written.
    """
    state = object.__new__(EstimatorState)
    for value in arrays.values():
        value.flags.writeable = False
    state.__dict__.update(arrays)  # the frozen dataclass has no __slots__
    return state


def init_state(n_agents: int, n_channels: int) -> EstimatorState:
    """Empty estimators: no rows, no snapshot.

    Parameters
    ----------
    n_agents : int
        Batch size B >= 1.
    n_channels : int
        Range channels K >= 1 (neighbours, then targets, then obstacles).

    Returns
    -------
    EstimatorState

    Examples
    --------
    >>> init_state(4, 6).P.shape
    (4, 3, 6)
    """
    if int(n_agents) != n_agents or n_agents < 1:
        raise ValueError(f"n_agents must be an integer >= 1, got {n_agents!r}")
    if int(n_channels) != n_channels or n_channels < 1:
        raise ValueError(f"n_channels must be an integer >= 1, got {n_channels!r}")
    b, k = int(n_agents), int(n_channels)
    nan_bk = np.full((b, k), np.nan)
    zeros_bk = np.zeros((b, k))
    return EstimatorState(
        M=np.zeros((b, 3, 3)),
        P=np.full((b, 3, k), np.nan),
        row_time=np.full((b, 3), np.nan),
        row_len=np.full((b, 3), np.nan),
        row_start=np.full((b, 3), -1, dtype=np.int64),
        row_end=np.full((b, 3), -1, dtype=np.int64),
        w_start=np.zeros((b, 3, k)),
        w_end=np.zeros((b, 3, k)),
        w_var=np.full((b, 3, k), np.nan),
        t0=np.full(b, np.nan),
        d0=nan_bk,
        u=np.zeros((b, 3)),
        snap_idx=np.full(b, -1, dtype=np.int64),
        t_last=np.full(b, np.nan),
        n_obs=np.zeros(b, dtype=np.int64),
        ready=np.zeros(b, dtype=np.bool_),
        ref=nan_bk.copy(),
        acc_n=zeros_bk,
        acc_s=zeros_bk.copy(),
        acc_s2=zeros_bk.copy(),
        acc_y=zeros_bk.copy(),
        acc_sy=zeros_bk.copy(),
    )


def _validate_observation(
    state: EstimatorState, t: ArrayLike, ranges: ArrayLike, du: ArrayLike
) -> tuple[_Array, _Array, _Array]:
    b, k = state.n_agents, state.n_channels
    t_arr = as_float_array("t", t)
    if t_arr.ndim == 0:
        t_arr = np.full(b, float(t_arr))
    check_shape("t", t_arr, (b,))
    check_finite("t", t_arr)
    if np.any(t_arr < state.t_last):
        raise ValueError("t must not decrease between observations of an agent")
    r = as_float_array("ranges", ranges)
    check_shape("ranges", r, (b, k))
    if np.any(np.isinf(r)):
        raise ValueError("ranges must be finite or NaN (missing), found inf")
    if np.any(r < 0.0):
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


def observe(
    state: EstimatorState,
    params: EstimatorParams,
    t: ArrayLike,
    ranges: ArrayLike,
    du: ArrayLike,
    backend: str = "auto",
) -> tuple[EstimatorState, NDArray[np.bool_]]:
    """One data-accumulation step for B agents (seed Section 2.1, Eqs. 1-5).

    Per agent: (1) rows older than ``max_age`` become empty; (2) without a snapshot, take
    one (``t0 = t``, ``d0 = ranges``, ``u = 0``; ``du`` is ignored); (3) otherwise
    ``u += du``, and if ``|u| > s_thr`` write ``M_k = u/|u|`` and ``P_k`` (Eqs. 4-5 divided by
    ``|u|``, or the lsq slope) into the row chosen by
    :func:`ephemeral.exploration.choose_row`, then take a new snapshot; (4) else, if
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
        agent (:mod:`ephemeral._observe_kernel`, compiled on first use) with the same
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
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "numba" and not _observe_kernel.NUMBA_AVAILABLE:
        raise ImportError("backend='numba' needs numba, which is not installed")
    t_arr, r, du_arr = _validate_observation(state, t, ranges, du)
    if backend == "numba" or (backend == "auto" and _observe_kernel.NUMBA_AVAILABLE):
        return _observe_numba(state, params, t_arr, r, du_arr)
    return _observe_numpy(state, params, t_arr, r, du_arr)


def _observe_numba(
    state: EstimatorState, params: EstimatorParams, t: _Array, r: _Array, du: _Array
) -> tuple[EstimatorState, NDArray[np.bool_]]:
    """:func:`observe` by :func:`ephemeral._observe_kernel.observe_py`, compiled."""
    copies = [getattr(state, name).copy() for name in _FIELDS]
    max_age = np.nan if params.max_age is None else params.max_age
    wp = np.array([params.s_thr, params.t_thr, params.kappa_thr, params.det_min, max_age])
    written = np.empty(state.n_agents, dtype=np.bool_)
    _observe_kernel.get_kernel()(
        *copies,
        np.ascontiguousarray(t),
        np.ascontiguousarray(r),
        np.ascontiguousarray(du),
        wp,
        _observe_kernel.RULE_CODE[params.replacement],
        params.slope == "lsq",
        written,
    )
    return _trusted_state(dict(zip(_FIELDS, copies, strict=True))), written


def _observe_numpy(
    state: EstimatorState, params: EstimatorParams, t_arr: _Array, r: _Array, du_arr: _Array
) -> tuple[EstimatorState, NDArray[np.bool_]]:
    """:func:`observe` as array expressions over the batch (the reference path)."""
    idx = state.n_obs
    arrays = {name: getattr(state, name) for name in _FIELDS}  # read-only, shared until changed

    # (1) ageing
    if params.max_age is not None:
        expired = state.filled & (t_arr[:, None] - state.row_time > params.max_age)
        if expired.any():
            for name, empty in _EMPTY_ROW.items():
                old = arrays[name]
                sel = expired.reshape(expired.shape + (1,) * (old.ndim - 2))
                arrays[name] = np.where(sel, empty, old)

    # (2)-(3) accumulate the window
    has_snap = np.isfinite(state.t0)
    u = np.where(has_snap[:, None], state.u + du_arr, 0.0)
    norm = np.sqrt((u[:, 0] * u[:, 0] + u[:, 1] * u[:, 1]) + u[:, 2] * u[:, 2])  # as the kernel
    valid = np.isfinite(r) & has_snap[:, None]
    ref = np.where(np.isnan(state.ref) & valid, r, state.ref)
    y = np.where(valid, r - ref, 0.0)
    s = np.where(valid, norm[:, None], 0.0)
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
        new_p, new_ws, new_we, new_var = _row_from_window(state.d0[w], params, r[w], norm[w], acc_w)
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
    snap_k = snap[:, None]
    arrays.update(
        t0=np.where(snap, t_arr, state.t0),
        d0=np.where(snap_k, r, state.d0),
        u=np.where(snap_k, 0.0, u),
        snap_idx=np.where(snap, idx, state.snap_idx),
        t_last=t_arr.copy(),
        n_obs=idx + 1,
        ref=np.where(snap_k, r, ref),
        acc_n=np.where(snap_k, np.isfinite(r).astype(np.float64), acc[0]),
        acc_s=np.where(snap_k, 0.0, acc[1]),
        acc_s2=np.where(snap_k, 0.0, acc[2]),
        acc_y=np.where(snap_k, 0.0, acc[3]),
        acc_sy=np.where(snap_k, 0.0, acc[4]),
    )
    geo = basis_geometry(arrays["M"], arrays["row_end"])
    full = np.isfinite(arrays["row_time"]).all(axis=1)
    ok = full & ~(geo.max_similarity > params.kappa_thr)
    if params.replacement in GEOMETRIC_RULES:
        ok &= ~(geo.abs_det < params.det_min)
    arrays["ready"] = ok
    return _trusted_state(arrays), written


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
    m = np.asarray(mask)
    if m.shape != (state.n_agents,):
        raise ShapeError(f"mask must have shape ({state.n_agents},), found {m.shape}")
    if m.dtype != np.bool_:
        raise ValueError(f"mask must be boolean, found dtype {m.dtype}")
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


_NEXT = np.array([1, 2, 0])  # i + 1 (mod 3)
_AFTER = np.array([2, 0, 1])  # i + 2 (mod 3)


def _basis_inverse(state: EstimatorState) -> tuple[_Array, NDArray[np.bool_]]:
    """``M^-1`` by cofactors (B, 3, 3), NaN where unusable, and the usable mask (B,).

    Cofactor ``C_ij = M_{i+1,j+1} M_{i+2,j+2} - M_{i+1,j+2} M_{i+2,j+1}`` (indices mod 3),
    ``det M = sum_j M_0j C_0j`` and ``M^-1 = C^T / det M``. Usable means ready and
    ``det M != 0``. For 3 x 3 matrices this batched closed form avoids one LAPACK call per
    agent (several times faster for hundreds of agents) and agrees with an LU solve to a few
    ``eps * cond(M)``.
    """
    M = state.M
    nn = M[:, _NEXT][:, :, _NEXT]
    aa = M[:, _AFTER][:, :, _AFTER]
    na = M[:, _NEXT][:, :, _AFTER]
    an = M[:, _AFTER][:, :, _NEXT]
    cof = nn * aa - na * an
    det = np.einsum("bj,bj->b", M[:, 0], cof[:, 0])
    usable = state.ready & (det != 0.0)
    inv = np.swapaxes(cof, 1, 2) / np.where(usable, det, 1.0)[:, None, None]
    return np.where(usable[:, None, None], inv, np.nan), usable


def _candidates(state: EstimatorState, U: ArrayLike) -> _Array:
    u_arr = as_float_array("U", U)
    if u_arr.ndim == 2:
        check_shape("U", u_arr, (None, 3))
    else:
        check_shape("U", u_arr, (state.n_agents, None, 3))
    check_finite("U", u_arr)
    return u_arr


def predict(state: EstimatorState, U: ArrayLike) -> _Array:
    """Predicted range changes for candidate displacements (seed Eqs. 10-11).

    Solves ``U = lambda M`` (Eq. 10) and returns ``lambda P`` (Eq. 11) as ``U (M^-1 P)``:
    one closed-form 3 x 3 inverse per agent (cofactors), then a matrix product over all
    candidates. A NaN entry of column j of P makes channel j NaN for every candidate (the
    other channels are not affected).

    Parameters
    ----------
    state : EstimatorState
    U : (C, 3) or (B, C, 3) array_like
        Candidate displacements (m, odometry frame), shared by all agents or per agent.

    Returns
    -------
    (B, C, K) ndarray
        Predicted change of each range (m); NaN for agents that are not ready (and for
        channels whose P column holds NaN).

    Examples
    --------
    >>> import numpy as np
    >>> p = EstimatorParams()
    >>> s = init_state(1, 1)
    >>> s, _ = observe(s, p, 0.0, [[5.0]], np.zeros((1, 3)))
    >>> for i, e in enumerate(np.eye(3)):
    ...     s, _ = observe(s, p, 0.1 * (i + 1), [[5.0 - 0.4 * (i + 1)]], [0.4 * e])
    >>> predict(s, [[1.0, 1.0, 0.0]]).round(6).tolist()
    [[[-2.0]]]
    """
    u_arr = _candidates(state, U)
    inv, _ = _basis_inverse(state)  # NaN for agents that cannot predict
    W = np.matmul(inv, state.P)  # (B, 3, K) = M^-1 P
    return np.asarray(np.matmul(u_arr, W), dtype=np.float64)


def _range_noise_cov(state: EstimatorState) -> _Array:
    """Covariance of the rows of P per channel, per unit range variance: (B, K, 3, 3) (1/m^2)."""
    var = np.moveaxis(state.w_var, 2, 1)  # (B, K, 3)
    ws = np.moveaxis(state.w_start, 2, 1)
    we = np.moveaxis(state.w_end, 2, 1)
    # row a's last reading is row b's first reading
    chained = (state.row_end[:, :, None] == state.row_start[:, None, :]) & (
        state.row_end[:, :, None] >= 0
    )  # (B, 3, 3) [a, b]
    cross = we[:, :, :, None] * ws[:, :, None, :] * chained[:, None, :, :]
    cov = cross + np.swapaxes(cross, 2, 3)
    eye = np.eye(3, dtype=np.bool_)
    return np.asarray(np.where(eye, var[:, :, :, None] * eye, cov), dtype=np.float64)


def predict_covariance(
    state: EstimatorState, U: ArrayLike, sigma_range: float, sigma_disp: float = 0.0
) -> _Array:
    """First-order variance of each predicted range change (Eq. 11).

    Derivation. The prediction is ``d = lambda P_{.j}`` with ``lambda = u M^-1``.

    (a) Range noise. Every reading carries independent noise of std ``sigma_range``. Row k
    of P is a linear combination of the readings of its window; for the difference of Eqs.
    4-5 the weights are ``-1/s_k`` and ``+1/s_k`` (``s_k = |u|`` of that move), giving
    variance ``2 sigma^2 / s_k^2``; for the lsq slope the variance is ``sigma^2 / S_xx``.
    Consecutive windows share a reading (the snapshot of a window is the last reading of the
    previous one), so rows a and b are correlated with covariance ``sigma^2 w_end,a w_start,b``
    when a's last reading is b's first. With the resulting 3 x 3 covariance ``S_j`` of column
    j of P, ``Var_a = lambda S_j lambda^T``.

    (b) Displacement error. The displacement of window k is measured with independent
    isotropic error ``e_k ~ N(0, sigma_disp^2 I)``. For a locally linear field
    ``P_k = (M_k - e_k / s_k) . g_j`` with ``g_j`` the range gradient, so the estimate
    ``W = M^-1 P`` carries the first-order error ``-M^-1 E W`` with ``E_k = e_k / s_k``, and
    the prediction error is ``-sum_k lambda_k (e_k . w_j) / s_k`` with ``w_j = W_{.j}``. Its
    variance is ``Var_b = sigma_disp^2 |w_j|^2 sum_k lambda_k^2 / s_k^2``.

    The result is ``Var_a + Var_b`` (the two sources are independent). First order: valid
    while ``sigma_disp / s_k`` is small compared with the smallest singular value of M.

    Parameters
    ----------
    state : EstimatorState
    U : (C, 3) or (B, C, 3) array_like
        Candidate displacements (m, odometry frame).
    sigma_range : float
        Standard deviation of each range reading (m), >= 0.
    sigma_disp : float, optional
        Standard deviation of each axis of a window's displacement error (m), >= 0.

    Returns
    -------
    (B, C, K) ndarray
        Variance (m^2) of each predicted range change; NaN where :func:`predict` is NaN.

    Examples
    --------
    >>> import numpy as np
    >>> p = EstimatorParams()
    >>> s = init_state(1, 1)
    >>> s, _ = observe(s, p, 0.0, [[5.0]], np.zeros((1, 3)))
    >>> for i, e in enumerate(np.eye(3)):
    ...     s, _ = observe(s, p, 0.1 * (i + 1), [[5.0]], [0.4 * e])
    >>> float(predict_covariance(s, [[0.4, 0.0, 0.0]], 0.1)[0, 0, 0]) == 2 * 0.1**2
    True
    """
    for name, value in (("sigma_range", sigma_range), ("sigma_disp", sigma_disp)):
        if not (np.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    u_arr = _candidates(state, U)
    inv, usable = _basis_inverse(state)
    lam = np.matmul(u_arr, inv)  # (B, C, 3): lambda = u M^-1
    with np.errstate(invalid="ignore"):
        S = _range_noise_cov(state)
        var = sigma_range**2 * np.einsum("bci,bkij,bcj->bck", lam, S, lam)
        if sigma_disp > 0.0:
            W = np.matmul(inv, state.P)
            w2 = np.sum(W**2, axis=1)  # (B, K)
            lam2 = np.sum(lam**2 / state.row_len[:, None, :] ** 2, axis=2)  # (B, C)
            var = var + sigma_disp**2 * lam2[:, :, None] * w2[:, None, :]
    return np.asarray(np.where(usable[:, None, None], var, np.nan), dtype=np.float64)


class BasisEstimator:
    """One agent's estimator: a batch-of-one :class:`EstimatorState` with the issue-2 API.

    Parameters
    ----------
    n_channels : int
        Number of range channels K.
    params : EstimatorParams, optional

    Examples
    --------
    >>> import numpy as np
    >>> est = BasisEstimator(n_channels=2)
    >>> est.observe(0.0, [1.0, 2.0], [0.0, 0.0, 0.0])
    False
    >>> est.ready
    False
    """

    def __init__(self, n_channels: int, params: EstimatorParams | None = None) -> None:
        self.params = EstimatorParams() if params is None else params
        self._state = init_state(1, n_channels)

    @property
    def state(self) -> EstimatorState:
        """The batch-of-one state (immutable)."""
        return self._state

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return self._state.n_channels

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> bool:
        """Feed one reading; see :func:`observe`. Returns whether a row was written.

        ``ranges`` is (K,) in m (NaN = missing), ``du`` (3,) in m (odometry frame). Raises
        before changing anything on bad input.
        """
        t_arr = as_float_array("t", t)
        check_shape("t", t_arr, ())
        r = as_float_array("ranges", ranges)
        check_shape("ranges", r, (self.n_channels,))
        d = as_float_array("du", du)
        check_shape("du", d, (3,))
        new_state, written = observe(self._state, self.params, t_arr, r[None], d[None])
        self._state = new_state
        return bool(written[0])

    def forget(self) -> None:
        """Drop all rows, the snapshot and the window sums; see :func:`forget_rows`."""
        self._state = forget_rows(self._state, np.ones(1, dtype=np.bool_))

    @property
    def ready(self) -> bool:
        """Whether M is an accepted basis (exactly when :meth:`exploration_action` is None)."""
        return bool(is_ready(self._state, self.params)[0])

    def exploration_action(self, rng: np.random.Generator) -> NDArray[np.float64] | None:
        """Exploration move (3,) in m (Eqs. 6-9), or None when ready. State is unchanged."""
        q = exploration_moves(self._state, self.params, rng)[0]
        return None if bool(np.isnan(q).any()) else q

    def _require_ready(self) -> None:
        if not self.ready:
            raise NotReadyError("M is not yet an accepted basis; explore first")

    def predict(self, U: ArrayLike) -> NDArray[np.float64]:
        """Range changes (..., K) in m for displacements U (..., 3) (Eq. 11).

        Raises
        ------
        NotReadyError
            If the basis is not ready.
        """
        self._require_ready()
        u_arr = as_float_array("U", U)
        if u_arr.ndim < 1 or u_arr.shape[-1] != 3:
            raise ShapeError(f"U must have shape (..., 3), found {u_arr.shape}")
        flat = u_arr.reshape(-1, 3)
        out = predict(self._state, flat)[0]
        return np.asarray(out.reshape(*u_arr.shape[:-1], self.n_channels), dtype=np.float64)

    def predict_ranges(self, U: ArrayLike, ranges: ArrayLike) -> NDArray[np.float64]:
        """Predicted ranges (..., K) in m after moving by U (..., 3) (Eqs. 12-13)."""
        r = as_float_array("ranges", ranges)
        check_shape("ranges", r, (self.n_channels,))
        return np.asarray(r + self.predict(U), dtype=np.float64)

    def predict_covariance(
        self, U: ArrayLike, sigma_range: float, sigma_disp: float = 0.0
    ) -> NDArray[np.float64]:
        """Variance (..., K) in m^2 of :meth:`predict`; see :func:`predict_covariance`."""
        self._require_ready()
        u_arr = as_float_array("U", U)
        if u_arr.ndim < 1 or u_arr.shape[-1] != 3:
            raise ShapeError(f"U must have shape (..., 3), found {u_arr.shape}")
        flat = u_arr.reshape(-1, 3)
        out = predict_covariance(self._state, flat, sigma_range, sigma_disp)[0]
        return np.asarray(out.reshape(*u_arr.shape[:-1], self.n_channels), dtype=np.float64)

    @property
    def M(self) -> NDArray[np.float64]:
        """(3, 3) read-only view: rows are unit displacements (zeros where empty)."""
        return np.asarray(self._state.M[0], dtype=np.float64)

    @property
    def P(self) -> NDArray[np.float64]:
        """(3, K) read-only view: range change per metre along each row (NaN where empty)."""
        return np.asarray(self._state.P[0], dtype=np.float64)

    @property
    def filled(self) -> NDArray[np.bool_]:
        """(3,) read-only: which rows are filled."""
        out = np.asarray(self._state.filled[0], dtype=np.bool_)
        out.flags.writeable = False
        return out
