"""Moved: the range-field regression is the predictor module :mod:`ephemeral.predictors.field`
(registered as ``"field"``); the old names still resolve here, with a
:class:`DeprecationWarning`."""

from __future__ import annotations

from ephemeral._deprecated import moved

__getattr__ = moved(
    __name__,
    {name: f"ephemeral.predictors.field:{name}"
     for name in ("FieldFit", "FieldParams", "FieldPredictor", "field_fit")},
)  # fmt: skip
