"""The moving open-loop scenes' neighbour motion: a stated stochastic law fitted to the flock.

The law is :class:`ephemeral.motion_bound.NeighbourMotion` (a damped, noise-driven
oscillator per axis about a home point; ``omega = 0`` is the Ornstein-Uhlenbeck velocity).
Its parameters come from the closed-loop flock (:func:`fit_flock_motion`): the default
scenario flown for a few seeds at 9 and 15 drones, the relative velocities ``v_j - v_i`` of
every pair after the flock has formed, per axis and centred per pair; ``sigma_v`` is their
pooled std and ``(tau, omega)`` minimise the squared difference between the measured
normalised autocorrelation and the model's (exact for the discrete model at the log step)
over lags up to :data:`FIT_MAX_LAG`. The position offsets' std is reported beside the
model's ``sigma_v / omega`` as a check (it is not fitted).

Attributing the whole relative motion to the neighbour is the conservative reading: in the
open loop the agent's own path is known to it, so only the neighbour's part is unknown.

``python -m analysis.studies.openloop_motion --out FILE`` flies the fit and writes it as
JSON (the parameters, the measured autocorrelation, the check, the command).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from analysis.engine.openloop_sim import SceneParams, Trajectories, make_scene
from ephemeral.motion_bound import NeighbourMotion, sample_offsets

__all__ = [
    "FIT_MAX_LAG",
    "FLOCK_MOTION",
    "fit_flock_motion",
    "fit_motion",
    "make_motion_scene",
    "model_acf",
    "relative_velocities",
    "scene_motion",
]

FloatArray = NDArray[np.float64]
#: Largest lag of the autocorrelation fit, s.
FIT_MAX_LAG = 3.0
#: The fit of :func:`fit_flock_motion` as committed in
#: ``papers/figures/curves/neighbour_motion_fit.json`` (aerial-a-white, 9 and 15 drones,
#: seeds 901-903, 40 s, relative velocities after 10 s); the moving scenes of the curve
#: scale ``sigma_v`` by their speed ratio.
FLOCK_MOTION = NeighbourMotion(tau=0.5, sigma_v=0.2164, omega=0.85, anchor_std=3.0)


def scene_motion(speed_ratio: float) -> NeighbourMotion:
    """The motion law of a moving scene: :data:`FLOCK_MOTION` with ``sigma_v`` scaled by
    ``speed_ratio`` (1: the flock's measured relative motion; ``tau``, ``omega`` kept).

    Raises
    ------
    ValueError
        For a negative ratio.
    """
    if not speed_ratio >= 0.0:
        raise ValueError(f"speed_ratio must be >= 0, got {speed_ratio!r}")
    return replace(FLOCK_MOTION, sigma_v=speed_ratio * FLOCK_MOTION.sigma_v)


def make_motion_scene(
    rng: np.random.Generator, n_agents: int, scene: SceneParams, motion: NeighbourMotion
) -> Trajectories:
    """B scenes whose neighbours move by ``motion`` about their home points.

    The agent's path and the neighbours' home points are those of
    :func:`analysis.engine.openloop_sim.make_scene` with static neighbours (same draws); each
    neighbour then follows its own path of :func:`ephemeral.motion_bound.sample_offsets`
    (started in the stationary law) about its home.

    Examples
    --------
    >>> sc = SceneParams(duration=1.0, warmup=0.5)
    >>> tr = make_motion_scene(np.random.default_rng(0), 2, sc, FLOCK_MOTION)
    >>> tr.p_nb.shape
    (51, 2, 4, 3)
    """
    base = make_scene(rng, n_agents, scene)
    y, _ = sample_offsets(rng, motion, scene.dt, scene.n_steps, base.p_nb.shape[1:3])
    return Trajectories(p_self=base.p_self, p_nb=base.p_nb + y, accel=base.accel)


def relative_velocities(
    times: FloatArray, positions: FloatArray, velocities: FloatArray, t_from: float
) -> tuple[FloatArray, FloatArray]:
    """Pairwise relative velocities and position offsets, centred per pair, after ``t_from``.

    Parameters
    ----------
    times : ndarray, shape (T,)
        Log times, s.
    positions, velocities : ndarray, shape (R, T, N, 3)
        World-frame positions (m) and velocities (m/s) of R runs of N drones.
    t_from : float
        First time used, s.

    Returns
    -------
    dv, dy : ndarray, shape (T', R * N (N - 1) / 2, 3)
        ``v_j - v_i`` and ``p_j - p_i`` of every pair ``i < j`` minus their time means.
    """
    sel = times >= t_from
    i, j = np.triu_indices(positions.shape[2], 1)
    dv = velocities[:, sel][:, :, j] - velocities[:, sel][:, :, i]  # (R, T', P, 3)
    dy = positions[:, sel][:, :, j] - positions[:, sel][:, :, i]
    out = []
    for a in (dv, dy):
        a = a - a.mean(axis=1, keepdims=True)
        out.append(np.concatenate(list(a), axis=1))  # runs side by side: (T', R P, 3)
    return out[0], out[1]


def _acf(x: FloatArray, n_lags: int) -> FloatArray:
    """Normalised autocorrelation of (T, ...) series pooled over the trailing axes."""
    var = float(np.mean(x * x))
    return np.array([np.mean(x[k:] * x[: len(x) - k]) / var for k in range(n_lags)])


def model_acf(model: NeighbourMotion, dt: float, n_lags: int) -> FloatArray:
    """Normalised velocity autocorrelation of the discrete model at lags ``0..n_lags-1`` dt.

    Examples
    --------
    The Ornstein-Uhlenbeck case is ``exp(-t / tau)``:

    >>> r = model_acf(NeighbourMotion(tau=0.5, sigma_v=1.0, omega=0.0), 0.1, 3)
    >>> bool(np.allclose(r, np.exp(-np.arange(3) * 0.1 / 0.5)))
    True
    """
    F, _ = model.axis_discrete(dt)
    S = model.axis_stationary()
    out, M = [], np.eye(2)
    for _k in range(n_lags):
        out.append((M @ S)[1, 1] / S[1, 1])
        M = F @ M
    return np.asarray(out)


def fit_motion(dv: FloatArray, dy: FloatArray, dt: float) -> dict[str, Any]:
    """Fit ``(tau, omega)`` to the velocity autocorrelation and ``sigma_v`` to its std.

    Grid search (tau 0.05-3 s by 0.05 s, omega 0-4 rad/s by 0.05 rad/s) of the squared
    autocorrelation mismatch over lags up to :data:`FIT_MAX_LAG`.

    Returns
    -------
    dict
        ``tau``, ``omega``, ``sigma_v`` (pooled), ``sigma_v_axes``, ``sigma_y_axes``
        (measured offset std), ``sigma_y_model`` (``sigma_v / omega``), ``acf_measured``,
        ``acf_model``, ``lag_step``, ``fit_rss``.
    """
    n_lags = int(FIT_MAX_LAG / dt) + 1
    acf = _acf(dv, n_lags)
    sigma_v = float(np.sqrt(np.mean(dv**2)))
    best = (np.inf, 0.0, 0.0)
    for tau in np.arange(0.05, 3.0001, 0.05):
        for omega in np.arange(0.0, 4.0001, 0.05):
            m = NeighbourMotion(tau=float(tau), sigma_v=1.0, omega=float(omega))
            rss = float(np.sum((model_acf(m, dt, n_lags) - acf) ** 2))
            if rss < best[0]:
                best = (rss, float(tau), float(omega))
    rss, tau, omega = best
    fitted = NeighbourMotion(tau=tau, sigma_v=sigma_v, omega=omega)
    return {
        "tau": round(tau, 4),
        "omega": round(omega, 4),
        "sigma_v": sigma_v,
        "sigma_v_axes": np.sqrt(np.mean(dv**2, axis=(0, 1))).tolist(),
        "sigma_y_axes": np.sqrt(np.mean(dy**2, axis=(0, 1))).tolist(),
        "sigma_y_model": sigma_v / omega if omega > 0 else float("inf"),
        "acf_measured": acf.tolist(),
        "acf_model": model_acf(fitted, dt, n_lags).tolist(),
        "lag_step": dt,
        "fit_rss": rss,
    }


def fit_flock_motion(
    drones: Sequence[int] = (9, 15), seeds: Sequence[int] = (901, 902, 903),
    duration: float = 40.0, t_from: float = 10.0, scenario: str = "aerial-a-white",
) -> dict[str, Any]:  # fmt: skip
    """Fly ``scenario`` at each flock size for ``seeds`` and fit the motion law.

    Returns the pooled fit (:func:`fit_motion` over every pair of every size) under
    ``"pooled"`` and one fit per size under ``"by_drones"``, with the flight settings.
    """
    from analysis.engine.config import apply_overrides, load_scenario
    from analysis.engine.loop import simulate

    dvs: list[FloatArray] = []
    dys: list[FloatArray] = []
    by: dict[str, Any] = {}
    dt = float("nan")
    for n in drones:
        cfg = apply_overrides(
            load_scenario(scenario), {"flock.n_drones": n, "timing.duration": duration}
        )
        run = simulate(cfg, seeds=list(seeds))
        dt = float(run.times[1] - run.times[0])
        dv, dy = relative_velocities(run.times, run.positions, run.velocities, t_from)
        by[str(n)] = fit_motion(dv, dy, dt)
        dvs.append(dv)
        dys.append(dy)
    pooled = fit_motion(np.concatenate(dvs, axis=1), np.concatenate(dys, axis=1), dt)
    return {
        "scenario": scenario,
        "drones": list(drones),
        "seeds": list(seeds),
        "duration": duration,
        "t_from": t_from,
        "pooled": pooled,
        "by_drones": by,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: fly the fit and write it as JSON to ``--out``."""
    ap = argparse.ArgumentParser(prog="python -m analysis.studies.openloop_motion")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--force", action="store_true", help="replace an existing --out file")
    args = ap.parse_args(argv)
    if args.out.exists() and not args.force:
        ap.error(f"{args.out} exists; pass --force to replace it")
    fit = fit_flock_motion(duration=args.duration)
    fit["command"] = "python -m analysis.studies.openloop_motion " + " ".join(
        sys.argv[1:] if argv is None else argv
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(fit, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
