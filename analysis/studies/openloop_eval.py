"""Fair open-loop comparison of range-change predictors, with the Cramer-Rao bounds.

Every estimator is fed the same readings (one scene of :func:`analysis.engine.openloop_sim.
make_scene` per agent, the same noise draw) and scored on the same samples:

Samples
    At every evaluation instant after the warm-up at which the reference M/P state (the
    seed's windows and row rule; every M/P-family estimator closes the same windows) has
    three filled rows, each (candidate, channel) pair of the seed's grid (Eqs. 26-27) is a
    sample. Where an estimator is not ready (its prediction is NaN) it is scored as
    predicting *no change*; the share of samples where it was ready is its ``coverage``.
Truth
    ``|x - q| - |x|`` with ``x`` the neighbour's current relative position (the neighbour
    held where it is).
Bounds (per sample, then root mean square over the samples)
    :func:`ephemeral.bounds.static_change_crlb` from (a) the readings M/P uses with
    difference rows (the end points of its three windows; a reading shared by two windows
    counted once), (b) every reading inside those three windows (what an lsq row may use),
    (c) the whole history up to now. With moving neighbours the lines of sight are those of
    the true positions at each reading: the bound of an estimator that is *given* the
    neighbour's motion relative to its start and lacks only the offset. Knowing more cannot
    hurt, so it is still a lower bound (for unbiased estimators), but a loose one.
    Moving scenes also get ``pcrlb_cv``: the posterior bound of a constant-velocity
    neighbour (:func:`ephemeral.bounds.cv_posterior_covariance`) from the whole history,
    white acceleration density ``v_nb^3 / wander`` (m^2/s^3: a velocity change of the order
    of the speed per waypoint leg of ``wander / v_nb``), prior std 3 m (position) and
    ``v_nb`` (velocity). It is the bound *of that model*; the scene's neighbours wander in
    a ball instead, which is far more predictable, so estimators can and do fall below it.
Uncertainty
    Agents are the independent realisations (each has its own path, neighbours and noise);
    95 % intervals are percentile bootstraps over agents (:func:`bootstrap_ratio`), and
    ``n_independent`` is the number of agents behind a number.
NEES
    For estimators that state a variance: mean of ``err^2 / var`` over the samples with
    ``var > 0`` (n = 1; consistent means 1), with its bootstrap interval.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from analysis.baselines import (
    RangeEKF,
    RangeFilterParams,
    RLSParams,
    RLSPredictor,
    range_only_predict,
    trilaterate,
)
from analysis.engine.openloop_sim import (
    OPENLOOP_BASELINES,
    SceneParams,
    Trajectories,
    candidate_grid,
)
from ephemeral.bounds import (
    CVModel,
    change_gradient,
    information_quadratic,
    posterior_change_crlb,
)
from ephemeral.estimator import EstimatorParams, init_state, observe
from ephemeral.predictors import REGISTRY, PredictorParams, make_predictor

__all__ = [
    "BOUNDS",
    "ESTIMATORS",
    "RINGS",
    "FairResult",
    "bootstrap_ratio",
    "run_fair",
    "summary_rows",
]

FloatArray = NDArray[np.float64]
#: The registry's M/P family, then the open-loop baselines
#: (:data:`analysis.engine.openloop_sim.OPENLOOP_BASELINES`: the RLS of
#: :class:`analysis.baselines.RLSPredictor` and the EKF started at the true position).
ESTIMATORS = (*REGISTRY.names(family="mp"), *OPENLOOP_BASELINES)
BOUNDS = ("same_readings", "window_readings", "history", "cv_posterior")
#: Candidate subsets: all 157, the 26 single steps of 0.07 m, the 26 full steps of 0.42 m.
RINGS = ("all", "q0.07", "q0.42")
_RING_NORM = {"q0.07": 0.07, "q0.42": 0.42}


@dataclass
class FairResult:
    """Per-agent sums of one :func:`run_fair` call (B agents).

    Attributes
    ----------
    count : dict ring -> ndarray (B,)
        Number of samples (shared by every estimator).
    sse : dict (estimator, ring) -> ndarray (B,)
        Sum of squared errors, m^2.
    ready : dict estimator -> ndarray (B,)
        Samples (ring "all") at which the estimator was ready.
    sse_zero : dict ring -> ndarray (B,)
        Sum of squared true changes (the error of predicting zero), m^2.
    bound : dict (bound, ring) -> ndarray (B,)
        Sum of the per-sample variance bounds, m^2 (NaN where not defined).
    nees_sum, nees_n : dict estimator -> ndarray (B,)
        Sum of ``err^2 / var`` and its number of terms (ring "all").
    """

    count: dict[str, FloatArray] = field(default_factory=dict)
    sse: dict[tuple[str, str], FloatArray] = field(default_factory=dict)
    ready: dict[str, FloatArray] = field(default_factory=dict)
    sse_zero: dict[str, FloatArray] = field(default_factory=dict)
    bound: dict[tuple[str, str], FloatArray] = field(default_factory=dict)
    nees_sum: dict[str, FloatArray] = field(default_factory=dict)
    nees_n: dict[str, FloatArray] = field(default_factory=dict)


def _ring_masks(U: FloatArray) -> dict[str, NDArray[np.bool_]]:
    norm = np.linalg.norm(U, axis=1)
    out = {"all": np.ones(len(U), dtype=bool)}
    for ring, r in _RING_NORM.items():
        out[ring] = np.isclose(norm, r, atol=1e-9)
    return out


class _Fed(Protocol):
    """What the runner needs of a predictor (the Predictor protocol, or the RLS baseline)."""

    def observe(self, t: float, ranges: FloatArray, du: FloatArray) -> object: ...

    def predict(self, U: FloatArray) -> FloatArray: ...


class _EKFInOpenLoop:
    """The range-only EKF of :mod:`analysis.baselines`, started by trilateration of the
    odometry and readings logged (every 5 steps) until the end of the warm-up."""

    def __init__(self, n_agents: int, n_channels: int, warm: int, sigma: FloatArray) -> None:
        self.warm, self.sigma, self.B, self.K = warm, sigma, n_agents, n_channels
        self.ekf: RangeEKF | None = None
        self.odo = np.zeros((n_agents, 3))
        self.log_odo: list[FloatArray] = []
        self.log_rng: list[FloatArray] = []
        self.n = 0
        self.t_last = float("nan")

    def observe(self, t: float, ranges: FloatArray, du: FloatArray) -> None:
        dt = 0.0 if np.isnan(self.t_last) else t - self.t_last
        self.t_last = t
        self.odo = self.odo + du
        if self.ekf is None:
            if self.n % 5 == 0:
                self.log_odo.append(self.odo.copy())
                self.log_rng.append(ranges)
            if self.n == self.warm:
                y0 = trilaterate(np.stack(self.log_odo, 1), np.stack(self.log_rng, 1))
                x0 = np.nan_to_num(y0 - self.odo[:, None, :], nan=1.0)
                self.ekf = RangeEKF(
                    x0,
                    0.3**2 * np.eye(3),
                    RangeFilterParams(),
                    sigma_agent=np.maximum(self.sigma, 0.01),
                )
        else:
            self.ekf.step(du, ranges, dt)
        self.n += 1

    def predict(self, U: FloatArray) -> FloatArray:
        if self.ekf is None:
            return np.full((self.B, len(U), self.K), np.nan)
        return self.ekf.predict(U)

    def predict_variance(self, U: FloatArray) -> FloatArray:
        if self.ekf is None:
            return np.full((self.B, len(U), self.K), np.nan)
        g = change_gradient(self.ekf.x, np.zeros(3), U)  # (B, K, C, 3)
        var: FloatArray = np.einsum("bkci,bkij,bkcj->bkc", g, self.ekf.P, g)
        return np.swapaxes(var, 1, 2)


def _prefix_geometry(traj: Trajectories) -> FloatArray:
    """Prefix sums over readings of ``e e^T`` per (agent, neighbour): (n_steps + 1, B, K, 3, 3).

    ``e`` is the unit line of sight from the agent's position at the reading to the
    neighbour's position at that reading (static neighbours: its only position).
    """
    rel = traj.p_nb - traj.p_self[:, :, None, :]
    e = rel / np.linalg.norm(rel, axis=-1, keepdims=True)
    outer = np.einsum("nbki,nbkj->nbkij", e, e)
    out = np.zeros((outer.shape[0] + 1, *outer.shape[1:]))
    np.cumsum(outer, axis=0, out=out[1:])
    return out


def _static_bounds(
    prefix: FloatArray,
    start: NDArray[np.int64],
    end: NDArray[np.int64],
    rel_now: FloatArray,
    n: int,
    U: FloatArray,
    sigma: FloatArray,
) -> dict[str, FloatArray]:
    """Per-sample variance bounds (B, C, K), m^2, for the three reading sets at step n.

    ``start``, ``end`` (B, 3) are the reading indices of the first and last reading of each
    of the three windows; ``rel_now`` (B, K, 3) the neighbours' relative positions now.
    """
    B = start.shape[0]
    b = np.arange(B)[:, None]
    ends = np.concatenate([start, end], axis=1)  # (B, 6) reading indices
    # endpoints: each distinct reading once
    srt = np.sort(ends, axis=1)
    first = np.concatenate([np.ones((B, 1), bool), srt[:, 1:] != srt[:, :-1]], axis=1)
    point = prefix[srt + 1, b] - prefix[srt, b]  # (B, 6, K, 3, 3)
    G_same = np.einsum("bj,bjkxy->bkxy", first.astype(float), point)
    # all readings inside the windows: each window [start, end], shared end points once
    G_win = np.sum(prefix[end + 1, b] - prefix[start, b], axis=1)
    shared = (end[:, :, None] == start[:, None, :]).any(axis=2)  # row's end is another's start
    end_pt = prefix[end + 1, b] - prefix[end, b]
    G_win = G_win - np.einsum("br,brkxy->bkxy", shared.astype(float), end_pt)
    G_hist = prefix[n + 1]
    grad = change_gradient(rel_now, np.zeros(3), U)  # w.r.t. the neighbour position: (B,K,C,3)
    out = {}
    for name, G in (("same_readings", G_same), ("window_readings", G_win), ("history", G_hist)):
        quad = information_quadratic(G, grad)  # (B, K, C), per unit sigma^2
        with np.errstate(invalid="ignore"):
            val = np.where(sigma[:, None, None] > 0, sigma[:, None, None] ** 2 * quad, 0.0)
        out[name] = np.swapaxes(val, 1, 2)
    return out


def run_fair(
    rng: np.random.Generator,
    traj: Trajectories,
    scene: SceneParams,
    est_params: EstimatorParams,
    sigma_range: FloatArray | float,
    *,
    estimators: Sequence[str] = ESTIMATORS,
    speed_ratio: float = 0.0,
    candidates: FloatArray | None = None,
    predictor_params: PredictorParams | None = None,
) -> FairResult:
    """Feed one batch of scenes to every estimator and score them on the same samples.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the white range noise.
    traj : Trajectories
        B scenes from :func:`analysis.engine.openloop_sim.make_scene`.
    scene : SceneParams
        dt, warm-up and evaluation stride.
    est_params : EstimatorParams
        Windows and rows of the M/P family (``slope`` is set per estimator name); RLS uses
        the same ``s_thr`` and ``t_thr``.
    sigma_range : float or ndarray, shape (B,)
        Range noise std per agent, m. When every agent has the same one, the registry's
        predictors are built with it (as in the closed loop); otherwise with 1 m and their
        variances scaled by each agent's ``sigma^2`` (exact for variances linear in the
        noise variance only).
    estimators : sequence of str
        Names from :data:`ESTIMATORS`.
    speed_ratio : float
        Neighbour speed over own speed of the scenes (0: static; selects the bound).
    candidates : ndarray, shape (C, 3), optional
        Default: the seed's grid.
    predictor_params : PredictorParams, optional
        Parameters of the registry's predictors (default ``PredictorParams()``; e.g.
        ``variance="model"`` for the uncalibrated variances).

    Returns
    -------
    FairResult

    Raises
    ------
    ValueError
        For an unknown estimator name.
    """
    unknown = set(estimators) - set(ESTIMATORS)
    if unknown:
        raise ValueError(f"unknown estimators {sorted(unknown)}; choose from {ESTIMATORS}")
    U = candidate_grid() if candidates is None else candidates
    rings = _ring_masks(U)
    n_steps, B, K = traj.p_nb.shape[:3]
    sigma = np.broadcast_to(np.asarray(sigma_range, dtype=float), (B,)).copy()
    warm = round(scene.warmup / scene.dt)
    uniform = bool(np.all(sigma == sigma[0]))
    preds = _make_estimators(estimators, B, K, est_params, warm, sigma, predictor_params)
    ref = init_state(B, K)  # the reference windows and rows (slope does not move them)
    static = speed_ratio == 0.0
    prefix = _prefix_geometry(traj)
    v_nb = speed_ratio * scene.speed
    cv = CVModel(accel_density=v_nb**3 / scene.wander, prior_pos_std=3.0, prior_vel_std=v_nb)
    P_cv = np.broadcast_to(cv.prior_covariance(), (B, K, 6, 6)).copy()
    F = np.eye(6)
    F[:3, 3:] = scene.dt * np.eye(3)
    Q = cv.process_covariance(scene.dt)
    res = _empty_result(estimators, B)
    sig_pos = np.maximum(sigma, 1e-9)
    for n in range(n_steps):
        t = n * scene.dt
        rel = traj.p_nb[n] - traj.p_self[n][:, None, :]
        true_rng = np.linalg.norm(rel, axis=-1)
        ranges = np.maximum(true_rng + sigma[:, None] * rng.normal(size=(B, K)), 0.0)
        du = traj.p_self[n] - traj.p_self[n - 1] if n else np.zeros((B, 3))
        ref, _ = observe(ref, est_params, t, ranges, du)
        for p in preds.values():
            p.observe(t, ranges, du)
        if not static:
            P_cv = _cv_bound_step(P_cv, F, Q, rel, true_rng, sig_pos, first=n == 0)
        if n < warm or (n - warm) % scene.eval_every:
            continue
        use = np.all(np.isfinite(ref.row_time), axis=1)  # (B,) three rows filled
        if not np.any(use):
            continue
        truth = range_only_predict(rel, U)  # (B, C, K)
        w = use[:, None, None].astype(float)
        start = np.where(use[:, None], ref.row_start, 0)
        end = np.where(use[:, None], ref.row_end, 0)
        bounds = _static_bounds(prefix, start, end, rel, n, U, sigma)
        bounds["cv_posterior"] = (
            np.full_like(truth, np.nan)
            if static
            else np.swapaxes(posterior_change_crlb(P_cv, rel, U), 1, 2)
        )
        errs = _score_estimators(res, preds, U, truth, w, use, None if uniform else sigma)
        _accumulate_rings(res, rings, w, truth, bounds, errs)
    return res


def _make_estimators(
    estimators: Sequence[str], B: int, K: int, est_params: EstimatorParams, warm: int,
    sigma: FloatArray, predictor_params: PredictorParams | None = None,
) -> dict[str, _Fed]:
    """The estimators of :func:`run_fair`, by name (the registry's with the agents' common
    range noise std, else with 1 m)."""
    assumed = float(sigma[0]) if np.all(sigma == sigma[0]) else 1.0
    preds: dict[str, _Fed] = {}
    for name in estimators:
        if name == "rls":
            preds[name] = RLSPredictor(
                B, K, RLSParams(s_thr=est_params.s_thr, t_thr=est_params.t_thr)
            )
        elif name == "ekf":
            preds[name] = _EKFInOpenLoop(B, K, warm, sigma)
        else:
            preds[name] = make_predictor(name, B, K, est_params, assumed,
                                         params=predictor_params)  # fmt: skip
    return preds


def _empty_result(estimators: Sequence[str], B: int) -> FairResult:
    """A :class:`FairResult` with zero sums for every ring, bound and estimator."""
    res = FairResult()
    zeros = np.zeros(B)
    for ring in RINGS:
        res.count[ring] = zeros.copy()
        res.sse_zero[ring] = zeros.copy()
        for bname in BOUNDS:
            res.bound[(bname, ring)] = zeros.copy()
        for name in estimators:
            res.sse[(name, ring)] = zeros.copy()
    for name in estimators:
        res.ready[name] = zeros.copy()
        res.nees_sum[name] = zeros.copy()
        res.nees_n[name] = zeros.copy()
    return res


def _cv_bound_step(
    P_cv: FloatArray, F: FloatArray, Q: FloatArray, rel: FloatArray, true_rng: FloatArray,
    sig_pos: FloatArray, *, first: bool,
) -> FloatArray:
    """One step of the constant-velocity posterior bound: predict (not at the first step),
    then the information of this step's ranges."""
    B, K = rel.shape[:2]
    if not first:
        P_cv = F @ P_cv @ F.T + Q
    H = np.zeros((B, K, 6))
    H[..., :3] = rel / true_rng[..., None]
    PH = np.einsum("bkij,bkj->bki", P_cv, H)
    S = np.einsum("bki,bki->bk", H, PH) + sig_pos[:, None] ** 2
    out: FloatArray = P_cv - np.einsum("bki,bkj->bkij", PH, PH) / S[..., None, None]
    return out


def _score_estimators(
    res: FairResult, preds: dict[str, _Fed], U: FloatArray, truth: FloatArray, w: FloatArray,
    use: NDArray[np.bool_], sigma: FloatArray | None,
) -> dict[str, FloatArray]:
    """Each estimator's errors on this sample (not ready: predicts zero), readiness and NEES
    (``sigma``: the per-agent std the variances of predictors built with 1 m are scaled by;
    None: they were built with the true one)."""
    errs: dict[str, FloatArray] = {}
    for name, p in preds.items():
        pred = p.predict(U)
        ok = np.isfinite(pred)
        errs[name] = np.where(ok, pred, 0.0) - truth
        res.ready[name] += np.sum(ok * w, axis=(1, 2))
        variance = getattr(p, "predict_variance", None)
        if variance is not None:
            var = variance(U)
            if name != "ekf" and sigma is not None:
                var = var * sigma[:, None, None] ** 2  # built with sigma 1
            good = ok & np.isfinite(var) & (var > 0) & use[:, None, None]
            z = np.where(good, errs[name] ** 2 / np.where(good, var, 1.0), 0.0)
            res.nees_sum[name] += z.sum(axis=(1, 2))
            res.nees_n[name] += good.sum(axis=(1, 2))
    return errs


def _accumulate_rings(
    res: FairResult, rings: dict[str, NDArray[np.bool_]], w: FloatArray, truth: FloatArray,
    bounds: dict[str, FloatArray], errs: dict[str, FloatArray],
) -> None:
    """Add this sample's squared errors, zero-prediction errors and bounds per ring."""
    for ring, m in rings.items():
        wm = w * m[None, :, None]
        res.count[ring] += np.sum(np.broadcast_to(wm, truth.shape), axis=(1, 2))
        res.sse_zero[ring] += np.sum(wm * truth**2, axis=(1, 2))
        for bname, val in bounds.items():
            with np.errstate(invalid="ignore"):  # inf bounds outside the samples
                term = np.where(wm > 0, wm * val, 0.0)
            res.bound[(bname, ring)] += np.sum(term, axis=(1, 2))
        for name, e in errs.items():
            res.sse[(name, ring)] += np.sum(wm * e**2, axis=(1, 2))


def bootstrap_ratio(
    rng: np.random.Generator,
    num: FloatArray,
    den: FloatArray,
    stat: Callable[[FloatArray, FloatArray], FloatArray] | None = None,
    n_boot: int = 2000,
    level: float = 0.95,
) -> tuple[float, float, float]:
    """Point value and percentile bootstrap interval of ``stat(sum num, sum den)`` over agents.

    Parameters
    ----------
    rng : numpy.random.Generator
    num, den : ndarray, shape (B,) or (m, B)
        Per-agent sums (e.g. squared errors and sample counts). With a leading axis, the
        rows are resampled jointly (same agents), so a statistic of several sums keeps its
        pairing.
    stat : callable, optional
        Maps the resampled sums ``(num_sum, den_sum)`` (shapes ``(..., n_boot)``) to the
        statistic; default ``sqrt(num / den)`` (a root mean square).
    n_boot : int
    level : float

    Returns
    -------
    (value, low, high)

    Examples
    --------
    >>> v, lo, hi = bootstrap_ratio(np.random.default_rng(0), np.ones(50), np.ones(50))
    >>> (v, lo, hi)
    (1.0, 1.0, 1.0)
    """
    f = stat or (lambda a, b: np.sqrt(a / b))
    B = num.shape[-1]
    idx = rng.integers(0, B, size=(n_boot, B))
    with np.errstate(invalid="ignore", divide="ignore"):
        value = float(f(np.sum(num, axis=-1), np.sum(den, axis=-1)))
        boots = f(np.sum(num[..., idx], axis=-1), np.sum(den[..., idx], axis=-1))
    a = (1.0 - level) / 2.0
    lo, hi = np.nanquantile(boots, [a, 1.0 - a]) if np.any(np.isfinite(boots)) else (np.nan,) * 2
    return value, float(lo), float(hi)


def summary_rows(
    rng: np.random.Generator,
    res: FairResult,
    agents: NDArray[np.bool_],
    keys: dict[str, float | str],
) -> list[dict[str, float | int | str]]:
    """One CSV row per estimator for the selected agents (the columns of the error-vs-noise table).

    Columns: ``keys`` (e.g. sigma_range, s_thr, scene), ``estimator``, ``rmse`` with its 95 %
    bootstrap interval, ``rmse_zero``, ``skill = 1 - rmse / rmse_zero`` with its interval,
    ``coverage``, the three bounds and ``pcrlb_cv`` (RMS of the per-sample bounds, m),
    ``ratio_to_window`` and ``ratio_to_history`` (rmse over the bound), ``nees`` with its
    interval, ``n_samples``, ``n_independent``, and per step ring (``q0.07``, ``q0.42``)
    ``rmse_``, ``rmse_zero_``, ``skill_`` and ``crlb_window_readings_``.
    """
    a = agents & (res.count["all"] > 0)
    n_ind = int(a.sum())
    rows: list[dict[str, float | int | str]] = []
    cnt = res.count["all"][a]

    def rms(x: FloatArray, c: FloatArray) -> float:
        return float(np.sqrt(np.sum(x) / np.sum(c))) if np.sum(c) > 0 else float("nan")

    def skill(num: FloatArray, den: FloatArray) -> FloatArray:
        return np.asarray(1.0 - np.sqrt(num[0] / den[0]) / np.sqrt(num[1] / den[1]))

    for name in dict.fromkeys(k[0] for k in res.sse):
        sse = res.sse[(name, "all")][a]
        rmse, lo, hi = bootstrap_ratio(rng, sse, cnt)
        z = res.sse_zero["all"][a]
        sk, sk_lo, sk_hi = bootstrap_ratio(
            rng, np.stack([sse, z]), np.stack([cnt, cnt]), stat=skill
        )
        row: dict[str, float | int | str] = {**keys, "estimator": name}
        bnd = {b: rms(res.bound[(b, "all")][a], cnt) for b in BOUNDS}
        nees, nees_lo, nees_hi = (
            bootstrap_ratio(
                rng, res.nees_sum[name][a], res.nees_n[name][a], stat=lambda x, y: x / y
            )
            if np.sum(res.nees_n[name][a]) > 0
            else (float("nan"),) * 3
        )
        row |= {
            "rmse": rmse,
            "rmse_ci_low": lo,
            "rmse_ci_high": hi,
            "rmse_zero": rms(z, cnt),
            "skill": sk,
            "coverage": float(np.sum(res.ready[name][a]) / np.sum(cnt)) if n_ind else np.nan,
            "crlb_same_readings": bnd["same_readings"],
            "crlb_window_readings": bnd["window_readings"],
            "crlb_history": bnd["history"],
            "nees": nees,
            "n_samples": int(np.sum(cnt)),
            "n_independent": n_ind,
            "pcrlb_cv": bnd["cv_posterior"],
            "skill_ci_low": sk_lo,
            "skill_ci_high": sk_hi,
            "nees_ci_low": nees_lo,
            "nees_ci_high": nees_hi,
            "ratio_to_window": rmse / bnd["window_readings"] if bnd["window_readings"] else np.nan,
            "ratio_to_history": rmse / bnd["history"] if bnd["history"] else np.nan,
        }
        for ring in ("q0.07", "q0.42"):
            c = res.count[ring][a]
            r_e = rms(res.sse[(name, ring)][a], c)
            r_z = rms(res.sse_zero[ring][a], c)
            row |= {
                f"rmse_{ring}": r_e,
                f"rmse_zero_{ring}": r_z,
                f"skill_{ring}": 1.0 - r_e / r_z if r_z > 0 else np.nan,
                f"crlb_window_readings_{ring}": rms(res.bound[("window_readings", ring)][a], c),
            }
        rows.append(row)
    return rows
