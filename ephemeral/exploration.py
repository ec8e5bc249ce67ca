"""Geometry of the estimator's basis: readiness, exploration moves and row replacement.

These functions read an :class:`~ephemeral.estimator.EstimatorState` and never change it.
They implement the seed's Section 2.2 (exploration, Eqs. 6-9) and the row choice of
Section 2.1 step 4, for a batch of B agents at once.

The three rows of M form three pairs, numbered 0: (0, 1), 1: (0, 2), 2: (1, 2); the row
outside pair p is ``THIRD[p]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from ephemeral.estimator import EstimatorParams, EstimatorState

__all__ = ["BasisGeometry", "basis_geometry", "choose_row", "exploration_moves", "is_ready"]

PAIR_A = np.array([0, 0, 1])
PAIR_B = np.array([1, 2, 2])
THIRD = np.array([2, 1, 0])
_TINY = 1e-9  # norm below which a cross product counts as vanishing


@dataclass(frozen=True)
class BasisGeometry:
    """Pairwise similarity of the rows of M, for B agents.

    Attributes
    ----------
    similarity : (B, 3) ndarray
        ``|M_a . M_b|`` for the pairs (0, 1), (0, 2), (1, 2); meaningful only where both
        rows are filled.
    old, new, third : (B,) int ndarray
        For the most similar pair: its older row k, its newer row m, and the row l outside it
        (older = written earlier).
    least_a, least_b, least_third : (B,) int ndarray
        The two rows of the least similar pair and the row outside it.
    abs_det : (B,) ndarray
        ``|det M|`` (1 for an orthonormal basis, 0 for coplanar rows).
    """

    similarity: NDArray[np.float64]
    old: NDArray[np.intp]
    new: NDArray[np.intp]
    third: NDArray[np.intp]
    least_a: NDArray[np.intp]
    least_b: NDArray[np.intp]
    least_third: NDArray[np.intp]
    abs_det: NDArray[np.float64]

    @property
    def max_similarity(self) -> NDArray[np.float64]:
        """(B,) largest pairwise ``|M_k . M_m|``."""
        return np.asarray(self.similarity.max(axis=1), dtype=np.float64)


def basis_geometry(M: NDArray[np.float64], order: NDArray[np.int64]) -> BasisGeometry:
    """Pairwise similarities, most and least similar pairs and ``|det M|``.

    Parameters
    ----------
    M : (B, 3, 3) ndarray
        Rows are unit displacements (odometry frame).
    order : (B, 3) int ndarray
        Write order of the rows (larger = newer), e.g. the observation index of each write.

    Returns
    -------
    BasisGeometry

    Examples
    --------
    >>> import numpy as np
    >>> geo = basis_geometry(np.eye(3)[None], np.array([[0, 1, 2]]))
    >>> float(geo.abs_det[0]), float(geo.max_similarity[0])
    (1.0, 0.0)
    """
    sim = np.abs(np.einsum("bpj,bpj->bp", M[:, PAIR_A, :], M[:, PAIR_B, :]))
    most = np.argmax(sim, axis=1)
    least = np.argmin(sim, axis=1)
    a, b = PAIR_A[most], PAIR_B[most]
    rows = np.arange(M.shape[0])
    a_older = order[rows, a] < order[rows, b]
    return BasisGeometry(
        similarity=sim,
        old=np.where(a_older, a, b),
        new=np.where(a_older, b, a),
        third=THIRD[most],
        least_a=PAIR_A[least],
        least_b=PAIR_B[least],
        least_third=THIRD[least],
        abs_det=np.abs(np.linalg.det(M)),
    )


def _three_row_flags(
    state: EstimatorState, params: EstimatorParams, geo: BasisGeometry
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
    """Return (full, similar, coplanar) flags, (B,) each; coplanar is used by "pair" only."""
    full = np.asarray(state.filled.all(axis=1), dtype=np.bool_)
    similar = full & (geo.max_similarity > params.kappa_thr)
    if params.replacement == "pair":
        coplanar = full & ~similar & (geo.abs_det < params.det_min)
    else:
        coplanar = np.zeros_like(full)
    return full, similar, coplanar


def is_ready(state: EstimatorState, params: EstimatorParams) -> NDArray[np.bool_]:
    """Whether each agent's M is an accepted basis (seed Section 2.2, step 4b).

    Ready means three filled rows, no pair with ``|M_k . M_m| > kappa_thr`` and, for the
    ``"pair"`` rule, ``|det M| >= det_min``. Exactly the agents for which
    :func:`exploration_moves` returns a NaN row.

    Parameters
    ----------
    state : EstimatorState
        Batch of B agents.
    params : EstimatorParams

    Returns
    -------
    (B,) bool ndarray

    Examples
    --------
    >>> from ephemeral.estimator import EstimatorParams, init_state
    >>> is_ready(init_state(2, 4), EstimatorParams()).tolist()
    [False, False]
    """
    geo = basis_geometry(state.M, state.row_end)
    full, similar, coplanar = _three_row_flags(state, params, geo)
    return np.asarray(full & ~similar & ~coplanar, dtype=np.bool_)


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.asarray(v / np.where(n > 0.0, n, 1.0), dtype=np.float64)


def _orthogonal(a: NDArray[np.float64], r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit vectors orthogonal to the rows of ``a`` (B, 3), along ``a x r`` (Eq. 7).

    If ``a x r`` vanishes, ``a`` crossed with the axis least aligned with ``a`` is used.
    """
    c = np.cross(a, r)
    axis = np.eye(3)[np.argmin(np.abs(a), axis=1)]
    bad = np.linalg.norm(c, axis=1, keepdims=True) < _TINY
    return _unit(np.where(bad, np.cross(a, axis), c))


def _normal(
    a: NDArray[np.float64], b: NDArray[np.float64], r: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Unit normal ``a x b`` (Eqs. 8-9); a random direction orthogonal to ``a`` if it vanishes."""
    c = np.cross(a, b)
    bad = np.linalg.norm(c, axis=1, keepdims=True) < _TINY
    return np.where(bad, _orthogonal(a, r), _unit(c))


def exploration_moves(
    state: EstimatorState, params: EstimatorParams, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Exploration displacement for each agent (seed Section 2.2, Eqs. 6-9).

    With no filled row a random direction (Eq. 6); with one, a random direction orthogonal to
    it (Eq. 7); with two, their normal (Eq. 8). With three rows, (k, m) the most similar pair
    (k older) and l the third row:

    * ``"paper"``/``"weighted"``: ``M_k x M_m`` if ``|M_k . M_m| > kappa_thr`` (Eq. 9), else
      ready.
    * ``"pair"``: ``M_m x M_l`` if the pair is similar (a random direction orthogonal to
      ``M_m`` if ``M_m`` and ``M_l`` are similar too); else the normal of the least similar
      pair if ``|det M| < det_min``; else ready.

    A vanishing cross product falls back to a random direction orthogonal to the pair's first
    row. The state is not changed.

    Parameters
    ----------
    state : EstimatorState
        Batch of B agents.
    params : EstimatorParams
        ``w_expl`` (m) scales the unit directions.
    rng : numpy.random.Generator
        Source of the random directions; one (B, 3) standard-normal draw per call.

    Returns
    -------
    (B, 3) ndarray
        Moves of length ``w_expl`` (m, odometry frame); NaN rows where the agent is ready.

    Examples
    --------
    >>> import numpy as np
    >>> from ephemeral.estimator import EstimatorParams, init_state
    >>> q = exploration_moves(init_state(1, 2), EstimatorParams(), np.random.default_rng(0))
    >>> round(float(np.linalg.norm(q)), 6)
    0.35
    """
    M = state.M
    n_agents = M.shape[0]
    r = rng.standard_normal((n_agents, 3))
    filled = state.filled
    n_filled = filled.sum(axis=1)
    rows = np.arange(n_agents)
    first = np.argsort(~filled, axis=1, kind="stable")  # filled rows first, in index order
    row0, row1 = M[rows, first[:, 0]], M[rows, first[:, 1]]

    geo = basis_geometry(M, state.row_end)
    full, similar, coplanar = _three_row_flags(state, params, geo)
    m_k, m_m, m_l = M[rows, geo.old], M[rows, geo.new], M[rows, geo.third]
    if params.replacement == "pair":
        ml_similar = np.abs(np.einsum("bj,bj->b", m_m, m_l)) > params.kappa_thr
        q_similar = np.where(ml_similar[:, None], _orthogonal(m_m, r), _normal(m_m, m_l, r))
        q_plane = _normal(M[rows, geo.least_a], M[rows, geo.least_b], r)
        q_full = np.where(similar[:, None], q_similar, q_plane)
    else:
        q_full = _normal(m_k, m_m, r)
    ready = full & ~similar & ~coplanar
    q_full = np.where(ready[:, None], np.nan, q_full)

    q = np.select(
        [n_filled[:, None] == 0, n_filled[:, None] == 1, n_filled[:, None] == 2],
        [_unit(r), _orthogonal(row0, r), _normal(row0, row1, r)],
        default=q_full,
    )
    return np.asarray(params.w_expl * q, dtype=np.float64)


def choose_row(
    state: EstimatorState, params: EstimatorParams, u_hat: NDArray[np.float64]
) -> NDArray[np.intp]:
    """Row of M to overwrite with the unit move ``u_hat`` (seed Section 2.1, step 4).

    The first empty row if any; otherwise by ``params.replacement``:

    * ``"paper"``: ``argmax_r |M_r . u_hat|``.
    * ``"weighted"``: ``argmax_r |M_r . u_hat| * sum_{s != r} |M_r . M_s|``.
    * ``"pair"``: the older row of the most similar pair if ``|M_k . M_m| > kappa_thr``; else
      the row outside the least similar pair if ``|det M| < det_min``; else as ``"paper"``.

    Ties go to the lowest row index.

    Parameters
    ----------
    state : EstimatorState
    params : EstimatorParams
    u_hat : (B, 3) ndarray
        Unit moves (odometry frame).

    Returns
    -------
    (B,) int ndarray

    Examples
    --------
    >>> import numpy as np
    >>> from ephemeral.estimator import EstimatorParams, init_state
    >>> choose_row(init_state(1, 1), EstimatorParams(), np.array([[1.0, 0.0, 0.0]])).tolist()
    [0]
    """
    M = state.M
    filled = state.filled
    dots = np.abs(np.einsum("brj,bj->br", M, u_hat))
    if params.replacement == "paper":
        rule = np.argmax(dots, axis=1)
    elif params.replacement == "weighted":
        gram = np.abs(np.einsum("brj,bsj->brs", M, M))
        redundancy = gram.sum(axis=2) - np.einsum("brr->br", gram)
        rule = np.argmax(dots * redundancy, axis=1)
    else:
        geo = basis_geometry(M, state.row_end)
        rule = np.where(
            geo.max_similarity > params.kappa_thr,
            geo.old,
            np.where(geo.abs_det < params.det_min, geo.least_third, np.argmax(dots, axis=1)),
        )
    empty = ~filled
    return np.asarray(np.where(empty.any(axis=1), np.argmax(empty, axis=1), rule), dtype=np.intp)
