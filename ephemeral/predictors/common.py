"""Helpers that predictors share: the checked reading, candidates per agent, the exact range
change of a known relative position."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ephemeral.errors import as_float_array, check_finite, check_shape
from ephemeral.predictors.base import FloatArray

__all__ = ["candidates_per_agent", "check_reading", "range_change"]


def check_reading(
    n_agents: int, n_channels: int, t: float, ranges: ArrayLike, du: ArrayLike
) -> tuple[float, FloatArray, FloatArray]:
    """One reading of :meth:`~ephemeral.predictors.Predictor.observe`, checked.

    Parameters
    ----------
    n_agents, n_channels : int
        B and K.
    t : float
        Time, s, finite.
    ranges : array_like, shape (B, K)
        Ranges, m (NaN: missing).
    du : array_like, shape (B, 3)
        Own displacement, m, finite.

    Returns
    -------
    (t, ranges, du) : float and float arrays.

    Raises
    ------
    ShapeError
        ``ranges`` not (B, K) or ``du`` not (B, 3).
    ValueError
        Non-finite ``du`` or ``t``.

    Examples
    --------
    >>> check_reading(1, 2, 0.5, [[1.0, np.nan]], [[0.0, 0.0, 0.1]])[0]
    0.5
    """
    r = as_float_array("ranges", ranges)
    d = as_float_array("du", du)
    check_shape("ranges", r, (n_agents, n_channels))
    check_shape("du", d, (n_agents, 3))
    check_finite("du", d)
    t_f = float(t)
    if not np.isfinite(t_f):
        raise ValueError(f"t must be a finite time in s, got {t}")
    return t_f, r, d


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
        The values of ``|x - q| - |x|`` element by element, computed from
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
