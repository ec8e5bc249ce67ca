"""Consistency of the predictors' covariances: NEES and NIS over Monte Carlo runs.

For an estimate with error ``e`` (n components) and claimed covariance ``S``, the normalised
estimation error squared ``e^T S^-1 e`` is chi-square with n degrees of freedom when the
estimator is consistent. Over N independent Monte Carlo runs the mean NEES lies, with
probability 95 %, in ``[chi2.ppf(0.025, N n) / N, chi2.ppf(0.975, N n) / N]``
(reference.md section 5). A mean above the band means the covariance is optimistic (errors
larger than claimed), below it pessimistic. NIS is the same test on the filter innovations.

Checked here:

* the M/P prediction (seed Eq. 11) for one random candidate per run against the exact range
  change, with the first-order variance of :func:`ephemeral.estimator.predict_covariance`
  (n = 1);
* the range-only filterpy EKF and UKF (:class:`analysis.baselines.FilterpyRangeBank`):
  NEES of the relative position (n = 3) and NIS of the last range innovation (n = 1).

Conditions (:data:`CONDITIONS`): distant static neighbours (curvature negligible: the
first-order model should hold), near static neighbours (curvature and the candidates' own
curvature bias the M/P prediction), and neighbours moving at half the agent's speed (the
static model attributes their motion to the agent).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from analysis.baselines import FilterpyRangeBank, RangeFilterParams, range_only_predict
from analysis.engine.openloop_sim import SceneParams, candidate_grid, make_scene
from analysis.report.openloop_figures import Row, write_csv
from ephemeral.estimator import EstimatorParams, init_state, observe, predict, predict_covariance

__all__ = [
    "CONDITIONS",
    "ConsistencyCondition",
    "chi2_band",
    "consistency_table",
    "filter_consistency",
    "mean_nees",
    "mp_consistency",
    "run_consistency",
]

FloatArray = NDArray[np.float64]


def chi2_band(n_runs: int, dof: int, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided band for the mean NEES over ``n_runs`` runs of a ``dof``-dimensional error.

    Examples
    --------
    >>> lo, hi = chi2_band(100, 3)
    >>> round(lo, 2), round(hi, 2)
    (2.54, 3.5)
    """
    if n_runs < 1 or dof < 1 or not (0 < confidence < 1):
        raise ValueError(f"need n_runs >= 1, dof >= 1, 0 < confidence < 1; got {n_runs}, {dof}")
    a = (1 - confidence) / 2
    return float(chi2.ppf(a, n_runs * dof) / n_runs), float(chi2.ppf(1 - a, n_runs * dof) / n_runs)


def mean_nees(err: FloatArray, cov: FloatArray) -> float:
    """Mean of ``e^T S^-1 e`` over runs; ``err`` (N, n), ``cov`` (N, n, n).

    Examples
    --------
    >>> mean_nees(np.array([[1.0, 0.0], [0.0, 2.0]]), np.broadcast_to(np.eye(2), (2, 2, 2)))
    2.5
    """
    sol = np.linalg.solve(cov, err[..., None])[..., 0]
    return float(np.mean(np.sum(err * sol, axis=-1)))


@dataclass(frozen=True)
class ConsistencyCondition:
    """One Monte Carlo condition.

    Attributes
    ----------
    name : str
    d_min, d_max : float
        Neighbour distance range, m.
    sigma : float
        Range noise std, m (> 0).
    speed_ratio : float
        Neighbour speed over own speed (0: static).
    """

    name: str
    d_min: float
    d_max: float
    sigma: float
    speed_ratio: float = 0.0

    def __post_init__(self) -> None:
        if not (0 < self.d_min <= self.d_max):
            raise ValueError(f"need 0 < d_min <= d_max (m), got {self.d_min}, {self.d_max}")
        if not self.sigma > 0:
            raise ValueError(f"sigma must be > 0 (m), got {self.sigma}")
        if self.speed_ratio < 0:
            raise ValueError(f"speed_ratio must be >= 0, got {self.speed_ratio}")


CONDITIONS = (
    ConsistencyCondition("static, distant (8-12 m)", 8.0, 12.0, 0.05),
    ConsistencyCondition("static, near (1.5-3 m)", 1.5, 3.0, 0.05),
    ConsistencyCondition("static, near, small noise", 1.5, 3.0, 0.01),
    ConsistencyCondition("moving 0.5x, distant", 8.0, 12.0, 0.05, 0.5),
)


def _scene(cond: ConsistencyCondition, duration: float) -> SceneParams:
    return SceneParams(
        n_neighbours=1, d_min=cond.d_min, d_max=cond.d_max, duration=duration, warmup=0.5 * duration
    )


def mp_consistency(
    rng: np.random.Generator, cond: ConsistencyCondition, n_runs: int, duration: float = 12.0
) -> Row:
    """Mean NEES of the M/P prediction for one random candidate per run (n = 1).

    Each run is one agent with one neighbour; at the last step the prediction for a
    random candidate of the outer ring (|q| = 0.42 m) is compared with the exact change and
    normalised by :func:`~ephemeral.estimator.predict_covariance`. Runs whose estimator is not
    ready are dropped (``n_runs`` reports those used).

    Examples
    --------
    >>> row = mp_consistency(np.random.default_rng(0), CONDITIONS[0], 50)  # doctest: +SKIP
    >>> row["verdict"]  # doctest: +SKIP
    'consistent'
    """
    scene = _scene(cond, duration)
    traj = make_scene(rng, n_runs, scene, speed_ratio=cond.speed_ratio)
    params = EstimatorParams(t_thr=2 * 0.35 / scene.speed)
    state = init_state(n_runs, 1)
    n_steps = traj.p_self.shape[0]
    for n in range(n_steps):
        ranges = np.linalg.norm(traj.p_nb[n] - traj.p_self[n][:, None, :], axis=-1)
        ranges = ranges + cond.sigma * rng.normal(size=ranges.shape)
        du = traj.p_self[n] - traj.p_self[n - 1] if n else np.zeros((n_runs, 3))
        state, _ = observe(state, params, n * scene.dt, ranges, du)
    ring = candidate_grid()[-27:-1]
    q = ring[rng.integers(0, len(ring), size=n_runs)][:, None, :]  # (B, 1, 3)
    rel = traj.p_nb[-1] - traj.p_self[-1][:, None, :]
    err = (predict(state, q) - range_only_predict(rel, q))[:, 0, 0]
    var = predict_covariance(state, q, cond.sigma)[:, 0, 0]
    ok = np.isfinite(err) & np.isfinite(var) & (var > 0)
    n_ok = int(ok.sum())
    lo, hi = chi2_band(max(n_ok, 1), 1)
    nees = float(np.mean(err[ok] ** 2 / var[ok])) if n_ok else float("nan")
    return _row(cond, "M/P (first-order covariance)", "NEES", 1, nees, lo, hi, n_ok)


def _row(
    cond: ConsistencyCondition,
    predictor: str,
    test: str,
    dof: int,
    value: float,
    lo: float,
    hi: float,
    n: int,
) -> Row:
    verdict = "consistent" if lo <= value <= hi else ("optimistic" if value > hi else "pessimistic")
    return {
        "condition": cond.name,
        "predictor": predictor,
        "test": test,
        "dof": dof,
        "mean": value,
        "band_lo": lo,
        "band_hi": hi,
        "ratio_to_dof": value / dof,
        "verdict": verdict,
        "n_runs": n,
    }


def filter_consistency(
    rng: np.random.Generator,
    cond: ConsistencyCondition,
    n_runs: int,
    kind: str = "ekf",
    duration: float = 4.0,
    p0_std: float = 0.1,
) -> list[Row]:
    """NEES (n = 3) and NIS (n = 1) of the filterpy range-only filter at the last step.

    The initial estimate of each run is drawn from the filter's own prior,
    ``x0 ~ N(x_true, p0_std^2 I)``, so the filter starts consistent; what is tested is
    whether the static-neighbour model with process noise keeps it so.

    Examples
    --------
    >>> rows = filter_consistency(np.random.default_rng(0), CONDITIONS[0], 5)  # doctest: +SKIP
    >>> [r["test"] for r in rows]  # doctest: +SKIP
    ['NEES', 'NIS']
    """
    scene = _scene(cond, duration)
    traj = make_scene(rng, n_runs, scene, speed_ratio=cond.speed_ratio)
    rel0 = traj.p_nb[0] - traj.p_self[0][:, None, :]
    x0 = rel0 + p0_std * rng.normal(size=rel0.shape)
    fp = RangeFilterParams(sigma_range=cond.sigma, q_rate=1e-4)
    bank = FilterpyRangeBank(x0, p0_std**2 * np.eye(3), fp, kind=kind, dt=scene.dt)  # type: ignore[arg-type]
    n_steps = traj.p_self.shape[0]
    for n in range(1, n_steps):
        rel = traj.p_nb[n] - traj.p_self[n][:, None, :]
        z = np.linalg.norm(rel, axis=-1) + cond.sigma * rng.normal(size=(n_runs, 1))
        bank.step(traj.p_self[n] - traj.p_self[n - 1], z, scene.dt)
    rel = traj.p_nb[-1] - traj.p_self[-1][:, None, :]
    err = (bank.x - rel)[:, 0]
    nees = mean_nees(err, bank.P[:, 0])
    y = np.array([float(np.ravel(f.y)[0]) for f in bank.filters])
    S = np.array([float(np.ravel(f.S)[0]) for f in bank.filters])
    nis = float(np.mean(y**2 / S))
    name = f"filterpy {kind.upper()}"
    lo3, hi3 = chi2_band(n_runs, 3)
    lo1, hi1 = chi2_band(n_runs, 1)
    return [
        _row(cond, name, "NEES", 3, nees, lo3, hi3, n_runs),
        _row(cond, name, "NIS", 1, nis, lo1, hi1, n_runs),
    ]


def consistency_table(rng: np.random.Generator, *, quick: bool) -> list[Row]:
    """Mean NEES / NIS against the 95 % band for every condition and predictor.

    Quick: 150 M/P runs and 40 filter runs per condition; full: 600 and 150.

    Examples
    --------
    >>> rows = consistency_table(np.random.default_rng(0), quick=True)  # doctest: +SKIP
    """
    n_mp, n_f = (150, 40) if quick else (600, 150)
    rows: list[Row] = []
    for cond in CONDITIONS:
        rows.append(mp_consistency(rng, cond, n_mp))
        for kind in ("ekf", "ukf"):
            rows += filter_consistency(rng, cond, n_f, kind=kind)
    return rows


def run_consistency(
    out_dir: Path, *, quick: bool, rng_seed: int = 0, prefix: str = ""
) -> list[Path]:
    """Write :func:`consistency_table` as ``{prefix}consistency.csv`` into ``out_dir``.

    Examples
    --------
    >>> run_consistency(Path("/tmp/c"), quick=True)  # doctest: +SKIP
    """
    rows = consistency_table(np.random.default_rng(rng_seed), quick=quick)
    return [write_csv(rows, Path(out_dir) / f"{prefix}consistency.csv")]
