"""The seed's M/P family behind the :class:`~ephemeral.predictors.Predictor` protocol.

``"estimator"``
    The agent's own M/P basis (seed Sec. 2, Eqs. 4-11) with the agents' estimator
    parameters as given: in the closed loop it is not an external predictor at all
    (:func:`ephemeral.agent.agent_step` predicts with the basis it holds).
``"mp-difference"``, ``"mp-lsq"``
    The same basis with the seed's difference rows (Eqs. 4-5) or least-squares rows (the
    closed-loop default), whatever the estimator's ``slope``.
``"mp-unit"``, ``"mp-unit-curved"``
    The seed's three rows with each channel's gradient ``g = M^-1 P`` replaced by the nearest
    unit vector in the metric of its own information ``M^T S^-1 M``
    (:func:`~ephemeral.estimator.unitnorm.unit_norm_gradient`): for a static point the range
    gradient is the unit line of sight, so ``|g| = 1`` is known. ``-curved`` predicts on the
    sphere, ``|r g + q| - r``, with the last reading ``r``
    (:func:`~ephemeral.estimator.unitnorm.gradient_change`).

:class:`MPPredictor` is a thin holder of an :class:`~ephemeral.estimator.EstimatorState`; the
arithmetic is in :func:`ephemeral.estimator.observe` and :func:`ephemeral.estimator.predict`.

Examples
--------
>>> import numpy as np
>>> from ephemeral.estimator import EstimatorParams
>>> mp = MPPredictor(1, 1, EstimatorParams())
>>> mp.observe(0.0, [[5.0]], np.zeros((1, 3)))
>>> for i, e in enumerate(np.eye(3)):
...     mp.observe(0.1 * (i + 1), [[5.0 - 0.4 * (i + 1)]], [0.4 * e])
>>> bool(mp.ready[0]), mp.predict([[1.0, 1.0, 0.0]]).round(6).tolist()
(True, [[[-2.0]]])
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike

from ephemeral.errors import as_float_array
from ephemeral.estimator import EstimatorParams, EstimatorState, init_state, observe, predict
from ephemeral.estimator._fastpath import basis_inverse
from ephemeral.estimator._kernels import checked_candidates, range_noise_cov
from ephemeral.estimator.predict import predict_covariance
from ephemeral.estimator.state import Slope
from ephemeral.estimator.unitnorm import gradient_change, unit_norm_gradient
from ephemeral.predictors.base import BoolArray, FloatArray
from ephemeral.predictors.registry import (
    REGISTRY,
    PredictorFactory,
    PredictorParams,
    PredictorSpec,
)

__all__ = ["MPPredictor", "UnitNormMPPredictor", "mp_unit_gradient"]


class MPPredictor:
    """The seed's M/P estimator (Sec. 2, Eqs. 4-11) behind the :class:`Predictor` protocol.

    A thin holder of an :class:`~ephemeral.estimator.EstimatorState`; the arithmetic is in
    :func:`ephemeral.estimator.observe` and :func:`ephemeral.estimator.predict`.

    Parameters
    ----------
    n_agents, n_channels : int
        B and K.
    params : EstimatorParams
        Estimator parameters (window threshold, timeout, replacement and slope rules).
    sigma_range : float
        Range noise std, m, used only by :meth:`predict_variance`; >= 0.

    Attributes
    ----------
    variance_scale : float
        Factor on the model variance of :meth:`predict_variance` (1: the model's own; the
        registry sets the calibrated one, :data:`ephemeral.predictors.registry.VARIANCE_SCALE`; NaN:
        no variance reported).
    """

    variance_scale: float = 1.0

    def __init__(
        self, n_agents: int, n_channels: int, params: EstimatorParams, sigma_range: float = 0.0
    ) -> None:
        if not (np.isfinite(sigma_range) and sigma_range >= 0.0):
            raise ValueError(f"sigma_range must be a finite number >= 0 m, got {sigma_range!r}")
        self.params = params
        self.sigma_range = float(sigma_range)
        self.state: EstimatorState = init_state(n_agents, n_channels)

    @property
    def n_agents(self) -> int:
        """Batch size B."""
        return self.state.n_agents

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return self.state.n_channels

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> None:
        """Feed one reading (:func:`ephemeral.estimator.observe`); rejected input changes
        nothing."""
        self.state, _ = observe(self.state, self.params, t, ranges, du)

    @property
    def ready(self) -> BoolArray:
        """(B,) bool: M is an accepted basis."""
        return np.asarray(self.state.ready, dtype=np.bool_)

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) predicted changes (Eq. 11), m; NaN where not ready."""
        return predict(self.state, candidates)

    def predict_variance(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) first-order variance of the predictions, m^2
        (:func:`ephemeral.estimator.predict.predict_covariance`)."""
        return self.variance_scale * predict_covariance(self.state, candidates, self.sigma_range)


def mp_unit_gradient(state: EstimatorState) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Unit-norm gradients from the seed's three rows: (B, K, 3), covariance per unit range
    variance (B, K, 3, 3) and the usable mask (B,).

    ``g0 = M^-1 P`` per channel (Eq. 11 read as a gradient), metric ``M^T S^-1 M`` with ``S``
    the rows' noise covariance (:func:`ephemeral.estimator.predict_covariance`'s), then
    :func:`unit_norm_gradient`; the covariance is ``M^-1 S M^-T`` projected on the tangent
    plane.
    """
    inv, usable = basis_inverse(state)
    safe_inv = np.where(usable[:, None, None], inv, np.eye(3))
    g0 = np.swapaxes(np.matmul(safe_inv, np.nan_to_num(state.P)), 1, 2)  # (B, K, 3)
    S = range_noise_cov(state)  # (B, K, 3, 3)
    finite = np.all(np.isfinite(S), axis=(2, 3)) & np.all(np.isfinite(state.P), axis=1)
    S_safe = np.where(finite[..., None, None], S, np.eye(3))
    C = np.einsum("bij,bkjl,bml->bkim", safe_inv, S_safe, safe_inv)  # M^-1 S M^-T
    H = np.linalg.inv(C)
    g = unit_norm_gradient(g0, H)
    Cg = np.einsum("bkij,bkj->bki", C, g)
    gCg = np.einsum("bki,bki->bk", g, Cg)
    Ct = C - np.einsum("bki,bkj->bkij", Cg, Cg) / np.where(gCg > 0, gCg, 1.0)[..., None, None]
    ok = usable[:, None] & finite
    g = np.where(ok[..., None], g, np.nan)
    return g, np.where(ok[..., None, None], Ct, np.nan), usable


class UnitNormMPPredictor(MPPredictor):
    """``mp-unit``: the seed's three rows with unit-norm gradients (:func:`mp_unit_gradient`).

    The state, the observation and the readiness are those of
    :class:`ephemeral.predictors.MPPredictor`; only the prediction differs.

    Parameters
    ----------
    n_agents, n_channels : int
    params : EstimatorParams
    sigma_range : float
        Range noise std assumed by :meth:`predict_variance`, m, >= 0.
    curved : bool
        Predict with the last range reading (:func:`gradient_change`).
    """

    def __init__(
        self,
        n_agents: int,
        n_channels: int,
        params: EstimatorParams,
        sigma_range: float = 0.0,
        curved: bool = False,
    ) -> None:
        super().__init__(n_agents, n_channels, params, sigma_range)
        self.curved = curved
        self.last_ranges = np.full((n_agents, n_channels), np.nan)

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> None:
        """Feed one reading (:func:`ephemeral.estimator.observe`); rejected input changes
        nothing."""
        super().observe(t, ranges, du)
        self.last_ranges = as_float_array("ranges", ranges).copy()

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) predicted changes (:func:`gradient_change`), m; NaN where not ready."""
        q = checked_candidates(self.state, candidates)
        g, C, _ = mp_unit_gradient(self.state)
        r = self.last_ranges if self.curved else None
        return gradient_change(q, g, C, self.sigma_range, r)[0]

    def predict_variance(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) first-order variance (gradient on the tangent plane), m^2."""
        q = checked_candidates(self.state, candidates)
        g, C, _ = mp_unit_gradient(self.state)
        r = self.last_ranges if self.curved else None
        return self.variance_scale * gradient_change(q, g, C, self.sigma_range, r)[1]


def _basis(slope: Slope | None) -> PredictorFactory:
    def build(
        n_agents: int, n_channels: int, *, estimator: EstimatorParams, sigma_range: float,
        params: PredictorParams,
    ) -> MPPredictor:  # fmt: skip
        est = estimator if slope is None else replace(estimator, slope=slope)
        return MPPredictor(n_agents, n_channels, est, sigma_range)

    return build


def _unit(curved: bool) -> PredictorFactory:
    def build(
        n_agents: int, n_channels: int, *, estimator: EstimatorParams, sigma_range: float,
        params: PredictorParams,
    ) -> UnitNormMPPredictor:  # fmt: skip
        return UnitNormMPPredictor(n_agents, n_channels, estimator, sigma_range, curved)

    return build


REGISTRY.register(PredictorSpec(
    "estimator", _basis(None), "reference", "the agent's own M/P basis (seed Sec. 2)",
    own_basis=True, tags=frozenset({"compared"}),
))  # fmt: skip
REGISTRY.register(PredictorSpec(
    "mp-difference", _basis("difference"), "mp", "the M/P basis with difference rows (Eqs. 4-5)",
    reads=("variance",),
))  # fmt: skip
REGISTRY.register(PredictorSpec(
    "mp-lsq", _basis("lsq"), "mp", "the M/P basis with least-squares rows", reads=("variance",),
))  # fmt: skip
REGISTRY.register(PredictorSpec(
    "mp-unit", _unit(False), "mp", "the seed's rows, unit-norm gradients",
    reads=("variance",), tags=frozenset({"compared"}),
))  # fmt: skip
REGISTRY.register(PredictorSpec(
    "mp-unit-curved", _unit(True), "mp", "unit-norm gradients, predicted on the sphere",
    reads=("variance",),
))  # fmt: skip
