"""Parameters and state of the M/P estimator (seed Sec. 2.1): what each agent remembers."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Final, Literal

import numpy as np
from numpy.typing import NDArray

from ephemeral.choices import check_choice, choices

__all__ = [
    "EXPLORATION_RULES",
    "READINESS_RULES",
    "REPLACEMENT_RULES",
    "SLOPE_RULES",
    "EstimatorParams",
    "EstimatorState",
    "Exploration",
    "Readiness",
    "Replacement",
    "Slope",
    "init_state",
]

#: Row replacement rule (:func:`ephemeral.estimator.explore.choose_row`).
Replacement = Literal["paper", "weighted", "pair", "fresh"]
#: How a window's range changes become a P row.
Slope = Literal["difference", "lsq", "lsq-index"]
#: When three rows make a basis.
Readiness = Literal["similarity", "similarity-span"]
#: The exploration move with three rows but no basis.
Exploration = Literal["seed", "first-dissimilar"]
REPLACEMENT_RULES: Final = choices(Replacement)
SLOPE_RULES: Final = choices(Slope)
READINESS_RULES: Final = choices(Readiness)
EXPLORATION_RULES: Final = choices(Exploration)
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
        :func:`ephemeral.estimator.explore.choose_row`.
    max_age : float or None
        Rows older than this (s), > 0, become empty; None keeps rows forever.
    slope : str
        ``"difference"`` (Eqs. 4-5: end minus start reading over ``|u|``), ``"lsq"``
        (least-squares slope of each channel's range against ``|u|`` over the window) or
        ``"lsq-index"`` (the authors' code: least-squares slope of the range against the
        reading's index in the window, the closing reading excluded, times the number of
        intervals the window spans, over ``|u|``).
    readiness : str
        ``"similarity"``: three rows and no pair with ``|M_k . M_m| > kappa_thr`` (Sec. 2.2
        step 4b; the geometric rules add ``|det M| >= det_min``). ``"similarity-span"`` (the
        authors' code): every pair ``|M_k . M_m| < kappa_thr`` and, on each axis, the spread
        (max - min) of the three rows' components ``> span_min``.
    span_min : float
        Smallest per-axis spread of the rows under ``"similarity-span"``, in [0, 1).
    exploration : str
        The move with three rows but no basis. ``"seed"``: Eq. 9 (the most similar pair's
        normal; see :func:`ephemeral.estimator.exploration_moves` for the geometric rules).
        ``"first-dissimilar"`` (the authors' code): the normal of the first pair in the order
        (0, 1), (1, 2), (2, 0) with ``|M_a . M_b| < 0.5``, else the first with
        ``< kappa_thr``, else of (0, 1); with two rows nearly parallel (``> 0.99``) the normal of
        row 0 and row 1 plus the random draw.
    """

    s_thr: float = 0.35
    t_thr: float = 0.5
    w_expl: float = 0.35
    kappa_thr: float = 0.9
    det_min: float = 0.2
    replacement: Replacement = "pair"
    max_age: float | None = None
    slope: Slope = "difference"
    readiness: Readiness = "similarity"
    span_min: float = 0.01
    exploration: Exploration = "seed"

    def __post_init__(self) -> None:
        for name in ("s_thr", "t_thr", "w_expl"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not 0.0 < self.kappa_thr < 1.0:
            raise ValueError(f"kappa_thr must lie in (0, 1), got {self.kappa_thr!r}")
        if not 0.0 <= self.det_min < 1.0:
            raise ValueError(f"det_min must lie in [0, 1), got {self.det_min!r}")
        check_choice("replacement", self.replacement, Replacement)
        check_choice("slope", self.slope, Slope)
        check_choice("readiness", self.readiness, Readiness)
        if not 0.0 <= self.span_min < 1.0:
            raise ValueError(f"span_min must lie in [0, 1), got {self.span_min!r}")
        check_choice("exploration", self.exploration, Exploration)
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
