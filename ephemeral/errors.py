"""Exceptions and input checks shared by the whole toolkit.

Every public function validates its input before touching any state, so a rejected
call leaves objects exactly as they were.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "NotReadyError",
    "ShapeError",
    "as_float_array",
    "check_finite",
    "check_shape",
]


class ShapeError(ValueError):
    """An array argument has the wrong shape.

    The message names the argument, the expected shape (``None`` stands for any length)
    and the shape that was found.
    """


class NotReadyError(RuntimeError):
    """The estimator was asked to predict before its matrix M forms a basis."""


def as_float_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Convert ``value`` to a float64 array, naming ``name`` if that is impossible.

    Raises
    ------
    TypeError
        If the value cannot be converted to a numeric array.
    """
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric array, got {type(value).__name__}") from exc


def check_shape(name: str, array: NDArray[np.float64], expected: Sequence[int | None]) -> None:
    """Raise :class:`ShapeError` unless ``array.shape`` matches ``expected``.

    Parameters
    ----------
    name
        Argument name used in the message.
    array
        The array to check.
    expected
        Expected shape; ``None`` entries match any length.
    """
    shape = array.shape
    ok = len(shape) == len(expected)
    if ok:  # a plain loop: this check runs several times per agent tick
        for e, s in zip(expected, shape, strict=True):
            if e is not None and e != s:
                ok = False
                break
    if not ok:
        want = "(" + ", ".join("any" if e is None else str(e) for e in expected) + ")"
        raise ShapeError(f"{name} must have shape {want}, found {shape}")


def check_finite(name: str, array: NDArray[np.float64]) -> None:
    """Raise ``ValueError`` if ``array`` holds NaN or infinite entries."""
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite, found non-finite entries")
