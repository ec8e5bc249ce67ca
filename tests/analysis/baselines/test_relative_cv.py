"""Constant-velocity range-only filters: agreement with filterpy, starts, tracking, closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from configs import sim_config
from filterpy.kalman import ExtendedKalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter

from analysis.engine.loop import simulate
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors.relative_cv import (
    CVFilterParams,
    RelativeCVPredictor,
    cv_ekf_update,
    cv_predict,
    cv_transition,
    cv_ukf_update,
    start_from_gradient,
)

DT = 1.0 / 17.0


def _truth(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Own displacements (weaving), relative positions and ranges of one moving neighbour."""
    t = np.arange(n) * DT
    own = np.stack([0.5 * np.sin(0.9 * t), 0.4 * np.cos(0.7 * t), 0.1 * np.sin(1.3 * t)], -1)
    nb = np.array([2.0, 1.0, 0.3]) + np.outer(t, [0.2, -0.1, 0.05])
    du = np.diff(own, axis=0, prepend=own[:1])
    x = nb - own
    z = np.linalg.norm(x, axis=1) + 0.05 * rng.standard_normal(n)
    return du, x, z


def test_ekf_agrees_with_filterpy() -> None:
    rng = np.random.default_rng(0)
    du, x_true, z = _truth(60, rng)
    F, Q = cv_transition(DT, 0.5, 0.01)
    s0 = np.concatenate([x_true[0] + [0.3, -0.2, 0.1], [0.0, 0.0, 0.0]])
    P0 = np.diag([0.5, 0.5, 0.5, 0.1, 0.1, 0.1])
    ref = ExtendedKalmanFilter(6, 1, dim_u=3)
    ref.x, ref.P, ref.F, ref.Q, ref.R = s0.copy(), P0.copy(), F, Q, np.array([[0.05**2]])
    ref.B = np.vstack([-np.eye(3), np.zeros((3, 3))])  # own displacement moves x by -du
    s, P = s0[None, None].copy(), P0[None, None].copy()
    for k in range(1, 60):
        ref.predict(u=du[k])
        s, P = cv_predict(s, P, du[k][None], F, Q)
        np.testing.assert_allclose(s[0, 0], ref.x, atol=1e-12)
        np.testing.assert_allclose(P[0, 0], ref.P, atol=1e-12)

        def hj(x: np.ndarray) -> np.ndarray:
            h = np.zeros((1, 6))
            h[0, :3] = x[:3] / np.linalg.norm(x[:3])
            return h

        ref.update(np.array([z[k]]), hj, lambda x: np.array([np.linalg.norm(x[:3])]))
        s, P, _ = cv_ekf_update(s, P, np.array([[z[k]]]), 0.05**2)
        np.testing.assert_allclose(s[0, 0], ref.x, atol=1e-10)
        np.testing.assert_allclose(P[0, 0], ref.P, atol=1e-10)


def test_ukf_agrees_with_filterpy() -> None:
    """Same sigma points, weights and model; filterpy's update is fed sigma points drawn from
    the predicted mean and covariance, as :func:`cv_ukf_update` draws them."""
    rng = np.random.default_rng(1)
    du, x_true, z = _truth(40, rng)
    F, Q = cv_transition(DT, 0.5, 0.0)
    pts = MerweScaledSigmaPoints(6, alpha=0.5, beta=2.0, kappa=0.0)
    ref = UnscentedKalmanFilter(6, 1, DT, hx=lambda x: np.array([np.linalg.norm(x[:3])]),
                                fx=lambda x, dt: F @ x, points=pts)
    s0 = np.concatenate([x_true[0] + [0.2, 0.2, -0.1], [0.1, 0.0, 0.0]])
    P0 = np.diag([0.3, 0.3, 0.3, 0.05, 0.05, 0.05])
    ref.x, ref.P, ref.Q, ref.R = s0.copy(), P0.copy(), Q, np.array([[0.05**2]])
    s, P = s0[None].copy(), P0[None].copy()
    for k in range(1, 40):
        s, P = cv_predict(s[None], P[None], du[k][None], F, Q)
        s, P = s[0], P[0]
        ref.x, ref.P = s[0].copy(), P[0].copy()  # linear prediction: compare the update
        ref.sigmas_f = pts.sigma_points(ref.x, ref.P)
        ref.update(np.array([z[k]]))
        s, P, _ = cv_ukf_update(s, P, np.array([z[k]]), 0.05**2)
        np.testing.assert_allclose(s[0], ref.x, atol=1e-10)
        np.testing.assert_allclose(P[0], ref.P, atol=1e-10)


def test_start_from_gradient_by_hand() -> None:
    p = CVFilterParams(sigma_range=0.1, init_bearing_std=0.5, init_vel_std=0.3)
    # neighbour 2 m along +y: the range falls when the agent moves +y, gradient (0, -1, 0)
    s, P = start_from_gradient(np.array([2.0]), np.array([[0.0, -0.8, 0.0]]), p)
    np.testing.assert_allclose(s[0], [0.0, 2.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(np.diag(P[0]), [1.0, 0.01, 1.0, 0.09, 0.09, 0.09])  # (2 x 0.5)^2


def _posterior_bound(x_true: np.ndarray, P0: np.ndarray) -> float:
    """Bayesian Cramer-Rao bound on the final position (trace, m^2) of a constant-velocity
    neighbour: prior P0 on (x_0, v), ranges with Jacobian (u_k, t_k u_k), mapped to the end."""
    n = x_true.shape[0]
    u = x_true / np.linalg.norm(x_true, axis=1, keepdims=True)
    t = np.arange(n)[:, None] * DT
    H = np.hstack([u[1:], t[1:] * u[1:]])
    C0 = np.linalg.inv(np.linalg.inv(P0) + H.T @ H / 0.05**2)
    A = np.block([[np.eye(3), t[-1, 0] * np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])
    return float(np.trace((A @ C0 @ A.T)[:3, :3]))


def test_ekf_and_ukf_track_a_moving_neighbour_near_the_posterior_bound() -> None:
    """A constant-velocity neighbour (the model exact, q_acc = 0), a weaving agent, 20 runs
    of 12 s: both filters' final position error lies between the Bayesian Cramer-Rao bound
    (computed from the true trajectory, not from the filters) and 1.5 times it. Their own
    covariances are optimistic (NEES above the 3-dof band), the UKF less so."""
    results = {}
    for name, update in (("ekf", cv_ekf_update), ("ukf", cv_ukf_update)):
        errs, nees, bound = [], [], []
        for seed in range(20):
            rng = np.random.default_rng(seed)
            du, x_true, z = _truth(200, rng)
            F, Q = cv_transition(DT, 0.0, 0.0)
            P0 = np.diag([0.01, 0.01, 0.01, 0.0025, 0.0025, 0.0025])
            s = np.concatenate([x_true[0], [0.2, -0.1, 0.05]]) + rng.multivariate_normal(
                np.zeros(6), P0
            )
            s, P = s[None], P0[None]
            for k in range(1, 200):
                s, P = cv_predict(s[None], P[None], du[k][None], F, Q)
                s, P, _ = update(s[0], P[0], np.array([z[k]]), 0.05**2)
            e = s[0, :3] - x_true[-1]
            errs.append(float(e @ e))
            nees.append(float(e @ np.linalg.solve(P[0, :3, :3], e)))
            bound.append(_posterior_bound(x_true, P0))
        rmse, crlb = np.sqrt(np.mean(errs)), np.sqrt(np.mean(bound))
        # 20 runs: the RMSE's own Monte Carlo spread is about 1/sqrt(2 x 20) = 16 %
        assert 0.8 * crlb <= rmse <= 1.5 * crlb, (name, rmse, crlb)
        results[name] = float(np.mean(nees))
    assert results["ekf"] > 4.5 and results["ukf"] > 4.5  # both optimistic ...
    assert results["ukf"] < results["ekf"]  # ... the unscented one less


def test_own_motion_barely_observes_a_moving_neighbour() -> None:
    """Why the communication-free filters struggle in a flock: the Fisher information of
    (x, v) from 6 s of ranges under a weaving agent (0.5 m swings at 2.3 m) leaves one
    direction with a Cramer-Rao std above 1 m even with a perfectly known motion model;
    after 12 s it is still 0.5 m. Computed independently of the filters, from the
    measurement Jacobian d|x_k| / d(x_0, v) = (u_k, t_k u_k)."""
    stds = []
    for n in (100, 200):
        _, x_true, _ = _truth(n, np.random.default_rng(0))
        u = x_true / np.linalg.norm(x_true, axis=1, keepdims=True)
        t = np.arange(n)[:, None] * DT
        H = np.hstack([u, t * u])
        info = H.T @ H / 0.05**2
        stds.append(1.0 / np.sqrt(np.linalg.eigvalsh(info)[0]))
    assert stds[0] > 1.0 and 0.3 < stds[1] < 1.0


def test_predictor_starts_from_the_mp_basis_and_rejects_bad_input() -> None:
    params = EstimatorParams(t_thr=4.0, w_expl=0.4)
    pred = RelativeCVPredictor(1, 1, params, CVFilterParams(sigma_range=0.01))
    nb = np.array([2.0, 1.0, 0.5])
    pos = np.zeros(3)
    t = 0.0
    pred.observe(t, [[np.linalg.norm(nb - pos)]], np.zeros((1, 3)))
    assert not pred.ready.any()
    for axis in range(3):  # three exact exploration legs of 0.4 m in 8 steps each
        for _ in range(8):
            t += DT
            step = np.zeros(3)
            step[axis] = 0.05
            pos = pos + step
            pred.observe(t, [[np.linalg.norm(nb - pos)]], step[None])
    assert pred.active.all()
    # secant slopes over 0.4 m legs at about 2.3 m carry a bearing error of order
    # leg / (2 d): the start is that far off the truth, no further
    d = np.linalg.norm(nb - pos)
    bearing_err = 0.4 / (2 * d)
    assert np.linalg.norm(pred.positions()[0, 0] - (nb - pos)) < 1.5 * bearing_err * d
    state = (pred.s.copy(), pred.P.copy(), pred.active.copy())
    with pytest.raises(ValueError, match="decrease"):
        pred.observe(t - 1.0, [[2.0]], np.zeros((1, 3)))
    with pytest.raises(ValueError):
        pred.observe(t + DT, [[2.0, 3.0]], np.zeros((1, 3)))
    np.testing.assert_array_equal(pred.s, state[0])
    np.testing.assert_array_equal(pred.P, state[1])
    with pytest.raises(ValueError, match="kind"):
        RelativeCVPredictor(1, 1, params, CVFilterParams(), kind="pf")
    with pytest.raises(ValueError, match="q_acc"):
        CVFilterParams(q_acc=-1.0)


@pytest.mark.parametrize("name", ["ekf", "ukf", "ekf-shared"])
def test_relative_filters_fly_in_closed_loop(name: str) -> None:
    cfg = sim_config({
        "search.predictor": name, "range.sigma": 0.05, "timing.duration": 8.0,
        "timing.hover_time": 0.5,
    }, "aerial-a")
    run = simulate(cfg, seeds=[2])
    assert np.isfinite(run.positions).all()
    after = run.times > 0
    assert run.explored[0, after].any()  # the M/P exploration starts the filters
    assert not run.explored[0, -5:].all()
    assert run.min_distance[0, after].min() > 2 * cfg.cost.r_drone


def _van_loan(dt: float, q_acc: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of one axis of ``dx = v dt``, ``dv = -v / tau dt + sqrt(q) dW``
    by Van Loan's matrix exponential (independent of :func:`cv_transition`'s closed form)."""
    from scipy.linalg import expm

    A = np.array([[0.0, 1.0], [0.0, -1.0 / tau]])
    G = np.array([[0.0], [np.sqrt(q_acc)]])
    M = np.block([[-A, G @ G.T], [np.zeros((2, 2)), A.T]]) * dt
    E = expm(M)
    Phi = E[2:, 2:].T
    return Phi, Phi @ E[:2, 2:]


@pytest.mark.parametrize("tau", [0.3, 1.0, 5.0, 1e6])
@pytest.mark.parametrize("dt", [1.0 / 170.0, 1.0 / 17.0, 0.5])
def test_ou_transition_is_the_exact_discretisation(dt: float, tau: float) -> None:
    F, Q = cv_transition(dt, 0.7, 0.0, vel_tau=tau)
    Phi, Qd = _van_loan(dt, 0.7, tau)
    for axis in range(3):
        idx = [axis, axis + 3]
        np.testing.assert_allclose(F[np.ix_(idx, idx)], Phi, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(Q[np.ix_(idx, idx)], Qd, rtol=1e-6, atol=1e-15)
    assert F[0, 4] == 0.0 and Q[0, 4] == 0.0  # the axes stay independent


def test_ou_transition_tends_to_the_wiener_model() -> None:
    F, Q = cv_transition(0.05, 0.5, 0.01)
    F_ou, Q_ou = cv_transition(0.05, 0.5, 0.01, vel_tau=1e7)
    np.testing.assert_allclose(F_ou, F, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(Q_ou, Q, rtol=1e-5, atol=1e-12)
    with pytest.raises(ValueError, match="vel_tau"):
        CVFilterParams(vel_tau=0.0)


def test_static_channel_is_the_static_point_ekf() -> None:
    """The target channel (static_channels=1) follows the static-point EKF of
    analysis.baselines.range_filters step for step: its velocity stays exactly zero and
    carries no variance, while the neighbour channel keeps its moving model."""
    from analysis.baselines import ekf_predict, ekf_update

    pred = RelativeCVPredictor(1, 2, EstimatorParams(), CVFilterParams(sigma_du=0.01,
                                                                       q_acc=0.5),
                               static_channels=1)
    assert pred.static.tolist() == [False, True]
    F, Q = pred._transitions(DT)
    rng = np.random.default_rng(4)
    du, x_true, z = _truth(80, rng)
    s = np.zeros((1, 2, 6))
    s[0, :, :3] = x_true[0] + 0.2
    P = np.zeros((1, 2, 6, 6))
    P[0, :, :3, :3] = 0.3 * np.eye(3)
    P[0, 0, 3:, 3:] = 0.1 * np.eye(3)
    x_ref, P_ref = s[:, 1:, :3].copy(), P[:, 1:, :3, :3].copy()
    for k in range(1, 80):
        s, P = cv_predict(s, P, du[k][None], F, Q)
        s, P, _ = cv_ekf_update(s, P, np.array([[z[k], z[k]]]), 0.05**2)
        x_ref, P_ref = ekf_predict(x_ref, P_ref, du[k][None], 0.01**2)
        x_ref, P_ref, _, _ = ekf_update(x_ref, P_ref, np.array([[z[k]]]), 0.05**2)
        np.testing.assert_allclose(s[0, 1, :3], x_ref[0, 0], atol=1e-10)
        np.testing.assert_allclose(P[0, 1, :3, :3], P_ref[0, 0], atol=1e-10)
    assert np.all(s[0, 1, 3:] == 0.0) and np.all(P[0, 1, 3:, :] == 0.0)
    assert np.any(P[0, 0, 3:, 3:] != 0.0)
    with pytest.raises(ValueError, match="static_channels"):
        RelativeCVPredictor(1, 2, EstimatorParams(), CVFilterParams(), static_channels=3)


def test_a_channel_whose_readings_stop_fitting_is_restarted_and_counted() -> None:
    params = EstimatorParams(t_thr=4.0, w_expl=0.4)
    pred = RelativeCVPredictor(1, 1, params, CVFilterParams(sigma_range=0.01, q_acc=0.0,
                                                            init_vel_std=1e-3))
    nb, pos, t = np.array([2.0, 1.0, 0.5]), np.zeros(3), 0.0
    pred.observe(t, [[np.linalg.norm(nb - pos)]], np.zeros((1, 3)))
    for axis in range(3):
        for _ in range(8):
            t += DT
            step = np.zeros(3)
            step[axis] = 0.05
            pos = pos + step
            pred.observe(t, [[np.linalg.norm(nb - pos)]], step[None])
    assert pred.active.all() and pred.n_restarts.sum() == 0
    w = pred.params.nis_window
    for _ in range(w):  # 0.2 m (20 sigma) further, held: the gate skips it, NIS keeps count
        t += DT
        assert pred.n_restarts[0, 0] == 0  # not before the window is full
        pred.observe(t, [[np.linalg.norm(nb - pos) + 0.2]], np.zeros((1, 3)))
    assert pred.n_restarts[0, 0] == 1
