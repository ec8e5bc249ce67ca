"""Shared helpers of the baseline predictors."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import as_float_array, check_shape

__all__ = ["FloatArray", "candidates_per_agent", "range_change"]

FloatArray = NDArray[np.float64]


def candidates_per_agent(U: ArrayLike, n_agents: int) -> FloatArray:
    """Broadcast candidates to one set per agent.

    Parameters
    ----------
    U : array_like, shape (C, 3) or (B, C, 3)
        Candidate displacements (odometry frame, m), shared or per agent.
    n_agents : int
        B.

    Returns
    -------
    ndarray, shape (B, C, 3)

    Raises
    ------
    ShapeError
        If ``U`` has neither shape.

    Examples
    --------
    >>> candidates_per_agent(np.zeros((5, 3)), 2).shape
    (2, 5, 3)
    """
    U = as_float_array("U", U)
    if U.ndim == 2:
        check_shape("U", U, (None, 3))
        return np.broadcast_to(U, (n_agents, *U.shape))
    check_shape("U", U, (n_agents, None, 3))
    return U


# --------------------------------------------------------------------------------------
# Recursive least squares with exponential forgetting
# --------------------------------------------------------------------------------------


def range_change(x: ArrayLike, candidates: ArrayLike) -> FloatArray:
    """Range changes ``|x - q| - |x|`` for every candidate, without a (B, C, K, 3) temporary.

    Parameters
    ----------
    x : array_like, shape (B, K, 3)
        Relative positions channel minus self, m (odometry frame); NaN rows give NaN.
    candidates : array_like, shape (C, 3)
        Candidate own displacements q, m.

    Returns
    -------
    ndarray, shape (B, C, K)
        Same values as :func:`analysis.baselines.range_only_predict`, computed from
        ``|x - q|^2 = |x|^2 - 2 x.q + |q|^2``.

    Examples
    --------
    >>> range_change(np.array([[[2.0, 0.0, 0.0]]]), np.array([[1.0, 0.0, 0.0]]))[0, 0, 0]
    np.float64(-1.0)
    """
    xa = as_float_array("x", x)
    qa = as_float_array("candidates", candidates)
    check_shape("x", xa, (None, None, 3))
    check_shape("candidates", qa, (None, 3))
    d0_sq = np.einsum("bki,bki->bk", xa, xa)
    cross = xa @ qa.T  # (B, K, C)
    q_sq = np.einsum("ci,ci->c", qa, qa)
    after_sq = d0_sq[..., None] - 2.0 * cross + q_sq
    after = np.sqrt(np.maximum(after_sq, 0.0, out=after_sq), out=after_sq)
    after -= np.sqrt(d0_sq)[..., None]
    return np.ascontiguousarray(np.swapaxes(after, 1, 2))
