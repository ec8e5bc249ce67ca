"""Moved: the predictors' shared helpers are :mod:`ephemeral.predictors.common`; the old names
still resolve here, with a :class:`DeprecationWarning`."""

from __future__ import annotations

from ephemeral._deprecated import moved

__getattr__ = moved(
    __name__,
    {
        "FloatArray": "ephemeral.predictors.base:FloatArray",
        "candidates_per_agent": "ephemeral.predictors.common:candidates_per_agent",
        "range_change": "ephemeral.predictors.common:range_change",
    },
)
