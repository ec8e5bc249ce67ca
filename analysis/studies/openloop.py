"""Open-loop experiments, curves 1-4 of the error analysis (the closed-loop curve 5 lives
elsewhere).

1. Error of the predicted range change vs range noise, per s_thr and scene (static and
   moving neighbours), for the M/P family, its variants and the RLS / EKF baselines on the
   same samples, with the Cramer-Rao bounds (:func:`curve_error_vs_range_noise`,
   :mod:`analysis.studies.openloop_eval`).
2. Double-integration error in M's rows vs IMU quality (:func:`curve_imu_quality`).
3. Error vs s_thr at fixed noise and the optimum s* (:func:`curve_error_vs_s_thr`,
   :func:`optimal_s_thr`).
4. Neighbour-motion bias vs neighbour / own speed (:func:`curve_neighbour_motion`).

:func:`run_openloop_curves` writes all four as CSV + PNG. The scenes, the runner and the
analytic error model are in :mod:`analysis.engine.openloop_sim` (re-exported here), the output
helpers in :mod:`analysis.report.openloop_figures`. All functions take a ``numpy.random.Generator``;
the same seed gives the same tables.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from analysis.baselines import RangeFilterParams
from analysis.engine.openloop_sim import (
    PREDICTORS,
    BaselineParams,
    OpenLoopResult,
    SceneParams,
    Trajectories,
    candidate_grid,
    dr_error_mean,
    dr_error_std,
    imu_row_errors,
    make_scene,
    run_openloop,
)
from analysis.report.openloop_figures import (
    Row,
    plot_error_vs_range_noise,
    plot_error_vs_s_thr,
    plot_imu_quality,
    plot_neighbour_motion,
    write_csv,
)
from analysis.studies.openloop_eval import run_fair, summary_rows
from ephemeral.estimator import EstimatorParams

__all__ = [
    "OPENLOOP_CURVES",
    "PREDICTORS",
    "SCENES",
    "OpenLoopResult",
    "Row",
    "SceneParams",
    "Trajectories",
    "candidate_grid",
    "curve_error_vs_range_noise",
    "curve_error_vs_s_thr",
    "curve_imu_quality",
    "curve_neighbour_motion",
    "dr_error_mean",
    "dr_error_std",
    "imu_row_errors",
    "make_scene",
    "openloop_curve",
    "optimal_s_thr",
    "run_openloop",
    "run_openloop_curves",
    "write_csv",
    "write_openloop_curve",
]


def _t_thr(s_thr: float, scene: SceneParams) -> float:
    """Window timeout long enough for a window of ``s_thr`` at the scene's speed (s)."""
    return max(0.5, 2.0 * s_thr / scene.speed)


def _scene(quick: bool, **kw: float) -> SceneParams:
    base = {"duration": 12.0, "warmup": 4.0} if quick else {"duration": 30.0, "warmup": 5.0}
    base.update(kw)
    return SceneParams(**base)  # type: ignore[arg-type]


#: Scenes of the error-vs-noise curve: neighbour speed over own speed.
SCENES = {"static": 0.0, "moving-0.25x": 0.25, "moving-0.5x": 0.5, "moving-1x": 1.0}


def curve_error_vs_range_noise(
    rng: np.random.Generator, *, quick: bool, select: Sequence[int] | None = None
) -> list[Row]:
    """Curve 1: open-loop error of every predictor vs range noise, per s_thr and scene.

    One row per (sigma_range, s_thr, scene, estimator), from
    :func:`analysis.studies.openloop_eval.run_fair` (same samples for every estimator, not
    ready counted as predicting zero, bootstrap intervals over agents, the Cramer-Rao bounds)
    and :func:`analysis.studies.openloop_eval.summary_rows` (the columns). The M/P family
    closes windows as the closed loop does (``replacement="fresh"``, ``max_age`` 30 s);
    ``t_thr`` scales with ``s_thr`` (:func:`_t_thr`). Noise levels are batched as groups of
    agents in one run per (s_thr, scene); every run draws its own scenes.

    Full: 7 noise levels x 16 agents; static neighbours at s_thr 0.25 / 0.35 / 0.5 m, the
    three moving scenes at 0.35 m (about 7 CPU-minutes). Quick: 5 x 4, s_thr 0.35 m, static
    and 0.5x. Each (s_thr, scene) cell draws from its own child generator of ``rng``, so
    ``select`` (indices of the cells to compute, in the order above) lets the cells run in
    separate processes and their rows, concatenated in cell order, equal those of one call.

    Examples
    --------
    >>> rows = curve_error_vs_range_noise(np.random.default_rng(0), quick=True)  # doctest: +SKIP
    """
    sigmas = (0.0, 0.05, 0.1, 0.2, 0.3) if quick else (0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3)
    if quick:
        cells = [(0.35, "static"), (0.35, "moving-0.5x")]
    else:
        cells = [(s, "static") for s in (0.25, 0.35, 0.5)]
        cells += [(0.35, name) for name in SCENES if name != "static"]
    per = 4 if quick else 16
    scene = _scene(quick)
    rows: list[Row] = []
    children = rng.spawn(len(cells))
    for i, (s_thr, scene_name) in enumerate(cells):
        if select is not None and i not in select:
            continue
        g = children[i]
        ratio = SCENES[scene_name]
        params = EstimatorParams(
            s_thr=s_thr, t_thr=_t_thr(s_thr, scene), replacement="fresh", max_age=30.0
        )
        sig = np.repeat(sigmas, per)
        traj = make_scene(g, sig.size, scene, speed_ratio=ratio)
        res = run_fair(g, traj, scene, params, sig, speed_ratio=ratio)
        for s in sigmas:
            keys: dict[str, float | str] = {
                "sigma_range": float(s),
                "s_thr": s_thr,
                "scene": scene_name,
            }
            rows += summary_rows(g, res, sig == s, keys)
    return rows


def curve_imu_quality(rng: np.random.Generator, *, quick: bool) -> list[Row]:
    """Curve 2: error of M's rows vs IMU quality, with and without velocity aiding.

    One row per (accel_noise_density, accel_bias, velocity_aiding): RMS of ``|m_hat - m|``
    over all rows written (dimensionless, ~ angle in rad), simulated and analytic. Aiding
    resets the velocity estimate at each window start with 0.02 m/s error (optical-flow-like).

    Examples
    --------
    >>> rows = curve_imu_quality(np.random.default_rng(0), quick=True)  # doctest: +SKIP
    """
    densities = (0.0, 1.7e-3, 1e-2, 5e-2) if quick else (0.0, 1.7e-3, 5e-3, 1e-2, 2e-2, 5e-2)
    biases = (0.0, 0.02) if quick else (0.0, 0.005, 0.02, 0.05)
    per = 6 if quick else 24
    configs = [(n, b, a) for n in densities for b in biases for a in (False, True)]
    configs = [c for c in configs if c[0] > 0 or c[1] > 0 or c[2]]
    nd = np.repeat([c[0] for c in configs], per)
    bs = np.repeat([c[1] for c in configs], per)
    aid = np.repeat([0.02 if c[2] else np.nan for c in configs], per)
    scene = _scene(quick)
    traj = make_scene(rng, nd.size, scene)
    params = EstimatorParams(t_thr=_t_thr(0.35, scene))
    sq, sq_an, cnt = imu_row_errors(rng, traj, scene, params, nd, bs, aid)
    rows: list[Row] = []
    for i, (n, b, a) in enumerate(configs):
        sl = slice(i * per, (i + 1) * per)
        c = float(cnt[sl].sum())
        rows.append(
            {
                "accel_noise_density": n,
                "accel_bias": b,
                "velocity_aiding": int(a),
                "row_error_rms": float(np.sqrt(sq[sl].sum() / c)) if c else np.nan,
                "row_error_rms_analytic": float(np.sqrt(sq_an[sl].sum() / c)) if c else np.nan,
                "n_rows": int(c),
            }
        )
    return rows


def optimal_s_thr(sigma: float, d: float) -> float:
    """Movement threshold minimising the per-row error of the M/P estimator (m).

    Derivation. A row of P written over a move of length ``s`` at angle ``theta`` to the line
    of sight of a static neighbour at distance ``d`` has noise variance ``2 sigma^2 / s^2``
    (difference of two readings over ``s``) and curvature bias ``s sin^2(theta) / (2 d)``
    (reference.md section 5). Averaged over isotropic directions, ``E sin^4 = 8/15``, so

        MSE(s) = 2 sigma^2 / s^2 + (8/15) s^2 / (4 d^2) = 2 sigma^2 / s^2 + 2 s^2 / (15 d^2).

    Setting ``dMSE/ds = -4 sigma^2 / s^3 + 4 s / (15 d^2) = 0`` gives
    ``s* = 15^(1/4) sqrt(sigma d)``. This covers curvature only; the gradient change between
    a row's window and the prediction (rows are older when ``s`` is larger) also grows like
    ``s / d``, which moves the measured optimum below ``s*`` (see
    :func:`curve_error_vs_s_thr`, which also reports a calibrated optimum).

    Examples
    --------
    >>> round(optimal_s_thr(0.05, 2.0), 3)
    0.622
    """
    return float(15.0**0.25 * np.sqrt(sigma * d))


def curve_error_vs_s_thr(
    rng: np.random.Generator, *, quick: bool, sigma: float = 0.02
) -> tuple[list[Row], Row]:
    """Curve 3: M/P error vs s_thr at fixed range noise, and the optimum s*.

    Returns the table (one row per s_thr: ``rmse`` at ``sigma``, ``rmse_noise_free``,
    ``rmse_analytic``, ``rmse_noise_linear``: the range-noise part of the plain solve's error in
    the linear model) and a summary row: ``s_star_curvature``
    (:func:`optimal_s_thr` with d the RMS neighbour distance), ``s_star_calibrated`` (the
    minimiser of ``A / s^2 + B s^2`` with ``A`` from ``rmse_noise_linear`` (its square times
    ``s^2``) and ``B``
    from the noise-free error (``rmse_0^2 / s^2``), both averaged over the grid), and
    ``s_measured_min`` (the grid point with the smallest measured ``rmse``).

    Examples
    --------
    >>> rows = curve_error_vs_s_thr(np.random.default_rng(0), quick=True)  # doctest: +SKIP
    """
    s_grid = (
        np.array([0.1, 0.15, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0])
        if quick
        else np.array(
            [0.08, 0.1, 0.13, 0.16, 0.2, 0.25, 0.3, 0.37, 0.45, 0.55, 0.65, 0.8, 1.0, 1.2]
        )
    )
    per = 16 if quick else 48
    scene = _scene(quick, duration=16.0 if quick else 40.0, wander=0.7)
    rows: list[Row] = []
    for s_thr in s_grid:
        sig = np.repeat([0.0, sigma], per)
        traj = make_scene(rng, sig.size, scene)
        params = EstimatorParams(s_thr=float(s_thr), t_thr=_t_thr(float(s_thr), scene))
        res = run_openloop(rng, traj, scene, params, sig, predictors=("mp",))
        noisy, clean = sig > 0, sig == 0
        rows.append(
            {
                "s_thr": float(s_thr),
                "sigma_range": sigma,
                "rmse": res.rmse("mp", noisy),
                "rmse_noise_free": res.rmse("mp", clean),
                "rmse_analytic": res.rmse("mp_analytic", noisy),
                "rmse_noise_linear": res.rmse("mp_noise", noisy),
                "n_samples": res.n_samples("mp", noisy),
            }
        )
    s = np.array([r["s_thr"] for r in rows], dtype=float)
    crlb = np.array([r["rmse_noise_linear"] for r in rows], dtype=float)
    r0 = np.array([r["rmse_noise_free"] for r in rows], dtype=float)
    rm = np.array([r["rmse"] for r in rows], dtype=float)
    A = np.nanmean(crlb**2 * s**2)
    fin = np.isfinite(r0)
    Bc, _floor = np.polyfit(s[fin] ** 2, r0[fin] ** 2, 1)
    d_rms = float(np.sqrt(np.mean(np.linspace(scene.d_min, scene.d_max, 101) ** 2)))
    summary: Row = {
        "sigma_range": sigma,
        "d_rms": d_rms,
        "s_star_curvature": optimal_s_thr(sigma, d_rms),
        "s_star_calibrated": float((A / Bc) ** 0.25) if Bc > 0 else float("inf"),
        "curvature_slope_B": float(Bc),
        "floor_rmse_F": float(np.sqrt(max(_floor, 0.0))),
        "s_measured_min": float(s[int(np.nanargmin(rm))]),
        "rmse_min": float(np.nanmin(rm)),
    }
    return rows, summary


def curve_neighbour_motion(
    rng: np.random.Generator, *, quick: bool, sigma: float = 0.02
) -> list[Row]:
    """Curve 4: bias from neighbours' own motion vs neighbour speed / own speed.

    The M/P rows (and the static-model RLS and EKF) attribute the neighbours' motion during a
    window to the agent's own move. One row per speed ratio: measured ``rmse`` of each
    predictor and the first-order analytic M/P error including the neighbour-motion term.

    Examples
    --------
    >>> rows = curve_neighbour_motion(np.random.default_rng(0), quick=True)  # doctest: +SKIP
    """
    ratios = (
        np.array([0.0, 0.25, 0.5, 1.0])
        if quick
        else np.array([0.0, 0.1, 0.25, 0.5, 0.75, 1.0, 1.5])
    )
    per = 16 if quick else 48
    scene = _scene(quick)
    ratio = np.repeat(ratios, per)
    traj = make_scene(rng, ratio.size, scene, speed_ratio=ratio)
    params = EstimatorParams(t_thr=_t_thr(0.35, scene))
    fp = RangeFilterParams(sigma_range=sigma)
    res = run_openloop(rng, traj, scene, params, sigma, baselines=BaselineParams(filter=fp))
    rows: list[Row] = []
    for q in ratios:
        a = ratio == q
        rows.append(
            {
                "speed_ratio": float(q),
                "sigma_range": sigma,
                "rmse": res.rmse("mp", a),
                "rmse_analytic": res.rmse("mp_analytic", a),
                "rmse_rls": res.rmse("rls", a),
                "rmse_ekf": res.rmse("ekf", a),
                "n_samples": res.n_samples("mp", a),
            }
        )
    return rows


#: The open-loop curves, in the order of :func:`run_openloop_curves`: name -> its file stem.
OPENLOOP_CURVES: dict[str, str] = {
    "error_vs_range_noise": "estimator_error_vs_range_noise",
    "imu_quality": "imu_row_error",
    "error_vs_s_thr": "error_vs_s_thr",
    "neighbour_motion": "neighbour_motion_bias",
}


def openloop_curve(name: str, *, quick: bool, rng_seed: int = 0) -> dict[str, Any]:
    """The rows of one open-loop curve (a key of :data:`OPENLOOP_CURVES`), drawn from its own
    child generator of ``numpy.random.default_rng(rng_seed)`` (child k for the k-th curve);
    ``{"rows": [...]}``, plus ``"summary"`` (the optimum row) for ``error_vs_s_thr``.

    Raises
    ------
    KeyError
        For a name that is not a curve.
    """
    k = list(OPENLOOP_CURVES).index(name) if name in OPENLOOP_CURVES else -1
    if k < 0:
        raise KeyError(f"unknown open-loop curve {name!r}; known: {', '.join(OPENLOOP_CURVES)}")
    rng = np.random.default_rng(rng_seed).spawn(len(OPENLOOP_CURVES))[k]
    if name == "error_vs_range_noise":
        return {"rows": curve_error_vs_range_noise(rng, quick=quick)}
    if name == "imu_quality":
        return {"rows": curve_imu_quality(rng, quick=quick)}
    if name == "error_vs_s_thr":
        rows, summary = curve_error_vs_s_thr(rng, quick=quick)
        return {"rows": rows, "summary": summary}
    return {"rows": curve_neighbour_motion(rng, quick=quick)}


def write_openloop_curve(name: str, curve: dict[str, Any], out_dir: Path, prefix: str = ""
                         ) -> list[Path]:  # fmt: skip
    """Write one curve of :func:`openloop_curve` as CSV + PNG into ``out_dir``."""
    stem = f"{prefix}{OPENLOOP_CURVES[name]}"
    rows = curve["rows"]
    out = [write_csv(rows, out_dir / f"{stem}.csv")]
    if name == "error_vs_range_noise":
        out += [plot_error_vs_range_noise(rows, out_dir / f"{stem}.png")]
    elif name == "imu_quality":
        out += [plot_imu_quality(rows, out_dir / f"{stem}.png")]
    elif name == "error_vs_s_thr":
        out += [write_csv([curve["summary"]], out_dir / f"{stem}_optimum.csv"),
                plot_error_vs_s_thr(rows, curve["summary"], out_dir / f"{stem}.png")]  # fmt: skip
    else:
        out += [plot_neighbour_motion(rows, out_dir / f"{stem}.png")]
    return out


def run_openloop_curves(
    out_dir: Path, *, quick: bool, rng_seed: int = 0, prefix: str = ""
) -> list[Path]:
    """Compute curves 1-4 and write each as CSV + PNG into ``out_dir``.

    Curve 1 is ``estimator_error_vs_range_noise.csv``; the others are
    ``imu_row_error``, ``error_vs_s_thr`` (+ ``error_vs_s_thr_optimum.csv``) and
    ``neighbour_motion_bias``, each with ``prefix`` prepended. Each curve draws from its own
    child generator of ``numpy.random.default_rng(rng_seed)`` (:func:`openloop_curve`), so the
    result is reproducible and one curve does not depend on another. Quick: under a minute on
    one core.

    Examples
    --------
    >>> paths = run_openloop_curves(Path("/tmp/curves"), quick=True)  # doctest: +SKIP
    """
    out: list[Path] = []
    for name in OPENLOOP_CURVES:
        curve = openloop_curve(name, quick=quick, rng_seed=rng_seed)
        out += write_openloop_curve(name, curve, Path(out_dir), prefix)
    return out
