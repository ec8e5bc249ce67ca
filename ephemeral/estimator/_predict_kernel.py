"""Compiled 3 x 3 basis inverse of :mod:`ephemeral.estimator.predict` (numba, optional).

:func:`inverse_py` is plain Python over the batch with the floating-point operations of the
array form in :func:`ephemeral.estimator._fastpath.basis_inverse_numpy` in the same order
(cofactor products and differences, ``det M`` summed left to right as ``numpy.einsum`` sums three
terms, one division per entry), so both give the same bits; a test compares them. The loop
calls it once per tick, where the array form spends most of its time on small-array overhead.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

__all__ = ["NUMBA_AVAILABLE", "get_kernel", "inverse_py"]

NUMBA_AVAILABLE: Final = importlib.util.find_spec("numba") is not None

_KERNEL: Any = None


def inverse_py(
    M: NDArray[np.float64],
    ready: NDArray[np.bool_],
    inv: NDArray[np.float64],
    usable: NDArray[np.bool_],
) -> None:
    """Fill ``inv`` (B, 3, 3) with ``M^-1`` by cofactors and ``usable`` (B,).

    ``usable[b]`` is ``ready[b] and det M_b != 0``; where it is False, ``inv[b]`` is NaN.
    Cofactor ``C_ij = M_{i+1,j+1} M_{i+2,j+2} - M_{i+1,j+2} M_{i+2,j+1}`` (indices mod 3)
    and ``M^-1_ij = C_ji / det M``.
    """
    cof = np.empty((3, 3))
    for b in range(M.shape[0]):
        for i in range(3):
            i1 = (i + 1) % 3
            i2 = (i + 2) % 3
            for j in range(3):
                j1 = (j + 1) % 3
                j2 = (j + 2) % 3
                cof[i, j] = M[b, i1, j1] * M[b, i2, j2] - M[b, i1, j2] * M[b, i2, j1]
        det = M[b, 0, 0] * cof[0, 0]
        det = det + M[b, 0, 1] * cof[0, 1]
        det = det + M[b, 0, 2] * cof[0, 2]
        ok = ready[b] and det != 0.0
        usable[b] = ok
        for i in range(3):
            for j in range(3):
                inv[b, i, j] = cof[j, i] / det if ok else np.nan


def get_kernel() -> Callable[..., None]:
    """Compile (once per process, cached on disk) and return the numba form of
    :func:`inverse_py`.

    Raises
    ------
    ImportError
        If numba is not installed.
    """
    global _KERNEL
    if _KERNEL is None:
        import numba

        _KERNEL = numba.njit(cache=True)(inverse_py)
    kernel: Callable[..., None] = _KERNEL
    return kernel
