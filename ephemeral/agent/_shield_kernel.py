"""Moved: the shield's compiled pass is :mod:`ephemeral.shield._kernel` now (internal).

The old names still resolve here, with a :class:`DeprecationWarning` that names their home.
"""

from __future__ import annotations

from ephemeral._deprecated import moved

__getattr__ = moved(
    __name__,
    {
        name: f"ephemeral.shield._kernel:{name}"
        for name in (
            "NUMBA_AVAILABLE", "escape_py", "get_kernels", "get_tick_kernel", "inferred_py",
            "tick_py",
        )
    },
)  # fmt: skip
