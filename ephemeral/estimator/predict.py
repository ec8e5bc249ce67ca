"""Exploitation of the seed's Sec. 2.3: predicted range changes by the basis transform
(Eqs. 10-11) and their first-order covariance."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.estimator._fastpath import basis_inverse, predict_checked
from ephemeral.estimator._kernels import checked_candidates, range_noise_cov
from ephemeral.estimator.state import EstimatorState

__all__ = ["predict", "predict_covariance"]

_Array = NDArray[np.float64]


def predict(state: EstimatorState, U: ArrayLike) -> _Array:
    """Predicted range changes for candidate displacements (seed Eqs. 10-11).

    Solves ``U = lambda M`` (Eq. 10) and returns ``lambda P`` (Eq. 11) as ``U (M^-1 P)``:
    one closed-form 3 x 3 inverse per agent (cofactors), then a matrix product over all
    candidates. A NaN entry of column j of P makes channel j NaN for every candidate (the
    other channels are not affected).

    Parameters
    ----------
    state : EstimatorState
    U : (C, 3) or (B, C, 3) array_like
        Candidate displacements (m, odometry frame), shared by all agents or per agent.

    Returns
    -------
    (B, C, K) ndarray
        Predicted change of each range (m); NaN for agents that are not ready (and for
        channels whose P column holds NaN).

    Examples
    --------
    >>> import numpy as np
    >>> from ephemeral.estimator import EstimatorParams, init_state, observe
    >>> p = EstimatorParams()
    >>> s = init_state(1, 1)
    >>> s, _ = observe(s, p, 0.0, [[5.0]], np.zeros((1, 3)))
    >>> for i, e in enumerate(np.eye(3)):
    ...     s, _ = observe(s, p, 0.1 * (i + 1), [[5.0 - 0.4 * (i + 1)]], [0.4 * e])
    >>> predict(s, [[1.0, 1.0, 0.0]]).round(6).tolist()
    [[[-2.0]]]
    """
    return predict_checked(state, checked_candidates(state, U))


def predict_covariance(
    state: EstimatorState, U: ArrayLike, sigma_range: float, sigma_disp: float = 0.0
) -> _Array:
    """First-order variance of each predicted range change (Eq. 11).

    Derivation. The prediction is ``d = lambda P_{.j}`` with ``lambda = u M^-1``.

    (a) Range noise. Every reading carries independent noise of std ``sigma_range``. Row k
    of P is a linear combination of the readings of its window; for the difference of Eqs.
    4-5 the weights are ``-1/s_k`` and ``+1/s_k`` (``s_k = |u|`` of that move), giving
    variance ``2 sigma^2 / s_k^2``; for the lsq slope the variance is ``sigma^2 / S_xx``.
    Consecutive windows share a reading (the snapshot of a window is the last reading of the
    previous one), so rows a and b are correlated with covariance ``sigma^2 w_end,a w_start,b``
    when a's last reading is b's first. With the resulting 3 x 3 covariance ``S_j`` of column
    j of P, ``Var_a = lambda S_j lambda^T``.

    (b) Displacement error. The displacement of window k is measured with independent
    isotropic error ``e_k ~ N(0, sigma_disp^2 I)``. For a locally linear field
    ``P_k = (M_k - e_k / s_k) . g_j`` with ``g_j`` the range gradient, so the estimate
    ``W = M^-1 P`` carries the first-order error ``-M^-1 E W`` with ``E_k = e_k / s_k``, and
    the prediction error is ``-sum_k lambda_k (e_k . w_j) / s_k`` with ``w_j = W_{.j}``. Its
    variance is ``Var_b = sigma_disp^2 |w_j|^2 sum_k lambda_k^2 / s_k^2``.

    The result is ``Var_a + Var_b`` (the two sources are independent). First order: valid
    while ``sigma_disp / s_k`` is small compared with the smallest singular value of M.

    Parameters
    ----------
    state : EstimatorState
    U : (C, 3) or (B, C, 3) array_like
        Candidate displacements (m, odometry frame).
    sigma_range : float
        Standard deviation of each range reading (m), >= 0.
    sigma_disp : float, optional
        Standard deviation of each axis of a window's displacement error (m), >= 0.

    Returns
    -------
    (B, C, K) ndarray
        Variance (m^2) of each predicted range change; NaN where :func:`predict` is NaN.

    Examples
    --------
    >>> import numpy as np
    >>> from ephemeral.estimator import EstimatorParams, init_state, observe
    >>> p = EstimatorParams()
    >>> s = init_state(1, 1)
    >>> s, _ = observe(s, p, 0.0, [[5.0]], np.zeros((1, 3)))
    >>> for i, e in enumerate(np.eye(3)):
    ...     s, _ = observe(s, p, 0.1 * (i + 1), [[5.0]], [0.4 * e])
    >>> float(predict_covariance(s, [[0.4, 0.0, 0.0]], 0.1)[0, 0, 0]) == 2 * 0.1**2
    True
    """
    for name, value in (("sigma_range", sigma_range), ("sigma_disp", sigma_disp)):
        if not (np.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    u_arr = checked_candidates(state, U)
    inv, usable = basis_inverse(state)
    lam = np.matmul(u_arr, inv)  # (B, C, 3): lambda = u M^-1
    with np.errstate(invalid="ignore"):
        S = range_noise_cov(state)
        var = sigma_range**2 * np.einsum("bci,bkij,bcj->bck", lam, S, lam)
        if sigma_disp > 0.0:
            W = np.matmul(inv, state.P)
            w2 = np.sum(W**2, axis=1)  # (B, K)
            lam2 = np.sum(lam**2 / state.row_len[:, None, :] ** 2, axis=2)  # (B, C)
            var = var + sigma_disp**2 * lam2[:, :, None] * w2[:, None, :]
    return np.asarray(np.where(usable[:, None, None], var, np.nan), dtype=np.float64)
