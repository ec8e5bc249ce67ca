"""Choice strings: each set of allowed names is one ``typing.Literal`` alias.

A parameter that takes one of a few names (a row rule, a sign rule, a backend) is annotated
with a ``Literal`` alias declared once, next to the code that implements the choice; the
record's ``__post_init__`` checks it with :func:`check_choice`, which reads the allowed names
from the alias (``typing.get_args``), and the configuration reads them from the same
annotation. The alias here is the one that several packages share: the compute backend.

Examples
--------
>>> check_choice("backend", "numpy", Backend)
'numpy'
>>> check_choice("backend", "gpu", Backend)
Traceback (most recent call last):
    ...
ValueError: backend must be one of ('auto', 'numba', 'numpy'), got 'gpu'
"""

from __future__ import annotations

import typing
from typing import Any, Final, Literal, TypeVar

__all__ = ["BACKENDS", "Backend", "check_choice", "choices"]

#: Kernel of the estimator's and the selection's hot loops: ``"numba"`` when numba is
#: installed under ``"auto"``, else ``"numpy"``; results are bit-identical.
Backend = Literal["auto", "numba", "numpy"]

_T = TypeVar("_T")


def choices(alias: Any) -> tuple[Any, ...]:
    """The names a ``Literal`` alias allows, in declaration order."""
    return typing.get_args(alias)


def check_choice(name: str, value: _T, alias: Any) -> _T:
    """Return ``value`` if it is one of the names of ``alias``.

    Raises
    ------
    ValueError
        Otherwise; the message names the parameter and lists the allowed names.
    """
    allowed = choices(alias)
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return value


BACKENDS: Final = choices(Backend)
