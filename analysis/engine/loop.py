"""Closed-loop flock simulation of the seed's experiments (Section 5).

Every agent runs its own M/P estimator and candidate search, sees only its own range readings
(and, with ``odometry.source = "imu"``, its own IMU), and sends set-points to its own
low-level controller; the quadrotor model moves all drones. All agents of all Monte Carlo runs
are stepped together: arrays are ``(R, N, ...)`` for R runs and N drones, flattened to
``B = R * N`` agents for the estimator and the search.

The loop is multi-rate:

* physics, low-level controller and IMU at ``timing.physics_hz`` (default 500 Hz), fused in
  :func:`dynamics.rollout.rollout`;
* ranges at ``timing.range_hz`` (default 17 Hz, as on the authors' hardware); one SPC step (the
  seed's Eq. 28) per new range reading;
* logging at every SPC step.

Randomness: one :class:`numpy.random.Generator` per call, seeded with the whole seed list
(``SeedSequence(seeds)``), so the same config and seeds give bit-identical results. Runs in a
batch are independent of each other, but a seed simulated alone is not the same sample as that
seed inside a batch.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from tqdm.auto import tqdm

from analysis.engine.config import SimConfig, config_to_dict
from analysis.engine.results import FlockRun, provenance
from dynamics.dead_reckoning import (
    DeadReckoningState,
    calibrate_biases,
    dead_reckon,
    init_dead_reckoning,
    read_displacement,
)
from dynamics.imu import ImuState, imu_advance, imu_init, imu_measure
from dynamics.llc import LLCState
from dynamics.quadrotor import QuadState, hover_state, rotation_matrix
from dynamics.rollout import RolloutRecord, rollout
from dynamics.sensors import altimeter_measure, range_advance, range_init, range_measure
from ephemeral.agent import agent_step, explore_away
from ephemeral.decision.candidates import ChannelLayout, candidate_set, oracle_change
from ephemeral.decision.costs import CostModel
from ephemeral.decision.neighbourhood import metric_neighbourhood, topological_neighbourhood
from ephemeral.estimator import EstimatorState, forget_rows, init_state, predict
from ephemeral.metrics import (
    centroid,
    dist_threshold,
    flock_radius,
    min_distance,
    radius_threshold,
)

__all__ = ["others_index", "simulate", "spawn_grid", "target_at"]


def spawn_grid(
    n: int, spacing: float, height: float, center: Sequence[float]
) -> NDArray[np.float64]:
    """Spawn positions on a horizontal grid, world frame, m.

    ``ceil(sqrt(n))`` columns (5 columns for 15 drones as 5 x 3, 3 x 3 for 9, 3 + 2 for 5),
    filled row by row and centred on ``center`` at ``height``.

    Returns
    -------
    ndarray, shape (n, 3)
    """
    cols = int(np.ceil(np.sqrt(n))) if n != 15 else 5
    idx = np.arange(n)
    gx = (idx % cols).astype(float)
    gy = (idx // cols).astype(float)
    gx -= gx.mean()
    gy -= gy.mean()
    return np.stack(
        [center[0] + spacing * gx, center[1] + spacing * gy, np.full(n, float(height))], axis=-1
    )


def others_index(n: int) -> NDArray[np.intp]:
    """For each agent i the indices of the other agents in increasing order, shape (n, n-1)."""
    full = np.broadcast_to(np.arange(n), (n, n))
    keep = ~np.eye(n, dtype=bool)
    return full[keep].reshape(n, n - 1)


def target_at(cfg: SimConfig, t: float) -> NDArray[np.float64]:
    """Target position at time ``t`` (s after the switch), world frame, m."""
    target = np.asarray(cfg.flock.target, dtype=float)
    for row in cfg.flock.target_path:
        if t >= row[0]:
            target = np.asarray(row[1:], dtype=float)
    return target


def _true_ranges(
    pos: NDArray[np.float64], target: NDArray[np.float64], others: NDArray[np.intp]
) -> NDArray[np.float64]:
    """True ranges ``(R, N, N)``: the N-1 other agents (increasing index), then the target."""
    diff = pos[..., others, :] - pos[..., :, None, :]  # (R, N, N-1, 3)
    d = np.sqrt(np.einsum("...k,...k->...", diff, diff))
    l_t = np.linalg.norm(pos - target, axis=-1)[..., None]
    return np.concatenate([d, l_t], axis=-1)


def _yaw_rotation(yaw: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotations about world z by ``yaw`` (rad), shape ``yaw.shape + (3, 3)``."""
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(yaw), np.ones_like(yaw)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


@dataclass
class _Imu:
    """IMU and dead-reckoning state of all agents (odometry source "imu")."""

    imu: ImuState
    dr: DeadReckoningState


def _imu_block(
    cfg: SimConfig, st: _Imu, rec: RolloutRecord, quad: QuadState, rng: np.random.Generator
) -> tuple[_Imu, NDArray[np.float64], NDArray[np.float64]]:
    """Measure a rollout block with the IMU and integrate it; returns the raw samples too."""
    acc, gyr = imu_measure(rec.f_B, rec.omega_B, st.imu, cfg.imu, rng)
    imu = imu_advance(st.imu, cfg.imu, rec.f_B.shape[0] * rec.dt, rng)
    vel_meas = None
    if cfg.odometry.velocity_aiding_sigma is not None:
        # an optical-flow-like sensor measures the velocity in the body frame: v_B = R_WB^T v_W
        v_b = np.einsum("...ji,...j->...i", rotation_matrix(quad.rpy), quad.vel)
        noise = rng.standard_normal(v_b.shape)
        vel_meas = v_b + cfg.odometry.velocity_aiding_sigma * noise
    dr = dead_reckon(st.dr, acc, gyr, rec.dt, g=cfg.vehicle.gravity, vel_meas=vel_meas)
    return _Imu(imu, dr), acc, gyr


def simulate(
    config: SimConfig,
    *,
    seeds: Sequence[int],
    progress: bool = False,
    backend: str = "auto",
) -> FlockRun:
    """Run the closed-loop flock experiment for every seed at once.

    Parameters
    ----------
    config
        The experiment (see :class:`analysis.engine.config.SimConfig`).
    seeds
        One Monte Carlo run per seed (at least one, no duplicates).
    progress
        Show a progress bar (SPC steps) on stderr.
    backend
        Physics backend for :func:`dynamics.rollout.rollout`: ``"auto"``, ``"numba"`` or
        ``"numpy"``.

    Returns
    -------
    FlockRun
        Times from the switch-on (the hover is logged with negative times), true states,
        set-points, explore flags, per-step metrics, config and provenance.

    Raises
    ------
    ValueError
        No seeds, or duplicate seeds.

    Notes
    -----
    Per SPC step (one per range reading) every agent: measures its ranges (N-1 neighbours, then
    the target), reads its own displacement since the previous step (truth or dead
    reckoning), feeds both to its estimator and either explores or selects a candidate
    (:func:`ephemeral.agent.agent_step`); the displacement set-point (odometry frame) becomes a
    position set-point ``p + q`` (or a velocity set-point ``gain * q``) of its LLC, held for the
    physics sub-steps until the next reading.

    An exploration move is held until the estimator writes a row or restarts its window (the
    seed applies q_expl "as control action"; re-drawing a random direction at every 17 Hz step
    would never travel s_thr). The LLC's feedback is the true state (standing for the drone's
    onboard state estimate); with odometry source "imu" the set-point displacement is rotated
    by the agent's heading error, since it is expressed in the agent's drifting frame.
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("simulate needs at least one seed")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct, got {seeds}")
    wall0 = time.perf_counter()
    cfg = config
    rng = np.random.default_rng(np.random.SeedSequence(seeds))
    n_runs, n = len(seeds), cfg.flock.n_drones
    n_agents = n_runs * n
    case = cfg.flock.case
    others = others_index(n)
    k_channels = n  # n - 1 neighbours, then the target
    layout = ChannelLayout(n_neighbours=n - 1, n_targets=1)
    model = CostModel(case=case, weights=cfg.cost, use_calm=cfg.search.use_calm)
    candidates = candidate_set(cfg.search.eps_q, cfg.search.n_q)
    use_oracle = cfg.search.predictor == "oracle"
    baseline = None
    if cfg.search.predictor in ("rls", "ekf"):
        from analysis.engine.predictors import make_predictor

        baseline = make_predictor(
            cfg.search.predictor,
            n_agents,
            k_channels,
            s_thr=cfg.estimator.s_thr,
            sigma_range=max(cfg.range.sigma, 0.01),
            t_thr=cfg.estimator.t_thr,
        )
    cyclic = cfg.search.schedule == "cyclic"

    sub = cfg.timing.substeps
    dt = 1.0 / cfg.timing.physics_hz
    dt_tick = sub * dt
    n_hover = round(cfg.timing.hover_time / dt_tick)
    n_ticks = round(cfg.timing.duration / dt_tick)
    n_log = n_hover + n_ticks + 1

    if cfg.flock.spawn_positions:
        spawn = np.asarray(cfg.flock.spawn_positions, dtype=float)
    else:
        spawn = spawn_grid(
            n, cfg.flock.grid_spacing, cfg.flock.spawn_height, cfg.flock.spawn_center
        )
    hover_sp = np.broadcast_to(spawn, (n_runs, n, 3)).copy()
    quad = hover_state(hover_sp, cfg.vehicle)
    llc = LLCState.zeros((n_runs, n))
    rstate = range_init((n_runs, n, k_channels), cfg.range, rng)
    use_imu = cfg.odometry.source == "imu"
    imu_st = (
        _Imu(imu_init((n_runs, n), cfg.imu, rng), init_dead_reckoning(quad)) if use_imu else None
    )
    calib_acc: list[NDArray[np.float64]] = []
    calib_gyr: list[NDArray[np.float64]] = []
    est = init_state(n_agents, k_channels)
    held = np.full((n_agents, 3), np.nan)
    sign_open = np.zeros(n_agents, dtype=bool)  # "cost-once": the window may still flip the move

    times = ((np.arange(n_log) - n_hover) * dt_tick).astype(np.float64)
    log_pos = np.empty((n_runs, n_log, n, 3))
    log_vel = np.empty((n_runs, n_log, n, 3))
    log_sp = np.zeros((n_runs, n_log, n, 3))
    log_explored = np.zeros((n_runs, n_log, n), dtype=bool)
    log_ready = np.zeros((n_runs, n_log, n), dtype=bool)
    log_targets = np.empty((n_log, 3))
    log_pos[:, 0], log_vel[:, 0] = quad.pos, quad.vel
    log_targets[0] = target_at(cfg, float(times[0]))

    bar = tqdm(total=n_log - 1, desc=cfg.name, disable=not progress, unit="step", leave=False)
    last_pos = quad.pos.copy()
    for i in range(1, n_log):
        t = float(times[i - 1])
        if i - 1 < n_hover:
            quad, llc, rec = rollout(
                quad, llc, hover_sp, None, sub, dt, cfg.vehicle, cfg.llc, backend=backend
            )
            if imu_st is not None:
                imu_st, acc, gyr = _imu_block(cfg, imu_st, rec, quad, rng)
                if cfg.odometry.calibrate_bias:
                    calib_acc.append(acc)
                    calib_gyr.append(gyr)
        else:
            if i - 1 == n_hover and imu_st is not None:
                imu_st = _switch_on_imu(cfg, imu_st, quad, calib_acc, calib_gyr)
            target = target_at(cfg, t)
            true_r = _true_ranges(quad.pos, target, others)
            # a range reading is never negative (noise near contact would make it so)
            meas = np.maximum(range_measure(true_r, rstate, cfg.range, rng), 0.0)
            rstate = range_advance(rstate, cfg.range, dt_tick, rng, reading=meas)
            if imu_st is not None:
                du_o, dr = read_displacement(imu_st.dr)
                imu_st = _Imu(imu_st.imu, dr)
            else:
                du_o = quad.pos - last_pos
            last_pos = quad.pos.copy()
            meas_flat = meas.reshape(n_agents, k_channels)
            mask = _neighbours(cfg, meas_flat[:, : n - 1])
            z = _vertical(cfg, quad.pos, rng).reshape(n_agents) if case != "AERIAL-A" else None
            if cyclic:
                est, held = _cyclic_reset(cfg, est, held, t, dt_tick, n_runs, n)
            predictor: str | NDArray[np.float64] = "estimator"
            if use_oracle:
                p_ch = np.concatenate(
                    [quad.pos[:, others, :], np.broadcast_to(target, (n_runs, n, 1, 3))], axis=2
                )
                predictor = oracle_change(
                    quad.pos.reshape(n_agents, 3), p_ch.reshape(n_agents, k_channels, 3), candidates
                )
            baseline_ready = None
            if baseline is not None:
                # the baseline predicts where it is ready; elsewhere the M/P estimate (from the
                # state before this tick) is used, and agents with neither explore
                baseline.observe(t, meas_flat, du_o.reshape(n_agents, 3))
                b_ready = np.asarray(baseline.ready)
                mp_ready = np.asarray(est.ready, dtype=bool)
                mp = predict(est, candidates)
                predictor = np.where(b_ready[:, None, None], baseline.predict(candidates), mp)
                baseline_ready = b_ready | mp_ready
            t0_before = est.t0
            est, dec = agent_step(
                est,
                cfg.estimator,
                t,
                meas_flat,
                du_o.reshape(n_agents, 3),
                rng,
                model,
                layout,
                candidates,
                mask,
                z=z,
                veto_distance=cfg.search.veto_distance,
                predictor=predictor,
                predictor_ready=baseline_ready,
            )
            new_held = dec.explored & (np.isnan(held[:, 0]) | ~(t0_before == est.t0))
            setpoint, held = _hold_exploration(dec.setpoint, dec.explored, held, t0_before, est.t0)
            if cfg.search.explore_sign != "random" and dec.explored.any():
                # a held move can only need a flip when it is new or the open window has grown
                # long enough to tell (explore_away uses it from s_thr / 4 on); otherwise the
                # information is that of the tick that already decided its sign. "cost-once"
                # looks at the open window only once per move: with every agent moving, the
                # range change over a short window is mostly the neighbours' motion, and
                # re-deciding at every tick makes the move flip back and forth
                min_window = cfg.estimator.s_thr / 4.0
                need, sign_open = sign_checks(
                    cfg.search.explore_sign,
                    new_held,
                    dec.explored,
                    np.linalg.norm(est.u, axis=1),
                    min_window,
                    sign_open,
                )
                if need.any():
                    cand = np.where(need[:, None], held, np.nan)
                    flipped = explore_away(est, meas_flat, mask, cand, min_window)
                    held = np.where(need[:, None], flipped, held)
                    setpoint = np.where(dec.explored[:, None], held, setpoint)
            if baseline is not None:  # an agent whose M/P basis completed this tick: hover once
                setpoint = np.nan_to_num(setpoint)
            q_o = setpoint.reshape(n_runs, n, 3)
            explored = dec.explored.reshape(n_runs, n)
            if cyclic:
                active = _active_mask(cfg, t, n_runs, n)
                q_o = np.where(active[..., None], q_o, 0.0)
                explored = explored & active
            q_w = q_o
            if imu_st is not None:
                yaw_err = quad.rpy[..., 2] - imu_st.dr.rpy[..., 2]
                q_w = np.einsum("...ij,...j->...i", _yaw_rotation(yaw_err), q_o)
            if cfg.search.action == "position":
                sp_pos, sp_vel = quad.pos + q_w, None
            else:
                sp_pos, sp_vel = None, cfg.search.velocity_gain * q_w
            quad, llc, rec = rollout(
                quad, llc, sp_pos, sp_vel, sub, dt, cfg.vehicle, cfg.llc, backend=backend
            )
            if imu_st is not None:
                imu_st, _, _ = _imu_block(cfg, imu_st, rec, quad, rng)
            log_sp[:, i] = q_o
            log_explored[:, i] = explored
            log_ready[:, i] = dec.ready.reshape(n_runs, n)
        log_pos[:, i], log_vel[:, i] = quad.pos, quad.vel
        log_targets[i] = target_at(cfg, float(times[i]))
        bar.update(1)
    bar.close()

    dmin = min_distance(log_pos)
    rad = flock_radius(log_pos)
    offset = centroid(log_pos) - log_targets[None]
    if case != "AERIAL-A":  # ground / surface target: the flock holds station above (below) it
        offset = offset[..., :2]
    cerr = np.linalg.norm(offset, axis=-1)
    r_drone = cfg.cost.r_drone
    run = FlockRun(
        times=times,
        positions=log_pos,
        velocities=log_vel,
        setpoints=log_sp,
        explored=log_explored,
        ready=log_ready,
        min_distance=dmin,
        radius=rad,
        centroid_error=cerr,
        targets=log_targets,
        seeds=seeds,
        config=config_to_dict(cfg),
        provenance=provenance(seeds),
        dist_thr=float(dist_threshold(r_drone, cfg.metrics.r_safety)),
        radius_thr=float(
            radius_threshold(r_drone, n, cfg.metrics.radius_factor, form=cfg.metrics.radius_form)
        ),
    )
    run.wall_seconds = time.perf_counter() - wall0
    return run


def sign_checks(
    mode: str,
    new_held: NDArray[np.bool_],
    explored: NDArray[np.bool_],
    window: NDArray[np.float64],
    min_window: float,
    sign_open: NDArray[np.bool_],
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Which agents' held exploration moves get their sign (re)decided this tick.

    Parameters
    ----------
    mode : {"cost", "cost-once"}
        ``search.explore_sign``.
    new_held : (B,) bool
        The agent took a new exploration move this tick (its sign is always decided).
    explored : (B,) bool
        The agent explores this tick.
    window : (B,) float
        Length of the open window ``|u|``, m.
    min_window : float
        Window length from which :func:`ephemeral.agent.explore_away` uses the open window, m.
    sign_open : (B,) bool
        ``"cost-once"`` only: the open window has not yet been used for this move.

    Returns
    -------
    need, sign_open : (B,) bool each
        ``"cost"``: every tick with a long enough window re-decides. ``"cost-once"``: the
        window is used once per move, on the first tick it is long enough; ``sign_open`` is
        the updated flag.
    """
    long_enough = explored & (window >= min_window)
    if mode == "cost-once":
        sign_open = new_held | sign_open
        long_enough &= sign_open
        sign_open = sign_open & ~long_enough
    return new_held | long_enough, sign_open


def _hold_exploration(
    setpoint: NDArray[np.float64],
    explored: NDArray[np.bool_],
    held: NDArray[np.float64],
    t0_before: NDArray[np.float64],
    t0_after: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Keep an exploration move until the estimator's window restarts (row written or timeout).

    Returns the set-points to apply (B, 3) and the new held moves (NaN where not exploring).
    """
    new_window = ~(t0_before == t0_after)  # NaN before the first snapshot counts as new
    take = explored & (np.isnan(held[:, 0]) | new_window)
    held = np.where(take[:, None], setpoint, held)
    held = np.where(explored[:, None], held, np.nan)
    return np.where(explored[:, None], held, setpoint), held


def _switch_on_imu(
    cfg: SimConfig,
    st: _Imu,
    quad: QuadState,
    calib_acc: list[NDArray[np.float64]],
    calib_gyr: list[NDArray[np.float64]],
) -> _Imu:
    """At the switch: restart the odometry frame at the true pose, apply the hover calibration."""
    dr = init_dead_reckoning(quad)
    if cfg.odometry.calibrate_bias and calib_acc:
        ab, gb = calibrate_biases(
            np.concatenate(calib_acc), np.concatenate(calib_gyr), g=cfg.vehicle.gravity
        )
        dr = dataclasses.replace(dr, accel_bias=ab, gyro_bias=gb)
    return _Imu(st.imu, dr)


def _neighbours(cfg: SimConfig, nb_ranges: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Neighbourhood mask (B, N-1) from measured ranges (missing ranges are never neighbours)."""
    if cfg.flock.neighbourhood == "metric":
        return metric_neighbourhood(nb_ranges, cfg.flock.r_h)
    if cfg.flock.neighbourhood == "topological":
        return topological_neighbourhood(nb_ranges, min(cfg.flock.k, nb_ranges.shape[-1]))
    return np.isfinite(nb_ranges)


def _vertical(
    cfg: SimConfig, pos: NDArray[np.float64], rng: np.random.Generator
) -> NDArray[np.float64]:
    """Altimeter reading (AERIAL-G) or depth below the surface (MARITIME), m, shape (R, N)."""
    height = altimeter_measure(pos[..., 2], cfg.altimeter, rng)
    if cfg.flock.case == "MARITIME":
        return cfg.flock.surface_z - height
    return height


def _active_mask(cfg: SimConfig, t: float, n_runs: int, n: int) -> NDArray[np.bool_]:
    """Which agents act at time t: all, or one per run in the cyclic schedule."""
    if cfg.search.schedule != "cyclic":
        return np.ones((n_runs, n), dtype=bool)
    who = int(t // cfg.search.slice_time) % n
    mask = np.zeros((n_runs, n), dtype=bool)
    mask[:, who] = True
    return mask


def _cyclic_reset(
    cfg: SimConfig,
    est: EstimatorState,
    held: NDArray[np.float64],
    t: float,
    dt_tick: float,
    n_runs: int,
    n: int,
) -> tuple[EstimatorState, NDArray[np.float64]]:
    """At the start of an agent's slice, empty its rows: it re-identifies among still neighbours."""
    slice_now = int(t // cfg.search.slice_time)
    slice_before = int((t - dt_tick) // cfg.search.slice_time) if t >= dt_tick else -1
    if slice_now == slice_before:
        return est, held
    mask = np.zeros((n_runs, n), dtype=bool)
    mask[:, slice_now % n] = True
    flat = mask.reshape(-1)
    held = np.where(flat[:, None], np.nan, held)
    return forget_rows(est, flat), held
