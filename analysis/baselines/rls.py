"""Moved: recursive least squares is the predictor module :mod:`ephemeral.predictors.rls`
(registered as ``"rls"``); the old names still resolve here, with a
:class:`DeprecationWarning`."""

from __future__ import annotations

from ephemeral._deprecated import moved

__getattr__ = moved(
    __name__,
    {name: f"ephemeral.predictors.rls:{name}"
     for name in ("RLSParams", "RLSPredictor", "RLSState", "rls_init", "rls_is_ready",
                  "rls_observe", "rls_predict", "rls_update")},
)  # fmt: skip
