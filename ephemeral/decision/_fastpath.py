"""Internal: the decision's pre-checked fast path. Not part of the API.

:func:`select_linear_checked` is :func:`ephemeral.decision.select_linear` without the
validation of the arrays: callers must have validated every shape, dtype and value
themselves (the agent's tick, which checked the readings once and built the rest). It runs
the selection's back end (:mod:`ephemeral.decision._selection`) directly.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.choices import Backend
from ephemeral.decision._selection import check_veto, checked_altitude, dispatch, use_numba_for
from ephemeral.decision.candidates import ChannelLayout, Selection
from ephemeral.decision.costs import CostModel

__all__ = ["select_linear_checked"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def select_linear_checked(
    model: CostModel,
    layout: ChannelLayout,
    candidates: FloatArray,
    gradient: FloatArray,
    ranges: FloatArray,
    neighbour_mask: BoolArray,
    z: ArrayLike | None,
    veto_distance: float | None,
    backend: Backend,
) -> Selection:
    """:func:`~ephemeral.decision.select_linear` for arguments the caller has already checked.

    For :func:`ephemeral.agent.agent_step`, which validated the readings once (by
    :func:`ephemeral.estimator.observe`) and built the others itself: finite (C, 3)
    candidates of a validated policy, (B, 3, K) gradient, (B, K) ranges >= 0 or NaN, (B, H)
    boolean mask. ``z``, ``veto_distance`` and ``backend`` are still checked. The result is
    the one of :func:`~ephemeral.decision.select_linear` for the same arguments (a test
    compares the two).
    """
    use_numba = use_numba_for(backend)
    zv = checked_altitude(model, z, ranges.shape[0])
    check_veto(veto_distance)
    return Selection(
        *dispatch(
            model, layout, candidates, None, gradient, ranges, neighbour_mask, zv,
            veto_distance, use_numba,
        )
    )
