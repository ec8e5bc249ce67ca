"""Conformance checks for any object implementing :class:`ephemeral.predictors.Predictor`.

Each check takes a *factory*, ``factory(n_agents, n_channels) -> Predictor``, because the
properties compare fresh predictors fed different histories. The searched properties (seed
Sec. 2, Eqs. 4-11) are:

``linear_exactness``
    On range channels that are linear in position, three exact moves along a
    well-conditioned basis make the predictor ready and its predictions exact.
``rotation_invariance``
    Rotating the whole scene (points and moves) rotates the predictions with it.
``channel_permutation``
    Permuting the channels permutes the predictions the same way.
``rejects_bad_input``
    ``observe`` raises ``ValueError`` for each malformed input of :data:`BAD_INPUTS` and
    leaves the predictor exactly as it was (checked by behaviour against a twin that never
    saw the bad call); a failure names every bad input mishandled, not only the first.
``accepts_missing_ranges``
    A NaN range (not measured) is valid input, never an error.

``covariance_consistency`` is a fixed-seed Monte Carlo test of ``predict_variance`` (the NEES
band), not a search. :func:`check_predictor` runs them all. The rules, with the exception each
bad input must raise, are written out in :class:`ephemeral.predictors.Predictor`.

Tolerances scale with the conditioning of the move set (``cond(M)``), the size of the ranges
and of the candidates, as in the toolkit's own tests.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import hypothesis
import numpy as np
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from ephemeral.predictors import Predictor
from ephemeral.testing._runner import PropertyViolation, run_search
from ephemeral.testing.report import ConformanceReport, SuiteReport, Verdict
from ephemeral.testing.strategies import LinearField, linear_fields, move_sets, point_channels

__all__ = [
    "BAD_INPUTS",
    "PredictorFactory",
    "check_accepts_missing_ranges",
    "check_channel_permutation",
    "check_covariance_consistency",
    "check_linear_exactness",
    "check_predictor",
    "check_rejects_bad_input",
    "check_rotation_invariance",
    "feed_moves",
]

FloatArray = NDArray[np.float64]
PredictorFactory = Callable[[int, int], Predictor]
Examples = Sequence[dict[str, Any]]

#: The malformed inputs ``rejects_bad_input`` feeds to ``observe``: ranges of shape
#: (B, K + 1), du of shape (B, 2), a NaN time, a time before the previous one, a NaN or
#: infinite displacement, a negative or infinite range.
BAD_INPUTS = (
    "ranges_shape", "du_shape", "t_nan", "t_backwards", "du_nan", "du_inf",
    "range_negative", "range_inf",
)

_DT = 0.1  # s between the readings the checks feed


def _subject(factory: PredictorFactory, name: str | None) -> str:
    if name is not None:
        return name
    try:
        return type(factory(1, 1)).__name__
    except Exception:
        return getattr(factory, "__qualname__", repr(factory))


def feed_moves(
    predictor: Predictor,
    ranges_at: Callable[[FloatArray], FloatArray],
    moves: ArrayLike,
    *,
    t0: float = 0.0,
    dt: float = _DT,
) -> FloatArray:
    """Feed a snapshot at the origin, then one reading after each move; exact displacements.

    Parameters
    ----------
    predictor : Predictor
        B agents.
    ranges_at : callable
        ``ranges_at(p)``: (B, K) ranges, m, at positions ``p`` (B, 3) m.
    moves : array_like, shape (B, n, 3)
        The moves, m, odometry frame.
    t0, dt : float
        Time of the snapshot and between readings, s.

    Returns
    -------
    ndarray, shape (B, 3)
        The final positions, m.
    """
    m = np.asarray(moves, dtype=np.float64)
    p = np.zeros((m.shape[0], 3))
    predictor.observe(t0, ranges_at(p), np.zeros_like(p))
    for i in range(m.shape[1]):
        p = p + m[:, i]
        predictor.observe(t0 + dt * (i + 1), ranges_at(p), m[:, i])
    return p


def _point_ranges(points: FloatArray) -> Callable[[FloatArray], FloatArray]:
    return lambda p: np.asarray(np.linalg.norm(points[None] - p[:, None, :], axis=-1))


def _ready_or_fail(pred: Predictor, moves: FloatArray) -> None:
    ready = np.asarray(pred.ready)
    if ready.shape != (pred.n_agents,):
        raise PropertyViolation(f"ready must have shape ({pred.n_agents},), found {ready.shape}")
    if not ready.all():
        lengths = np.linalg.norm(moves, axis=-1).round(3).tolist()
        raise PropertyViolation(
            f"not ready after three exact moves of lengths {lengths} m along a "
            f"well-conditioned basis (cond {_cond(moves):.3g})"
        )


def _predict(pred: Predictor, candidates: FloatArray) -> FloatArray:
    out = np.asarray(pred.predict(candidates), dtype=np.float64)
    want = (pred.n_agents, candidates.shape[0], pred.n_channels)
    if out.shape != want:
        raise PropertyViolation(f"predict must return shape {want}, found {out.shape}")
    return out


def _cond(moves: FloatArray) -> float:
    m = moves.reshape(-1, 3, 3)[0]
    return float(np.linalg.cond(m / np.linalg.norm(m, axis=1, keepdims=True)))


_candidates = arrays(np.float64, (6, 3), elements=st.floats(-2.0, 2.0))


# --- linear exactness --------------------------------------------------------------------


def check_linear_exactness(
    factory: PredictorFactory,
    *,
    min_move: float = 0.36,
    rtol: float = 1e-12,
    max_channels: int = 4,
    name: str | None = None,
    settings: hypothesis.settings | None = None,
    seed: int | None = None,
    examples: Examples = (),
) -> ConformanceReport:
    """Exact predictions on linear range fields (seed Eqs. 4-11 are exact there).

    One agent at the origin observes K channels ``r(p) = c + G p`` (c in [5, 20] m, entries
    of G in [-1, 1] m/m, K in [1, max_channels]), makes three exact moves of length in
    [min_move, 1] m along a well-conditioned basis, and predicts six candidates in
    [-2, 2]^3 m. Property: ready, and ``|predict(U) - U G^T| <= rtol cond(M) (1 + max c)
    (1 + max |U|) / min_move`` entrywise (M: the unit move directions).

    Parameters
    ----------
    factory : callable
        ``factory(n_agents, n_channels)`` -> a fresh predictor.
    min_move : float
        Shortest move, m; must exceed the predictor's own movement threshold.
    rtol : float
        Relative tolerance per unit of conditioning.
    max_channels : int
        Largest K drawn.
    name : str, optional
        Subject name in the report (default: the predictor's class name).
    settings : hypothesis.settings, optional
        Default: the loaded profile.
    seed : int, optional
        Seed of the search (see :func:`ephemeral.testing.run_search`).
    examples : sequence of dict
        Explicit inputs (``field``, ``moves``, ``candidates``) run first.

    Returns
    -------
    ConformanceReport
    """

    def body(field: LinearField, moves: FloatArray, candidates: FloatArray) -> None:
        pred = factory(1, field.n_channels)
        feed_moves(pred, field.ranges, moves[None])
        _ready_or_fail(pred, moves)
        got = _predict(pred, candidates)[0]
        want = candidates @ field.G.T
        lengths = np.linalg.norm(moves, axis=1)
        tol = (rtol * _cond(moves) * (1 + np.abs(field.c).max())
               * (1 + np.abs(candidates).max()) / lengths.min())
        err = np.abs(got - want)
        if not np.all(err <= tol):
            c, k = np.unravel_index(int(np.nanargmax(np.where(np.isnan(err), np.inf, err))),
                                    err.shape)
            raise PropertyViolation(
                f"channel {k}, candidate {candidates[c].tolist()} m: predicted "
                f"{float(got[c, k])!r} m, exact {float(want[c, k])!r} m (|error| {err[c, k]:.3g} > "
                f"tolerance {tol:.3g} m)"
            )

    return run_search(
        "linear_exactness",
        "three exact moves on linear range fields give exact predictions (Eqs. 4-11)",
        _subject(factory, name),
        body,
        {"field": linear_fields(max_channels=max_channels), "moves": move_sets(min_move),
         "candidates": _candidates},
        settings=settings, seed=seed, examples=examples,
    )


# --- rotation invariance -----------------------------------------------------------------


def check_rotation_invariance(
    factory: PredictorFactory,
    *,
    min_move: float = 0.36,
    rtol: float = 1e-11,
    max_channels: int = 4,
    name: str | None = None,
    settings: hypothesis.settings | None = None,
    seed: int | None = None,
    examples: Examples = (),
) -> ConformanceReport:
    """Rotating the scene rotates the predictions: ``pred_R(R U) = pred(U)``.

    K in [1, max_channels] static points at 2-8 m, three exact moves (lengths in
    [min_move, 1] m), a rotation R; one predictor sees the scene, a second the scene and the
    moves rotated by R. Tolerance ``rtol cond(M)`` m on each predicted change.
    Arguments as :func:`check_linear_exactness`.
    """
    from ephemeral.testing.strategies import rotations

    def body(points: FloatArray, moves: FloatArray, rotation: FloatArray,
             candidates: FloatArray) -> None:
        k = points.shape[0]
        a, b = factory(1, k), factory(1, k)
        feed_moves(a, _point_ranges(points), moves[None])
        feed_moves(b, _point_ranges(points @ rotation.T), (moves @ rotation.T)[None])
        _ready_or_fail(a, moves)
        _ready_or_fail(b, moves @ rotation.T)
        pa = _predict(a, candidates)[0]
        pb = _predict(b, candidates @ rotation.T)[0]
        tol = rtol * _cond(moves)
        err = np.abs(pa - pb)
        if not np.all(err <= tol):
            raise PropertyViolation(
                f"predictions differ by up to {np.nanmax(np.where(np.isnan(err), np.inf, err)):.3g}"
                f" m after rotating the scene (tolerance {tol:.3g} m):\n"
                f"  original {pa.tolist()}\n  rotated  {pb.tolist()}"
            )

    return run_search(
        "rotation_invariance",
        "rotating points and moves together rotates the predictions (frame invariance)",
        _subject(factory, name),
        body,
        {"points": point_channels(max_channels=max_channels), "moves": move_sets(min_move),
         "rotation": rotations(), "candidates": _candidates},
        settings=settings, seed=seed, examples=examples,
    )


# --- channel permutation -----------------------------------------------------------------


@st.composite
def _points_and_permutation(draw: st.DrawFn, max_channels: int) -> tuple[FloatArray, list[int]]:
    points = draw(point_channels(min_channels=2, max_channels=max_channels))
    perm = draw(st.permutations(list(range(points.shape[0]))))
    return points, perm


def check_channel_permutation(
    factory: PredictorFactory,
    *,
    min_move: float = 0.36,
    rtol: float = 1e-12,
    max_channels: int = 4,
    name: str | None = None,
    settings: hypothesis.settings | None = None,
    seed: int | None = None,
    examples: Examples = (),
) -> ConformanceReport:
    """Permuting the channels permutes the predictions: ``pred_perm[..., j] = pred[..., perm[j]]``.

    K in [2, max_channels] static points at 2-8 m, three exact moves, a permutation of the
    channels. Tolerance ``rtol cond(M) (1 + max range)`` m. Arguments as
    :func:`check_linear_exactness`; ``examples`` take ``scene=(points, perm)``.
    """

    def body(scene: tuple[FloatArray, list[int]], moves: FloatArray,
             candidates: FloatArray) -> None:
        points, perm = scene
        k = points.shape[0]
        a, b = factory(1, k), factory(1, k)
        feed_moves(a, _point_ranges(points), moves[None])
        feed_moves(b, _point_ranges(points[perm]), moves[None])
        _ready_or_fail(a, moves)
        _ready_or_fail(b, moves)
        pa = _predict(a, candidates)[0][:, perm]
        pb = _predict(b, candidates)[0]
        tol = rtol * _cond(moves) * (1 + np.linalg.norm(points, axis=1).max())
        err = np.abs(pa - pb)
        bad = ~(err <= tol)
        if bad.any():
            j = int(np.flatnonzero(bad.any(axis=0))[0])
            raise PropertyViolation(
                f"the point measured on channel {perm[j]} is predicted {pa[:, j].tolist()} m "
                f"there and {pb[:, j].tolist()} m when measured on channel {j} "
                f"(tolerance {tol:.3g} m)"
            )

    return run_search(
        "channel_permutation",
        "permuting the range channels permutes the predictions (no channel is special)",
        _subject(factory, name),
        body,
        {"scene": _points_and_permutation(max_channels), "moves": move_sets(min_move),
         "candidates": _candidates},
        settings=settings, seed=seed, examples=examples,
    )


# --- bad input -----------------------------------------------------------------------------


def _same_behaviour(a: Predictor, b: Predictor, candidates: FloatArray, when: str) -> None:
    ra, rb = np.asarray(a.ready), np.asarray(b.ready)
    if not np.array_equal(ra, rb):
        raise PropertyViolation(f"{when}: ready is {ra.tolist()}, a twin that never saw the "
                                f"bad call has {rb.tolist()}")
    pa, pb = _predict(a, candidates), _predict(b, candidates)
    if not np.array_equal(pa, pb, equal_nan=True):
        raise PropertyViolation(f"{when}: predictions differ from a twin that never saw the "
                                f"bad call by up to {np.nanmax(np.abs(pa - pb)):.3g} m")


def _bad_call(kind: str, t_last: float, ranges: FloatArray, agent: int, channel: int
              ) -> tuple[float, FloatArray, FloatArray]:
    b = ranges.shape[0]
    t, r, du = t_last + _DT, ranges.copy(), np.zeros((b, 3))
    if kind == "ranges_shape":
        r = np.concatenate([r, r[:, :1]], axis=1)
    elif kind == "du_shape":
        du = np.zeros((b, 2))
    elif kind == "t_nan":
        t = float("nan")
    elif kind == "t_backwards":
        t = t_last - 0.5 * _DT
    elif kind in ("du_nan", "du_inf"):
        du[agent, channel % 3] = np.nan if kind == "du_nan" else np.inf
    elif kind == "range_negative":
        r[agent, channel] = -r[agent, channel]
    elif kind == "range_inf":
        r[agent, channel] = np.inf
    else:
        raise ValueError(f"unknown bad input {kind!r}; known: {BAD_INPUTS}")
    return t, r, du


@st.composite
def _bad_inputs(draw: st.DrawFn, max_channels: int) -> dict[str, Any]:
    points = draw(point_channels(max_channels=max_channels))
    return {
        "points": points,
        "history": draw(st.integers(0, 3)),
        "agent": draw(st.integers(0, 1)),
        "channel": draw(st.integers(0, points.shape[0] - 1)),
    }


def _rejects(factory: PredictorFactory, kind: str, case: dict[str, Any],
             moves: FloatArray) -> None:  # fmt: skip
    """One rule of ``rejects_bad_input``: the bad input ``kind`` after the case's history."""
    points, h = case["points"], case["history"]
    k = points.shape[0]
    a, b = factory(2, k), factory(2, k)
    field = _point_ranges(points)
    both = np.stack([moves[:h], moves[:h] @ np.diag([1.0, -1.0, 1.0])])
    ends = feed_moves(a, field, both)
    feed_moves(b, field, both)
    t_last = _DT * h
    t, r, du = _bad_call(kind, t_last, field(ends), case["agent"], case["channel"])
    try:
        a.observe(t, r, du)
    except ValueError:
        pass
    except Exception as exc:
        raise PropertyViolation(
            f"observe raised {type(exc).__name__}, expected ValueError: {exc}"
        ) from exc
    else:
        raise PropertyViolation(f"observe accepted it (t={t!r}, ranges {r.tolist()}, "
                                f"du {du.tolist()})")
    candidates = np.array([[0.3, 0.0, 0.0], [0.0, -0.2, 0.1], [0.1, 0.1, 0.1]])
    _same_behaviour(a, b, candidates, "after rejecting it")
    step = moves[h % 3][None].repeat(2, axis=0)
    for x in (a, b):
        x.observe(t_last + _DT, field(ends + step), step)
    _same_behaviour(a, b, candidates, "one valid reading after rejecting it")


def check_rejects_bad_input(
    factory: PredictorFactory,
    *,
    min_move: float = 0.36,
    max_channels: int = 3,
    name: str | None = None,
    settings: hypothesis.settings | None = None,
    seed: int | None = None,
    examples: Examples = (),
) -> ConformanceReport:
    """Malformed input raises ``ValueError`` and changes nothing; every rule in one run.

    Two agents observe K in [1, max_channels] static points; after 0-3 valid moves each of
    :data:`BAD_INPUTS` in turn is fed to a fresh pair of predictors (the rules are listed in
    :class:`ephemeral.predictors.Predictor`). Property, per bad input: ``observe`` raises
    ``ValueError`` (``ShapeError`` is one), and afterwards the predictor behaves exactly like
    a twin fed the same valid history without the bad call: the same ``ready`` and
    bit-identical predictions, now and after one more valid reading. A failure names every
    bad input the predictor mishandles on the counterexample found, one line each, not only
    the first. Arguments as :func:`check_linear_exactness`; ``examples`` take
    ``case={"points", "history", "agent", "channel"}`` and ``moves`` (a ``"kind"`` entry,
    which earlier versions drew, is ignored: every kind is fed).
    """

    def body(case: dict[str, Any], moves: FloatArray) -> None:
        failed: list[str] = []
        for kind in BAD_INPUTS:
            try:
                _rejects(factory, kind, case, moves)
            except PropertyViolation as exc:
                failed.append(f"{kind}: {exc}")
        if failed:
            raise PropertyViolation(
                f"{len(failed)} of {len(BAD_INPUTS)} bad inputs mishandled:\n" + "\n".join(failed)
            )

    return run_search(
        "rejects_bad_input",
        "observe raises ValueError for each malformed input and leaves the predictor unchanged",
        _subject(factory, name),
        body,
        {"case": _bad_inputs(max_channels), "moves": move_sets(min_move)},
        settings=settings, seed=seed, examples=examples,
    )


def check_accepts_missing_ranges(
    factory: PredictorFactory,
    *,
    min_move: float = 0.36,
    max_channels: int = 3,
    name: str | None = None,
    settings: hypothesis.settings | None = None,
    seed: int | None = None,
    examples: Examples = (),
) -> ConformanceReport:
    """A NaN range (a channel not measured) is valid input: ``observe`` does not raise.

    Two agents, K in [1, max_channels] static points, three moves; at one drawn reading one
    drawn (agent, channel) entry is NaN. Arguments as :func:`check_linear_exactness`.
    """

    def body(points: FloatArray, moves: FloatArray, when: int, agent: int, channel: int
             ) -> None:
        k = points.shape[0]
        pred = factory(2, k)
        field = _point_ranges(points)
        channel = channel % k
        p = np.zeros((2, 3))
        for i in range(4):
            du = np.zeros((2, 3)) if i == 0 else moves[i - 1][None].repeat(2, axis=0)
            p = p + du
            r = field(p)
            if i == when:
                r[agent, channel] = np.nan
            try:
                pred.observe(_DT * i, r, du)
            except Exception as exc:
                raise PropertyViolation(
                    f"observe raised {type(exc).__name__} for a NaN range at reading {i}, "
                    f"agent {agent}, channel {channel}: {exc}"
                ) from exc

    return run_search(
        "accepts_missing_ranges",
        "a NaN range means 'not measured' and is never an error",
        _subject(factory, name),
        body,
        {"points": point_channels(max_channels=max_channels), "moves": move_sets(min_move),
         "when": st.integers(0, 3), "agent": st.integers(0, 1),
         "channel": st.integers(0, max_channels - 1)},
        settings=settings, seed=seed, examples=examples,
    )


# --- covariance consistency (fixed seed) ------------------------------------------------


def _seed_of(rng: np.random.Generator) -> int | None:
    entropy = getattr(getattr(rng.bit_generator, "seed_seq", None), "entropy", None)
    return entropy if isinstance(entropy, int) else None


def check_covariance_consistency(
    factory: PredictorFactory,
    rng: np.random.Generator,
    *,
    sigma_range: float = 0.01,
    n_runs: int = 400,
    level: float = 0.95,
    name: str | None = None,
) -> ConformanceReport:
    """Mean NEES of ``predict_variance`` within its chi-square band (fixed seed, no search).

    ``n_runs`` agents observe two linear channels ``r(p) = c + G p`` (rows of G unit, c = 5
    and 8 m) with independent Gaussian range noise of std ``sigma_range`` m, and make three
    exact 0.4 m moves along a well-conditioned basis. For the candidate (0.2, -0.2, 0.4) m
    the error ``e`` of each predicted change has stated variance ``v``; the mean of
    ``e^2 / v`` over the 2 N terms (independent chi-square(1) variables when the variance is
    right) must lie in the two-sided ``level`` band ``[chi2.ppf(a/2, 2N), chi2.ppf(1 - a/2,
    2N)] / 2N``, ``a = 1 - level``. The nominal false-alarm rate is ``1 - level`` per seed;
    the outcome is fixed by ``rng``.

    Parameters
    ----------
    factory : callable
        ``factory(n_agents, n_channels)`` -> a predictor with ``predict_variance`` built for
        the same ``sigma_range`` (e.g. ``MPPredictor(b, k, params, sigma_range=0.01)``).
    rng : numpy.random.Generator
        Source of the range noise.
    sigma_range : float
        Range noise std, m, > 0.
    n_runs : int
        Monte Carlo runs N (agents of one batch), >= 10.
    level : float
        Coverage of the band, in (0, 1).
    name : str, optional
        Subject name in the report.

    Returns
    -------
    ConformanceReport
        ``verdict "error"`` if the predictor has no ``predict_variance`` or is not ready.
    """
    if not (np.isfinite(sigma_range) and sigma_range > 0):
        raise ValueError(f"sigma_range must be a finite number > 0 m, got {sigma_range!r}")
    if int(n_runs) != n_runs or n_runs < 10:
        raise ValueError(f"n_runs must be an integer >= 10, got {n_runs!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level!r}")
    statement = (f"mean NEES of predict_variance in its {100 * level:g} % chi-square band "
                 f"({n_runs} runs, range noise {sigma_range:g} m)")
    subject = _subject(factory, name)
    seed = _seed_of(rng)

    def report(verdict: Verdict, message: str) -> ConformanceReport:
        return ConformanceReport("covariance_consistency", subject, verdict, statement,
                                 message=message, seed=seed, n_examples=n_runs)

    g = np.array([[0.6, -0.8, 0.0], [0.0, 0.6, 0.8]])
    c = np.array([5.0, 8.0])
    dirs = np.array([[1.0, 0.0, 0.0], [0.6, 0.8, 0.0], [0.2, 0.4, 0.9]])
    moves = 0.4 * dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    u = np.array([[0.2, -0.2, 0.4]])
    pred = factory(n_runs, 2)
    if not callable(getattr(pred, "predict_variance", None)):
        return report("error", f"{type(pred).__name__} has no predict_variance")

    def noisy(p: FloatArray) -> FloatArray:
        return np.asarray(c + p @ g.T + sigma_range * rng.standard_normal((n_runs, 2)))

    feed_moves(pred, noisy, np.broadcast_to(moves, (n_runs, 3, 3)))
    if not np.asarray(pred.ready).all():
        return report("error", "not ready after three exact 0.4 m moves")
    err = np.asarray(pred.predict(u))[:, 0, :] - (u @ g.T)[0]
    var = np.asarray(pred.predict_variance(u))[:, 0, :]  # type: ignore[attr-defined]
    if not (np.all(np.isfinite(var)) and np.all(var > 0)):
        return report("fail", "predict_variance returned non-finite or non-positive values")
    dof = err.size
    mean = float(np.mean(err**2 / var))
    a = 1.0 - level
    lo, hi = stats.chi2.ppf(a / 2, dof) / dof, stats.chi2.ppf(1 - a / 2, dof) / dof
    text = f"mean NEES {mean:.3f} over {dof} terms, band [{lo:.3f}, {hi:.3f}]"
    if mean > hi:
        return report("fail", text + ": the stated variance is too small (optimistic)")
    if mean < lo:
        return report("fail", text + ": the stated variance is too large (pessimistic)")
    return report("pass", text)


# --- the whole suite -------------------------------------------------------------------------


def check_predictor(
    factory: PredictorFactory,
    *,
    rng: np.random.Generator | None = None,
    sigma_range: float = 0.01,
    min_move: float = 0.36,
    name: str | None = None,
    settings: hypothesis.settings | None = None,
    seed: int | None = None,
) -> SuiteReport:
    """Every predictor property; ``covariance_consistency`` only when ``rng`` is given and
    the predictor has ``predict_variance``.

    Parameters
    ----------
    factory : callable
        ``factory(n_agents, n_channels)`` -> a fresh predictor.
    rng : numpy.random.Generator, optional
        Noise source of the fixed-seed NEES check.
    sigma_range : float
        Range noise std of the NEES check, m (the factory must use the same).
    min_move : float
        Shortest teaching move, m (above the predictor's movement threshold).
    name, settings, seed
        As for :func:`check_linear_exactness` (one seed for every search).

    Returns
    -------
    SuiteReport

    Examples
    --------
    >>> from hypothesis import settings
    >>> from ephemeral.estimator import EstimatorParams
    >>> from ephemeral.predictors import MPPredictor
    >>> params = EstimatorParams(replacement="paper", det_min=0.0)
    >>> suite = check_predictor(lambda b, k: MPPredictor(b, k, params),
    ...                         settings=settings(max_examples=5), seed=1)
    >>> suite.passed, len(suite)
    (True, 5)
    """
    common: dict[str, Any] = {"name": _subject(factory, name), "settings": settings,
                              "seed": seed, "min_move": min_move}
    reports = [
        check_linear_exactness(factory, **common),
        check_rotation_invariance(factory, **common),
        check_channel_permutation(factory, **common),
        check_rejects_bad_input(factory, **common),
        check_accepts_missing_ranges(factory, **common),
    ]
    if rng is not None and callable(getattr(factory(1, 1), "predict_variance", None)):
        reports.append(check_covariance_consistency(
            factory, rng, sigma_range=sigma_range, name=common["name"]))
    return SuiteReport(common["name"], tuple(reports))
