"""Internal: the estimator's pre-checked fast paths. Not part of the API.

Callers must have validated their inputs: :func:`predict_checked` is
:func:`ephemeral.estimator.predict` for finite float candidates of a valid shape, and
:func:`basis_inverse` the closed-form ``M^-1`` that the prediction and the predictors built on
the basis share (compiled with numba when installed, :mod:`ephemeral.estimator._predict_kernel`;
:func:`basis_inverse_numpy` is the array form, with the same bits).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ephemeral.estimator import _predict_kernel
from ephemeral.estimator.state import EstimatorState

__all__ = ["basis_inverse", "basis_inverse_numpy", "predict_checked"]

_Array = NDArray[np.float64]

_NEXT = np.array([1, 2, 0])  # i + 1 (mod 3)
_AFTER = np.array([2, 0, 1])  # i + 2 (mod 3)


def _flat(rows: NDArray[np.intp], cols: NDArray[np.intp]) -> NDArray[np.intp]:
    """Indices into a flattened 3 x 3 matrix of the entries ``[rows[i], cols[j]]``, (9,)."""
    return np.asarray((rows[:, None] * 3 + cols[None, :]).ravel(), dtype=np.intp)


# the four cofactor terms as one gather each (one index op instead of two per term)
_NN, _AA = _flat(_NEXT, _NEXT), _flat(_AFTER, _AFTER)
_NA, _AN = _flat(_NEXT, _AFTER), _flat(_AFTER, _NEXT)


def basis_inverse(state: EstimatorState) -> tuple[_Array, NDArray[np.bool_]]:
    """``M^-1`` by cofactors (B, 3, 3), NaN where unusable, and the usable mask (B,).

    Compiled (:mod:`ephemeral.estimator._predict_kernel`) when numba is installed and B > 1,
    else :func:`basis_inverse_numpy`; the two give the same bits. (For B = 1 ``numpy.einsum``
    sums the three terms of ``det M`` in another order, so that case keeps the array form.)
    """
    M = state.M
    b = M.shape[0]
    if b < 2 or not _predict_kernel.NUMBA_AVAILABLE:
        return basis_inverse_numpy(state)
    inv = np.empty((b, 3, 3))
    usable = np.empty(b, dtype=np.bool_)
    ready = np.ascontiguousarray(state.ready, dtype=np.bool_)
    _predict_kernel.get_kernel()(np.ascontiguousarray(M), ready, inv, usable)
    return inv, usable


def basis_inverse_numpy(state: EstimatorState) -> tuple[_Array, NDArray[np.bool_]]:
    """``M^-1`` by cofactors (B, 3, 3), NaN where unusable, and the usable mask (B,): arrays.

    Cofactor ``C_ij = M_{i+1,j+1} M_{i+2,j+2} - M_{i+1,j+2} M_{i+2,j+1}`` (indices mod 3),
    ``det M = sum_j M_0j C_0j`` and ``M^-1 = C^T / det M``. Usable means ready and
    ``det M != 0``. For 3 x 3 matrices this batched closed form avoids one LAPACK call per
    agent (several times faster for hundreds of agents) and agrees with an LU solve to a few
    ``eps * cond(M)``.
    """
    M = state.M
    flat = M.reshape(M.shape[0], 9)
    shape = M.shape
    nn = flat[:, _NN].reshape(shape)  # M[:, i + 1, j + 1]
    aa = flat[:, _AA].reshape(shape)
    na = flat[:, _NA].reshape(shape)
    an = flat[:, _AN].reshape(shape)
    cof = nn * aa - na * an
    det = np.einsum("bj,bj->b", M[:, 0], cof[:, 0])
    usable = state.ready & (det != 0.0)
    inv = np.swapaxes(cof, 1, 2) / np.where(usable, det, 1.0)[:, None, None]
    return np.where(usable[:, None, None], inv, np.nan), usable


def predict_checked(state: EstimatorState, u_arr: _Array) -> _Array:
    """:func:`~ephemeral.estimator.predict` for finite float candidates of a valid shape
    (checked by the caller)."""
    inv, _ = basis_inverse(state)  # NaN for agents that cannot predict
    W = np.matmul(inv, state.P)  # (B, 3, K) = M^-1 P
    return np.asarray(np.matmul(u_arr, W), dtype=np.float64)
