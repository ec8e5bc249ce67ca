"""Internal: helpers that several modules of :mod:`ephemeral.estimator` and the predictors
built on it share. Not part of the API.

The names below are public within the toolkit (``ephemeral``) and may change without notice;
no other module keeps a private copy of them, and none imports another module's ``_name``
(``tests/ephemeral/test_internal_imports.py``).

- :func:`checked_candidates`: the validation of the candidate displacements ``U`` of
  :func:`ephemeral.estimator.predict` and of every predictor's ``predict``.
- :func:`range_noise_cov`: the covariance of the rows of P per unit range variance, shared by
  :func:`ephemeral.estimator.predict_covariance` and the M/P predictors.
- :data:`STATE_FIELDS`, :data:`EMPTY_ROW`, :func:`trusted_state`: how
  :mod:`ephemeral.estimator.observe` rebuilds an :class:`~ephemeral.estimator.EstimatorState`
  without re-validating arrays it built itself.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import as_float_array, check_finite, check_shape
from ephemeral.estimator.state import EstimatorState

__all__ = ["EMPTY_ROW", "STATE_FIELDS", "checked_candidates", "range_noise_cov", "trusted_state"]

FloatArray = NDArray[np.float64]

#: Names of the fields of :class:`~ephemeral.estimator.EstimatorState`, in declaration order.
STATE_FIELDS: Final = tuple(f.name for f in fields(EstimatorState))

#: Value of each per-row field for an empty row.
EMPTY_ROW: Final[dict[str, float]] = {
    "M": 0.0,
    "P": np.nan,
    "row_time": np.nan,
    "row_len": np.nan,
    "row_start": -1,
    "row_end": -1,
    "w_start": 0.0,
    "w_end": 0.0,
    "w_var": np.nan,
}


def trusted_state(arrays: dict[str, NDArray[np.generic]]) -> EstimatorState:
    """An :class:`~ephemeral.estimator.EstimatorState` from arrays the estimator built itself
    (right shapes and dtypes, one per name of :data:`STATE_FIELDS`).

    Skips the dataclass machinery of the internal hot path: every array is made read-only,
    exactly as ``__post_init__`` does, and arrays may be shared with the previous state
    because no state array is ever written.
    """
    state = object.__new__(EstimatorState)
    for value in arrays.values():
        value.flags.writeable = False
    state.__dict__.update(arrays)  # the frozen dataclass has no __slots__
    return state


def checked_candidates(state: EstimatorState, U: ArrayLike) -> FloatArray:
    """Candidate displacements ``U`` as a float array, checked: (C, 3) shared by all agents or
    (B, C, 3) per agent (B = ``state.n_agents``), finite; m, odometry frame.

    Raises
    ------
    ShapeError
        If ``U`` has neither shape.
    ValueError
        If an entry is not finite.
    """
    u_arr = as_float_array("U", U)
    if u_arr.ndim == 2:
        check_shape("U", u_arr, (None, 3))
    else:
        check_shape("U", u_arr, (state.n_agents, None, 3))
    check_finite("U", u_arr)
    return u_arr


def range_noise_cov(state: EstimatorState) -> FloatArray:
    """Covariance of the rows of P per channel, per unit range variance: (B, K, 3, 3) (1/m^2).

    Row k's variance is ``w_var`` and rows a, b that share a reading (a's last is b's first)
    have covariance ``w_end,a w_start,b`` (the derivation is in
    :func:`ephemeral.estimator.predict_covariance`).
    """
    var = np.moveaxis(state.w_var, 2, 1)  # (B, K, 3)
    ws = np.moveaxis(state.w_start, 2, 1)
    we = np.moveaxis(state.w_end, 2, 1)
    # row a's last reading is row b's first reading
    chained = (state.row_end[:, :, None] == state.row_start[:, None, :]) & (
        state.row_end[:, :, None] >= 0
    )  # (B, 3, 3) [a, b]
    cross = we[:, :, :, None] * ws[:, :, None, :] * chained[:, None, :, :]
    cov = cross + np.swapaxes(cross, 2, 3)
    eye = np.eye(3, dtype=np.bool_)
    return np.asarray(np.where(eye, var[:, :, :, None] * eye, cov), dtype=np.float64)
