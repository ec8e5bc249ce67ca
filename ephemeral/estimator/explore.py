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

from ephemeral.choices import Backend, check_choice
from ephemeral.estimator import _observe_kernel

if TYPE_CHECKING:
    from ephemeral.estimator import EstimatorParams, EstimatorState

__all__ = [
    "BasisGeometry",
    "basis_geometry",
    "choose_row",
    "exploration_moves",
    "is_ready",
    "row_to_replace",
]

#: Replacement rules that also require ``|det M| >= det_min`` for a usable basis.
GEOMETRIC_RULES = ("pair", "fresh")

PAIR_A = np.array([0, 0, 1])
PAIR_B = np.array([1, 2, 2])
THIRD = np.array([2, 1, 0])
#: Pair order of the ``"first-dissimilar"`` exploration rule: (0, 1), (1, 2), (2, 0).
CYCLE_A = np.array([0, 1, 2])
CYCLE_B = np.array([1, 2, 0])
DISSIMILAR = 0.5  #: first choice of ``"first-dissimilar"``: a pair with ``|M_a . M_b|`` below this
PARALLEL = 0.99  #: ``"first-dissimilar"``: two rows more similar than this count as parallel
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

    Dot products are summed left to right and ``det M`` is expanded by cofactors of row 0
    (within a few eps of an LU factorisation for unit rows), so the compiled kernels of
    :mod:`ephemeral.estimator._observe_kernel` reproduce every decision bit for bit.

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
    sim = np.abs(_dot(M[:, PAIR_A, :], M[:, PAIR_B, :]))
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
        abs_det=np.abs(_det3(M)),
    )


def _dot(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Dot products over the last axis (length 3), summed left to right.

    The fixed order ``(x0 y0 + x1 y1) + x2 y2`` is shared with the compiled observe kernel
    (:mod:`ephemeral.estimator._observe_kernel`), so both give the same bits.
    """
    return np.asarray(
        x[..., 0] * y[..., 0] + x[..., 1] * y[..., 1] + x[..., 2] * y[..., 2], dtype=np.float64
    )


def _det3(M: NDArray[np.float64]) -> NDArray[np.float64]:
    """``det M`` (B,) by cofactors of row 0: ``(M00 C00 + M01 C01) + M02 C02``.

    For rows of length <= 1 the absolute error is a few ``eps``, as for an LU factorisation,
    without one LAPACK call per agent; the same expression is used by the observe kernel.
    """
    c0 = M[:, 1, 1] * M[:, 2, 2] - M[:, 1, 2] * M[:, 2, 1]
    c1 = M[:, 1, 2] * M[:, 2, 0] - M[:, 1, 0] * M[:, 2, 2]
    c2 = M[:, 1, 0] * M[:, 2, 1] - M[:, 1, 1] * M[:, 2, 0]
    return np.asarray(M[:, 0, 0] * c0 + M[:, 0, 1] * c1 + M[:, 0, 2] * c2, dtype=np.float64)


def span_ok(M: NDArray[np.float64], span_min: float) -> NDArray[np.bool_]:
    """(B,) bool: on every axis the rows' components spread (max - min) by more than
    ``span_min`` (the ``"similarity-span"`` readiness of the authors' code)."""
    spread = M.max(axis=1) - M.min(axis=1)
    return np.asarray((spread > span_min).all(axis=1), dtype=np.bool_)


def three_row_flags(
    M: NDArray[np.float64],
    row_time: NDArray[np.float64],
    params: EstimatorParams,
    geo: BasisGeometry,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
    """Return (full, similar, unusable) flags, (B,) each; ready = full & ~similar & ~unusable.

    ``similar``: a pair with ``|M_k . M_m| > kappa_thr`` (``>= kappa_thr`` under the
    ``"similarity-span"`` readiness). ``unusable``: otherwise rejected, by ``|det M| <
    det_min`` (geometric rules) or by a per-axis spread ``<= span_min`` (``"similarity-span"``).
    """
    full = np.asarray(np.isfinite(row_time).all(axis=1), dtype=np.bool_)
    if params.readiness == "similarity-span":
        similar = full & ~(geo.max_similarity < params.kappa_thr)
        unusable = full & ~similar & ~span_ok(M, params.span_min)
    else:
        similar = full & (geo.max_similarity > params.kappa_thr)
        unusable = np.zeros_like(full)
    if params.replacement in GEOMETRIC_RULES:
        unusable = unusable | (full & ~similar & (geo.abs_det < params.det_min))
    return full, similar, unusable


def _three_row_flags(
    state: EstimatorState, params: EstimatorParams, geo: BasisGeometry
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
    """:func:`three_row_flags` of a state."""
    return three_row_flags(state.M, state.row_time, params, geo)


def is_ready(state: EstimatorState, params: EstimatorParams) -> NDArray[np.bool_]:
    """Whether each agent's M is an accepted basis (seed Section 2.2, step 4b).

    Ready means three filled rows, no pair with ``|M_k . M_m| > kappa_thr`` and, for the
    ``"pair"`` and ``"fresh"`` rules, ``|det M| >= det_min``; ``readiness = "similarity-span"``
    asks for ``< kappa_thr`` and a per-axis spread of the rows above ``span_min``. Exactly the
    agents for which :func:`exploration_moves` returns a NaN row.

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


def _norm(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Euclidean norms of the rows of ``v`` (B, 3) -> (B, 1)."""
    return np.asarray(np.sqrt(_dot(v, v))[:, None], dtype=np.float64)


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    n = _norm(v)
    return np.asarray(v / np.where(n > 0.0, n, 1.0), dtype=np.float64)


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Row-wise ``a x b`` for (B, 3) arrays, without the axis juggling of ``np.cross``."""
    out = np.empty(a.shape)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


_EYE = np.eye(3)


def _orthogonal(a: NDArray[np.float64], r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit vectors orthogonal to the rows of ``a`` (B, 3), along ``a x r`` (Eq. 7).

    If ``a x r`` vanishes, ``a`` crossed with the axis least aligned with ``a`` is used.
    """
    c = _cross(a, r)
    axis = _EYE[np.argmin(np.abs(a), axis=1)]
    bad = _norm(c) < _TINY
    return _unit(np.where(bad, _cross(a, axis), c))


def _normal(
    a: NDArray[np.float64], b: NDArray[np.float64], r: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Unit normal ``a x b`` (Eqs. 8-9); a random direction orthogonal to ``a`` if it vanishes.

    ``_normal(a, a, r)`` is ``_orthogonal(a, r)``: ``a x a`` is exactly zero.
    """
    c = _cross(a, b)
    bad = _norm(c) < _TINY
    return np.where(bad, _orthogonal(a, r), _unit(c))


def exploration_moves(
    state: EstimatorState,
    params: EstimatorParams,
    rng: np.random.Generator,
    backend: Backend = "auto",
) -> NDArray[np.float64]:
    """Exploration displacement for each agent (seed Section 2.2, Eqs. 6-9).

    With no filled row a random direction (Eq. 6); with one, a random direction orthogonal to
    it (Eq. 7); with two, their normal (Eq. 8). With three rows, (k, m) the most similar pair
    (k older) and l the third row (``exploration = "seed"``; for ``"first-dissimilar"`` see
    :class:`ephemeral.estimator.EstimatorParams`):

    * ``"paper"``/``"weighted"``: ``M_k x M_m`` if ``|M_k . M_m| > kappa_thr`` (Eq. 9), else
      ready.
    * ``"pair"``: ``M_m x M_l`` if the pair is similar (a random direction orthogonal to
      ``M_m`` if ``M_m`` and ``M_l`` are similar too); else the normal of the least similar
      pair if ``|det M| < det_min``; else ready.

    A vanishing cross product falls back to a random direction orthogonal to the pair's first
    row. The state is not changed. Every case is the normal of one pair of rows (a row paired
    with itself gives Eq. 7), so one vectorised evaluation serves all agents.

    Parameters
    ----------
    state : EstimatorState
        Batch of B agents.
    params : EstimatorParams
        ``w_expl`` (m) scales the unit directions.
    rng : numpy.random.Generator
        Source of the random directions; one (B, 3) standard-normal draw per call.
    backend : {"auto", "numba", "numpy"}
        ``"numpy"``: array expressions over the batch. ``"numba"``: one compiled pass
        (:mod:`ephemeral.estimator._observe_kernel`, compiled on first use) with the same operations
        in the same order, hence the same bits. ``"auto"``: numba if installed.

    Returns
    -------
    (B, 3) ndarray
        Moves of length ``w_expl`` (m, odometry frame); NaN rows where the agent is ready.

    Raises
    ------
    ValueError
        If ``backend`` is unknown.
    ImportError
        For ``backend="numba"`` when numba is not installed.

    Examples
    --------
    >>> import numpy as np
    >>> from ephemeral.estimator import EstimatorParams, init_state
    >>> q = exploration_moves(init_state(1, 2), EstimatorParams(), np.random.default_rng(0))
    >>> round(float(np.linalg.norm(q)), 6)
    0.35
    """
    check_choice("backend", backend, Backend)
    if backend == "numba" and not _observe_kernel.NUMBA_AVAILABLE:
        raise ImportError("backend='numba' needs numba, which is not installed")
    r = rng.standard_normal((state.M.shape[0], 3))
    if backend == "numba" or (backend == "auto" and _observe_kernel.NUMBA_AVAILABLE):
        out = np.empty_like(r)
        wp = np.array([params.w_expl, params.kappa_thr, params.det_min, params.span_min])
        kernel = _observe_kernel.get_exploration_kernel()
        geometric = params.replacement in GEOMETRIC_RULES
        kernel(
            state.M, state.row_time, state.row_end, r, wp, geometric,
            params.readiness == "similarity-span", params.exploration == "first-dissimilar", out,
        )  # fmt: skip
        return out
    return _exploration_numpy(state, params, r)


def _exploration_numpy(
    state: EstimatorState, params: EstimatorParams, r: NDArray[np.float64]
) -> NDArray[np.float64]:
    """:func:`exploration_moves` as array expressions, given the draw ``r`` (B, 3)."""
    M = state.M
    n_agents = M.shape[0]
    filled = state.filled
    n_filled = filled.sum(axis=1)
    rows = np.arange(n_agents)
    first = np.argsort(~filled, axis=1, kind="stable")  # filled rows first, in index order

    geo = basis_geometry(M, state.row_end)
    full, similar, coplanar = _three_row_flags(state, params, geo)
    if params.replacement in GEOMETRIC_RULES:
        m_m, m_l = M[rows, geo.new], M[rows, geo.third]
        ml_similar = np.abs(_dot(m_m, m_l)) > params.kappa_thr
        first_row = np.where(similar, geo.new, geo.least_a)
        second_row = np.where(similar, np.where(ml_similar, geo.new, geo.third), geo.least_b)
    else:
        first_row, second_row = geo.old, geo.new
    if params.exploration == "first-dissimilar":
        cyc = np.abs(_dot(M[:, CYCLE_A, :], M[:, CYCLE_B, :]))  # (B, 3)
        low, mid = cyc < DISSIMILAR, cyc < params.kappa_thr
        pick = np.where(low.any(axis=1), np.argmax(low, axis=1), np.argmax(mid, axis=1))
        first_row, second_row = CYCLE_A[pick], CYCLE_B[pick]
    first_row = np.where(n_filled < 3, first[:, 0], first_row)
    second_row = np.where(n_filled == 2, first[:, 1], np.where(n_filled < 3, first_row, second_row))
    b_vec = M[rows, second_row]
    if params.exploration == "first-dissimilar":
        parallel = (n_filled == 2) & (np.abs(_dot(M[rows, first_row], b_vec)) > PARALLEL)
        b_vec = np.where(parallel[:, None], b_vec + r, b_vec)
    q = _normal(M[rows, first_row], b_vec, r)
    q = np.where((n_filled == 0)[:, None], _unit(r), q)
    ready = full & ~similar & ~coplanar
    return np.asarray(np.where(ready[:, None], np.nan, params.w_expl * q), dtype=np.float64)


def choose_row(
    state: EstimatorState, params: EstimatorParams, u_hat: NDArray[np.float64]
) -> NDArray[np.intp]:
    """Row of M to overwrite with the unit move ``u_hat`` (seed Section 2.1, step 4).

    The first empty row if any; otherwise by ``params.replacement``:

    * ``"paper"``: ``argmax_r |M_r . u_hat|``.
    * ``"weighted"``: ``argmax_r |M_r . u_hat| * sum_{s != r} |M_r . M_s|``.
    * ``"pair"``: the older row of the most similar pair if ``|M_k . M_m| > kappa_thr``; else
      the row outside the least similar pair if ``|det M| < det_min``; else as ``"paper"``.
    * ``"fresh"``: the oldest row whose replacement leaves a usable basis (``|det| >=
      det_min`` and every pairwise ``|M_k . M_m| <= kappa_thr``); if no row does, the row
      whose replacement gives the largest ``|det|``. Under the paper's rule a row that the
      agent's moves never come close to is never refreshed, so one bad range difference can
      steer the agent for tens of seconds (``papers/estimator_findings.md``, Finding 6).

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
    return row_to_replace(state.M, state.row_time, state.row_end, params, u_hat)


def replacement_geometry(
    M: NDArray[np.float64], u_hat: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``|det|`` and largest pairwise ``|M_k . M_m|`` of the basis with row i replaced by
    ``u_hat``, for i = 0, 1, 2; shapes (B, 3) each.

    The cross product of the two kept rows and the dot products are formed in the fixed order
    of the compiled observe kernel, so both give the same bits.
    """
    dets = np.empty(M.shape[:2])
    sims = np.empty(M.shape[:2])
    for i, (j, m) in enumerate(((1, 2), (0, 2), (0, 1))):
        a, c = M[:, j], M[:, m]
        cross = np.stack(
            [
                a[:, 1] * c[:, 2] - a[:, 2] * c[:, 1],
                a[:, 2] * c[:, 0] - a[:, 0] * c[:, 2],
                a[:, 0] * c[:, 1] - a[:, 1] * c[:, 0],
            ],
            axis=1,
        )
        dets[:, i] = np.abs(_dot(u_hat, cross))
        sims[:, i] = np.maximum(
            np.maximum(np.abs(_dot(u_hat, a)), np.abs(_dot(u_hat, c))), np.abs(_dot(a, c))
        )
    return dets, sims


def _oldest_usable_row(
    M: NDArray[np.float64],
    row_end: NDArray[np.int64],
    params: EstimatorParams,
    u_hat: NDArray[np.float64],
) -> NDArray[np.intp]:
    """The ``"fresh"`` rule of :func:`choose_row` for full bases."""
    dets, sims = replacement_geometry(M, u_hat)
    usable = ~(dets < params.det_min) & ~(sims > params.kappa_thr)
    age_key = np.where(usable, row_end.astype(np.float64), np.inf)
    return np.asarray(
        np.where(usable.any(axis=1), np.argmin(age_key, axis=1), np.argmax(dets, axis=1)),
        dtype=np.intp,
    )


def row_to_replace(
    M: NDArray[np.float64],
    row_time: NDArray[np.float64],
    row_end: NDArray[np.int64],
    params: EstimatorParams,
    u_hat: NDArray[np.float64],
) -> NDArray[np.intp]:
    """:func:`choose_row` on the state's arrays ``M`` (B, 3, 3), ``row_time`` (B, 3) (s,
    NaN = empty) and ``row_end`` (B, 3) (write order), for callers that hold no state."""
    filled = np.isfinite(row_time)
    dots = np.abs(_dot(M, u_hat[:, None, :]))
    if params.replacement == "paper":
        rule = np.argmax(dots, axis=1)
    elif params.replacement == "weighted":
        gram = np.abs(_dot(M[:, :, None, :], M[:, None, :, :]))
        redundancy = gram.sum(axis=2) - np.einsum("brr->br", gram)
        rule = np.argmax(dots * redundancy, axis=1)
    elif params.replacement == "fresh":
        rule = _oldest_usable_row(M, row_end, params, u_hat)
    else:
        geo = basis_geometry(M, row_end)
        rule = np.where(
            geo.max_similarity > params.kappa_thr,
            geo.old,
            np.where(geo.abs_det < params.det_min, geo.least_third, np.argmax(dots, axis=1)),
        )
    empty = ~filled
    return np.asarray(np.where(empty.any(axis=1), np.argmax(empty, axis=1), rule), dtype=np.intp)
