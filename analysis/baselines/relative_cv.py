"""Moved: the constant-velocity range-only filters are the predictor module
:mod:`ephemeral.predictors.relative_cv` (registered as ``"ekf"``, ``"ukf"`` and
``"ekf-shared"``); the old names still resolve here, with a :class:`DeprecationWarning`."""

from __future__ import annotations

from ephemeral._deprecated import moved

__getattr__ = moved(
    __name__,
    {name: f"ephemeral.predictors.relative_cv:{name}"
     for name in ("KINDS", "CVFilterParams", "RelativeCVPredictor", "cv_ekf_update",
                  "cv_predict", "cv_transition", "cv_ukf_update", "start_from_gradient")},
)  # fmt: skip
