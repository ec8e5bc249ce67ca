"""Linear analysis of the LLC on the hover linearisation, with python-control.

The cascaded LLC decouples at hover into a horizontal channel per axis (position P ->
velocity PI -> pitch or roll command -> second-order attitude -> ``v' = g theta``) and a
vertical channel (position P -> velocity PI -> thrust command -> first-order thrust lag ->
``vz' = dT / m``). :func:`closed_loop_report` builds both from :func:`hover_statespace` and
reports closed-loop poles, the position step response (rise time, settling time, overshoot)
and the gain and phase margins with the loop broken at the plant input.

Print the figures with ``python -m dynamics.control_design``.

The firmware-like default gains (position P 2.0 1/s; velocity PI 25 deg per m/s and 1 deg per m;
vertical PI 7.5 m/s^2 per m/s and 4.5 per m) give a stable loop with this model, so they are
verified here rather than redesigned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import control
import numpy as np
from numpy.typing import NDArray

from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import linearise_hover

__all__ = [
    "ClosedLoopReport",
    "braking_per_speed",
    "closed_loop_report",
    "closed_loop_statespace",
    "escape_bounds",
    "graded_stop_lengths",
    "hold_statespace",
    "hover_statespace",
    "stop_path_per_step",
    "velocity_loop_statespace",
    "velocity_peak_gain",
]

FloatArray = NDArray[np.float64]


def hover_statespace(params: CrazyflieParams) -> control.StateSpace:
    """The hover linearisation as a ``control.StateSpace`` (all 13 states as outputs).

    States and inputs as in :func:`dynamics.quadrotor.linearise_hover`.

    Examples
    --------
    >>> sys = hover_statespace(CrazyflieParams())
    >>> sys.nstates, sys.ninputs
    (13, 4)
    """
    A, B = linearise_hover(params)
    return control.ss(A, B, np.eye(13), np.zeros((13, 4)))


def _channel_plant(params: CrazyflieParams, axis: str) -> control.StateSpace:
    """Single-input plant of one channel; outputs (position, velocity)."""
    sys = hover_statespace(params)
    if axis == "x":
        idx, inp = [0, 3, 7, 10], 1
    elif axis == "y":
        idx, inp = [1, 4, 6, 9], 0
    elif params.thrust_tau > 0.0:
        idx, inp = [2, 5, 12], 3
    else:  # no thrust lag: the command acts on vz' at once (see linearise_hover)
        idx, inp = [2, 5], 3
    A = sys.A[np.ix_(idx, idx)]
    B = sys.B[np.ix_(idx, [inp])]
    C = np.zeros((2, len(idx)))
    C[0, 0] = 1.0
    C[1, 1] = 1.0
    return control.ss(A, B, C, np.zeros((2, 1)))


def _channel_controller(
    params: CrazyflieParams, llc: LLCParams, axis: str
) -> tuple[control.TransferFunction, float]:
    """Velocity PI (as a transfer function) and the static gain to the plant input."""
    if axis == "z":
        kp, ki = llc.kp_vz, llc.ki_vz
        scale = params.mass / params.cmd_f_coef if llc.compensate_dc_gain else params.mass
    else:
        kp, ki = llc.kp_vel, llc.ki_vel
        dc = params.att_dc_gain[1 if axis == "x" else 0] if llc.compensate_dc_gain else 1.0
        # Roll acts on -y, so its command carries a minus sign; fold it in here.
        scale = (1.0 if axis == "x" else -1.0) / dc
    pi = control.tf([kp, ki], [1.0, 0.0])
    return pi, scale


def closed_loop_statespace(
    params: CrazyflieParams, llc_params: LLCParams, axis: str = "x"
) -> control.StateSpace:
    """Linear closed loop of one channel from position set-point to position (m -> m).

    Valid while no limit is active (velocity set-point below ``vel_max``, tilt below
    ``tilt_max``, thrust inside its limits).

    Parameters
    ----------
    axis
        ``"x"``, ``"y"`` or ``"z"``.

    Examples
    --------
    >>> cl = closed_loop_statespace(CrazyflieParams(), LLCParams(), "x")
    >>> bool(np.all(cl.poles().real < 0))
    True
    """
    _check_axis(axis)
    plant = _channel_plant(params, axis)
    pi, scale = _channel_controller(params, llc_params, axis)
    # u = K(s) (kp_pos x_sp - F y) with y = (x, v), F = (kp_pos, 1), K = scale * PI(s).
    forward = plant * control.ss(scale * pi)
    fb = control.ss([], [], [], [[llc_params.kp_pos, 1.0]])
    closed = control.feedback(forward, fb, sign=-1)
    return control.ss(llc_params.kp_pos * closed[0, 0])


def velocity_loop_statespace(
    params: CrazyflieParams, llc_params: LLCParams, axis: str = "x"
) -> control.StateSpace:
    """Linear closed velocity loop of one channel, velocity set-point to velocity (m/s -> m/s).

    The position loop is open: this is the LLC as a zero displacement set-point drives it
    (the set-point is the position the drone is at, so the velocity set-point is about zero).
    Valid while no limit is active.

    Examples
    --------
    >>> vl = velocity_loop_statespace(CrazyflieParams(), LLCParams(), "x")
    >>> bool(np.all(vl.poles().real < 0))
    True
    """
    _check_axis(axis)
    plant = _channel_plant(params, axis)
    # the position state feeds nothing back once the position loop is open: drop it
    a, b = np.asarray(plant.A)[1:, 1:], np.asarray(plant.B)[1:]
    kp_v, ki_v, scale = _gains(params, llc_params, axis)
    n = a.shape[0]
    err = np.zeros((1, n))  # velocity error v_sp - v
    err[0, 0] = -1.0
    a_cl = np.block([[a + scale * kp_v * b @ err, scale * ki_v * b], [err, np.zeros((1, 1))]])
    b_cl = np.vstack([scale * kp_v * b, [[1.0]]])
    c_cl = np.zeros((1, n + 1))
    c_cl[0, 0] = 1.0
    return control.ss(a_cl, b_cl, c_cl, np.zeros((1, 1)))


def _gains(params: CrazyflieParams, llc: LLCParams, axis: str) -> tuple[float, float, float]:
    """Velocity PI gains and the static gain to the plant input (as ``_channel_controller``)."""
    if axis == "z":
        scale = params.mass / params.cmd_f_coef if llc.compensate_dc_gain else params.mass
        return llc.kp_vz, llc.ki_vz, scale
    dc = params.att_dc_gain[1 if axis == "x" else 0] if llc.compensate_dc_gain else 1.0
    return llc.kp_vel, llc.ki_vel, (1.0 if axis == "x" else -1.0) / dc


def hold_statespace(
    params: CrazyflieParams, llc_params: LLCParams, axis: str = "x"
) -> control.StateSpace:
    """Linear closed position loop of one channel with its states exposed.

    States: the channel plant's (position m, velocity m/s, then attitude or thrust states)
    and the velocity integrator (m); input the position set-point (m); outputs the states.
    The same loop as :func:`closed_loop_statespace`, in a basis where a flight state can be
    set directly (steady flight at speed v: velocity v, everything else zero).
    """
    _check_axis(axis)
    plant = _channel_plant(params, axis)
    a, b = np.asarray(plant.A), np.asarray(plant.B)
    kp_v, ki_v, scale = _gains(params, llc_params, axis)
    kp = llc_params.kp_pos
    n = a.shape[0]
    err = np.zeros((1, n))  # velocity error v_sp - v = kp (x_sp - x) - v
    err[0, 0], err[0, 1] = -kp, -1.0
    a_cl = np.block([[a + scale * kp_v * b @ err, scale * ki_v * b], [err, np.zeros((1, 1))]])
    b_cl = np.vstack([scale * kp_v * kp * b, [[kp]]])
    return control.ss(a_cl, b_cl, np.eye(n + 1), np.zeros((n + 1, 1)))


def braking_per_speed(
    params: CrazyflieParams | None = None, llc_params: LLCParams | None = None,
    axis: str = "x", *, tick: float = 0.058, dt: float = 0.002, horizon: float = 300.0,
) -> float:  # fmt: skip
    """Path flown per m/s of initial speed under the shield's stop, linear model, s.

    From steady flight at speed v along ``axis`` the set-point becomes, at every tick, the
    position the drone is at (a zero displacement set-point, as :mod:`ephemeral.shield`
    commands); the path until ``horizon`` s is v times this figure (m per m/s), so the braking
    distance from any speed up to v is at most v times it. The loop is
    :func:`hold_statespace` discretised exactly (zero-order hold) at ``dt``, the set-point
    re-sampled every ``round(tick / dt)`` steps, the speed integrated by the trapezoid rule.

    Examples
    --------
    >>> [round(float(braking_per_speed(axis=a)), 3) for a in ("x", "z")]
    [0.431, 0.229]
    """
    p = params or CrazyflieParams()
    lp = llc_params or LLCParams()
    sys = control.c2d(hold_statespace(p, lp, axis), dt, method="zoh")
    phi, gam = np.asarray(sys.A), np.asarray(sys.B)[:, 0]
    state = np.zeros(phi.shape[0])
    state[1] = 1.0
    sub = max(1, round(tick / dt))
    path, x_sp = 0.0, 0.0
    for k in range(round(horizon / dt)):
        if k % sub == 0:
            x_sp = float(state[0])
        new = phi @ state + gam * x_sp
        path += 0.5 * (abs(state[1]) + abs(new[1])) * dt
        state = new
    return float(path)


def stop_path_per_step(
    params: CrazyflieParams | None = None, llc_params: LLCParams | None = None,
    axis: str = "x", *, tick: float = 0.058, dt: float = 0.002, horizon: float = 300.0,
    reset_integrator: bool = False,
) -> FloatArray:  # fmt: skip
    """Path flown from a tick on per metre of a set-point issued d ticks earlier, linear model.

    From rest, one displacement set-point of 1 m along ``axis`` at tick 0, then, every tick,
    the position the drone is at (zero displacement: the shield's stop). Entry d is the path
    (integral of ``|v|``, trapezoid rule) from tick d until ``horizon`` s, m per m. The loop
    is linear and time-invariant in the displacement set-points ``s_j`` (each tick's
    set-point is the position then plus ``s_j``), so from tick k on a drone whose later
    set-points are zero flies at most ``sum_d |s_(k-d)| P[d]`` along the axis (triangle
    inequality): the linear bound behind assumption A2g. Zero-order hold at ``dt``, set-point
    re-sampled every ``round(tick / dt)`` steps.

    With ``reset_integrator`` the stop also zeroes the channel's velocity integrator at the
    start of every stopped tick (``ShieldParams.reset_on_stop``): entry d is then the path
    of tick d under the plain loop (ticks 1 .. d are moves of zero length, no reset) plus the
    path from tick d + 1 on with a reset at every tick (:func:`_reset_hold_paths`). The loop is
    then linear but not time-invariant; the sum bounds histories whose moves all come after
    the last stop before them (checked for other histories by the tests).

    Parameters
    ----------
    axis : str
        ``"x"``, ``"y"`` or ``"z"``.
    tick, dt, horizon : float
        Decision tick, integration step and horizon, s.
    reset_integrator : bool
        The stop resets the velocity integrator (see above).

    Returns
    -------
    (round(horizon / tick),) float
        m per m, non-increasing.

    Examples
    --------
    >>> p = stop_path_per_step(horizon=60.0)
    >>> bool(p[0] > p[5] > p[50] > 0.0)
    True
    """
    p = params or CrazyflieParams()
    lp = llc_params or LLCParams()
    sys = control.c2d(hold_statespace(p, lp, axis), dt, method="zoh")
    phi, gam = np.asarray(sys.A), np.asarray(sys.B)[:, 0]
    sub, n = max(1, round(tick / dt)), round(horizon / dt)
    state, x_sp = np.zeros(phi.shape[0]), 1.0
    speed = np.empty(n + 1)
    speed[0] = 0.0
    at_tick = []  # state at the start of every tick
    for k in range(n):
        if k % sub == 0:
            if k > 0:
                x_sp = float(state[0])
            at_tick.append(state)
        state = phi @ state + gam * x_sp
        speed[k + 1] = abs(state[1])
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt)])
    starts = np.arange(0, n, sub)
    if not reset_integrator:
        return np.asarray(cum[-1] - cum[starts], dtype=np.float64)
    first = cum[np.minimum(starts + sub, n)] - cum[starts]  # tick d itself, no reset yet
    after = np.stack([*at_tick[1:], state], axis=1)  # (states, ticks): start of tick d + 1
    hold = _reset_hold_paths(phi, gam, after, sub, round(min(horizon, 20.0) / dt), dt)
    return np.asarray(first + hold, dtype=np.float64)


def _reset_hold_paths(
    phi: FloatArray, gam: FloatArray, states: FloatArray, sub: int, n: int, dt: float
) -> FloatArray:
    """Path (integral of ``|v|``, trapezoid rule) of each column of ``states`` under the stop
    with the integrator (last state) zeroed at the start of every tick, over ``n`` steps.

    With the resets the tick map's largest eigenvalue apart from the position's 1 (which no
    velocity sees) is 0.69 on x and y and 0.41 on z for the default gains, so 20 s (345
    ticks) leave less than 1e-50 of the initial state.
    """
    x = np.array(states, dtype=np.float64)
    path = np.zeros(x.shape[1])
    x_sp = x[0].copy()
    for k in range(n):
        if k % sub == 0:
            x[-1] = 0.0
            x_sp = x[0].copy()
        v0 = np.abs(x[1])
        x = phi @ x + np.outer(gam, x_sp)
        path += 0.5 * (v0 + np.abs(x[1])) * dt
    return path


@lru_cache(maxsize=16)
def _combined_paths(
    params: CrazyflieParams | None, llc_params: LLCParams | None, tick: float,
    horizon: float, reset_on_stop: bool, dt: float = 0.002,
) -> FloatArray:  # fmt: skip
    """Per-step 3-D paths, m per m of set-point: :func:`stop_path_per_step` of x, y and z
    combined as ``hypot(P_x, P_z)`` when x and y have the same model, else the 3-norm.
    Cached per arguments (all hashable); the result is read-only."""
    px, py, pz = (
        stop_path_per_step(params, llc_params, a, tick=tick, dt=dt, horizon=horizon,
                           reset_integrator=reset_on_stop and a != "z")
        for a in ("x", "y", "z")
    )  # fmt: skip
    same = np.allclose(px, py, rtol=1e-12, atol=0.0)
    out = np.asarray(np.hypot(px, pz) if same else np.sqrt(px**2 + py**2 + pz**2), np.float64)
    out.flags.writeable = False
    return out


def graded_stop_lengths(
    caps: tuple[float, ...], memory: int, params: CrazyflieParams | None = None,
    llc_params: LLCParams | None = None, *, tick: float = 0.058, horizon: float = 300.0,
    reset_on_stop: bool = False, dt: float = 0.002,
) -> FloatArray:  # fmt: skip
    """Linear-model stop lengths ``L_c`` of the graded shield (assumption A2g), m.

    A drone whose set-points of the last ``memory`` ticks had length <= ``s_c`` and all
    earlier ones <= ``s_n`` flies from the tick on, while every later set-point is zero, at
    most ``L_c = s_c sum_(d < m) P[d] + s_n sum_(d >= m) P[d]``, with ``P`` the per-step
    paths of :func:`stop_path_per_step` combined over the axes as ``hypot(P_x, P_z)`` when x
    and y have the same linear model (then the horizontal velocity is one impulse response
    times the horizontal set-points, so ``|v| <= |v_xy| + |v_z|`` and
    ``|s_xy| P_x + |s_z| P_z <= |s| hypot(P_x, P_z)``), else ``sqrt(P_x^2 + P_y^2 + P_z^2)``.
    The record before the switch-on is at rest. No saturation: check the figures on the
    nonlinear model.

    Parameters
    ----------
    caps : tuple of float
        ``s_1 < ... < s_n``, m.
    memory : int
        m, ticks, >= 1.
    reset_on_stop : bool
        The stop zeroes the horizontal velocity integrators (``ShieldParams.reset_on_stop``):
        ``P_x`` and ``P_y`` from :func:`stop_path_per_step` with ``reset_integrator``; the
        vertical integrator (the hover trim) is kept, so ``P_z`` is the plain one.
    dt : float
        Integration (physics) step, s.

    Returns
    -------
    (n,) float
        m.

    Examples
    --------
    >>> np.round(graded_stop_lengths((0.05, 0.15), 10), 3).tolist()
    [0.118, 0.187]
    """
    if memory < 1:
        raise ValueError(f"memory must be >= 1 ticks, got {memory!r}")
    p = _combined_paths(params, llc_params, tick, horizon, reset_on_stop, dt)
    head, tail = float(p[:memory].sum()), float(p[memory:].sum())
    s = np.asarray(caps, dtype=np.float64)
    return np.asarray(s * head + s[-1] * tail, dtype=np.float64)


def escape_bounds(
    top_cap: float, wait: int, params: CrazyflieParams | None = None,
    llc_params: LLCParams | None = None, *, tick: float = 0.058, horizon: float = 300.0,
    reset_on_stop: bool = False, dt: float = 0.002,
) -> tuple[float, float]:  # fmt: skip
    """Linear-model bounds of the shield's escape move (``ShieldParams.escape_wait``).

    With the per-step paths ``P`` of :func:`graded_stop_lengths` (x and z combined): a drone
    whose set-points of the last ``wait`` ticks (that tick's included) were zero and all
    earlier ones at most ``top_cap`` flies from the tick on, while every later set-point is
    zero, at most ``rest = top_cap sum_(d >= wait) P[d]``; one that commands a set-point of
    length s after ``wait`` zero ones flies at most ``gain s + rest`` with
    ``gain = sum_d P[d]`` (its older set-points lie ``wait + 1`` ticks back or more).

    Parameters
    ----------
    top_cap : float
        ``s_n``, m, > 0.
    wait : int
        Ticks, >= 1.
    reset_on_stop, dt
        As :func:`graded_stop_lengths`.

    Returns
    -------
    rest : float
        m.
    gain : float
        m per m of set-point.

    Examples
    --------
    >>> rest, gain = escape_bounds(0.42, 40, reset_on_stop=True)
    >>> round(rest, 3), round(gain, 3)
    (0.028, 0.886)
    """
    if isinstance(wait, bool) or int(wait) != wait or wait < 1:
        raise ValueError(f"wait must be an integer >= 1 ticks, got {wait!r}")
    if not (math.isfinite(top_cap) and top_cap > 0):
        raise ValueError(f"top_cap must be a finite number > 0 m, got {top_cap!r}")
    p = _combined_paths(params, llc_params, tick, horizon, reset_on_stop, dt)
    return float(top_cap * p[int(wait):].sum()), float(p.sum())


def velocity_peak_gain(
    params: CrazyflieParams | None = None, llc_params: LLCParams | None = None,
    axis: str = "x", *, horizon: float = 300.0, n: int = 300001,
) -> float:
    """Peak-to-peak gain of the velocity loop: the L1 norm of its impulse response.

    ``sup_t |v(t)| <= gain * sup_t |v_sp(t)|`` for every velocity set-point signal (from rest),
    the linear model's speed bound per axis (dimensionless, >= 1 with overshoot). Integrated
    by the trapezoid rule over ``horizon`` s on ``n`` points.

    Examples
    --------
    >>> 1.0 <= velocity_peak_gain(axis="z") < 1.2
    True
    """
    p = params or CrazyflieParams()
    lp = llc_params or LLCParams()
    t = np.linspace(0.0, horizon, n)
    resp = control.impulse_response(velocity_loop_statespace(p, lp, axis), T=t)
    return float(np.trapezoid(np.abs(np.asarray(resp.outputs, dtype=np.float64).ravel()), t))


def _loop_gain(
    params: CrazyflieParams, llc_params: LLCParams, axis: str, inner_only: bool
) -> control.TransferFunction:
    """Loop transfer function broken at the plant input."""
    plant = control.tf(_channel_plant(params, axis))
    pi, scale = _channel_controller(params, llc_params, axis)
    p_pos, p_vel = plant[0, 0], plant[1, 0]
    feedback = p_vel if inner_only else llc_params.kp_pos * p_pos + p_vel
    return control.minreal(scale * pi * feedback, verbose=False)


def _margins(loop: control.TransferFunction) -> tuple[float, float, float, float]:
    """Upper and lower gain margins, smallest phase margin (deg) and its crossover (rad/s)."""
    gms, pms, _, _, wcps, _ = control.stability_margins(loop, returnall=True)
    gms = np.atleast_1d(np.asarray(gms, dtype=float))
    pms = np.atleast_1d(np.asarray(pms, dtype=float))
    wcps = np.atleast_1d(np.asarray(wcps, dtype=float))
    up = gms[(gms > 1.0) & (gms < 1e6)]  # larger values are numerical artefacts
    low = gms[gms < 1.0]
    gm = float(up.min()) if up.size else float("inf")
    gm_low = float(low.max()) if low.size else 0.0
    if pms.size == 0:
        return gm, gm_low, float("inf"), float("nan")
    k = int(np.argmin(np.abs(pms)))
    return gm, gm_low, float(pms[k]), float(wcps[k])


def _check_axis(axis: str) -> None:
    if axis not in ("x", "y", "z"):
        raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")


@dataclass(frozen=True)
class ClosedLoopReport:
    """Figures of one channel of the linearised closed loop.

    Attributes
    ----------
    axis
        ``"x"``, ``"y"`` or ``"z"``.
    poles
        Closed-loop poles, 1/s (complex).
    stable
        All poles in the open left half-plane.
    rise_time, settling_time
        Of the unit position step response (10-90 %, 2 % band), s.
    overshoot
        Of the position step response, percent.
    gain_margin
        Of the full cascade (loop broken at the plant input): the smallest factor > 1 by which
        the loop gain may grow before instability (inf if unbounded).
    gain_margin_low
        The largest factor < 1 to which the loop gain may shrink before instability (0 if
        none): the cascades with an integrator are conditionally stable.
    phase_margin
        Same loop, degrees.
    crossover
        Gain-crossover frequency of that loop, rad/s.
    inner_gain_margin, inner_phase_margin
        Margins of the velocity loop alone (position loop open), factor and degrees.
    """

    axis: str
    poles: NDArray[np.complex128]
    stable: bool
    rise_time: float
    settling_time: float
    overshoot: float
    gain_margin: float
    gain_margin_low: float
    phase_margin: float
    crossover: float
    inner_gain_margin: float
    inner_phase_margin: float

    def __str__(self) -> str:
        poles = ", ".join(f"{p.real:.2f}{p.imag:+.2f}j" for p in self.poles)
        return (
            f"axis {self.axis}: stable={self.stable}\n"
            f"  poles [1/s]: {poles}\n"
            f"  step: rise {self.rise_time:.3f} s, settle (2%) {self.settling_time:.3f} s, "
            f"overshoot {self.overshoot:.2f} %\n"
            f"  cascade margins: gain x{self.gain_margin:.2f} up / x{self.gain_margin_low:.3f} down"
            f", phase {self.phase_margin:.1f} deg at {self.crossover:.2f} rad/s\n"
            f"  velocity-loop margins: gain {self.inner_gain_margin:.2f}, "
            f"phase {self.inner_phase_margin:.1f} deg"
        )


def closed_loop_report(
    params: CrazyflieParams | None = None, llc_params: LLCParams | None = None, axis: str = "x"
) -> ClosedLoopReport:
    """Poles, step-response figures and margins of one channel.

    Examples
    --------
    >>> r = closed_loop_report(axis="x")
    >>> r.stable and r.phase_margin > 30.0
    True
    """
    _check_axis(axis)
    params = params or CrazyflieParams()
    llc_params = llc_params or LLCParams()
    cl = closed_loop_statespace(params, llc_params, axis)
    poles = np.sort_complex(cl.poles())
    info = control.step_info(cl, SettlingTimeThreshold=0.02, RiseTimeLimits=(0.1, 0.9))
    gm, gm_low, pm, wcp = _margins(_loop_gain(params, llc_params, axis, False))
    igm, _, ipm, _ = _margins(_loop_gain(params, llc_params, axis, True))
    return ClosedLoopReport(
        axis=axis,
        poles=poles,
        stable=bool(np.all(poles.real < 0.0)),
        rise_time=float(info["RiseTime"]),
        settling_time=float(info["SettlingTime"]),
        overshoot=float(info["Overshoot"]),
        gain_margin=float(gm),
        gain_margin_low=float(gm_low),
        phase_margin=float(pm),
        crossover=float(wcp),
        inner_gain_margin=float(igm),
        inner_phase_margin=float(ipm),
    )


if __name__ == "__main__":
    for ax in ("x", "y", "z"):
        print(closed_loop_report(axis=ax))
