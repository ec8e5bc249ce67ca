"""The stages of one closed-loop tick: sense -> odometry -> decide -> act -> physics.

Each stage is a function of the loop's fixed context (:class:`LoopContext`) and its state
(:class:`LoopState`); it returns what it produced and, where it changes state, a new
:class:`LoopState`. The decision is entirely :func:`ephemeral.agent.agent_step`: the stages
only measure, convert frames and move the drones. Arrays are ``(R, N, ...)`` for R runs and
N drones, flattened to ``B = R N`` agents for the agent.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from analysis.engine.config import SimConfig
from analysis.engine.streams import Streams
from analysis.engine.world import (
    channel_ranges,
    heard_neighbours,
    target_at,
    true_ranges,
    yaw_rotation,
)
from dynamics.dead_reckoning import (
    DeadReckoningState,
    calibrate_biases,
    dead_reckon,
    exp_so3,
    init_dead_reckoning,
    read_displacement,
)
from dynamics.flow_fusion import (
    FlowFusionState,
    deck_fusion_noise,
    flow_schedule,
    fuse_flow,
    init_flow_fusion,
    samples_per_update,
)
from dynamics.flowdeck import flow_velocity, flowdeck_measure
from dynamics.ground import GroundState, apply_ground
from dynamics.imu import ImuState, imu_advance, imu_measure
from dynamics.llc import LLCState
from dynamics.quadrotor import QuadState, rotation_matrix
from dynamics.rollout import RolloutRecord, rollout
from dynamics.sensors import (
    RangeSensorParams,
    RangeSensorState,
    altimeter_measure,
    range_advance,
    range_measure,
)
from ephemeral.agent import (
    AgentDecision,
    AgentObservation,
    AgentPolicy,
    AgentState,
    agent_step,
    forget_agent_channels,
)
from ephemeral.decision import assign_channels
from ephemeral.predictors import Prediction, Predictor

__all__ = [
    "Command",
    "ImuTrack",
    "LoopContext",
    "LoopState",
    "Reading",
    "act",
    "brake_mask",
    "decide",
    "evolve",
    "height_band_setpoint",
    "hover_command",
    "odometry",
    "own_height",
    "physics",
    "reset_stopped",
    "sense",
    "switch_on",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class LoopContext:
    """What stays fixed during a run: config, policy, streams, predictor and shapes.

    Attributes
    ----------
    cfg : SimConfig
    policy : AgentPolicy
        The agents' decision rules.
    streams : Streams
        Random sources per role.
    predictor : Predictor or None
        A predictor that replaces the M/P basis where it is ready (None: M/P alone). It
        holds its own state (it is fed every tick by :func:`decide`).
    others : (N, N-1) int
        For each drone the indices of the others (the neighbour channels' order).
    n_runs, n_drones : int
    sub : int
        Physics sub-steps per tick.
    dt : float
        Physics step, s.
    backend : str
        Physics backend of :func:`dynamics.rollout.rollout`.
    """

    cfg: SimConfig
    policy: AgentPolicy
    streams: Streams
    predictor: Predictor | None
    others: NDArray[np.intp]
    n_runs: int
    n_drones: int
    sub: int
    dt: float
    backend: str

    @property
    def n_agents(self) -> int:
        """B = R N."""
        return self.n_runs * self.n_drones

    @cached_property
    def range_params(self) -> RangeSensorParams:
        """The range sensor model in use (:meth:`SimConfig.range_params`)."""
        return self.cfg.range_params()

    @property
    def dt_tick(self) -> float:
        """One tick (range reading), s."""
        return self.sub * self.dt

    @cached_property
    def links(self) -> NDArray[np.intp]:
        """(B, N - 1) the drone each neighbour channel carries in the seed's layout
        (:attr:`others` per run): the ids the shield reads (:mod:`ephemeral.shield.links`)."""
        out = np.tile(self.others, (self.n_runs, 1)).astype(np.intp)
        out.flags.writeable = False
        return out


@dataclass(frozen=True)
class ImuTrack:
    """IMU and dead-reckoning state of all agents (odometry sources ``"imu"``, ``"flowdeck"``).

    ``calib_acc`` / ``calib_gyr`` collect the hover's raw samples for the bias calibration;
    ``flow`` is the flow-deck fusion's filter state (``"flowdeck"`` only).
    """

    imu: ImuState
    dr: DeadReckoningState
    calib_acc: tuple[FloatArray, ...] = ()
    calib_gyr: tuple[FloatArray, ...] = ()
    flow: FlowFusionState | None = None


@dataclass(frozen=True)
class LoopState:
    """Everything that changes from tick to tick.

    Attributes
    ----------
    quad : QuadState
        True vehicle states, (R, N).
    llc : LLCState
        Low-level controller states.
    ranges : RangeSensorState
        Range sensor noise state (pink noise, last reading).
    imu : ImuTrack or None
        IMU and dead reckoning (odometry ``"imu"`` and ``"flowdeck"``).
    agents : AgentState
        The B agents' memory.
    ground : GroundState
        Which drones have crashed into the ground, when and where.
    last_pos : (R, N, 3) float
        True positions at the previous tick (ground-truth odometry), m.
    slots : (R, N, c) int or None
        With ``flock.channels``: the drone each neighbour channel carries (-1 = none); None
        when every agent has a channel per other drone (:attr:`LoopContext.others`).
    """

    quad: QuadState
    llc: LLCState
    ranges: RangeSensorState
    imu: ImuTrack | None
    agents: AgentState
    ground: GroundState
    last_pos: FloatArray = field(repr=False)
    slots: NDArray[np.intp] | None = field(default=None, repr=False)


@dataclass(frozen=True)
class Reading:
    """One tick's sensor readings, flattened to B agents."""

    t: float
    ranges: FloatArray  # (B, K) m
    z: FloatArray | None  # (B,) m: altitude (AERIAL-G) or depth (MARITIME)
    target: FloatArray  # (3,) m, world (for the oracle and the log)
    changed: BoolArray | None = None  # (B, K) channels that changed neighbour (flock.channels)
    links: NDArray[np.intp] | None = None  # (B, H) the drone on each neighbour channel, -1 none


@dataclass(frozen=True)
class Command:
    """Set-points for the LLC for one tick: position or velocity, world frame."""

    pos_W: FloatArray | None
    vel_W: FloatArray | None
    setpoint_O: FloatArray  # (R, N, 3) the agents' own displacement set-points, m
    decision: AgentDecision | None


_LoopT = TypeVar("_LoopT", "LoopState", "ImuTrack")


def evolve(record: _LoopT, **changes: object) -> _LoopT:
    """A copy of a loop record with some fields replaced.

    The same result as :func:`dataclasses.replace` for these records (frozen dataclasses
    whose fields are all set by the stages), without its per-call validation: the loop
    replaces a few fields several times per tick.
    """
    new = object.__new__(type(record))
    new.__dict__.update(record.__dict__)
    new.__dict__.update(changes)
    return new


def _relink(ctx: LoopContext, ls: LoopState, target: FloatArray) -> tuple[
    FloatArray, BoolArray, LoopState
]:
    """``flock.channels``: the heard neighbours into their channels; true ranges (R, N, c + 1),
    the channels that changed neighbour (B, c + 1) and the state with the new links (a changed
    channel's held reading is dropped: it belonged to the previous neighbour)."""
    assert ls.slots is not None
    r, n, c = ls.slots.shape
    heard = heard_neighbours(ls.quad.pos, c, ctx.range_params.max_range)
    slots, changed = assign_channels(ls.slots.reshape(r * n, c), heard.reshape(r * n, c))
    changed_k = np.concatenate([changed, np.zeros((r * n, 1), dtype=np.bool_)], axis=1)
    slots = slots.reshape(r, n, c)
    rs = ls.ranges
    if changed.any():
        held = np.where(changed_k.reshape(rs.held.shape), np.nan, rs.held)
        rs = RangeSensorState(corr=rs.corr, held=held, time_to_next=rs.time_to_next)
    return channel_ranges(ls.quad.pos, target, slots), changed_k, evolve(ls, slots=slots,
                                                                       ranges=rs)


def sense(ctx: LoopContext, ls: LoopState, t: float) -> tuple[Reading, LoopState]:
    """Ranges (N-1 neighbours, or the linked ones, then the target) and, off AERIAL-A, the
    vertical reading."""
    cfg = ctx.cfg
    target = target_at(cfg, t)
    changed = None
    if ls.slots is None:
        true_r = true_ranges(ls.quad.pos, target, ctx.others)
        links = ctx.links
    else:
        true_r, changed, ls = _relink(ctx, ls, target)
        assert ls.slots is not None
        links = ls.slots.reshape(ctx.n_agents, -1)
    # a range reading is never negative (noise near contact would make it so)
    rp = ctx.range_params
    meas = np.maximum(range_measure(true_r, ls.ranges, rp, ctx.streams.range), 0.0)
    rstate = range_advance(ls.ranges, rp, ctx.dt_tick, ctx.streams.range, reading=meas)
    z = None
    if cfg.flock.case != "AERIAL-A" or cfg.cost.w_floor > 0.0:  # the floor term reads it too
        height = altimeter_measure(ls.quad.pos[..., 2], cfg.altimeter, ctx.streams.altimeter)
        z = cfg.flock.surface_z - height if cfg.flock.case == "MARITIME" else height
        z = z.reshape(ctx.n_agents)
    reading = Reading(
        t=t, ranges=meas.reshape(ctx.n_agents, -1), z=z, target=target, changed=changed,
        links=links,
    )
    return reading, evolve(ls, ranges=rstate)


def odometry(ctx: LoopContext, ls: LoopState) -> tuple[FloatArray, LoopState]:
    """Own displacement since the previous tick, (B, 3) m, odometry frame."""
    imu = ls.imu
    if imu is not None:
        du, dr = read_displacement(imu.dr)
        ls = evolve(ls, imu=evolve(imu, dr=dr))
    else:
        du = ls.quad.pos - ls.last_pos
    ls = evolve(ls, last_pos=ls.quad.pos.copy())
    return du.reshape(ctx.n_agents, 3), ls


def _prediction(ctx: LoopContext, ls: LoopState, reading: Reading, du: FloatArray) -> (
    Prediction | None
):
    pred = ctx.predictor
    if pred is None:
        return None
    set_geometry = getattr(pred, "set_geometry", None)
    if set_geometry is not None:  # a predictor told the true geometry (the oracle)
        pos = ls.quad.pos
        tgt = np.broadcast_to(reading.target, (ctx.n_runs, ctx.n_drones, 1, 3))
        p_ch = np.concatenate([pos[:, ctx.others, :], tgt], axis=2)
        set_geometry(pos.reshape(ctx.n_agents, 3), p_ch.reshape(ctx.n_agents, -1, 3))
    if getattr(pred, "shared", False):  # neighbours tell their own displacement (UWB swarms)
        own = du.reshape(ctx.n_runs, ctx.n_drones, 3)
        still = np.zeros((ctx.n_runs, ctx.n_drones, 1, 3))  # the target does not move
        du_ch = np.concatenate([own[:, ctx.others, :], still], axis=2)
        pred.share_odometry(du_ch.reshape(ctx.n_agents, -1, 3))  # type: ignore[attr-defined]
    pred.observe(reading.t, reading.ranges, du)
    return Prediction.from_predictor(pred, ctx.policy.candidates)


def decide(
    ctx: LoopContext, ls: LoopState, reading: Reading, du: FloatArray
) -> tuple[AgentDecision, LoopState]:
    """The agents' decision (:func:`ephemeral.agent.agent_step`), fed by the predictor if any."""
    prediction = _prediction(ctx, ls, reading, du)
    obs = AgentObservation(
        t=np.full(ctx.n_agents, reading.t), ranges=reading.ranges, du=du, z=reading.z,
        links=reading.links,
    )
    agents = ls.agents
    if reading.changed is not None:  # channels that carry another neighbour start afresh
        agents = forget_agent_channels(agents, reading.changed)
    before = ctx.streams.explore_draws()
    decision, agents = agent_step(agents, obs, ctx.policy, ctx.streams.explore, prediction)
    ctx.streams.align_explore(ctx.streams.explore_draws() != before, ctx.n_agents)
    return decision, evolve(ls, agents=agents)


def act(ctx: LoopContext, ls: LoopState, decision: AgentDecision) -> Command:
    """The LLC set-point: ``p + q`` (position action) or ``gain q`` (velocity), world frame.

    With IMU odometry the displacement is rotated by the agent's heading error, since it is
    expressed in the agent's drifting frame. The LLC's feedback is the true state (standing for
    the drone's onboard state estimate). With ``odometry.height_band`` the set-point's height
    is first clipped to the band (:func:`height_band_setpoint`, from :func:`own_height`).
    """
    q_o = decision.setpoint.reshape(ctx.n_runs, ctx.n_drones, 3)
    band = ctx.cfg.odometry.height_band
    if band is not None:
        q_o = height_band_setpoint(q_o, own_height(ls), band)
    q_w = q_o
    if ls.imu is not None:
        yaw_err = ls.quad.rpy[..., 2] - ls.imu.dr.rpy[..., 2]
        q_w = np.einsum("...ij,...j->...i", yaw_rotation(yaw_err), q_o)
    flyer = ctx.cfg.search.actuation  # the record itself: no key lookup per tick
    if flyer.action == "position":
        return Command(pos_W=ls.quad.pos + q_w, vel_W=None, setpoint_O=q_o, decision=decision)
    return Command(pos_W=None, vel_W=flyer.velocity_gain * q_w, setpoint_O=q_o, decision=decision)


def own_height(ls: LoopState) -> FloatArray:
    """Each drone's own estimate of its height above the floor, (R, N) m.

    With the flow deck: the vertical filter's height (frame O's origin height ``h_ref`` plus
    the estimated ``p_O`` z, :mod:`dynamics.flow_fusion`), NaN before its first ranger reading;
    with the other odometry sources the true height (an ideal altimeter).
    """
    imu = ls.imu
    if imu is not None and imu.flow is not None:
        return np.asarray(imu.flow.h_ref + imu.dr.p_O[..., 2], dtype=np.float64)
    return np.asarray(ls.quad.pos[..., 2], dtype=np.float64)


def height_band_setpoint(
    q: FloatArray, height: FloatArray, band: tuple[float, float]
) -> FloatArray:
    """Displacement set-points whose height stays inside ``band`` (``odometry.height_band``).

    Parameters
    ----------
    q : S + (3,) float
        Displacement set-points, m; the third component is vertical (world z; the odometry
        frame's yaw drift leaves it unchanged).
    height : S float
        The drones' height estimates, m above the floor; NaN: unknown, ``q`` is kept.
    band : (float, float)
        ``(z_min, z_max)``, m.

    Returns
    -------
    S + (3,) float
        ``q`` with its vertical component ``clip(height + q_z, z_min, z_max) - height``: a
        drone inside the band never steps out of it, one outside steps back to its edge. The
        horizontal components are unchanged; the input is not modified.

    Examples
    --------
    >>> q = np.array([[0.0, 0.1, 0.5], [0.0, 0.0, -0.2]])
    >>> height_band_setpoint(q, np.array([3.2, 4.1]), (0.5, 3.5))[:, 2].round(3).tolist()
    [0.3, -0.6]
    """
    z_min, z_max = band
    h = np.asarray(height, dtype=np.float64)
    dz = np.clip(h + q[..., 2], z_min, z_max) - h
    out = np.array(q, dtype=np.float64, copy=True)
    out[..., 2] = np.where(np.isfinite(h), dz, q[..., 2])
    return out


def hover_command(ctx: LoopContext, hover_pos: FloatArray) -> Command:
    """The hover before the switch: hold the spawn positions; no sensing, no decision."""
    zeros = np.zeros((ctx.n_runs, ctx.n_drones, 3))
    return Command(pos_W=hover_pos, vel_W=None, setpoint_O=zeros, decision=None)


def _flow_readings(ctx: LoopContext, flow: FlowFusionState, rec: RolloutRecord,
                   quad0: QuadState, gyr: FloatArray) -> tuple[
    FloatArray, FloatArray
]:  # fmt: skip
    """The flow deck's updates inside a rollout block: body velocity (m, R, N, 2), distance.

    The true velocity at a sample is the position increment over it (exact for the
    integrator, which moves the position with the new velocity); the true attitude is the
    block's start attitude carried by the recorded body rates (the record holds no attitude;
    integrating its rates reproduces the flight, ``papers/dynamics_notes.md``).
    """
    deck = ctx.cfg.flowdeck
    n = rec.f_B.shape[0]
    ks = flow_schedule(flow.clock, n, samples_per_update(rec.dt, deck))
    pos = rec.pos_W
    prev = np.concatenate([quad0.pos[None], pos[:-1]])
    vel_w = (pos[ks] - prev[ks]) / rec.dt
    R = rotation_matrix(quad0.rpy)
    steps = exp_so3(rec.omega_B[: int(ks[-1]) + 1] * rec.dt) if ks.size else None
    R_list = []
    for k in range(int(ks[-1]) + 1 if ks.size else 0):
        R = R @ steps[k]  # type: ignore[index]
        if k in ks:
            R_list.append(R)
    R_WB = np.stack(R_list) if R_list else np.zeros((0, *quad0.rpy.shape, 3))
    v_b = np.einsum("...ji,...j->...i", R_WB, vel_w)
    pixels, dist = flowdeck_measure(
        v_b, rec.omega_B[ks], pos[ks][..., 2], R_WB[..., 2, 2], deck, ctx.streams.flowdeck
    )
    return flow_velocity(pixels, dist, gyr[ks], deck), dist


def _imu_block(ctx: LoopContext, imu: ImuTrack, rec: RolloutRecord, quad0: QuadState,
               quad: QuadState, calibrating: bool) -> ImuTrack:  # fmt: skip
    """Measure a rollout block with the IMU (and the flow deck) and integrate it."""
    cfg, st = ctx.cfg, ctx.streams
    acc, gyr = imu_measure(rec.f_B, rec.omega_B, imu.imu, cfg.imu, st.imu_noise)
    imu_state = imu_advance(imu.imu, cfg.imu, rec.f_B.shape[0] * rec.dt, st.imu_bias)
    flow = imu.flow
    if flow is not None:
        vel_b, dist = _flow_readings(ctx, flow, rec, quad0, gyr)
        noise = deck_fusion_noise(cfg.imu, cfg.flowdeck, cfg.vehicle.gravity)
        dr, flow = fuse_flow(imu.dr, flow, (acc, gyr), rec.dt, vel_b, dist, cfg.flowdeck, noise,
            g=cfg.vehicle.gravity,
        )  # fmt: skip
    else:
        vel_meas = None
        if cfg.odometry.velocity_aiding_sigma is not None:
            # an optical-flow-like sensor measures the velocity in the body frame: R_WB^T v_W
            v_b = np.einsum("...ji,...j->...i", rotation_matrix(quad.rpy), quad.vel)
            noise_v = st.aiding.standard_normal(v_b.shape)
            vel_meas = v_b + cfg.odometry.velocity_aiding_sigma * noise_v
        dr = dead_reckon(imu.dr, acc, gyr, rec.dt, g=cfg.vehicle.gravity, vel_meas=vel_meas)
    if calibrating:
        return ImuTrack(imu_state, dr, (*imu.calib_acc, acc), (*imu.calib_gyr, gyr), flow)
    return ImuTrack(imu_state, dr, imu.calib_acc, imu.calib_gyr, flow)


def reset_stopped(ctx: LoopContext, llc: LLCState, command: Command) -> LLCState:
    """The LLC state with the horizontal velocity integrators of the stopped agents zeroed.

    Only with a shield whose ``reset_on_stop`` is set (``ShieldParams``); otherwise, and on
    ticks without a decision (the hover), ``llc`` itself is returned. The vertical integrator
    (the hover trim) is kept.

    Parameters
    ----------
    ctx : LoopContext
    llc : LLCState
        ``vel_int`` (R, N, 3), m.
    command : Command
        This tick's command; its decision's ``stopped`` is (B,) with B = R N.

    Returns
    -------
    LLCState
        A new state when an integrator is reset; the input is not modified.
    """
    shield = ctx.policy.shield
    stopped = _stopped(ctx, command) if shield is not None and shield.reset_on_stop else None
    if stopped is None:
        return llc
    vel_int = llc.vel_int.copy()
    vel_int[..., :2] = np.where(stopped[..., None], 0.0, vel_int[..., :2])
    return LLCState(vel_int, llc.yaw_sp)


def brake_mask(ctx: LoopContext, command: Command) -> BoolArray | None:
    """The drones whose LLC brakes this tick: (R, N) bool, the agents the shield stopped.

    Only with a shield whose ``brake_on_stop`` is set (``ShieldParams``); otherwise, on ticks
    without a decision (the hover) and when no agent is stopped, None (no drone brakes).
    """
    shield = ctx.policy.shield
    return _stopped(ctx, command) if shield is not None and shield.brake_on_stop else None


def _stopped(ctx: LoopContext, command: Command) -> BoolArray | None:
    """(R, N) bool: the agents the shield stopped this tick; None without a decision (the
    hover) or when none is stopped."""
    decision = command.decision
    if decision is None or decision.stopped is None or not decision.stopped.any():
        return None
    return np.asarray(decision.stopped, dtype=np.bool_).reshape(ctx.n_runs, ctx.n_drones)


def physics(
    ctx: LoopContext, ls: LoopState, command: Command, hovering: bool, t: float
) -> LoopState:
    """Hold the command for the tick's physics sub-steps (from time ``t``, s); drones that
    reach the ground crash and stay there; the IMU measures the block. A stopped agent's
    horizontal velocity integrator is zeroed first when the shield asks for it
    (:func:`reset_stopped`), and its LLC brakes to a zero velocity when the shield asks for
    that (:func:`brake_mask`)."""
    cfg = ctx.cfg
    quad, llc, rec = rollout(
        ls.quad, reset_stopped(ctx, ls.llc, command), command.pos_W, command.vel_W, ctx.sub,
        ctx.dt, cfg.vehicle, cfg.llc,
        backend=ctx.backend, brake=brake_mask(ctx, command),
    )
    ground, quad = apply_ground(ls.ground, quad, rec.pos_W, t_start=t, dt=ctx.dt)
    imu = ls.imu
    if imu is not None:
        calibrating = hovering and cfg.odometry.calibrate_bias
        imu = _imu_block(ctx, imu, rec, ls.quad, quad, calibrating)
    return evolve(ls, quad=quad, llc=llc, imu=imu, ground=ground)


def switch_on(ctx: LoopContext, ls: LoopState) -> LoopState:
    """At the switch: restart the odometry frame at the true pose, apply the hover calibration.

    With the flow deck its filters restart too (velocity known, height reference from the
    next ranger reading); their clock runs on.
    """
    imu = ls.imu
    if imu is None:
        return ls
    dr = init_dead_reckoning(ls.quad)
    if ctx.cfg.odometry.calibrate_bias and imu.calib_acc:
        ab, gb = calibrate_biases(
            np.concatenate(imu.calib_acc), np.concatenate(imu.calib_gyr), g=ctx.cfg.vehicle.gravity
        )
        dr = dataclasses.replace(dr, accel_bias=ab, gyro_bias=gb)
    flow = imu.flow
    if flow is not None:
        noise = deck_fusion_noise(ctx.cfg.imu, ctx.cfg.flowdeck, ctx.cfg.vehicle.gravity)
        flow = init_flow_fusion(dr.shape, noise, clock=flow.clock)
    return evolve(ls, imu=ImuTrack(imu.imu, dr, flow=flow))
