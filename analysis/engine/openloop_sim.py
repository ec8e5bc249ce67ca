"""Open-loop simulation: synthetic scenes, the predictors fed in windows, the analytic error model.

An agent flies a smooth random path (piecewise towards random waypoints, velocity following the
commanded one with a first-order lag) among K point neighbours that are static or wander at a
chosen fraction of the agent's speed. Ranges carry the noise of the dynamics range-sensor
model (white by default) scaled to each agent's sigma; own displacements are exact (odometry
frame == world frame translated to the start point) unless a displacement error is injected
(curve 2 integrates a simulated accelerometer instead). Every predictor sees the same data;
after a warm-up, at regular evaluation steps, each predicts the range change for every
candidate of the seed's grid (Eqs. 26-27) and is compared with the exact change
``|x - q| - |x|`` (``x`` neighbour minus self, the neighbour held at its current position).

Alongside the measured error the runner accumulates, for the M/P estimator, the first-order
analytic prediction of that error: variance from :func:`ephemeral.estimator.predict_covariance`
plus a deterministic bias from the geometry of each row's window (reference.md section 5):

* row k is written over a window from position ``a_k`` of length ``s_k`` along ``m_k``; to
  second order its P entry is ``e_a . m_k + s_k sin^2(theta_k) / (2 d_k)`` minus the
  neighbour's own displacement over the window projected on the line of sight, divided by
  ``s_k`` (``e_a`` the unit vector neighbour-to-self at ``a_k``, ``theta_k`` the angle between
  ``m_k`` and the line of sight, ``d_k`` the distance);
* the correct row for the current position is ``e_now . m_k``; the difference ``beta_k`` is
  the row's bias (curvature, gradient change since the row was written, neighbour motion);
* the prediction bias for candidate ``q = lambda M`` is ``lambda . beta`` minus the curvature
  of the candidate itself, ``|q|^2 sin^2(theta_q) / (2 d)``.

``mp_noise`` is the range-noise variance of the plain solve in the linear model
``P = M g + noise`` with independent rows ``2 sigma^2 / s_k^2``: the solve's own covariance,
which it meets by construction. It is not a bound of the estimation problem; those are in
:mod:`ephemeral.bounds` and the fair comparison in :mod:`analysis.studies.openloop_eval`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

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
from dynamics.error_model import displacement_error_std
from dynamics.sensors import RangeSensorParams, init_range_state, range_advance, range_measure
from ephemeral.decision.candidates import candidate_set
from ephemeral.estimator import (
    EstimatorParams,
    EstimatorState,
    init_state,
    observe,
    predict,
    predict_covariance,
)

__all__ = [
    "OPENLOOP_BASELINES",
    "PREDICTORS",
    "BaselineParams",
    "OpenLoopResult",
    "SceneParams",
    "Trajectories",
    "candidate_grid",
    "dr_error_mean",
    "dr_error_std",
    "imu_row_errors",
    "make_scene",
    "run_openloop",
]

FloatArray = NDArray[np.float64]
#: The open-loop harness's own baselines, fed the scene in windows beside the M/P basis
#: (``"mp"``): ``"rls"`` is :class:`analysis.baselines.RLSPredictor` with the open-loop
#: defaults and ``"ekf"`` a static-point :class:`analysis.baselines.RangeEKF` started at the
#: true position, which no agent could fly. Their labels are those of the results' columns;
#: the predictors a flock flies are the entries of :data:`ephemeral.predictors.REGISTRY`.
OPENLOOP_BASELINES = ("rls", "ekf")
PREDICTORS = ("mp", *OPENLOOP_BASELINES)


def candidate_grid(eps_q: float = 0.07, n_q: int = 6) -> FloatArray:
    """The seed's candidate set (Eqs. 26-27), (26 n_q + 1, 3), zero vector last.

    Thin wrapper of :func:`ephemeral.decision.candidates.candidate_set` with the authors' defaults
    (eps_Q 0.07 m, N_Q 6: 157 candidates).

    Examples
    --------
    >>> candidate_grid().shape
    (157, 3)
    """
    return np.asarray(candidate_set(eps_q, n_q), dtype=np.float64)


@dataclass(frozen=True)
class SceneParams:
    """Synthetic open-loop scene.

    Attributes
    ----------
    n_neighbours : int
        K point neighbours per agent, >= 1.
    d_min, d_max : float
        Neighbours' home positions are at a distance drawn uniformly in [d_min, d_max] from the
        agent's start point, m; 0 < d_min <= d_max, and d_min > 2 * wander (no collisions).
    wander : float
        Radius of the ball (around each start/home point) from which waypoints are drawn, m.
    speed : float
        Agent speed along its path, m/s, > 0.
    tau : float
        Velocity lag time constant, s, > 0 (keeps accelerations finite for IMU models).
    dt : float
        Step, s, > 0 (one range reading and one displacement per step).
    duration : float
        Simulated time, s.
    warmup : float
        Time before the first evaluation, s, < duration.
    eval_every : int
        Evaluate every this many steps, >= 1.
    """

    n_neighbours: int = 4
    d_min: float = 1.5
    d_max: float = 3.0
    wander: float = 0.6
    speed: float = 0.5
    tau: float = 0.2
    dt: float = 0.02
    duration: float = 20.0
    warmup: float = 5.0
    eval_every: int = 10

    def __post_init__(self) -> None:
        if self.n_neighbours < 1:
            raise ValueError(f"n_neighbours must be >= 1, got {self.n_neighbours}")
        if not (0 < self.d_min <= self.d_max):
            raise ValueError(f"need 0 < d_min <= d_max (m), got {self.d_min}, {self.d_max}")
        if not (0 < self.wander and 2 * self.wander < self.d_min):
            raise ValueError(f"need 0 < wander < d_min / 2 (m), got {self.wander}")
        for name in ("speed", "tau", "dt", "duration"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not (0 <= self.warmup < self.duration):
            raise ValueError(f"need 0 <= warmup < duration (s), got {self.warmup}")
        if self.eval_every < 1:
            raise ValueError(f"eval_every must be >= 1, got {self.eval_every}")

    @property
    def n_steps(self) -> int:
        """Number of steps (readings) in the scene."""
        return round(self.duration / self.dt) + 1


@dataclass(frozen=True)
class Trajectories:
    """True positions of a scene (world frame, m); step n is at time n dt.

    Attributes
    ----------
    p_self : ndarray, shape (n_steps, B, 3)
    p_nb : ndarray, shape (n_steps, B, K, 3)
    accel : ndarray, shape (n_steps, B, 3)
        Agent acceleration over step n -> n+1, m/s^2 (last row repeats).
    """

    p_self: FloatArray
    p_nb: FloatArray
    accel: FloatArray


def _wander_paths(
    rng: np.random.Generator,
    home: FloatArray,
    speed: FloatArray,
    scene: SceneParams,
) -> tuple[FloatArray, FloatArray]:
    """Lagged waypoint paths for points ``home`` (..., 3) at speeds ``speed`` (...)."""
    shape = home.shape[:-1]

    def waypoint(n: int) -> FloatArray:
        v = rng.normal(size=(n, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        return v * scene.wander * rng.uniform(size=(n, 1)) ** (1 / 3)

    p = home.reshape(-1, 3).copy()
    h = home.reshape(-1, 3)
    sp = np.broadcast_to(speed, shape).reshape(-1)
    wp = h + waypoint(p.shape[0])
    vel = np.zeros_like(p)
    out = np.empty((scene.n_steps, *p.shape))
    acc = np.empty_like(out)
    for n in range(scene.n_steps):
        out[n] = p
        gap = wp - p
        dist = np.linalg.norm(gap, axis=1)
        reached = dist < 0.05
        if np.any(reached):
            wp[reached] = h[reached] + waypoint(int(reached.sum()))
            gap = wp - p
            dist = np.linalg.norm(gap, axis=1)
        v_cmd = sp[:, None] * gap / np.maximum(dist, 1e-9)[:, None]
        a = (v_cmd - vel) / scene.tau
        acc[n] = a
        vel = vel + a * scene.dt
        p = p + vel * scene.dt
    return out.reshape(scene.n_steps, *shape, 3), acc.reshape(scene.n_steps, *shape, 3)


def make_scene(
    rng: np.random.Generator,
    n_agents: int,
    scene: SceneParams,
    speed_ratio: FloatArray | float = 0.0,
) -> Trajectories:
    """Draw B independent scenes (one agent each, with its own K neighbours).

    Parameters
    ----------
    rng : numpy.random.Generator
    n_agents : int
        B.
    scene : SceneParams
    speed_ratio : float or array_like, shape (B,)
        Neighbour speed over own speed, per agent (0: static neighbours).

    Examples
    --------
    >>> tr = make_scene(np.random.default_rng(0), 2, SceneParams(duration=1.0, warmup=0.5))
    >>> tr.p_self.shape, tr.p_nb.shape
    ((51, 2, 3), (51, 2, 4, 3))
    """
    B, K = n_agents, scene.n_neighbours
    ratio = np.broadcast_to(np.asarray(speed_ratio, dtype=float), (B,))
    if np.any(ratio < 0):
        raise ValueError("speed_ratio must be >= 0")
    dirs = rng.normal(size=(B, K, 3))
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    homes = dirs * rng.uniform(scene.d_min, scene.d_max, size=(B, K, 1))
    p_self, acc = _wander_paths(rng, np.zeros((B, 3)), np.full(B, scene.speed), scene)
    moving = ratio > 0
    p_nb = np.broadcast_to(homes, (scene.n_steps, B, K, 3)).copy()
    if np.any(moving):
        sp = np.broadcast_to((ratio[moving] * scene.speed)[:, None], (int(moving.sum()), K))
        paths, _ = _wander_paths(rng, homes[moving], sp, scene)
        p_nb[:, moving] = paths
    return Trajectories(p_self=p_self, p_nb=p_nb, accel=acc)


@dataclass
class OpenLoopResult:
    """Per-agent accumulated squared errors of one open-loop run.

    Attributes
    ----------
    sse, count : dict of str to ndarray, shape (B,)
        Sum of squared errors (m^2) and number of (eval step, candidate, channel) samples per
        agent, for each predictor ("mp", "rls", "ekf") and for the M/P analytic prediction
        ("mp_analytic"), its bias part ("mp_bias") and the range-noise variance of the plain
        solve under independent row noise ("mp_noise": the linear model's own covariance,
        not a bound of the estimation problem; see :mod:`ephemeral.bounds`), which share
        the M/P counts.
    """

    sse: dict[str, FloatArray] = field(default_factory=dict)
    count: dict[str, FloatArray] = field(default_factory=dict)

    def rmse(self, key: str, agents: NDArray[np.bool_] | None = None) -> float:
        """Root mean square over the selected agents (all by default); NaN without samples."""
        count_key = key if key in PREDICTORS else "mp"
        sel = slice(None) if agents is None else agents
        n = float(np.sum(self.count[count_key][sel]))
        return float(np.sqrt(np.sum(self.sse[key][sel]) / n)) if n > 0 else float("nan")

    def n_samples(self, key: str, agents: NDArray[np.bool_] | None = None) -> int:
        """Number of samples behind :meth:`rmse`."""
        sel = slice(None) if agents is None else agents
        return int(np.sum(self.count[key][sel]))


def _mp_analytic(
    state: EstimatorState,
    usable: NDArray[np.bool_],
    traj: Trajectories,
    n: int,
    U: FloatArray,
    sigma: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Analytic M/P error model at step n: (bias, variance, linear-model noise variance),
    each (B, C, K).

    Rows of agents that are not ``usable`` hold meaningless finite numbers.
    """
    M = np.where(usable[:, None, None], state.M, np.eye(3))
    start = np.where(usable[:, None], np.maximum(state.row_start, 0), 0)
    end = np.where(usable[:, None], np.maximum(state.row_end, 0), 1)
    s_len = np.where(usable[:, None], state.row_len, 1.0)  # (B, 3)
    B = M.shape[0]
    b_idx = np.arange(B)[:, None]
    a_self = traj.p_self[start, b_idx]  # (B, 3, 3) row, xyz
    a_nb = traj.p_nb[start, b_idx]  # (B, 3, K, 3)
    e_nb = traj.p_nb[end, b_idx]
    rel = a_self[:, :, None, :] - a_nb  # self minus neighbour
    d = np.linalg.norm(rel, axis=-1)  # (B, 3, K)
    e_a = rel / d[..., None]
    cos = np.einsum("brkx,brx->brk", e_a, M)
    nb_motion = np.einsum("brkx,brkx->brk", e_a, e_nb - a_nb)
    row_model = cos + s_len[..., None] * (1 - cos**2) / (2 * d) - nb_motion / s_len[..., None]
    rel_now = traj.p_self[n][:, None, :] - traj.p_nb[n]  # (B, K, 3)
    d_now = np.linalg.norm(rel_now, axis=-1)
    e_now = rel_now / d_now[..., None]
    beta = row_model - np.einsum("bkx,brx->brk", e_now, M)  # (B, 3, K)
    lam_t = np.linalg.solve(np.swapaxes(M, 1, 2), np.broadcast_to(U.T, (B, 3, len(U))))
    lam = np.swapaxes(lam_t, 1, 2)  # (B, C, 3): U = lam M
    q_norm2 = np.sum(U**2, axis=1)  # (C,)
    cos_q = np.einsum("bkx,cx->bck", e_now, U)
    curv_q = (q_norm2[None, :, None] - cos_q**2) / (2 * d_now[:, None, :])
    bias = np.einsum("bcr,brk->bck", lam, beta) - curv_q
    var1 = np.nan_to_num(predict_covariance(state, U, 1.0))
    var = sigma[:, None, None] ** 2 * var1
    crlb = sigma[:, None, None] ** 2 * np.einsum("bcr,br->bc", lam**2, 2.0 / s_len**2)[..., None]
    return bias, var, np.broadcast_to(crlb, var.shape)


@dataclass(frozen=True)
class BaselineParams:
    """Parameters of the open-loop baselines; None keeps each one's default.

    Attributes
    ----------
    rls : RLSParams or None
        The RLS predictor's (window threshold in m, timeout in s, forgetting).
    filter : RangeFilterParams or None
        The range-only EKF's (range noise std in m, process noise, displacement error).
    """

    rls: RLSParams | None = None
    filter: RangeFilterParams | None = None


def run_openloop(
    rng: np.random.Generator,
    traj: Trajectories,
    scene: SceneParams,
    est_params: EstimatorParams,
    sigma_range: FloatArray | float,
    *,
    predictors: tuple[str, ...] = PREDICTORS,
    baselines: BaselineParams | None = None,
    sigma_disp: FloatArray | float = 0.0,
    candidates: FloatArray | None = None,
    sensor: RangeSensorParams | None = None,
) -> OpenLoopResult:
    """Feed the scene to the predictors and accumulate their errors against the truth.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the range noise and displacement errors.
    traj : Trajectories
        From :func:`make_scene` (B agents).
    scene : SceneParams
        The scene's parameters (dt, warm-up, evaluation stride).
    est_params : EstimatorParams
        M/P estimator parameters (``s_thr`` etc.).
    sigma_range : float or array_like, shape (B,)
        White range noise std per agent, m.
    predictors : tuple of str
        Any of "mp", "rls", "ekf".
    baselines : BaselineParams, optional
        Parameters of the RLS and EKF baselines (defaults: ``s_thr``, ``t_thr`` copied from
        ``est_params``; the EKF's range noise is each agent's ``sigma_range``, floor 0.01 m).
    sigma_disp : float or array_like, shape (B,)
        White per-step, per-axis displacement error std, m.
    candidates : ndarray, shape (C, 3), optional
        Defaults to :func:`candidate_grid`.
    sensor : dynamics.sensors.RangeSensorParams, optional
        Shape of the range noise (``noise`` "white", "gauss-markov" or "pink", ``tau``):
        the dynamics range-sensor model run at unit ``sigma`` and scaled by each agent's
        ``sigma_range``. Default: white. Biases, outliers, dropouts and a held update rate
        are not scaled sensibly this way and are rejected. The analytic M/P variance assumes
        white noise. Noisy readings are clipped at 0 m.

    Returns
    -------
    OpenLoopResult

    Raises
    ------
    ValueError
        If ``sensor`` has a bias, outliers, dropouts or an update rate.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> sc = SceneParams(duration=3.0, warmup=2.0)
    >>> res = run_openloop(rng, make_scene(rng, 2, sc), sc, EstimatorParams(t_thr=1.4), 0.05)
    >>> sorted(res.sse)
    ['ekf', 'mp', 'mp_analytic', 'mp_bias', 'mp_noise', 'rls']
    """
    unit = replace(sensor or RangeSensorParams(), sigma=1.0)
    if unit.bias or unit.scale_bias or unit.outlier_prob or unit.dropout_prob or unit.rate_hz:
        raise ValueError("sensor may only set the noise model and tau (no bias/outliers/rate)")
    U = candidate_grid() if candidates is None else candidates
    n_steps, B, K = traj.p_nb.shape[0], traj.p_nb.shape[1], traj.p_nb.shape[2]
    sigma = np.broadcast_to(np.asarray(sigma_range, dtype=float), (B,))
    s_du = np.broadcast_to(np.asarray(sigma_disp, dtype=float), (B,))
    base = baselines if baselines is not None else BaselineParams()
    filter_params = base.filter
    rls_p = base.rls or RLSParams(s_thr=est_params.s_thr, t_thr=est_params.t_thr)
    f_p = filter_params or RangeFilterParams()
    res = OpenLoopResult()
    keys = (*predictors, "mp_analytic", "mp_bias", "mp_noise") if "mp" in predictors else predictors
    for key in keys:
        res.sse[key] = np.zeros(B)
    for key in predictors:
        res.count[key] = np.zeros(B)
    state = init_state(B, K)
    rls = RLSPredictor(B, K, rls_p)
    ekf: RangeEKF | None = None
    warm = round(scene.warmup / scene.dt)
    odo = np.zeros((B, 3))
    odo_log: list[FloatArray] = []
    rng_log: list[FloatArray] = []
    sensor_state = init_range_state((B, K), unit, rng)
    for n in range(n_steps):
        t = n * scene.dt
        rel = traj.p_nb[n] - traj.p_self[n][:, None, :]
        true_rng = np.linalg.norm(rel, axis=-1)
        unit_reading = range_measure(true_rng, sensor_state, unit, rng)
        sensor_state = range_advance(sensor_state, unit, scene.dt, rng, reading=unit_reading)
        # readings are clipped at 0 m: a range sensor never reports a negative range
        ranges = np.maximum(true_rng + sigma[:, None] * (unit_reading - true_rng), 0.0)
        if n == 0:
            du = np.zeros((B, 3))
        else:
            du = traj.p_self[n] - traj.p_self[n - 1] + s_du[:, None] * rng.normal(size=(B, 3))
        odo = odo + du
        if "mp" in predictors:
            state, _ = observe(state, est_params, t, ranges, du)
        if "rls" in predictors:
            rls.observe(t, ranges, du)
        if "ekf" in predictors:
            if ekf is None:
                if n % 5 == 0:
                    odo_log.append(odo.copy())
                    rng_log.append(ranges)
                if n == warm:
                    y0 = trilaterate(np.stack(odo_log, 1), np.stack(rng_log, 1))
                    x0 = np.nan_to_num(y0 - odo[:, None, :], nan=1.0)
                    sig_ekf = None if filter_params else np.maximum(sigma, 0.01)
                    ekf = RangeEKF(x0, (0.3**2) * np.eye(3), f_p, sigma_agent=sig_ekf)
            else:
                ekf.step(du, ranges, scene.dt)
        if n < warm or (n - warm) % scene.eval_every:
            continue
        truth = range_only_predict(rel, U)
        if "mp" in predictors:
            err = predict(state, U) - truth
            ok = np.isfinite(err)
            res.sse["mp"] += np.sum(np.where(ok, err**2, 0.0), axis=(1, 2))
            res.count["mp"] += ok.sum(axis=(1, 2))
            usable = np.all(ok, axis=(1, 2))
            if np.any(usable):
                bias, var, crlb = _mp_analytic(state, usable, traj, n, U, sigma)
                parts = (("mp_analytic", bias**2 + var), ("mp_bias", bias**2), ("mp_noise", crlb))
                for key, val in parts:
                    res.sse[key] += np.where(usable, np.sum(np.nan_to_num(val), axis=(1, 2)), 0.0)
        for key, pred in (("rls", rls.predict), ("ekf", ekf.predict if ekf is not None else None)):
            if key in predictors and pred is not None:
                err = pred(U) - truth
                ok = np.isfinite(err)
                res.sse[key] += np.sum(np.where(ok, err**2, 0.0), axis=(1, 2))
                res.count[key] += ok.sum(axis=(1, 2))
    return res


def dr_error_std(
    T: FloatArray, accel_noise_density: FloatArray, velocity_error_std: FloatArray
) -> FloatArray:
    """Per-axis displacement error std after ``T`` s of double integration (m).

    Independent terms add in variance (reference.md section 4): white accelerometer noise
    ``N T^1.5 / sqrt(3)`` and an initial velocity error ``dv T``, as implemented by
    :func:`dynamics.error_model.displacement_error_std`. A constant bias is a mean, see
    :func:`dr_error_mean`.

    Examples
    --------
    >>> float(dr_error_std(np.array(1.0), np.array(0.0), np.array(0.1)))
    0.1
    """
    return np.asarray(
        displacement_error_std(
            T, accel_noise_density=accel_noise_density, velocity_error_std=velocity_error_std
        ),
        dtype=np.float64,
    )


def dr_error_mean(
    T: FloatArray, bias: FloatArray | float, t_start: FloatArray, aided: bool
) -> FloatArray:
    """Mean displacement error of a window from a constant accelerometer bias (m, per axis).

    ``b T^2 / 2`` within the window, plus ``b t_start T`` from the velocity error the bias has
    built up since the start (t = 0, at rest) when velocity is not aided.

    Examples
    --------
    >>> float(dr_error_mean(np.array(1.0), 0.02, np.array(2.0), aided=False))
    0.05
    """
    return np.asarray(bias * T**2 / 2.0 + (0.0 if aided else 1.0) * bias * t_start * T)


def imu_row_errors(
    rng: np.random.Generator,
    traj: Trajectories,
    scene: SceneParams,
    params: EstimatorParams,
    noise_density: FloatArray,
    bias: FloatArray,
    aid_sigma: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Direction error of M's rows when displacements come from double integration.

    Level strapdown model: the accelerometer reads the true acceleration plus a constant bias
    vector (random direction, magnitude ``bias``) plus white noise of density
    ``noise_density`` (m/s^2/sqrt(Hz)); velocity is integrated from rest at t = 0. With
    velocity aiding (``aid_sigma`` finite, m/s) the velocity estimate is reset to the true
    velocity plus N(0, aid_sigma^2) at every window start (snapshot); with NaN it never is.

    Returns
    -------
    (sq_err, sq_analytic, count) : ndarray, shape (B,) each
        Sum over written rows of ``|m_hat - m_true|^2`` (measured), of its analytic
        expectation ``(2 sigma^2 + |mu_perp|^2) / s^2``, and the number of rows.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> sc = SceneParams(duration=3.0, warmup=1.0)
    >>> tr = make_scene(rng, 2, sc)
    >>> out = imu_row_errors(rng, tr, sc, EstimatorParams(t_thr=1.4), np.full(2, 1e-3),
    ...                      np.zeros(2), np.full(2, np.nan))
    >>> [a.shape for a in out]
    [(2,), (2,), (2,)]
    """
    n_steps, B = traj.p_self.shape[:2]
    K = traj.p_nb.shape[2]
    dt = scene.dt
    bdir = rng.normal(size=(B, 3))
    bvec = bias[:, None] * bdir / np.linalg.norm(bdir, axis=1, keepdims=True)
    aided = np.isfinite(aid_sigma)
    v_hat = np.zeros((B, 3))
    state = init_state(B, K)
    sq = np.zeros(B)
    sq_an = np.zeros(B)
    cnt = np.zeros(B)
    for n in range(n_steps):
        if n == 0:
            du = np.zeros((B, 3))
        else:
            meas = (
                traj.accel[n - 1]
                + bvec
                + noise_density[:, None] / np.sqrt(dt) * rng.normal(size=(B, 3))
            )
            v_hat = v_hat + meas * dt
            du = v_hat * dt
        ranges = np.linalg.norm(traj.p_nb[n] - traj.p_self[n][:, None, :], axis=-1)
        t0_before = state.t0
        state, written = observe(state, params, n * dt, ranges, du)
        resnap = ~(state.t0 == t0_before) & aided
        if np.any(resnap):
            v_true = (traj.p_self[min(n + 1, n_steps - 1)] - traj.p_self[n]) / dt
            noise = np.nan_to_num(aid_sigma)[:, None] * rng.normal(size=(B, 3))
            v_hat = np.where(resnap[:, None], v_true + noise, v_hat)
        if not np.any(written):
            continue
        row = np.argmax(np.where(state.row_end == n, 1, 0), axis=1)  # the row just written
        b = np.flatnonzero(written)
        r = row[b]
        start = state.row_start[b, r]
        m_hat = state.M[b, r]
        true_u = traj.p_self[n, b] - traj.p_self[start, b]
        s = np.linalg.norm(true_u, axis=1)
        m_true = true_u / s[:, None]
        sq[b] += np.sum((m_hat - m_true) ** 2, axis=1)
        T = (n - start) * dt
        sd = dr_error_std(T, noise_density[b], np.where(aided[b], np.nan_to_num(aid_sigma[b]), 0.0))
        sd_unaided = noise_density[b] * np.sqrt(start * dt)  # velocity error built up since rest
        sd = np.sqrt(sd**2 + np.where(aided[b], 0.0, (sd_unaided * T) ** 2))
        mu = np.where(
            aided[b][:, None],
            dr_error_mean(T, 1.0, start * dt, True)[:, None] * bvec[b],
            dr_error_mean(T, 1.0, start * dt, False)[:, None] * bvec[b],
        )
        mu_perp = mu - np.sum(mu * m_true, axis=1, keepdims=True) * m_true
        sq_an[b] += (2 * sd**2 + np.sum(mu_perp**2, axis=1)) / s**2
        cnt[b] += 1
    return sq, sq_an, cnt
