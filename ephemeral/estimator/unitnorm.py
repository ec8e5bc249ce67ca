"""Unit-norm range gradients and predictions from them (linear or on the sphere).

For a static point the gradient of its range with respect to the own position is the unit
line of sight, ``g = (p - x) / |p - x|``. :func:`unit_norm_gradient` is the constrained
least-squares step that imposes ``|g| = 1`` on an unconstrained estimate;
:func:`gradient_change` predicts a candidate's range change from a gradient, either on the
tangent plane (``q . g``, seed Eq. 11 read as a gradient) or on the sphere through the
measured range. Used by :mod:`ephemeral.estimator.variants` and
:mod:`ephemeral.estimator.field`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import ShapeError, as_float_array

__all__ = ["gradient_change", "unit_norm_gradient"]

FloatArray = NDArray[np.float64]


def unit_norm_gradient(g0: ArrayLike, H: ArrayLike, iterations: int = 80) -> FloatArray:
    """The unit vector nearest to ``g0`` in the metric ``H``: argmin over ``|g| = 1`` of
    ``(g - g0)^T H (g - g0)``.

    The constrained least-squares estimate of a gradient whose norm is known to be one
    (static point: the range gradient is the unit line of sight). With the eigen-decomposition
    ``H = V diag(l) V^T`` and ``b = diag(l) V^T g0`` the stationary points are
    ``g = V b / (l - mu)``; the minimum has ``mu < min(l)``, found by bisection on
    ``sum b_i^2 / (l_i - mu)^2 = 1`` between ``min(l) - |b|`` and ``min(l)``. In the "hard
    case" (``b`` has no component along the smallest eigenvector and the equation has no
    root below ``min(l)``) the missing norm is put along that eigenvector.

    Parameters
    ----------
    g0 : array_like, shape (..., 3)
        Unconstrained estimates.
    H : array_like, shape (..., 3, 3)
        Symmetric positive semi-definite metrics (information matrices).
    iterations : int
        Bisection steps (each halves the bracket).

    Returns
    -------
    ndarray, shape (..., 3)
        Unit vectors.

    Examples
    --------
    With an isotropic metric the answer is the plain normalisation:

    >>> unit_norm_gradient([2.0, 0.0, 0.0], np.eye(3)).tolist()
    [1.0, 0.0, 0.0]
    """
    g = as_float_array("g0", g0)
    Ha = as_float_array("H", H)
    if g.shape[-1:] != (3,) or Ha.shape[-2:] != (3, 3):
        raise ShapeError(f"g0 must be (..., 3) and H (..., 3, 3), found {g.shape}, {Ha.shape}")
    lam, V = np.linalg.eigh(0.5 * (Ha + np.swapaxes(Ha, -1, -2)))
    a = np.einsum("...ji,...j->...i", V, g)
    b = lam * a
    bn = np.linalg.norm(b, axis=-1)
    lo = lam[..., 0] - bn - 1e-300
    hi = lam[..., 0].copy()
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.sum((b / (lam - mid[..., None])) ** 2, axis=-1)
        big = ~(f < 1.0)
        hi = np.where(big, mid, hi)
        lo = np.where(big, lo, mid)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(np.abs(lam - lo[..., None]) > 0, b / (lam - lo[..., None]), 0.0)
    short = np.sqrt(np.clip(1.0 - np.sum(c[..., 1:] ** 2, axis=-1), 0.0, None))
    hard = np.sum(c**2, axis=-1) < 1.0 - 1e-9
    c0 = np.where(hard, np.where(a[..., 0] < 0, -short, short), c[..., 0])
    c = np.concatenate([c0[..., None], c[..., 1:]], axis=-1)
    out = np.einsum("...ij,...j->...i", V, c)
    out = out / np.linalg.norm(out, axis=-1, keepdims=True)
    return np.asarray(out, dtype=np.float64)


def gradient_change(
    q: FloatArray, g: FloatArray, C: FloatArray, sigma: float, r: FloatArray | None = None
) -> tuple[FloatArray, FloatArray]:
    """Predicted range changes and their variance from gradients, linear or curved.

    Linear (``r`` None, seed Eq. 11 read as a gradient): ``q . g``, variance
    ``sigma^2 q^T C q``. Curved (``r`` given): for a static point the gradient of the range
    with respect to the own position is ``g = -x / |x|`` (``x`` neighbour minus self), so
    with the measured range ``r`` the neighbour is at ``x = -r g`` and the change of a move
    ``q`` is ``|r g + q| - r``; this removes the candidates' own curvature, which no
    prediction linear in ``q`` can represent. First-order variance
    ``sigma^2 (a^T C a + b^2)`` with ``a = r v / |v|``, ``b = g . v / |v| - 1``,
    ``v = r g + q`` (``C`` per unit range variance, the reading's own noise ``sigma``).

    Parameters
    ----------
    q : ndarray, shape (C, 3) or (B, C, 3)
        Candidate displacements, m.
    g : ndarray, shape (B, K, 3)
        Gradients (unit norm for the curved form).
    C : ndarray, shape (B, K, 3, 3)
        Their covariance per unit range variance.
    sigma : float
        Range noise std, m.
    r : ndarray, shape (B, K), optional
        Current ranges, m.

    Returns
    -------
    (change, variance) : ndarray, shape (B, C, K) each, m and m^2.

    Examples
    --------
    >>> g = np.array([[[-1.0, 0.0, 0.0]]])  # neighbour 2 m ahead along x
    >>> ch, _ = gradient_change(np.array([[0.0, 2.0, 0.0]]), g, np.zeros((1, 1, 3, 3)), 0.1,
    ...                         np.array([[2.0]]))
    >>> round(float(ch[0, 0, 0]), 6)  # sqrt(8) - 2
    0.828427
    """
    if r is None:
        ch = np.einsum("...ci,bki->bck", q, g)
        var = sigma**2 * np.einsum("...ci,bkij,...cj->bck", q, C, q)
        return np.asarray(ch, dtype=np.float64), np.asarray(var, dtype=np.float64)
    qb = q if q.ndim == 3 else q[None]
    v = r[:, :, None, None] * g[:, :, None, :] + qb[:, None, :, :]  # (B, K, C, 3)
    vn = np.linalg.norm(v, axis=-1)
    ch = vn - r[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        unit_v = v / vn[..., None]
    a = r[..., None, None] * unit_v
    b = np.einsum("bki,bkci->bkc", g, unit_v) - 1.0
    var = sigma**2 * (np.einsum("bkci,bkij,bkcj->bkc", a, C, a) + b**2)
    return (
        np.asarray(np.swapaxes(ch, 1, 2), dtype=np.float64),
        np.asarray(np.swapaxes(var, 1, 2), dtype=np.float64),
    )
