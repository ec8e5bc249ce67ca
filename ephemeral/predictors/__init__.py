"""Range-change predictors: one protocol, one module per family, one registry.

A *predictor* answers, for B agents at once, the question the decision needs (seed Eq. 11):
for a candidate own displacement ``q`` (odometry frame, m), by how much does each of the K
ranges change? The protocol is :class:`Predictor` (:mod:`ephemeral.predictors.base`, with
:class:`CovariancePredictor` and :class:`Prediction`, what a predictor hands to
:func:`ephemeral.agent.agent_step`). The families, each a module beside the protocol:

:mod:`~ephemeral.predictors.mp`
    The seed's M/P basis (``estimator``, ``mp-difference``, ``mp-lsq``) and its unit-norm
    variants (``mp-unit``, ``mp-unit-curved``).
:mod:`~ephemeral.predictors.oracle`
    Exact geometry (``oracle``), the decision's best case.
:mod:`~ephemeral.predictors.rls`
    Least squares over every recent window (``rls``).
:mod:`~ephemeral.predictors.relative_cv`
    Constant-velocity range-only filters per neighbour (``ekf``, ``ukf``, ``ekf-shared``).
:mod:`~ephemeral.predictors.windows`
    Window regressions (``wls`` and its drift, unit-norm, curved and transported forms).
:mod:`~ephemeral.predictors.field`
    Every recent reading against the own position (``field``).
:mod:`~ephemeral.predictors.pointfit`
    Each neighbour located from its range levels along the own track (``point-fit``).

Every name is registered in :data:`REGISTRY` (:mod:`ephemeral.predictors.registry`), which
the scenario files (``search.predictor``), the command line and the studies read;
:func:`make_predictor` builds any of them. Importing :mod:`analysis` adds the predictors only
the experiments use (``ekf-static``).

Examples
--------
>>> import numpy as np
>>> p = make_predictor("mp-lsq", 1, 1)
>>> p.observe(0.0, [[5.0]], np.zeros((1, 3)))
>>> for i, e in enumerate(np.eye(3)):
...     p.observe(0.1 * (i + 1), [[5.0 - 0.4 * (i + 1)]], [0.4 * e])
>>> bool(p.ready[0]), p.predict([[1.0, 1.0, 0.0]]).round(6).tolist()
(True, [[[-2.0]]])
"""

# the family modules register their entries when imported, in this order (the registry then
# lists them by family, each family in this order)
from ephemeral.predictors import mp, oracle, rls, relative_cv, windows  # noqa: I001
from ephemeral.predictors import field
from ephemeral.predictors import motion
from ephemeral.predictors import pointfit
from ephemeral.predictors.base import CovariancePredictor, Prediction, Predictor
from ephemeral.predictors.mp import MPPredictor, UnitNormMPPredictor
from ephemeral.predictors.oracle import OraclePredictor
from ephemeral.predictors.registry import (
    FAMILIES,
    REGISTRY,
    PredictorParams,
    PredictorSpec,
    Registry,
    make_predictor,
)

__all__ = [
    "FAMILIES",
    "REGISTRY",
    "CovariancePredictor",
    "MPPredictor",
    "OraclePredictor",
    "Prediction",
    "Predictor",
    "PredictorParams",
    "PredictorSpec",
    "Registry",
    "UnitNormMPPredictor",
    "field",
    "make_predictor",
    "motion",
    "mp",
    "oracle",
    "pointfit",
    "relative_cv",
    "rls",
    "windows",
]
