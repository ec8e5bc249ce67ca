"""The generated tables of the notes (``<!-- table: NAME -->`` blocks of :mod:`.notes`).

Each function takes the folder of the note and returns the table's markdown lines, read from
the results files under ``figures/``; :func:`table` registers it under its name.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from analysis.report.notes import TABLES

__all__ = ["table"]

TableFn = Callable[[Path], list[str]]


def table(name: str) -> Callable[[TableFn], TableFn]:
    """Register ``fn`` as the generated table ``name``."""

    def register(fn: TableFn) -> TableFn:
        TABLES[name] = fn
        return fn

    return register
