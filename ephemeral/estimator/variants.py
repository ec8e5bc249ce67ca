"""Moved: the M/P variants are predictors now, :mod:`ephemeral.predictors` (one module per
family, every name in :data:`ephemeral.predictors.REGISTRY`).

The old names still resolve here, with a :class:`DeprecationWarning`: the window regressions
are in :mod:`ephemeral.predictors.windows`, the unit-norm basis in
:mod:`ephemeral.predictors.mp`, the gradient helpers in :mod:`ephemeral.estimator.unitnorm`,
``PREDICTOR_NAMES`` is ``REGISTRY.names(family="mp")`` and ``make_predictor`` is
:func:`ephemeral.predictors.make_predictor` (with ``n_windows`` and ``forgetting``:
:func:`ephemeral.predictors.windows.wls_predictor`).
"""

from __future__ import annotations

from ephemeral._deprecated import moved
from ephemeral.estimator.state import EstimatorParams
from ephemeral.predictors import REGISTRY, CovariancePredictor
from ephemeral.predictors import make_predictor as _make
from ephemeral.predictors.windows import wls_predictor

_PREDICTOR_NAMES = REGISTRY.names(family="mp")


def _make_predictor(
    name: str,
    n_agents: int,
    n_channels: int,
    est_params: EstimatorParams,
    sigma_range: float = 0.0,
    *,
    n_windows: int = 16,
    forgetting: float = 0.9,
) -> CovariancePredictor:
    """The old ``make_predictor``: an M/P-family predictor by name."""
    if name not in _PREDICTOR_NAMES:
        raise ValueError(f"predictor name must be one of {_PREDICTOR_NAMES}, got {name!r}")
    if name.startswith("wls"):
        return wls_predictor(
            name, n_agents, n_channels, est_params, sigma_range, n_windows=n_windows,
            forgetting=forgetting,
        )  # fmt: skip
    pred = _make(name, n_agents, n_channels, est_params, sigma_range)
    assert isinstance(pred, CovariancePredictor)
    return pred


__getattr__ = moved(
    __name__,
    {
        "PREDICTOR_NAMES": f"{__name__}:_PREDICTOR_NAMES",
        "UnitNormMPPredictor": "ephemeral.predictors.mp:UnitNormMPPredictor",
        "WindowBuffer": "ephemeral.predictors.windows:WindowBuffer",
        "WindowFit": "ephemeral.predictors.windows:WindowFit",
        "WindowRegressionParams": "ephemeral.predictors.windows:WindowRegressionParams",
        "WindowRegressionPredictor": "ephemeral.predictors.windows:WindowRegressionPredictor",
        "gradient_change": "ephemeral.estimator.unitnorm:gradient_change",
        "init_buffer": "ephemeral.predictors.windows:init_buffer",
        "make_predictor": f"{__name__}:_make_predictor",
        "mp_unit_gradient": "ephemeral.predictors.mp:mp_unit_gradient",
        "push_windows": "ephemeral.predictors.windows:push_windows",
        "unit_norm_gradient": "ephemeral.estimator.unitnorm:unit_norm_gradient",
        "window_fit": "ephemeral.predictors.windows:window_fit",
        "windows_closed": "ephemeral.predictors.windows:windows_closed",
    },
)
