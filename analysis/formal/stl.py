"""The flock requirements as Signal Temporal Logic with quantitative robustness.

The signals of one run are sampled at times ``t_0 < t_1 < ... < t_{T-1}`` (seconds); every
formula is evaluated at the first sample and all time bounds are measured from ``t_0``.
Write ``s = t - t_0`` for the elapsed time and ``S = t_{T-1} - t_0`` for the run length.
The robustness of an atomic predicate ``x >= c`` is ``x - c`` (of ``x <= c``: ``c - x``);
``G`` (always) takes the minimum over its window, ``F`` (eventually) the maximum. A window
holding no sample gives ``+inf`` for G and ``-inf`` for F (vacuous truth / falsity).

Specifications (seed Sec. 3.5, Eqs. 22-25; Sec. 5.2 for the bounded-violation variant)

``safety``
    ``G_[t_switch, S] (dmin >= dist_thr)``: after the switch the minimum pairwise distance
    (Eq. 22) stays above the collision threshold (Eq. 23). Unit: m.
``compactness``
    ``F_[0, t_settle] G_[0, inf) (radius <= radius_thr)``: the reading used is "at some sample
    no later than ``t_settle``, the radius (Eq. 24) falls below the threshold (Eq. 25) and
    stays below it until the end of the run". Unit: m.
``target_holding``
    ``F_[0, S - t_hold] G_[0, inf) (centroid_err <= r_tar)``. On a finite trace the plain
    ``F G`` reduces to the last sample; requiring the hold to start at least ``t_hold``
    before the end makes it a statement about holding. Unit: m.
``bounded_violation``
    ``G_[t_switch, S - tau] F_[0, tau] (dmin >= dist_thr)``: from every time after the
    switch, within ``tau`` seconds, the distance is fine again; i.e. no violation lasts
    longer than ``tau``. The outer window stops ``tau`` before the end so that each inner
    window is complete (a violation that starts in the last ``tau`` seconds is not judged).
    Unit: m.
``bounded_violation_time``
    ``tau - L`` where ``L`` is the longest violation of ``dmin >= dist_thr`` after the
    switch: a maximal run of violating samples ``i..j`` lasts ``t_{j+1} - t_i`` (zero-order
    hold; the last sample holds for one more period). Not an STL formula; positive iff
    every violation is shorter than ``tau``. With uniform sampling (period dt) and
    violations away from the end it has the sign of ``bounded_violation`` (a run of n
    violating samples lasts n dt; the STL form fails iff ``n > floor(tau / dt)``). Unit: s.
``longest_violation``
    ``L`` itself. Unit: s.

Two evaluators: :func:`evaluate_specs`, vectorised numpy over a batch of runs ``(R, T)``,
and :func:`evaluate_specs_rtamt`, the same STL formulas monitored by rtamt's discrete-time
offline monitor (one run, uniform sampling), used to cross-check the numpy code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import ShapeError, as_float_array, check_finite

__all__ = [
    "STL_SPECS",
    "SpecThresholds",
    "evaluate_specs",
    "evaluate_specs_rtamt",
    "longest_run_duration",
    "window_max",
]

#: Names of the STL formulas (those :func:`evaluate_specs_rtamt` monitors).
STL_SPECS = ("safety", "compactness", "target_holding", "bounded_violation")

_EPS_T = 1e-9  # s, slack when comparing sample times with window bounds


@dataclass(frozen=True)
class SpecThresholds:
    """Thresholds and time bounds of the flock specifications.

    Attributes
    ----------
    dist_thr
        Collision threshold on the minimum pairwise distance, m (``2 r_drone + r_safety``,
        seed Eq. 23). Must be > 0.
    radius_thr
        Compactness threshold on the flock radius, m (seed Eq. 25). Must be > 0.
    r_tar
        Target-holding radius for the centroid-to-target distance, m. Must be > 0.
    t_switch
        Start of the safety windows, s after the first sample (e.g. the time the controller
        takes over from the start-up hover). Must be >= 0.
    t_settle
        Latest time by which the flock must be compact for good, s after the first sample.
        Must be >= 0.
    t_hold
        Minimum time the centroid must be held within ``r_tar`` at the end of the run, s.
        Must be >= 0.
    tau
        Longest tolerated violation of the collision threshold, s. Must be > 0.
    """

    dist_thr: float
    radius_thr: float
    r_tar: float
    t_switch: float = 0.0
    t_settle: float = 30.0
    t_hold: float = 10.0
    tau: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"{f.name} must be a finite number, got {value!r}")
        for name in ("dist_thr", "radius_thr", "r_tar", "tau"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("t_switch", "t_settle", "t_hold"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")


def _check_inputs(
    times: ArrayLike, signals: dict[str, ArrayLike]
) -> tuple[NDArray[np.float64], dict[str, NDArray[np.float64]], bool]:
    t = as_float_array("times", times)
    if t.ndim != 1 or t.shape[0] < 2:
        raise ShapeError(f"times must have shape (T,) with T >= 2, found {t.shape}")
    check_finite("times", t)
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0])
        what = "equal time stamps" if steps[i] == 0 else "a time stamp going back"
        raise ValueError(
            f"times must increase from sample to sample, found {what}: t[{i}] = {t[i]} s, "
            f"t[{i + 1}] = {t[i + 1]} s"
        )
    out = {}
    shape: tuple[int, ...] | None = None
    for name, value in signals.items():
        x = as_float_array(name, value)
        if x.ndim not in (1, 2) or x.shape[-1] != t.shape[0]:
            raise ShapeError(f"{name} must have shape (T,) or (R, T) with T={t.shape[0]}, "
                             f"found {x.shape}")
        if shape is not None and x.shape != shape:
            raise ShapeError(f"{name} must have the same shape as the other signals {shape}, "
                             f"found {x.shape}")
        shape = x.shape
        check_finite(name, x)
        out[name] = x
    single = shape is not None and len(shape) == 1
    return t, {k: np.atleast_2d(v) for k, v in out.items()}, single


def window_max(
    x: NDArray[np.float64], lo: NDArray[np.intp], hi: NDArray[np.intp]
) -> NDArray[np.float64]:
    """Maximum of ``x`` over index windows ``[lo[k], hi[k]]`` (inclusive), for all rows.

    A sparse table (doubling) answers every window in O(1) after O(T log T) set-up, so the
    windows may have any lengths (non-uniform sampling).

    Parameters
    ----------
    x
        Values, shape (R, T).
    lo, hi
        Window bounds, shape (W,), with ``0 <= lo <= hi < T``.

    Returns
    -------
    ndarray
        Shape (R, W).

    Examples
    --------
    >>> window_max(np.array([[1.0, 3.0, 2.0, 0.0]]), np.array([0, 2]), np.array([1, 3]))
    array([[3., 2.]])
    """
    n = x.shape[-1]
    table = [x]
    span = 1
    while 2 * span <= n:
        prev = table[-1]
        table.append(np.maximum(prev[:, : prev.shape[1] - span], prev[:, span:]))
        span *= 2
    length = hi - lo + 1
    level = np.floor(np.log2(length)).astype(np.intp)
    out = np.empty((x.shape[0], lo.shape[0]))
    for lev in np.unique(level):
        sel = level == lev
        tab = table[lev]
        out[:, sel] = np.maximum(tab[:, lo[sel]], tab[:, hi[sel] - (1 << lev) + 1])
    return out


def _suffix_min(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``out[:, k] = min(x[:, k:])``."""
    return np.minimum.accumulate(x[:, ::-1], axis=1)[:, ::-1]


def _eventually_always(
    rho: NDArray[np.float64], s: NDArray[np.float64], bound: float
) -> NDArray[np.float64]:
    """Robustness of ``F_[0, bound] G_[0, inf) (rho >= 0)`` at the first sample."""
    mask = s <= bound + _EPS_T
    if not np.any(mask):
        return np.full(rho.shape[0], -np.inf)
    return np.asarray(np.max(_suffix_min(rho)[:, mask], axis=1), dtype=np.float64)


def longest_run_duration(
    violating: NDArray[np.bool_], times: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Longest duration of consecutive ``True`` samples in each row, s (zero-order hold).

    A run of samples ``i..j`` lasts ``t_{j+1} - t_i``; the last sample is held for one more
    sample period ``t_{T-1} - t_{T-2}``.

    Parameters
    ----------
    violating
        Shape (R, T) bool.
    times
        Sample times, shape (T,), s, strictly increasing.

    Returns
    -------
    ndarray
        Shape (R,), zero for rows with no ``True``.

    Examples
    --------
    >>> v = np.array([[False, True, True, False, True]])
    >>> longest_run_duration(v, np.arange(5) * 0.1)
    array([0.2])
    """
    r, n = violating.shape
    edges = np.append(times, times[-1] + (times[-1] - times[-2]))
    padded = np.zeros((r, n + 2), dtype=np.int8)
    padded[:, 1:-1] = violating
    step = np.diff(padded, axis=1)
    rows_s, starts = np.nonzero(step == 1)
    _, stops = np.nonzero(step == -1)  # both sorted row-major, so they pair up
    out = np.zeros(r)
    if starts.size:
        np.maximum.at(out, rows_s, edges[stops] - edges[starts])
    return out


def evaluate_specs(
    times: ArrayLike,
    dmin: ArrayLike,
    radius: ArrayLike,
    centroid_err: ArrayLike,
    thresholds: SpecThresholds,
) -> dict[str, Any]:
    """Robustness of the flock specifications for one run or a batch of runs (numpy).

    Parameters
    ----------
    times
        Sample times, shape (T,), s, strictly increasing, T >= 2.
    dmin
        Minimum pairwise distance (seed Eq. 22), shape (T,) or (R, T), m.
    radius
        Flock radius (Eq. 24), same shape, m.
    centroid_err
        Distance from the flock centroid to the target, same shape, m.
    thresholds
        Thresholds and time bounds.

    Returns
    -------
    dict
        ``safety``, ``compactness``, ``target_holding``, ``bounded_violation`` (m),
        ``bounded_violation_time`` and ``longest_violation`` (s), as defined in the module
        docstring. Floats for (T,) input, arrays (R,) for (R, T) input. Positive robustness
        means satisfied.

    Raises
    ------
    ShapeError
        If ``times`` is not (T,) with T >= 2 or the signals do not share a (T,) / (R, T)
        shape.
    ValueError
        If values are not finite or the times are not strictly increasing.

    Examples
    --------
    >>> th = SpecThresholds(dist_thr=0.3, radius_thr=2.0, r_tar=1.0, t_settle=1.0,
    ...                     t_hold=1.0, tau=0.25)
    >>> t = np.arange(6) * 0.5
    >>> rob = evaluate_specs(t, [1.0, 0.2, 0.5, 0.5, 0.5, 0.5], [3, 1.5, 1, 1, 1, 1],
    ...                      [2, 2, 0.5, 0.4, 0.3, 0.2], th)
    >>> round(rob["safety"], 3), rob["compactness"], rob["longest_violation"]
    (-0.1, 1.0, 0.5)
    """
    if not isinstance(thresholds, SpecThresholds):
        raise TypeError(f"thresholds must be SpecThresholds, got {type(thresholds).__name__}")
    t, sig, single = _check_inputs(
        times, {"dmin": dmin, "radius": radius, "centroid_err": centroid_err}
    )
    th = thresholds
    s = t - t[0]
    span = float(s[-1])
    rho_d = sig["dmin"] - th.dist_thr

    after = s >= th.t_switch - _EPS_T
    safety = np.min(rho_d[:, after], axis=1) if np.any(after) else np.full(len(rho_d), np.inf)
    compact = _eventually_always(th.radius_thr - sig["radius"], s, th.t_settle)
    target = _eventually_always(th.r_tar - sig["centroid_err"], s, span - th.t_hold)

    outer = np.nonzero(after & (s <= span - th.tau + _EPS_T))[0]
    if outer.size:
        hi = np.searchsorted(s, s[outer] + th.tau + _EPS_T, side="right") - 1
        bounded = np.min(window_max(rho_d, outer, hi), axis=1)
    else:
        bounded = np.full(len(rho_d), np.inf)
    longest = longest_run_duration((rho_d < 0) & after, t)

    result: dict[str, NDArray[np.float64]] = {
        "safety": safety,
        "compactness": compact,
        "target_holding": target,
        "bounded_violation": bounded,
        "bounded_violation_time": th.tau - longest,
        "longest_violation": longest,
    }
    if single:
        return {k: float(v[0]) for k, v in result.items()}
    return dict(result)


def _sample_bounds(t: NDArray[np.float64], th: SpecThresholds) -> tuple[float, dict[str, int]]:
    dt = float(np.mean(np.diff(t)))
    if np.max(np.abs(np.diff(t) - dt)) > 1e-6 * dt:
        raise ValueError("evaluate_specs_rtamt needs uniformly sampled times")
    n = t.shape[0]

    def floor(x: float) -> int:
        return math.floor(x / dt + 1e-6)

    def ceil(x: float) -> int:
        return math.ceil(x / dt - 1e-6)

    return dt, {
        "switch": ceil(th.t_switch),
        "end": n - 1,
        "settle": floor(th.t_settle),
        "hold_start": floor((n - 1) * dt - th.t_hold),
        "tau": floor(th.tau),
        "outer_end": floor((n - 1) * dt - th.tau),
    }


def _rtamt_eval(formula: str, x: NDArray[np.float64]) -> float:
    import rtamt

    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    spec.declare_var("x", "float")
    spec.spec = formula
    spec.parse()
    out = spec.evaluate({"time": list(range(x.shape[0])), "x": [float(v) for v in x]})
    return float(out[0][1])


def evaluate_specs_rtamt(
    times: ArrayLike,
    dmin: ArrayLike,
    radius: ArrayLike,
    centroid_err: ArrayLike,
    thresholds: SpecThresholds,
) -> dict[str, float]:
    """The STL specifications of :func:`evaluate_specs` monitored with rtamt (one run).

    Time is mapped to sample indices (rtamt's discrete-time offline monitor with unit
    period) and every bound to a whole number of samples: lower bounds rounded up, upper
    bounds rounded down, as the numpy evaluator does. Each atomic predicate is passed as
    the signal ``x = margin`` with the formula ``x >= 0``, so no threshold is printed into
    the formula text.

    Parameters
    ----------
    times, dmin, radius, centroid_err, thresholds
        As in :func:`evaluate_specs`, but one run (T,) and uniform sampling.

    Returns
    -------
    dict of str to float
        Keys :data:`STL_SPECS`.

    Raises
    ------
    ShapeError
        If the signals are not (T,).
    ValueError
        Non-finite values, non-increasing or non-uniform times.

    Examples
    --------
    >>> th = SpecThresholds(dist_thr=0.3, radius_thr=2.0, r_tar=1.0, t_settle=1.0,
    ...                     t_hold=1.0, tau=0.25)
    >>> t = np.arange(6) * 0.5
    >>> rob = evaluate_specs_rtamt(t, [1.0, 0.2, 0.5, 0.5, 0.5, 0.5], [3, 1.5, 1, 1, 1, 1],
    ...                            [2, 2, 0.5, 0.4, 0.3, 0.2], th)
    >>> round(rob["safety"], 3), rob["compactness"]
    (-0.1, 1.0)
    """
    if not isinstance(thresholds, SpecThresholds):
        raise TypeError(f"thresholds must be SpecThresholds, got {type(thresholds).__name__}")
    t, sig, single = _check_inputs(
        times, {"dmin": dmin, "radius": radius, "centroid_err": centroid_err}
    )
    if not single:
        raise ShapeError(f"evaluate_specs_rtamt takes one run (T,), found {sig['dmin'].shape}")
    th = thresholds
    _, b = _sample_bounds(t, th)
    rho_d = sig["dmin"][0] - th.dist_thr
    out: dict[str, float] = {}
    out["safety"] = (
        _rtamt_eval(f"always[{b['switch']},{b['end']}](x >= 0)", rho_d)
        if b["switch"] <= b["end"] else math.inf
    )
    out["compactness"] = _rtamt_eval(
        f"eventually[0,{b['settle']}](always(x >= 0))", th.radius_thr - sig["radius"][0]
    )
    out["target_holding"] = (
        _rtamt_eval(
            f"eventually[0,{b['hold_start']}](always(x >= 0))", th.r_tar - sig["centroid_err"][0]
        )
        if b["hold_start"] >= 0 else -math.inf
    )
    out["bounded_violation"] = (
        _rtamt_eval(
            f"always[{b['switch']},{b['outer_end']}](eventually[0,{b['tau']}](x >= 0))", rho_d
        )
        if b["switch"] <= b["outer_end"] else math.inf
    )
    return out
