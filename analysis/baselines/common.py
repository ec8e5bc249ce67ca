"""Shared helpers of the baseline predictors."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import as_float_array, check_shape

__all__ = ["FloatArray", "candidates_per_agent"]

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


