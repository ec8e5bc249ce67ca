"""Posterior Cramer-Rao bound of the range-change prediction among neighbours that move by a
stated stochastic law (the yardstick for seed Eq. 11 when neighbours are not static).

Motion model (per axis, independent axes, continuous time)
    A neighbour sits at ``x = c + y``: ``c`` is its unknown home point (constant, m) and the
    offset ``y`` with velocity ``v`` follows a damped, noise-driven oscillator

        dy = v dt,    dv = (-v / tau - omega^2 y) dt + sqrt(2 / tau) sigma_v dW.

    With ``omega = 0`` this is the Ornstein-Uhlenbeck velocity (correlation time ``tau``,
    stationary std ``sigma_v``) and the position drifts without bound; ``omega > 0`` pulls
    the neighbour back to its home, as neighbours in a flock that holds its shape are. The
    stationary law of ``(y, v)`` is Gaussian with zero mean, ``var v = sigma_v^2`` and
    ``var y = sigma_v^2 / omega^2`` (uncorrelated); :class:`NeighbourMotion` holds the
    parameters and the exact discretisation (Van Loan), :func:`sample_offsets` draws paths.

Bound
    Readings ``r_k = |x_k - p_k| + noise`` (white, std ``sigma``) at known own positions
    ``p_k``. The state ``s = (y, v, c)`` (9 components) moves linearly with additive
    Gaussian noise, so the Bayesian information recursion of Tichavsky, Muravchik and
    Nehorai (1998) reduces to the Kalman covariance recursion with the measurement row
    ``H_k = (e_k, 0, e_k)`` taken on the true trajectory (``e_k`` the unit line of sight
    from the agent to the neighbour). The prior is the stationary law of ``(y, v)`` and an
    isotropic Gaussian of std ``anchor_std`` for ``c``. :func:`posterior_step` is one step,
    :func:`motion_posterior_covariance` the whole recursion, :func:`motion_change_crlb`
    maps the state bound to the predicted change ``|x - q| - |x|`` (the neighbour held
    where it is now, as the toolkit's truth is).

The bound holds for every estimator of the change whose error is unbiased in the Bayesian
sense (the van Trees inequality); estimators with a bias that depends on the geometry can
fall below it, as for the static bounds of :mod:`ephemeral.bounds`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from ephemeral.bounds import posterior_change_crlb
from ephemeral.errors import ShapeError, as_float_array, check_finite

__all__ = [
    "NeighbourMotion",
    "motion_change_crlb",
    "motion_posterior_covariance",
    "posterior_step",
    "range_rows",
    "sample_offsets",
]

FloatArray = NDArray[np.float64]
N_STATE = 9  # (y, v, c), three axes each


@dataclass(frozen=True)
class NeighbourMotion:
    """The stochastic motion of a neighbour about its home point (see the module docstring).

    Attributes
    ----------
    tau : float
        Velocity correlation (damping) time, s, > 0.
    sigma_v : float
        Stationary std of each velocity axis, m/s, >= 0.
    omega : float
        Natural frequency of the pull towards the home point, rad/s, >= 0 (0: an
        Ornstein-Uhlenbeck velocity, the offset drifts).
    anchor_std : float
        Prior std of each axis of the home point, m, > 0 (the information about where the
        neighbour is that precedes any reading).

    Raises
    ------
    ValueError
        A value outside its range.

    Examples
    --------
    >>> m = NeighbourMotion(tau=0.5, sigma_v=0.2, omega=1.0)
    >>> F, Q = m.discrete(0.02)
    >>> F.shape, Q.shape
    ((9, 9), (9, 9))
    """

    tau: float = 0.5
    sigma_v: float = 0.25
    omega: float = 1.0
    anchor_std: float = 3.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.tau) and self.tau > 0.0):
            raise ValueError(f"tau must be finite and > 0 (s), got {self.tau!r}")
        if not (np.isfinite(self.sigma_v) and self.sigma_v >= 0.0):
            raise ValueError(f"sigma_v must be finite and >= 0 (m/s), got {self.sigma_v!r}")
        if not (np.isfinite(self.omega) and self.omega >= 0.0):
            raise ValueError(f"omega must be finite and >= 0 (rad/s), got {self.omega!r}")
        if not (np.isfinite(self.anchor_std) and self.anchor_std > 0.0):
            raise ValueError(f"anchor_std must be finite and > 0 (m), got {self.anchor_std!r}")

    def axis_discrete(self, dt: float) -> tuple[FloatArray, FloatArray]:
        """Exact transition ``F`` (2, 2) and noise covariance ``Q`` (2, 2) of one axis's
        ``(y, v)`` over ``dt`` s (Van Loan's matrix exponential).

        Raises
        ------
        ValueError
            For ``dt`` not finite and > 0.
        """
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be finite and > 0 (s), got {dt!r}")
        A = np.array([[0.0, 1.0], [-self.omega**2, -1.0 / self.tau]])
        GG = np.array([[0.0, 0.0], [0.0, 2.0 * self.sigma_v**2 / self.tau]])
        M = np.zeros((4, 4))
        M[:2, :2], M[:2, 2:], M[2:, 2:] = -A, GG, A.T
        E = scipy.linalg.expm(M * dt)
        F = E[2:, 2:].T
        Q = F @ E[:2, 2:]
        return np.asarray(F), np.asarray(0.5 * (Q + Q.T))

    def discrete(self, dt: float) -> tuple[FloatArray, FloatArray]:
        """Transition ``F`` (9, 9) and noise covariance ``Q`` (9, 9) of ``(y, v, c)`` over
        ``dt`` s (the home point does not move)."""
        F2, Q2 = self.axis_discrete(dt)
        F = np.eye(N_STATE)
        Q = np.zeros((N_STATE, N_STATE))
        F[:6, :6] = np.kron(F2, np.eye(3))
        Q[:6, :6] = np.kron(Q2, np.eye(3))
        return F, Q

    def axis_stationary(self) -> FloatArray:
        """Stationary covariance (2, 2) of one axis's ``(y, v)``; ``var y = 0`` when
        ``omega = 0`` (the offset is counted from the start point, which is the home)."""
        var_y = self.sigma_v**2 / self.omega**2 if self.omega > 0.0 else 0.0
        return np.diag([var_y, self.sigma_v**2])

    def prior_covariance(self) -> FloatArray:
        """(9, 9) prior covariance of ``(y, v, c)``: the stationary law and the home's prior."""
        S = self.axis_stationary()
        return np.asarray(
            scipy.linalg.block_diag(np.kron(S, np.eye(3)), self.anchor_std**2 * np.eye(3))
        )


def sample_offsets(
    rng: np.random.Generator, model: NeighbourMotion, dt: float, n_steps: int,
    shape: tuple[int, ...],
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """Draw offset and velocity paths of the exact discrete model, started in its stationary law.

    Parameters
    ----------
    rng : numpy.random.Generator
    model : NeighbourMotion
    dt : float
        Step, s, > 0.
    n_steps : int
        Number of samples, >= 1 (sample n at time n dt).
    shape : tuple of int
        Batch shape (e.g. (B, K) agents and neighbours).

    Returns
    -------
    y, v : ndarray, shape ``(n_steps, *shape, 3)``
        Offsets from the home point (m) and velocities (m/s), world axes.

    Raises
    ------
    ValueError
        For ``n_steps < 1`` or a bad ``dt``.

    Examples
    --------
    >>> y, v = sample_offsets(np.random.default_rng(0), NeighbourMotion(), 0.02, 5, (2,))
    >>> y.shape
    (5, 2, 3)
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    F2, Q2 = model.axis_discrete(dt)
    L0 = np.sqrt(np.diag(model.axis_stationary()))  # the stationary law is diagonal
    LQ = np.linalg.cholesky(Q2 + 1e-30 * np.eye(2))
    s = rng.normal(size=(*shape, 3, 2)) * L0
    out = np.empty((n_steps, *shape, 3, 2))
    out[0] = s
    for n in range(1, n_steps):
        s = s @ F2.T + rng.normal(size=s.shape) @ LQ.T
        out[n] = s
    return np.asarray(out[..., 0]), np.asarray(out[..., 1])


def range_rows(rel: ArrayLike) -> FloatArray:
    """Measurement rows ``(e, 0, e)`` (..., 9) of a range reading at relative positions
    ``rel`` (..., 3), neighbour minus self, m.

    Raises
    ------
    ValueError
        A relative position of zero (the range's gradient is not defined).
    """
    r = as_float_array("rel", rel)
    if r.ndim < 1 or r.shape[-1] != 3:
        raise ShapeError(f"rel must have shape (..., 3), found {r.shape}")
    d = np.linalg.norm(r, axis=-1, keepdims=True)
    if np.any(d == 0.0):
        raise ValueError("a reading coincides with the neighbour (range 0)")
    e = r / d
    return np.concatenate([e, np.zeros_like(e), e], axis=-1)


def posterior_step(
    P: FloatArray, F: FloatArray | None, Q: FloatArray | None, H: FloatArray,
    r2: FloatArray | float,
    observed: NDArray[np.bool_] | None = None,
) -> FloatArray:  # fmt: skip
    """One step of the posterior bound: predict with ``(F, Q)`` (skipped when None), then
    the information of one scalar reading per batch entry.

    Parameters
    ----------
    P : ndarray, shape (..., n, n)
        Bound (error covariance) after the previous reading.
    F, Q : ndarray, shape (n, n), or None
        Transition and process-noise covariance; None at the first reading.
    H : ndarray, shape (..., n)
        Measurement row of this reading.
    r2 : ndarray, broadcastable to (...)
        Measurement noise variance, > 0.
    observed : ndarray of bool, broadcastable to (...), optional
        Entries whose reading is used (default all); the others are only predicted.

    Returns
    -------
    ndarray, shape (..., n, n)
    """
    if F is not None and Q is not None:
        P = F @ P @ F.T + Q
    PH = np.einsum("...ij,...j->...i", P, H)
    S = np.einsum("...i,...i->...", H, PH) + r2
    upd = P - np.einsum("...i,...j->...ij", PH, PH) / S[..., None, None]
    if observed is not None:
        upd = np.where(np.asarray(observed)[..., None, None], upd, P)
    return np.asarray(0.5 * (upd + np.swapaxes(upd, -1, -2)), dtype=np.float64)


def motion_posterior_covariance(
    rel: ArrayLike, dt: float, sigma: ArrayLike, model: NeighbourMotion,
    observed: ArrayLike | None = None,
) -> FloatArray:  # fmt: skip
    """Posterior CRLB (a covariance) of ``(y, v, c)`` after the last of T readings.

    Parameters
    ----------
    rel : array_like, shape (T, ..., 3)
        True relative positions neighbour minus self at the readings, m.
    dt : float
        Time between readings, s, > 0.
    sigma : array_like, broadcastable to (...)
        Range noise std, m, > 0.
    model : NeighbourMotion
    observed : array_like of bool, shape (T, ...), optional
        Which readings are used (default all).

    Returns
    -------
    ndarray, shape (..., 9, 9)
        Lower bound on the error covariance of ``(y_T, v_T, c)`` (m^2, m^2/s, m^2/s^2).

    Raises
    ------
    ShapeError
        If the shapes do not fit.
    ValueError
        For a bad ``dt`` or ``sigma``, or a reading at the neighbour's position.

    Examples
    --------
    A neighbour that does not move (``sigma_v = 0``), 50 readings along x: the bound on x
    is ``0.01 / 50`` (m^2), as for a static point.

    >>> rel = np.tile([[2.0, 0.0, 0.0]], (50, 1))
    >>> P = motion_posterior_covariance(rel, 0.02, 0.1, NeighbourMotion(sigma_v=0.0))
    >>> round(float(P[6, 6]), 6)
    0.0002
    """
    r = as_float_array("rel", rel)
    if r.ndim < 2 or r.shape[-1] != 3:
        raise ShapeError(f"rel must have shape (T, ..., 3), found {r.shape}")
    check_finite("rel", r)
    s = as_float_array("sigma", sigma)
    if not np.all(np.isfinite(s) & (s > 0.0)):
        raise ValueError("sigma must be finite and > 0 (m)")
    batch = r.shape[1:-1]
    obs = np.ones(r.shape[:-1], dtype=bool) if observed is None else np.asarray(observed)
    if obs.shape != r.shape[:-1]:
        raise ShapeError(f"observed must have shape {r.shape[:-1]}, found {obs.shape}")
    F, Q = model.discrete(dt)
    r2 = np.broadcast_to(s, batch) ** 2
    H = range_rows(r)
    P = np.broadcast_to(model.prior_covariance(), (*batch, N_STATE, N_STATE)).copy()
    for n in range(r.shape[0]):
        P = posterior_step(P, F if n else None, Q if n else None, H[n], r2, obs[n])
    return P


def motion_change_crlb(P_state: ArrayLike, rel: ArrayLike, q: ArrayLike) -> FloatArray:
    """Bound on the variance of the predicted change ``|x - q| - |x|`` from a bound on
    ``(y, v, c)`` (:func:`motion_posterior_covariance`), ``x = y + c``.

    Parameters
    ----------
    P_state : array_like, shape (..., 9, 9)
        State bound, m^2 ...
    rel : array_like, shape (..., 3)
        True relative position neighbour minus self now, m.
    q : array_like, shape (C, 3)
        Candidate displacements, m.

    Returns
    -------
    ndarray, shape (..., C)
        Variance bound, m^2.

    Examples
    --------
    Only ``x = y + c`` matters: a bound split between offset and home adds up.

    >>> P = np.zeros((9, 9)); P[0, 0] = P[6, 6] = 0.005
    >>> P[1, 1] = P[2, 2] = P[7, 7] = P[8, 8] = 0.005
    >>> v = motion_change_crlb(P, [2.0, 0.0, 0.0], [[0.0, 0.4, 0.0]])
    >>> bool(np.isclose(v[0], 0.01 * (2 - 2 * 2 / np.hypot(2, 0.4))))
    True
    """
    Pa = as_float_array("P_state", P_state)
    if Pa.ndim < 2 or Pa.shape[-2:] != (N_STATE, N_STATE):
        raise ShapeError(f"P_state must have shape (..., 9, 9), found {Pa.shape}")
    T = np.zeros((3, N_STATE))
    T[:, :3] = np.eye(3)
    T[:, 6:] = np.eye(3)
    Px = np.einsum("ai,...ij,bj->...ab", T, Pa, T)
    return posterior_change_crlb(Px, rel, q)
