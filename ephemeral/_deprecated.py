"""Names that moved: a module ``__getattr__`` that still serves them, with a warning.

A module whose names moved to another home keeps, for one release, a ``__getattr__`` built by
:func:`moved`: the old name resolves to the object at its new home and a
:class:`DeprecationWarning` says where that is.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["moved"]


def moved(module: str, moves: Mapping[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` for ``module`` whose names moved.

    Parameters
    ----------
    module : str
        The old module's name (for the messages).
    moves : mapping
        Old name -> new home, ``"package.module:name"``.

    Returns
    -------
    callable
        ``__getattr__(name)``: the moved object, after a :class:`DeprecationWarning`;
        :class:`AttributeError` for any other name.

    Examples
    --------
    >>> import warnings
    >>> get = moved("old", {"pi": "math:pi"})
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     value = get("pi")
    >>> round(value, 2), str(caught[0].message)
    (3.14, 'old.pi moved to math.pi; import it from there')
    """

    def __getattr__(name: str) -> Any:
        if name not in moves:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        home, _, new = moves[name].partition(":")
        warnings.warn(
            f"{module}.{name} moved to {home}.{new}; import it from there",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(home), new)

    return __getattr__
