"""Closed-loop flock simulation of the seed's experiments (Section 5): the driver.

Every agent runs :func:`ephemeral.agent.agent_step` on its own range readings (and, with
``odometry.source = "imu"`` or ``"flowdeck"``, its own IMU and flow deck) and sends
set-points to its own low-level controller; the quadrotor model moves all drones. All agents
of all Monte Carlo runs are stepped together: arrays are ``(R, N, ...)`` for R runs and N
drones, flattened to ``B = R N`` agents.

The loop is multi-rate:

* physics, low-level controller and IMU at ``timing.physics_hz`` (default 500 Hz), fused in
  :func:`dynamics.rollout.rollout`;
* ranges at ``timing.range_hz`` (default 17 Hz, as on the authors' hardware); one tick (the
  seed's Eq. 28) per range reading;
* logging at every ``timing.log_every``-th tick (exploration flags are ORed over the ticks
  between two samples), after a check that the log fits in memory.

One tick is the stages of :mod:`analysis.engine.stages`: sense -> odometry -> decide -> act ->
physics, then the logger records. The hover before the switch is the same loop under the hover
command (hold the spawn positions, no sensing).

Randomness: per run and per role (:class:`analysis.engine.streams.Streams`): seed ``s`` gives
the same run alone or inside any batch, and variants share their noise.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np
from tqdm.auto import tqdm

from analysis.engine.config import SimConfig
from analysis.engine.logger import FlockLogger
from analysis.engine.predictors import closed_loop_predictor
from analysis.engine.progress import WARMUP_FORMAT, rate_from_here
from analysis.engine.results import FlockRun, check_log_memory, log_samples
from analysis.engine.stages import (
    Command,
    ImuTrack,
    LoopContext,
    LoopState,
    Reading,
    act,
    decide,
    hover_command,
    odometry,
    physics,
    sense,
    switch_on,
)
from analysis.engine.streams import Streams
from analysis.engine.world import others_index, spawn_grid, spawn_positions, target_at
from dynamics.dead_reckoning import init_dead_reckoning
from dynamics.flow_fusion import deck_fusion_noise, init_flow_fusion
from dynamics.ground import init_ground
from dynamics.imu import imu_init
from dynamics.llc import LLCState
from dynamics.quadrotor import hover_state
from dynamics.sensors import range_init
from ephemeral.agent import AgentDecision, init_agent_state

#: A callback of :func:`simulate` run once per tick after the switch-on, after the decision:
#: ``observer(ctx, state, reading, decision)`` (it must not modify what it is given).
TickObserver = Callable[[LoopContext, LoopState, Reading, AgentDecision], None]

__all__ = [
    "TickObserver",
    "initial_state",
    "loop_context",
    "others_index",
    "simulate",
    "spawn_grid",
    "target_at",
]


def _check_seeds(seeds: Sequence[int]) -> list[int]:
    out = [int(s) for s in seeds]
    if not out:
        raise ValueError("simulate needs at least one seed")
    if len(set(out)) != len(out):
        raise ValueError(f"seeds must be distinct, got {out}")
    if min(out) < 0:
        raise ValueError(f"seeds must be integers >= 0, got {out}")
    return out


def initial_state(ctx: LoopContext) -> LoopState:
    """Drones hovering at their spawn positions; sensors, IMU and agents initialised."""
    cfg, r, n = ctx.cfg, ctx.n_runs, ctx.n_drones
    hover_sp = np.broadcast_to(spawn_positions(cfg), (r, n, 3)).copy()
    quad = hover_state(hover_sp, cfg.vehicle)
    n_ch = cfg.flock.n_neighbour_channels + 1  # neighbour channels, then the target
    rstate = range_init((r, n, n_ch), ctx.range_params, ctx.streams.range)
    imu = None
    if cfg.odometry.source != "truth":
        flow = None
        if cfg.odometry.source == "flowdeck":
            noise = deck_fusion_noise(cfg.imu, cfg.flowdeck, cfg.vehicle.gravity)
            flow = init_flow_fusion((r, n), noise)
        imu = ImuTrack(
            imu_init((r, n), cfg.imu, ctx.streams.imu_bias), init_dead_reckoning(quad), flow=flow
        )
    return LoopState(
        quad=quad,
        llc=LLCState.zeros((r, n)),
        ranges=rstate,
        imu=imu,
        agents=init_agent_state(r * n, n_ch, flock_size=n, policy=ctx.policy,
                                linked=cfg.flock.channels is not None),
        ground=init_ground((r, n), z_ground=0.0),
        last_pos=quad.pos.copy(),
        slots=None if cfg.flock.channels is None else np.full((r, n, n_ch - 1), -1, np.intp),
    )


def loop_context(
    cfg: SimConfig, seeds: Sequence[int], *, backend: str = "auto", streams: Streams | None = None
) -> LoopContext:
    """The fixed context of a run of ``cfg`` for ``seeds`` (see :func:`simulate`)."""
    n_runs, n = len(seeds), cfg.flock.n_drones
    return LoopContext(
        cfg=cfg,
        policy=cfg.agent_policy(),
        streams=Streams.for_seeds(seeds) if streams is None else streams,
        predictor=closed_loop_predictor(cfg, n_runs * n, n),
        # per-drone channel order; with flock.channels the links change and live in LoopState
        others=others_index(n) if cfg.flock.channels is None else np.empty((n, 0), np.intp),
        n_runs=n_runs,
        n_drones=n,
        sub=cfg.timing.substeps,
        dt=1.0 / cfg.timing.physics_hz,
        backend=backend,
    )


def simulate(
    config: SimConfig,
    *,
    seeds: Sequence[int],
    progress: bool = False,
    backend: str = "auto",
    streams: Streams | None = None,
    observer: TickObserver | None = None,
) -> FlockRun:
    """Run the closed-loop flock experiment for every seed at once.

    Parameters
    ----------
    config
        The experiment (see :class:`analysis.engine.config.SimConfig`).
    seeds
        One Monte Carlo run per seed (at least one, distinct, >= 0).
    progress
        Show a progress bar (ticks) on stderr.
    backend
        Physics backend for :func:`dynamics.rollout.rollout`: ``"auto"``, ``"numba"`` or
        ``"numpy"``.
    streams
        Random sources per role; default :meth:`Streams.for_seeds` of ``seeds`` (one stream
        per run and role).
    observer
        Called once per tick after the switch-on with the context, the state, the tick's
        readings and the decision (e.g. :class:`analysis.engine.monitors.TraceRecorder`);
        None (default): nothing. It sees the run, it does not change it.

    Returns
    -------
    FlockRun
        Times from the switch-on (the hover is logged with negative times), true states,
        set-points, explore flags, per-step metrics, config and provenance.

    Raises
    ------
    ValueError
        No seeds, duplicate or negative seeds.

    Notes
    -----
    Per tick every agent measures its ranges (N-1 neighbours, or with ``flock.channels`` the
    drones its channels carry, then the target), reads its own
    displacement since the previous tick (truth or dead reckoning) and decides
    (:func:`ephemeral.agent.agent_step` with the policy of
    :meth:`analysis.engine.config.SimConfig.agent_policy`); the displacement set-point
    (odometry frame) becomes a position set-point ``p + q`` (or a velocity set-point
    ``gain q``) of its LLC, held for the physics sub-steps until the next reading.
    """
    seeds = _check_seeds(seeds)
    wall0 = time.perf_counter()
    cfg = config
    n_runs = len(seeds)
    ctx = loop_context(cfg, seeds, backend=backend, streams=streams)
    n_hover = round(cfg.timing.hover_time / ctx.dt_tick)
    n_ticks = round(cfg.timing.duration / ctx.dt_tick)
    every = cfg.timing.log_every
    check_log_memory(cfg, n_runs)  # before anything grows with the duration
    n_log = log_samples(cfg)
    times = ((np.arange(n_log) * every - n_hover) * ctx.dt_tick).astype(np.float64)

    ls = initial_state(ctx)
    hover_pos = ls.quad.pos.copy()
    log = FlockLogger(times, n_runs, ctx.n_drones)
    log.record(0, ls.quad, target_at(cfg, float(times[0])), None)
    bar = tqdm(total=n_hover + n_ticks, desc=cfg.name, disable=not progress, unit="step",
               leave=False, bar_format=WARMUP_FORMAT)
    warm_at = min(n_hover + 2, n_hover + n_ticks)  # the first agent tick compiles its kernels
    for i in range(1, n_hover + n_ticks + 1):
        t = (i - 1 - n_hover) * ctx.dt_tick
        hovering = i - 1 < n_hover
        command: Command
        if hovering:
            command = hover_command(ctx, hover_pos)
        else:
            if i - 1 == n_hover:
                ls = switch_on(ctx, ls)
            reading, ls = sense(ctx, ls, t)
            du, ls = odometry(ctx, ls)
            decision, ls = decide(ctx, ls, reading, du)
            if observer is not None:
                observer(ctx, ls, reading, decision)
            command = act(ctx, ls, decision)
        ls = physics(ctx, ls, command, hovering, t)
        log.accumulate(command)
        if i % every == 0:
            j = i // every
            log.record(j, ls.quad, target_at(cfg, float(times[j])), command)
        bar.update(1)
        if i == warm_at:
            rate_from_here(bar)
    bar.close()
    run = log.finish(cfg, seeds)
    run.wall_seconds = time.perf_counter() - wall0
    return run
