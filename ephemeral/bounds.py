"""Cramer-Rao bounds of the range-change prediction (the yardstick for seed Eq. 11).

The decision asks, for a candidate own displacement ``q`` (m), by how much the range to a
neighbour changes. For a neighbour at ``x`` and the agent at ``p`` (one common frame, m) the
answer is

    h(x) = |x - p - q| - |x - p|.

Every estimator of the toolkit predicts ``h`` from range readings ``r_k = |x_k - p_k| + v_k``
(``v_k ~ N(0, sigma^2)`` independent) taken at known own positions ``p_k``. The bounds here
are those of that estimation problem, not of any estimator's own model:

Static neighbour (``x_k = x`` unknown, no prior)
    The Fisher information of ``x`` is ``J = sum_k e_k e_k^T / sigma^2`` with ``e_k`` the unit
    line of sight ``(x - p_k) / |x - p_k|``, and any unbiased estimator of ``h`` has variance
    at least ``grad_h^T J^+ grad_h`` with ``grad_h = e(x - p - q) - e(x - p)``
    (:func:`static_change_crlb`). Which readings enter the sum is the caller's choice: the
    readings one estimator uses (for M/P with difference rows: the end points of its three
    windows), all readings inside those windows, or the whole history.

Moving neighbour (constant velocity, white acceleration)
    The state is the relative position and the neighbour's velocity; the posterior (Bayesian)
    bound of a linear motion model with additive Gaussian noise and a nonlinear measurement
    is the Kalman covariance recursion with the measurement Jacobian taken on the true
    trajectory (Tichavsky, Muravchik and Nehorai, 1998). :func:`cv_posterior_covariance`
    runs it; :func:`posterior_change_crlb` maps it to ``h``.

The bounds hold for unbiased estimators. An estimator with a bias (every estimator linear
in ``q`` has the candidates' own curvature as bias, and "predict zero" is all bias) can fall
below them; that is a property of the bound, not a violation.

Arrays are batched over any leading axes ``...``; shapes are stated per function. All
functions are pure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import ShapeError, as_float_array, check_finite

__all__ = [
    "CVModel",
    "change_gradient",
    "cv_posterior_covariance",
    "information_quadratic",
    "posterior_change_crlb",
    "range_fisher",
    "static_change_crlb",
]

FloatArray = NDArray[np.float64]
_EIG_RTOL = 1e-10  # eigenvalues below this fraction of the largest count as unobserved


def _unit(v: FloatArray) -> FloatArray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n == 0.0):
        raise ValueError("a reading or candidate position coincides with the neighbour (range 0)")
    return np.asarray(v / n, dtype=np.float64)


def _check_last(name: str, a: FloatArray, n: int) -> None:
    if a.ndim < 1 or a.shape[-1] != n:
        raise ShapeError(f"{name} must have shape (..., {n}), found {a.shape}")


def range_fisher(
    x: ArrayLike, positions: ArrayLike, sigma: ArrayLike, weights: ArrayLike | None = None
) -> FloatArray:
    """Fisher information of a static point from range readings: ``sum_k w_k e_k e_k^T / s^2``.

    Parameters
    ----------
    x : array_like, shape (..., 3)
        Position of the neighbour, m.
    positions : array_like, shape (..., N, 3)
        Own positions at which the N readings were taken, m (same frame as ``x``).
    sigma : array_like, broadcastable to (...)
        Range noise std, m, > 0.
    weights : array_like, shape (..., N), optional
        Multiplicity of each reading (0 leaves it out, 2 counts it twice); default 1.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Information matrix, 1/m^2.

    Raises
    ------
    ShapeError
        If the shapes do not fit.
    ValueError
        For a non-positive or non-finite ``sigma``, negative weights, or a reading taken at
        the neighbour's position.

    Examples
    --------
    >>> J = range_fisher([0.0, 0.0, 0.0], -2.0 * np.eye(3), 0.1)
    >>> np.allclose(J, 100.0 * np.eye(3))
    True
    """
    xa = as_float_array("x", x)
    pa = as_float_array("positions", positions)
    _check_last("x", xa, 3)
    _check_last("positions", pa, 3)
    if pa.ndim < 2:
        raise ShapeError(f"positions must have shape (..., N, 3), found {pa.shape}")
    s = as_float_array("sigma", sigma)
    if not np.all(np.isfinite(s) & (s > 0.0)):
        raise ValueError("sigma must be finite and > 0 (m)")
    e = _unit(xa[..., None, :] - pa)  # (..., N, 3)
    w = np.ones(e.shape[:-1]) if weights is None else as_float_array("weights", weights)
    if w.shape != e.shape[:-1]:
        raise ShapeError(f"weights must have shape {e.shape[:-1]}, found {w.shape}")
    if np.any(~np.isfinite(w) | (w < 0.0)):
        raise ValueError("weights must be finite and >= 0")
    G = np.einsum("...n,...ni,...nj->...ij", w, e, e)
    return np.asarray(G / (s[..., None, None] ** 2), dtype=np.float64)


def change_gradient(x: ArrayLike, p: ArrayLike, q: ArrayLike) -> FloatArray:
    """Gradient of ``h(x) = |x - p - q| - |x - p|`` with respect to the neighbour position x.

    Parameters
    ----------
    x : array_like, shape (..., 3)
        Neighbour position, m.
    p : array_like, shape (..., 3)
        Current own position, m.
    q : array_like, shape (C, 3)
        Candidate own displacements, m.

    Returns
    -------
    ndarray, shape (..., C, 3)
        ``e(x - p - q) - e(x - p)`` (dimensionless), ``e(v) = v / |v|``.

    Examples
    --------
    Moving along the line of sight leaves the direction, hence the change, unchanged:

    >>> change_gradient([3.0, 0.0, 0.0], [0.0, 0.0, 0.0], [[1.0, 0.0, 0.0]]).tolist()
    [[0.0, 0.0, 0.0]]
    """
    xa, pa, qa = (as_float_array(n, v) for n, v in (("x", x), ("p", p), ("q", q)))
    for name, a in (("x", xa), ("p", pa), ("q", qa)):
        _check_last(name, a, 3)
    if qa.ndim != 2:
        raise ShapeError(f"q must have shape (C, 3), found {qa.shape}")
    rel = np.broadcast_to(xa - pa, np.broadcast_shapes(xa.shape, pa.shape))
    after = _unit(rel[..., None, :] - qa)
    return np.asarray(after - _unit(rel)[..., None, :], dtype=np.float64)


def information_quadratic(J: ArrayLike, g: ArrayLike) -> FloatArray:
    """``g^T J^+ g`` for each vector g, infinite where g leaves the observed subspace.

    Parameters
    ----------
    J : array_like, shape (..., n, n)
        Symmetric positive semi-definite information matrices.
    g : array_like, shape (..., C, n)
        Gradients of the quantity of interest.

    Returns
    -------
    ndarray, shape (..., C)
        The bound on the variance. Eigenvalues below ``1e-10`` times the largest are treated
        as zero; a component of g along them (relative size above ``1e-6``) gives ``inf``:
        the quantity is not identifiable from those readings. ``J = 0`` with ``g = 0`` gives 0.

    Examples
    --------
    >>> float(information_quadratic(np.diag([4.0, 1.0, 0.0]), [[1.0, 1.0, 0.0]])[0])
    1.25
    >>> float(information_quadratic(np.diag([4.0, 1.0, 0.0]), [[0.0, 0.0, 1.0]])[0])
    inf
    """
    Ja = as_float_array("J", J)
    ga = as_float_array("g", g)
    if Ja.ndim < 2 or Ja.shape[-1] != Ja.shape[-2]:
        raise ShapeError(f"J must have shape (..., n, n), found {Ja.shape}")
    if ga.ndim < 2 or ga.shape[-1] != Ja.shape[-1]:
        raise ShapeError(f"g must have shape (..., C, {Ja.shape[-1]}), found {ga.shape}")
    check_finite("J", Ja)
    lam, V = np.linalg.eigh(0.5 * (Ja + np.swapaxes(Ja, -1, -2)))
    top = np.max(np.abs(lam), axis=-1, keepdims=True)
    observed = lam > _EIG_RTOL * np.where(top > 0, top, 1.0)
    comp = np.einsum("...ji,...cj->...ci", V, ga)  # (..., C, n): g in the eigenbasis
    inv = np.where(observed, 1.0 / np.where(observed, lam, 1.0), 0.0)[..., None, :]
    quad = np.sum(comp**2 * inv, axis=-1)
    g2 = np.sum(ga**2, axis=-1)
    lost = np.sum(np.where(observed[..., None, :], 0.0, comp**2), axis=-1)
    return np.asarray(np.where(lost > 1e-12 * np.maximum(g2, 1e-300), np.inf, quad))


def static_change_crlb(
    x: ArrayLike,
    positions: ArrayLike,
    p: ArrayLike,
    q: ArrayLike,
    sigma: ArrayLike,
    weights: ArrayLike | None = None,
) -> FloatArray:
    """CRLB of the predicted range change for a static neighbour from the given readings.

    ``grad_h^T J^+ grad_h`` with ``J`` from :func:`range_fisher` and ``grad_h`` from
    :func:`change_gradient`.

    Parameters
    ----------
    x : array_like, shape (..., 3)
        True neighbour position, m.
    positions : array_like, shape (..., N, 3)
        Own positions of the readings, m.
    p : array_like, shape (..., 3)
        Own position at which the change is predicted, m.
    q : array_like, shape (C, 3)
        Candidate displacements, m.
    sigma : array_like, broadcastable to (...)
        Range noise std, m, > 0.
    weights : array_like, shape (..., N), optional
        Multiplicity of each reading.

    Returns
    -------
    ndarray, shape (..., C)
        Variance bound, m^2 (``inf`` where the readings do not determine ``h``).

    Examples
    --------
    Readings along the three axes, a step of 0.4 m across the first line of sight at 2 m:

    >>> v = static_change_crlb([0.0, 0, 0], -2.0 * np.eye(3), [-2.0, 0, 0], [[0, 0.4, 0]], 0.1)
    >>> bool(np.isclose(v[0], 0.01 * (2 - 2 * 2 / np.hypot(2, 0.4))))
    True
    """
    J = range_fisher(x, positions, sigma, weights)
    g = change_gradient(x, p, q)
    return information_quadratic(J, g)


@dataclass(frozen=True)
class CVModel:
    """Constant-velocity neighbour in the agent's frame, for the posterior bound.

    The state is ``(x, v)``: relative position neighbour minus self (m) and the neighbour's
    velocity (m/s). Between readings ``dt`` apart, ``x <- x + v dt - du`` (``du`` the agent's
    own known displacement, which does not change the information) and ``v`` takes a white
    acceleration of spectral density ``accel_density`` per axis.

    Attributes
    ----------
    accel_density : float
        White acceleration spectral density per axis, m^2/s^3, >= 0. 0 means a neighbour
        that moves exactly at constant velocity.
    prior_pos_std : float
        Prior std of each relative position axis, m, > 0.
    prior_vel_std : float
        Prior std of each velocity axis, m/s, >= 0 (0: the velocity is known, e.g. a static
        neighbour).
    """

    accel_density: float = 0.0
    prior_pos_std: float = 3.0
    prior_vel_std: float = 0.5

    def __post_init__(self) -> None:
        if not (np.isfinite(self.accel_density) and self.accel_density >= 0.0):
            raise ValueError(
                f"accel_density must be finite and >= 0 (m^2/s^3), got {self.accel_density!r}"
            )
        if not (np.isfinite(self.prior_pos_std) and self.prior_pos_std > 0.0):
            raise ValueError(
                f"prior_pos_std must be finite and > 0 (m), got {self.prior_pos_std!r}"
            )
        if not (np.isfinite(self.prior_vel_std) and self.prior_vel_std >= 0.0):
            raise ValueError(
                f"prior_vel_std must be finite and >= 0 (m/s), got {self.prior_vel_std!r}"
            )

    def process_covariance(self, dt: float) -> FloatArray:
        """(6, 6) covariance of the state increment over ``dt`` s (white-acceleration CV)."""
        q = self.accel_density
        blk = np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]]) * q
        return np.asarray(np.kron(blk, np.eye(3)), dtype=np.float64)

    def prior_covariance(self) -> FloatArray:
        """(6, 6) prior covariance of ``(x, v)``."""
        return np.diag([self.prior_pos_std**2] * 3 + [self.prior_vel_std**2] * 3)


def cv_posterior_covariance(
    rel: ArrayLike,
    dt: float,
    sigma: ArrayLike,
    model: CVModel,
    observed: ArrayLike | None = None,
) -> FloatArray:
    """Posterior CRLB (as a covariance) of ``(x, v)`` after the last of T readings.

    Linear motion with additive Gaussian noise and the range measurement ``|x| + v``: the
    Bayesian information recursion reduces to the Kalman covariance recursion with the
    measurement row ``H_n = (x_n / |x_n|, 0)`` evaluated at the true relative position
    ``x_n`` (Tichavsky et al. 1998, the linear-dynamics case). Each reading is a scalar
    update, so a singular prior (``prior_vel_std = 0``) is allowed.

    Parameters
    ----------
    rel : array_like, shape (T, ..., 3)
        True relative positions neighbour minus self at the readings, m.
    dt : float
        Time between readings, s, > 0.
    sigma : array_like, broadcastable to (...)
        Range noise std, m, > 0.
    model : CVModel
    observed : array_like of bool, shape (T, ...), optional
        Which readings are used (default all); unused ones only advance the motion model.

    Returns
    -------
    ndarray, shape (..., 6, 6)
        Lower bound on the error covariance of ``(x_T, v_T)`` (m^2, m^2/s, m^2/s^2).

    Examples
    --------
    >>> rel = np.tile([[2.0, 0.0, 0.0]], (50, 1))
    >>> P = cv_posterior_covariance(rel, 0.02, 0.1, CVModel(prior_vel_std=0.0))
    >>> round(float(P[0, 0]), 6)  # 50 readings along x: 0.01 / 50, nearly
    0.0002
    """
    r = as_float_array("rel", rel)
    if r.ndim < 2 or r.shape[-1] != 3:
        raise ShapeError(f"rel must have shape (T, ..., 3), found {r.shape}")
    check_finite("rel", r)
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be finite and > 0 (s), got {dt!r}")
    s = as_float_array("sigma", sigma)
    if not np.all(np.isfinite(s) & (s > 0.0)):
        raise ValueError("sigma must be finite and > 0 (m)")
    batch = r.shape[1:-1]
    obs = np.ones(r.shape[:-1], dtype=bool) if observed is None else np.asarray(observed)
    if obs.shape != r.shape[:-1]:
        raise ShapeError(f"observed must have shape {r.shape[:-1]}, found {obs.shape}")
    r2 = np.broadcast_to(s, batch) ** 2
    F = np.eye(6)
    F[:3, 3:] = dt * np.eye(3)
    Q = model.process_covariance(dt)
    P = np.broadcast_to(model.prior_covariance(), (*batch, 6, 6)).copy()
    H = np.zeros((*batch, 6))
    for n in range(r.shape[0]):
        if n > 0:
            P = F @ P @ F.T + Q
        H[..., :3] = _unit(r[n])
        PH = np.einsum("...ij,...j->...i", P, H)
        S = np.einsum("...i,...i->...", H, PH) + r2
        upd = P - np.einsum("...i,...j->...ij", PH, PH) / S[..., None, None]
        P = np.where(obs[n][..., None, None], upd, P)
        P = 0.5 * (P + np.swapaxes(P, -1, -2))
    return np.asarray(P, dtype=np.float64)


def posterior_change_crlb(P_state: ArrayLike, rel: ArrayLike, q: ArrayLike) -> FloatArray:
    """Bound on the variance of the predicted change ``|x - q| - |x|`` from a state bound.

    Parameters
    ----------
    P_state : array_like, shape (..., n, n), n >= 3
        Bound on the error covariance whose first three components are the relative
        position (e.g. :func:`cv_posterior_covariance`), m^2.
    rel : array_like, shape (..., 3)
        True relative position neighbour minus self now, m.
    q : array_like, shape (C, 3)
        Candidate displacements, m.

    Returns
    -------
    ndarray, shape (..., C)
        ``g^T P_xx g`` with ``g = e(x - q) - e(x)``, m^2.

    Examples
    --------
    >>> P = np.diag([0.01, 0.01, 0.01, 1.0, 1.0, 1.0])
    >>> v = posterior_change_crlb(P, [2.0, 0.0, 0.0], [[0.0, 0.4, 0.0]])
    >>> bool(np.isclose(v[0], 0.01 * (2 - 2 * 2 / np.hypot(2, 0.4))))
    True
    """
    Pa = as_float_array("P_state", P_state)
    if Pa.ndim < 2 or Pa.shape[-1] < 3 or Pa.shape[-1] != Pa.shape[-2]:
        raise ShapeError(f"P_state must have shape (..., n, n) with n >= 3, found {Pa.shape}")
    g = change_gradient(rel, np.zeros(3), q)
    Pxx = Pa[..., :3, :3]
    return np.asarray(np.einsum("...ci,...ij,...cj->...c", g, Pxx, g), dtype=np.float64)
