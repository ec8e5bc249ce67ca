"""Compiled inner loop of :func:`dynamics.dead_reckoning.dead_reckon` (numba backend).

The arithmetic is the same as the numpy path of ``dead_reckon``; the two are tested to agree
to 1e-9. Kept apart so that importing the package never triggers compilation.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["get_kernel"]

FloatArray = NDArray[np.float64]
_KERNEL: Any = None


def _kernel_py(
    R: FloatArray, v: FloatArray, p: FloatArray, u: FloatArray, ba: FloatArray, bg: FloatArray,
    acc: FloatArray, gyr: FloatArray, vm: FloatArray, use_vm: bool, dt: float, g: float,
) -> None:  # fmt: skip
    """Scalar loop over samples and agents (same arithmetic as the numpy path), in place."""
    n_steps, n = acc.shape[0], acc.shape[1]
    E = np.empty((3, 3))
    Rn = np.empty((3, 3))
    for i in range(n):
        for k in range(n_steps):
            x = (gyr[k, i, 0] - bg[i, 0]) * dt
            y = (gyr[k, i, 1] - bg[i, 1]) * dt
            z = (gyr[k, i, 2] - bg[i, 2]) * dt
            th2 = x * x + y * y + z * z
            th = np.sqrt(th2)
            if th < 1e-4:
                a = 1.0 - th2 / 6.0
                b = 0.5 - th2 / 24.0
            else:
                a = np.sin(th) / th
                b = (1.0 - np.cos(th)) / (th * th)
            # E = I + a K + b K^2 with K = [phi]_x
            E[0, 0] = 1.0 + b * (-(y * y) - z * z)
            E[0, 1] = -a * z + b * (x * y)
            E[0, 2] = a * y + b * (x * z)
            E[1, 0] = a * z + b * (x * y)
            E[1, 1] = 1.0 + b * (-(x * x) - z * z)
            E[1, 2] = -a * x + b * (y * z)
            E[2, 0] = -a * y + b * (x * z)
            E[2, 1] = a * x + b * (y * z)
            E[2, 2] = 1.0 + b * (-(x * x) - y * y)
            for r in range(3):
                for c in range(3):
                    Rn[r, c] = R[i, r, 0] * E[0, c] + R[i, r, 1] * E[1, c] + R[i, r, 2] * E[2, c]
            for r in range(3):
                for c in range(3):
                    R[i, r, c] = Rn[r, c]
            if use_vm:
                for r in range(3):
                    v[i, r] = (
                        R[i, r, 0] * vm[k, i, 0]
                        + R[i, r, 1] * vm[k, i, 1]
                        + (R[i, r, 2] * vm[k, i, 2])
                    )
            else:
                f0 = acc[k, i, 0] - ba[i, 0]
                f1 = acc[k, i, 1] - ba[i, 1]
                f2 = acc[k, i, 2] - ba[i, 2]
                for r in range(3):
                    a_r = R[i, r, 0] * f0 + R[i, r, 1] * f1 + R[i, r, 2] * f2
                    if r == 2:
                        a_r -= g
                    v[i, r] = v[i, r] + dt * a_r
            for r in range(3):
                p[i, r] = p[i, r] + dt * v[i, r]
                u[i, r] = u[i, r] + dt * v[i, r]


def get_kernel() -> Any:
    """Compile (once, cached on disk) and return the numba kernel."""
    global _KERNEL
    if _KERNEL is None:
        import numba

        _KERNEL = numba.njit(cache=True)(_kernel_py)
    return _KERNEL
