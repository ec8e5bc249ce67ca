"""Real UWB ranges: the noise models fitted and compared, and every predictor on the flight.

``python -m analysis realdata --out DIR [--data FILE]`` (default: the MILUV segment shipped
in ``dynamics/data/miluv``, :mod:`dynamics.uwb_data`) writes ``realdata.json``,
``realdata.md`` and four figures (:mod:`analysis.report.realdata_figures`).

Noise (``noise``, ``models``, ``tails``)
    Errors are measured minus motion-capture range, m, per link kind (robot-robot,
    robot-anchor). Split in time: the flight is cut into blocks of ``split_block`` s (2 s)
    from its first reading; the even blocks are fitted, the odd ones held back
    (:func:`time_split`). Alternating blocks keep the fitted and held-back parts alike in
    what the robots did (the first seconds of the shipped segment are on the ground and far
    quieter than the flight); the literal reading, the first two thirds fitted and the last
    third held back, is reported too (``models_late_split``). Every family of
    :data:`dynamics.range_noise.NOISE_FAMILIES` is fitted by maximum likelihood on the
    fitted part and scored by its log-likelihood per held-back reading;
    ``tails`` holds ``P(error > x)`` for ``x`` = 0.1-1.0 m, held-back readings against each
    model.
Predictors (``predictors``)
    Each tag is an agent. Its odometry is its own displacement from motion capture (plus an
    optional white velocity error, ``odometry_sigma_v``, through
    :func:`dynamics.error_model.displacement_error_std`); its channels are the anchors
    (static) and the other robots' tags (moving). Every ``1 / tick_hz`` s each predictor is
    fed the latest reading of every channel (held between readings, as the simulator's
    rate-limited sensor holds them). A *sample* is a reading on a link and the first later
    reading on the same link once the tag has moved at least ``s_thr`` (the closed-loop
    estimator's movement threshold) from where it was, within ``max_gap`` s: the predictor,
    in its state at the last tick before the first reading, predicts the range change of the
    tag's displacement between the two readings. ``rmse`` scores it against the
    motion-capture range change (what the controller needs), ``rmse_measured`` against the
    measured one; ``rmse_zero`` predicts no change; ``skill = 1 - rmse / rmse_zero``. Where
    a predictor is not ready it is scored as predicting zero, and ``coverage`` is the share of
    samples where it was ready. ``nees`` is the mean of ``err^2 / var`` over the ready
    samples of predictors that state a variance (consistent: 1). Intervals (``skill_ci``,
    95 %) are percentile bootstraps over independent blocks: a block is one link (pair of
    ends) in one ``boot_block`` s (4 s) stretch of the flight; ``n_blocks`` says how many.
    All predictors are scored on the same samples.
Simulated heavy tail (``simulated``)
    What the outlier-robust variants gain where the estimators can work at all: agents fly
    3-D random headings at 0.5 m/s among the flight's anchors (:class:`SimFlightParams`),
    reading every anchor each 0.05 s with errors of the scenario's ``uwb`` noise (the fit's
    core, tail and per-link bias) or white noise of the same std; every ``every`` ticks a
    random candidate of length ``s_thr`` is scored against its true range change
    (:func:`simulated_skill`). ``n_sim_seeds`` seeds, the robust variant and its base on the
    same readings: paired gains with a t-interval and the worst seed (:func:`robust_gains`).
    The real flight cannot show this: in its 20 s few tags close enough move windows for
    the window regressions to be ready.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from analysis.engine.claims import t_interval
from analysis.engine.config import SimConfig, load_scenario
from analysis.engine.io import OutputDir, dumps_json
from dynamics.error_model import displacement_error_std
from dynamics.range_noise import (
    NOISE_FAMILIES,
    fit_noise,
    heldback_loglik,
    noise_sample,
    tail_probability,
)
from dynamics.uwb_data import LINK_KINDS, FlightData, load_flight
from ephemeral.estimator.robust import (
    ROBUST_PREDICTOR_NAMES,
    MedianFilteredPredictor,
    RobustWindowPredictor,
    make_robust_predictor,
)
from ephemeral.predictors import MPPredictor, OraclePredictor, Predictor
from ephemeral.predictors.pointfit import PointFitParams, PointFitPredictor

__all__ = [
    "FIGURES",
    "POINT_FIT_VARIANTS",
    "ROBUST_PAIRS",
    "TAIL_X",
    "RealdataParams",
    "Samples",
    "SimFlightParams",
    "Streams",
    "build_predictor",
    "channel_ready",
    "fit_models",
    "make_samples",
    "make_streams",
    "noise_figures",
    "predictor_names",
    "robust_gains",
    "run_realdata",
    "score_predictors",
    "simulated_skill",
    "summarise_scores",
    "time_split",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Thresholds of the tail probabilities ``P(error > x)``, m.
TAIL_X = tuple(round(0.1 * i, 1) for i in range(1, 11))
#: The figures the command writes.
FIGURES = ("error_density.png", "qq.png", "link_bias.png", "predictor_skill.png")
#: Variants of the registry's ``point-fit`` scored beside it on the flight (open loop only):
#: its loss replaced by plain least squares or Cauchy's (95 % efficiency, k 2.385), fed each
#: channel's median of its last 5 distinct readings, or keeping held readings as new ones.
POINT_FIT_VARIANTS: dict[str, tuple[dict[str, Any], int]] = {
    "point-fit-l2": ({"loss": "l2"}, 1),
    "point-fit-cauchy": ({"loss": "cauchy", "loss_k": 2.385}, 1),
    "point-fit-median": ({}, 5),
    "point-fit-held": ({"skip_repeats": False}, 1),
}


@dataclass(frozen=True)
class RealdataParams:
    """Settings of :func:`run_realdata`.

    Attributes
    ----------
    scenario : str
        Scenario whose estimator and predictor settings the predictors use (its range noise
        scale is their assumed noise std).
    tick_hz : float
        Rate at which the predictors are fed, Hz (> 0).
    split_block : float
        Length of the alternating fit / held-back blocks of the noise fits, s (> 0).
    boot_block : float
        Length of the bootstrap's time blocks, s (> 0).
    n_boot : int
        Bootstrap resamples (>= 100).
    max_gap : float or None
        Longest time between a sample's two readings, s (> 0); None: the scenario's
        ``estimator.t_thr``.
    s_thr : float or None
        Smallest own displacement of a sample, m (> 0); None: the scenario's ``s_thr``.
    odometry_sigma_v : float
        Std of a white velocity error added to the odometry, m/s (>= 0; 0: motion capture).
    n_sim_seeds : int
        Draws of the simulated readings (>= 0; 0 skips that part).
    seed : int
        Seed of the bootstrap, the odometry error and the simulated readings.
    held_variant : bool
        Also score ``point-fit-held`` (the point fit taking held readings as new ones; it
        keeps every tick's reading and costs about four times the rest of the point fits
        together: 18 s of CPU on the shipped segment). Default False.
    """

    scenario: str = "aerial-a-uwb"
    tick_hz: float = 20.0
    split_block: float = 2.0
    boot_block: float = 4.0
    n_boot: int = 1000
    max_gap: float | None = None
    s_thr: float | None = None
    odometry_sigma_v: float = 0.0
    n_sim_seeds: int = 10
    seed: int = 0
    held_variant: bool = False

    def __post_init__(self) -> None:
        for name in ("tick_hz", "split_block", "boot_block"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        for name in ("max_gap", "s_thr"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be None or a finite number > 0, got {value!r}")
        if not (np.isfinite(self.odometry_sigma_v) and self.odometry_sigma_v >= 0):
            raise ValueError(f"odometry_sigma_v must be >= 0 m/s, got {self.odometry_sigma_v!r}")
        if self.n_boot < 100:
            raise ValueError(f"n_boot must be >= 100, got {self.n_boot!r}")
        if self.n_sim_seeds < 0:
            raise ValueError(f"n_sim_seeds must be >= 0, got {self.n_sim_seeds!r}")


# -- noise --------------------------------------------------------------------------------


def _kind_masks(flight: FlightData) -> dict[str, BoolArray]:
    rr = flight.robot_robot
    return {LINK_KINDS[0]: rr, LINK_KINDS[1]: ~rr}


def noise_figures(flight: FlightData) -> dict[str, dict[str, float]]:
    """Per link kind: ``n``, ``mean``, ``std``, ``median_abs``, ``p95_abs`` of the errors, m.

    Examples
    --------
    >>> round(noise_figures(load_flight())["robot_robot"]["std"], 3)
    0.175
    """
    err = flight.error
    out = {}
    for kind, m in _kind_masks(flight).items():
        e = err[m]
        out[kind] = {
            "n": int(e.size),
            "mean": float(np.mean(e)) if e.size else float("nan"),
            "std": float(np.std(e)) if e.size else float("nan"),
            "median_abs": float(np.median(np.abs(e))) if e.size else float("nan"),
            "p95_abs": float(np.percentile(np.abs(e), 95)) if e.size else float("nan"),
        }
    return out


def time_split(times: FloatArray, block: float) -> BoolArray:
    """(N,) True for readings in the even ``block``-second blocks from the first reading
    (fitted), False for the odd ones (held back).

    Examples
    --------
    >>> time_split(np.array([0.0, 1.9, 2.0, 4.5]), 2.0).tolist()
    [True, True, False, True]
    """
    idx = np.floor((times - times[0]) / block).astype(np.int64)
    return np.asarray(idx % 2 == 0)


def _late_split(times: FloatArray) -> BoolArray:
    return np.asarray(times < times[0] + (times[-1] - times[0]) * 2.0 / 3.0)


def fit_models(flight: FlightData, fit_mask: BoolArray) -> list[dict[str, Any]]:
    """Every family fitted per link kind on ``fit_mask``, scored on the rest.

    Returns
    -------
    list of dict
        ``{name, link, loglik_per_reading, params}`` (nats per held-back reading; the
        parameters of :func:`dynamics.range_noise.fit_noise`), kinds with fewer than 10
        readings on either side skipped.
    """
    err, links = flight.error, flight.link
    rows = []
    for kind, m in _kind_masks(flight).items():
        a, b = m & fit_mask, m & ~fit_mask
        if a.sum() < 10 or b.sum() < 10:
            continue
        for name in NOISE_FAMILIES:
            params = fit_noise(name, err[a], links[a])
            ll = heldback_loglik(
                name, params, err[b], test_links=links[b], fit=err[a], fit_links=links[a]
            )
            rows.append({"name": name, "link": kind, "loglik_per_reading": ll, "params": params})
    return rows


def tail_table(
    flight: FlightData, fit_mask: BoolArray, models: list[dict[str, Any]]
) -> dict[str, Any]:
    """``P(error > x)`` for :data:`TAIL_X`: held-back readings and every model, per kind."""
    err = flight.error
    out: dict[str, Any] = {"x": list(TAIL_X)}
    for kind, m in _kind_masks(flight).items():
        e = err[m & ~fit_mask]
        if e.size == 0:
            continue
        entry = {"heldback": [float(np.mean(e > x)) for x in TAIL_X], "n_heldback": int(e.size)}
        for row in models:
            if row["link"] == kind:
                entry[row["name"]] = tail_probability(row["name"], row["params"], TAIL_X).tolist()
        out[kind] = entry
    return out


def link_biases(flight: FlightData) -> list[dict[str, Any]]:
    """Per link: kind, number of readings, median error in the fitted and held-back blocks
    (m), the figure's data (a bias that persists lies on the diagonal)."""
    err, links = flight.error, flight.link
    fit = time_split(flight.times, 2.0)
    kinds = flight.kind
    rows = []
    for lk in np.unique(links):
        m = links == lk
        rows.append({
            "link": int(lk), "kind": str(kinds[m][0]), "n": int(m.sum()),
            "median_fit": float(np.median(err[m & fit])) if np.any(m & fit) else None,
            "median_heldback": float(np.median(err[m & ~fit])) if np.any(m & ~fit) else None,
        })  # fmt: skip
    return rows


# -- predictors: the flight as agents -------------------------------------------------------


def predictor_names(*, held_variant: bool = True) -> tuple[str, ...]:
    """Every predictor the toolkit has, by name: the one place this study reads them from.

    The registry (:data:`ephemeral.predictors.REGISTRY`: the agents' own estimator, the
    oracle, RLS, the EKF/UKF baselines and the M/P family), then the outlier-robust and
    span-aware variants of :data:`ephemeral.estimator.robust.ROBUST_PREDICTOR_NAMES` (open
    loop only here: the span variants predict NaN outside their span, which the closed
    loop's decision does not accept), then the variants of the point fit
    (:data:`POINT_FIT_VARIANTS`; ``held_variant=False`` leaves out ``point-fit-held``).
    """
    import analysis.engine.predictors  # noqa: F401  (registers the analysis-only entries)
    from ephemeral.predictors import REGISTRY

    robust = (n for n in ROBUST_PREDICTOR_NAMES if n not in REGISTRY)
    variants = (n for n in POINT_FIT_VARIANTS if held_variant or n != "point-fit-held")
    return (*REGISTRY, *robust, *variants)


def build_predictor(name: str, cfg: SimConfig, n_agents: int, n_channels: int) -> Predictor:
    """The predictor ``name`` (:func:`predictor_names`) for B agents and K channels, with the
    scenario's settings; ``"estimator"`` is the agents' own M/P basis."""
    from analysis.engine.predictors import SIGMA_FLOOR, closed_loop_predictor
    from ephemeral.predictors import REGISTRY

    sigma = max(cfg.range.noise_scale, SIGMA_FLOOR)
    if name == "estimator":
        return MPPredictor(n_agents, n_channels, cfg.estimator_params(), sigma)
    if name in ROBUST_PREDICTOR_NAMES:
        return make_robust_predictor(name, n_agents, n_channels, cfg.estimator_params(), sigma)
    if name in POINT_FIT_VARIANTS:
        change, window = POINT_FIT_VARIANTS[name]
        inner = PointFitPredictor(n_agents, n_channels, PointFitParams(**change), sigma)
        return inner if window == 1 else MedianFilteredPredictor(inner, window)
    if name not in REGISTRY:
        raise ValueError(f"predictor must be one of {predictor_names()}, got {name!r}")
    named = dataclasses.replace(cfg, search=dataclasses.replace(cfg.search, predictor=name))
    built = closed_loop_predictor(named, n_agents, n_channels)
    if built is None:  # pragma: no cover - only "estimator" builds nothing
        raise ValueError(f"predictor {name!r} builds nothing")
    return built


@dataclass(frozen=True)
class Streams:
    """What B tag agents see at ``n`` ticks (K channels: anchors, then the other robots' tags).

    Attributes
    ----------
    times : ndarray, shape (n,)
        Tick times, s.
    odo : ndarray, shape (n, B, 3)
        Odometry positions (motion capture plus the optional error), m, world frame.
    true_pos : ndarray, shape (n, B, 3)
        Motion-capture tag positions, m.
    channel_pos : ndarray, shape (n, B, K, 3)
        Motion-capture positions of what each channel ranges to, m.
    held : ndarray, shape (n, B, K)
        Latest reading of each channel at the tick, m (NaN before the first).
    channel_ids : ndarray of int, shape (B, K)
        Anchor or tag id of each channel.
    static : ndarray of bool, shape (K,)
        Anchors (True) and tags.
    """

    times: FloatArray
    odo: FloatArray
    true_pos: FloatArray
    channel_pos: FloatArray
    held: FloatArray
    channel_ids: IntArray
    static: BoolArray


def _interp(times: FloatArray, t: FloatArray, values: FloatArray) -> FloatArray:
    flat = values.reshape(values.shape[0], -1)
    out = np.stack([np.interp(times, t, flat[:, j]) for j in range(flat.shape[1])], axis=1)
    return out.reshape((times.size, *values.shape[1:]))


def _channels(flight: FlightData) -> tuple[IntArray, BoolArray]:
    tags, anchors = flight.tag_ids, flight.anchor_ids
    rows = []
    for i in range(len(tags)):
        others = [t for j, t in enumerate(tags) if flight.tag_robot[j] != flight.tag_robot[i]]
        rows.append([*anchors, *others])
    width = {len(r) for r in rows}
    if len(width) != 1:
        raise ValueError("every robot must carry the same number of tags")
    static = np.array([True] * len(anchors) + [False] * (width.pop() - len(anchors)))
    return np.array(rows, dtype=np.int64), static


def _position_of(flight: FlightData, ident: int, rows_pos: FloatArray) -> FloatArray:
    """Positions (N, 3) of a tag or anchor at every reading row."""
    if ident in flight.tag_ids:
        return rows_pos[:, flight.tag_ids.index(ident)]
    return np.broadcast_to(
        flight.anchor_positions[flight.anchor_ids.index(ident)], (rows_pos.shape[0], 3)
    )


def make_streams(
    flight: FlightData,
    tick_hz: float,
    *,
    measured: FloatArray | None = None,
    odometry_sigma_v: float = 0.0,
    rng: np.random.Generator | None = None,
) -> Streams:
    """The flight as tick streams for its tag agents (see :class:`Streams`).

    ``measured`` (N,) replaces the readings (the simulated part); ``odometry_sigma_v`` (m/s)
    adds a white velocity error to the odometry, drawn from ``rng``.
    """
    t = flight.times
    times = np.arange(t[0], t[-1] + 1e-9, 1.0 / tick_hz)
    ids, static = _channels(flight)
    B, K = ids.shape
    true_pos = _interp(times, t, flight.tag_positions)  # (n, B, 3) for B = tags
    channel_pos = np.empty((times.size, B, K, 3))
    for k in range(K):
        for b in range(B):
            channel_pos[:, b, k] = _interp(
                times, t, _position_of(flight, int(ids[b, k]), flight.tag_positions)
            )
    odo = true_pos.copy()
    if odometry_sigma_v > 0.0:
        if rng is None:
            raise ValueError("odometry_sigma_v > 0 needs a numpy Generator (rng)")
        step = float(displacement_error_std(1.0 / tick_hz, velocity_error_std=odometry_sigma_v))
        odo += np.cumsum(step * rng.standard_normal(odo.shape), axis=0)
    reading = flight.measured if measured is None else measured
    held = np.full((times.size, B, K), np.nan)
    tick_of = np.searchsorted(times, t, side="left")  # first tick at or after each reading
    for b, tag in enumerate(flight.tag_ids):
        for k in range(K):
            other = int(ids[b, k])
            m = ((flight.from_id == tag) & (flight.to_id == other)) | (
                (flight.to_id == tag) & (flight.from_id == other)
            )
            idx = np.flatnonzero(m)
            if idx.size == 0:
                continue
            col = np.full(times.size, np.nan)
            # the latest reading at or before each tick: later readings overwrite
            col[tick_of[idx].clip(max=times.size - 1)] = reading[idx]
            filled = np.where(np.isfinite(col), np.arange(times.size), -1)
            last = np.maximum.accumulate(filled)
            held[:, b, k] = np.where(last >= 0, col[np.maximum(last, 0)], np.nan)
    return Streams(times, odo, true_pos, channel_pos, held, ids, static)


@dataclass(frozen=True)
class Samples:
    """S samples (see the module docstring), the same for every predictor.

    Attributes
    ----------
    agent, channel, tick : ndarray of int, shape (S,)
        Tag agent, channel and the tick whose state predicts (the last at or before the
        first reading).
    u : ndarray, shape (S, 3)
        The tag's odometry displacement between the two readings, m.
    truth, measured : ndarray, shape (S,)
        Motion-capture and measured range change, m.
    static : ndarray of bool, shape (S,)
        Anchor channel.
    block : ndarray of int, shape (S,)
        Bootstrap block (link x time block).
    """

    agent: IntArray
    channel: IntArray
    tick: IntArray
    u: FloatArray
    truth: FloatArray
    measured: FloatArray
    static: BoolArray
    block: IntArray

    @property
    def n(self) -> int:
        """S."""
        return int(self.agent.size)


def make_samples(
    flight: FlightData,
    streams: Streams,
    *,
    s_thr: float,
    max_gap: float,
    boot_block: float,
    measured: FloatArray | None = None,
) -> Samples:
    """Every sample of the flight (pairs of readings on one link, the tag moved >= s_thr)."""
    t = flight.times
    reading = flight.measured if measured is None else measured
    true_r = flight.true_range
    times = streams.times
    K = streams.channel_ids.shape[1]
    out: dict[str, list[Any]] = {k: [] for k in ("agent", "channel", "tick", "u", "truth",
                                                  "measured", "static", "block")}  # fmt: skip
    for b, tag in enumerate(flight.tag_ids):
        pos = flight.tag_positions[:, b]
        odo_at = _interp(t, times, streams.odo[:, b])  # odometry at every reading time
        for k in range(K):
            other = int(streams.channel_ids[b, k])
            idx = np.flatnonzero(
                ((flight.from_id == tag) & (flight.to_id == other))
                | ((flight.to_id == tag) & (flight.from_id == other))
            )
            for n_i, i in enumerate(idx):
                later = idx[n_i + 1 :]
                later = later[t[later] - t[i] <= max_gap]
                moved = np.linalg.norm(pos[later] - pos[i], axis=1) >= s_thr
                if not moved.any():
                    continue
                j = later[np.argmax(moved)]
                tick = int(np.searchsorted(times, t[i], side="right") - 1)
                if tick < 1:
                    continue
                out["agent"].append(b)
                out["channel"].append(k)
                out["tick"].append(tick)
                out["u"].append(odo_at[j] - odo_at[i])
                out["truth"].append(true_r[j] - true_r[i])
                out["measured"].append(reading[j] - reading[i])
                out["static"].append(bool(streams.static[k]))
                pair = 100 * min(tag, other) + max(tag, other)
                out["block"].append(pair * 1000 + int((t[i] - t[0]) // boot_block))
    if not out["agent"]:
        raise ValueError("the flight has no sample: no tag moved s_thr between two readings")
    return Samples(
        agent=np.array(out["agent"], dtype=np.int64),
        channel=np.array(out["channel"], dtype=np.int64),
        tick=np.array(out["tick"], dtype=np.int64),
        u=np.array(out["u"], dtype=np.float64).reshape(-1, 3),
        truth=np.array(out["truth"], dtype=np.float64),
        measured=np.array(out["measured"], dtype=np.float64),
        static=np.array(out["static"], dtype=bool),
        block=np.array(out["block"], dtype=np.int64),
    )


def channel_ready(pred: Predictor) -> BoolArray:
    """(B, K) bool: which channels' predictions are usable.

    Where the predictor states readiness per channel (the window regressions and the range
    field: ``fit.ready``; the span variants: ``span.ready``; a median-filtered one: its
    inner predictor's), that; otherwise its per-agent ``ready`` for every channel. A tag
    whose fit to one anchor is ready is scored on that anchor even if another channel of
    its (a tag it rarely hears) is not.
    """
    inner = pred.inner if isinstance(pred, MedianFilteredPredictor) else pred
    if isinstance(inner, RobustWindowPredictor) and inner.robust.span:
        return np.asarray(inner.span.ready, dtype=np.bool_)
    fit = getattr(inner, "fit", None)
    per = getattr(fit, "ready", None)
    if isinstance(per, np.ndarray) and per.shape == (pred.n_agents, pred.n_channels):
        return np.asarray(per, dtype=np.bool_)
    ready = np.asarray(pred.ready, dtype=np.bool_)
    return np.asarray(np.broadcast_to(ready[:, None], (pred.n_agents, pred.n_channels)))


def score_predictors(
    names: Sequence[str],
    streams: Streams,
    samples: Samples,
    cfg: SimConfig,
    *,
    on_done: Callable[[str, float], None] | None = None,
) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Feed every predictor the streams; its prediction and variance (NaN: none) per sample.

    Returns
    -------
    dict
        name -> ``(prediction (S,), variance (S,))``, m and m^2, NaN where not ready.
    """
    n_ticks, B, K = streams.held.shape
    by_tick: dict[int, IntArray] = {}
    for tick in np.unique(samples.tick):
        by_tick[int(tick)] = np.flatnonzero(samples.tick == tick)
    du_all = np.diff(streams.odo, axis=0, prepend=streams.odo[:1])
    ch_du = np.diff(streams.channel_pos, axis=0, prepend=streams.channel_pos[:1])
    out = {}
    for name in names:
        start = time.perf_counter()
        pred = build_predictor(name, cfg, B, K)
        pred_s = np.full(samples.n, np.nan)
        var_s = np.full(samples.n, np.nan)
        has_var = hasattr(pred, "predict_variance")
        share = getattr(pred, "share_odometry", None) if getattr(pred, "shared", False) else None
        for tick in range(n_ticks):
            if share is not None:
                share(np.where(streams.static[None, :, None], 0.0, ch_du[tick]))
            pred.observe(float(streams.times[tick]), streams.held[tick], du_all[tick])
            sel = by_tick.get(tick)
            if sel is None:
                continue
            if isinstance(pred, OraclePredictor):
                pred.set_geometry(streams.true_pos[tick], streams.channel_pos[tick])
            q = samples.u[sel]
            ch = pred.predict(q)  # (B, C, K)
            cols = np.arange(sel.size)
            ready = channel_ready(pred)[samples.agent[sel], samples.channel[sel]]
            val = ch[samples.agent[sel], cols, samples.channel[sel]]
            pred_s[sel] = np.where(ready, val, np.nan)
            if has_var:
                v = pred.predict_variance(q)[samples.agent[sel], cols, samples.channel[sel]]  # type: ignore[attr-defined]
                var_s[sel] = np.where(ready, v, np.nan)
        out[name] = (pred_s, var_s)
        if on_done is not None:
            on_done(name, time.perf_counter() - start)
    return out


def _bootstrap_skill(
    rng: np.random.Generator, err2: FloatArray, zero2: FloatArray, block: IntArray, n_boot: int
) -> tuple[float, float]:
    _, inv = np.unique(block, return_inverse=True)
    n_b = int(inv.max()) + 1
    se = np.bincount(inv, err2, n_b)
    sz = np.bincount(inv, zero2, n_b)
    draws = rng.integers(0, n_b, size=(n_boot, n_b))
    num, den = se[draws].sum(axis=1), sz[draws].sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        skill = 1.0 - np.sqrt(num / den)
    lo, hi = np.nanpercentile(skill, [2.5, 97.5])
    return float(lo), float(hi)


def summarise_scores(
    scores: Mapping[str, tuple[FloatArray, FloatArray]],
    samples: Samples,
    rng: np.random.Generator,
    n_boot: int,
) -> list[dict[str, Any]]:
    """One row per predictor and channel class: the ``predictors`` entries of
    ``realdata.json`` plus ``n_samples`` and ``n_blocks``."""
    rows = []
    for name, (pred, var) in scores.items():
        for channels, m in (("static", samples.static), ("moving", ~samples.static)):
            if not m.any():
                continue
            p, v = pred[m], var[m]
            ready = np.isfinite(p)
            used = np.where(ready, p, 0.0)
            truth, meas = samples.truth[m], samples.measured[m]
            err2, zero2 = (used - truth) ** 2, truth**2
            rmse, rmse_zero = float(np.sqrt(err2.mean())), float(np.sqrt(zero2.mean()))
            ok_v = ready & np.isfinite(v) & (v > 0)
            nees = float(np.mean((p[ok_v] - truth[ok_v]) ** 2 / v[ok_v])) if ok_v.any() else None
            rows.append({
                "name": name,
                "channels": channels,
                "rmse": rmse,
                "rmse_zero": rmse_zero,
                "skill": 1.0 - rmse / rmse_zero if rmse_zero > 0 else None,
                "skill_ci": list(_bootstrap_skill(rng, err2, zero2, samples.block[m], n_boot)),
                "coverage": float(ready.mean()),
                "nees": nees,
                "rmse_measured": float(np.sqrt(np.mean((used - meas) ** 2))),
                "n_samples": int(m.sum()),
                "n_blocks": int(np.unique(samples.block[m]).size),
            })  # fmt: skip
    return rows


# -- the simulated heavy tail -----------------------------------------------------------------

#: (base, robust variant) pairs compared on simulated readings.
ROBUST_PAIRS = (
    ("wls", "wls-tukey"),
    ("wls-unit-curved", "wls-unit-curved-tukey"),
    ("mp-lsq", "mp-lsq-median"),
    ("wls", "wls-median"),
    ("wls-unit-curved", "wls-unit-curved-median"),
)


@dataclass(frozen=True)
class SimFlightParams:
    """A synthetic flight among the anchors, where the own moves do span three dimensions.

    Attributes
    ----------
    n_agents : int
        Agents flown at once (independent of each other), >= 1.
    n_ticks : int
        Ticks per flight, > warmup.
    dt : float
        Tick, s (> 0); a fresh reading of every anchor each tick.
    speed : float
        Constant speed, m/s (> 0); the heading turns by a white change of ``turn`` m/s per
        tick (renormalised to ``speed``).
    turn : float
        Heading change per tick, m/s (>= 0).
    warmup : int
        Ticks before the first scored candidate.
    every : int
        Ticks between scored candidates (one random direction of length ``s_thr`` each).
    """

    n_agents: int = 8
    n_ticks: int = 300
    dt: float = 0.05
    speed: float = 0.5
    turn: float = 0.15
    warmup: int = 100
    every: int = 10

    def __post_init__(self) -> None:
        if self.n_agents < 1 or self.warmup < 0 or self.every < 1:
            raise ValueError("n_agents and every must be >= 1 and warmup >= 0")
        if self.n_ticks <= self.warmup:
            raise ValueError(f"n_ticks must exceed warmup ({self.warmup}), got {self.n_ticks}")
        for name in ("dt", "speed"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {getattr(self, name)!r}")
        if not (np.isfinite(self.turn) and self.turn >= 0):
            raise ValueError(f"turn must be a finite number >= 0, got {self.turn!r}")


def simulated_skill(
    names: Sequence[str],
    cfg: SimConfig,
    anchors: FloatArray,
    noise: str,
    rng: np.random.Generator,
    sim: SimFlightParams | None = None,
) -> dict[str, float]:
    """Skill on the anchors of every predictor in one synthetic flight (module docstring).

    Parameters
    ----------
    names : sequence of str
        Predictors (:func:`predictor_names`), all fed the same readings.
    cfg : SimConfig
        Its ``range`` section's ``uwb_*`` parameters draw the ``"uwb"`` errors (a bias per
        agent and anchor, drawn once, then core or tail per reading); ``"white"`` draws
        ``N(0, noise_std^2)`` of the same std (:attr:`dynamics.sensors.RangeSensorParams.
        noise_std`). Its estimator settings and ``s_thr`` are the predictors'.
    anchors : ndarray, shape (A, 3)
        Static points, m; the agents start at their centroid.
    noise : {"uwb", "white"}
    rng : numpy.random.Generator
    sim : SimFlightParams, optional

    Returns
    -------
    dict
        name -> ``1 - rmse / rmse_zero`` over the scored candidates (not ready: zero).
    """
    if noise not in ("uwb", "white"):
        raise ValueError(f"noise must be 'uwb' or 'white', got {noise!r}")
    sim = sim or SimFlightParams()
    r = cfg.range
    s_thr = cfg.estimator.s_thr
    B, K = sim.n_agents, anchors.shape[0]
    preds = {n: build_predictor(n, cfg, B, K) for n in names}
    pos = np.broadcast_to(anchors.mean(axis=0), (B, 3)).copy()
    vel = rng.standard_normal((B, 3))
    vel *= sim.speed / np.linalg.norm(vel, axis=1, keepdims=True)
    bias = r.uwb_link_bias_std * rng.standard_normal((B, K))
    uwb = {
        "core_mean": r.uwb_core_mean, "core_std": r.uwb_core_std, "tail_prob": r.uwb_tail_prob,
        "tail_mean": r.uwb_tail_mean, "tail_std": r.uwb_tail_std,
    }  # fmt: skip
    sq_err = {n: 0.0 for n in names}
    sq_zero = 0.0
    for tick in range(sim.n_ticks):
        vel += sim.turn * rng.standard_normal((B, 3)) / np.sqrt(sim.dt) * sim.dt
        vel *= sim.speed / np.linalg.norm(vel, axis=1, keepdims=True)
        du = vel * sim.dt
        pos = pos + du
        true = np.linalg.norm(pos[:, None, :] - anchors[None], axis=-1)
        if noise == "uwb":
            e = bias + noise_sample("mixture", uwb, rng, (B, K))
        else:
            e = r.noise_std * rng.standard_normal((B, K))
        reading = np.maximum(true + e, 0.0)
        for pred in preds.values():
            pred.observe(tick * sim.dt, reading, du)
        if tick < sim.warmup or (tick - sim.warmup) % sim.every:
            continue
        q = rng.standard_normal((1, 3))
        q *= s_thr / np.linalg.norm(q)
        truth = np.linalg.norm(pos[:, None, :] + q[None] - anchors[None], axis=-1) - true
        sq_zero += float(np.sum(truth**2))
        for n, pred in preds.items():
            ch = pred.predict(q)[:, 0, :]
            used = np.where(channel_ready(pred) & np.isfinite(ch), ch, 0.0)
            sq_err[n] += float(np.sum((used - truth) ** 2))
    return {n: 1.0 - float(np.sqrt(sq_err[n] / sq_zero)) for n in names}


def robust_gains(
    cfg: SimConfig,
    anchors: FloatArray,
    n_seeds: int,
    seed: int = 0,
    pairs: Sequence[tuple[str, str]] = ROBUST_PAIRS,
    sim: SimFlightParams | None = None,
) -> dict[str, Any]:
    """Skill of every predictor of ``pairs`` and the robust variants' gains over their base,
    per seed, under ``uwb`` noise and white noise of the same std.

    Each seed draws one synthetic flight per noise (:func:`simulated_skill`,
    ``numpy.random.default_rng([seed, i, noise])``); every predictor of that seed sees the
    same readings, so the gain is paired. Returns, per noise, ``skill`` (name -> per-seed
    list, mean, 95 % t-interval) and ``gain`` (``"robust-vs-base"`` -> per-seed list, mean,
    t-interval, worst seed).
    """
    if n_seeds < 2:
        raise ValueError(f"n_seeds must be >= 2 (an interval needs two), got {n_seeds!r}")
    names = list(dict.fromkeys(n for pair in pairs for n in pair))
    out: dict[str, Any] = {"n_seeds": n_seeds, "noise_std": cfg.range.noise_std,
                           "sim": dataclasses.asdict(sim or SimFlightParams())}  # fmt: skip
    for code, noise in enumerate(("uwb", "white")):
        per = [
            simulated_skill(names, cfg, anchors, noise, np.random.default_rng([seed, i, code]), sim)
            for i in range(n_seeds)
        ]
        skill = {}
        for n in names:
            v = [p[n] for p in per]
            skill[n] = {"per_seed": v, "mean": float(np.mean(v)), "ci95": list(t_interval(v))}
        gain = {}
        for base, robust in pairs:
            d = [p[robust] - p[base] for p in per]
            worst = int(np.argmin(d))
            gain[f"{robust}-vs-{base}"] = {
                "per_seed": d, "mean": float(np.mean(d)), "ci95": list(t_interval(d)),
                "worst": d[worst], "worst_seed": worst,
            }  # fmt: skip
        out[noise] = {"skill": skill, "gain": gain}
    return out


# -- the command --------------------------------------------------------------------------------


def _markdown(result: dict[str, Any]) -> str:
    lines = ["# Real UWB ranges: noise models and predictors", "", f"Data: `{result['data']}`", ""]
    lines += [
        "## Errors (measured minus motion capture, m)",
        "",
        "| link | n | mean | std | median abs | p95 abs |",
        "|---|---|---|---|---|---|",
    ]
    for kind, s in result["noise"].items():
        lines.append(
            f"| {kind} | {s['n']} | {s['mean']:.3f} | {s['std']:.3f} | "
            f"{s['median_abs']:.3f} | {s['p95_abs']:.3f} |"
        )
    lines += [
        "",
        "## Models: log-likelihood per held-back reading (nats)",
        "",
        "| model | link | held-back (alternating 2 s blocks) | held-back (last third) |",
        "|---|---|---|---|",
    ]
    late = {(m["name"], m["link"]): m["loglik_per_reading"] for m in result["models_late_split"]}
    for m in result["models"]:
        lat = late.get((m["name"], m["link"]))
        lines.append(
            f"| {m['name']} | {m['link']} | {m['loglik_per_reading']:.3f} | "
            f"{'-' if lat is None else format(lat, '.3f')} |"
        )
    lines += ["", "## P(error > x), held-back readings and models", ""]
    xs = result["tails"]["x"]
    for kind in LINK_KINDS:
        if kind not in result["tails"]:
            continue
        tail = result["tails"][kind]
        lines += [
            f"{kind} ({tail['n_heldback']} held-back readings):",
            "",
            "| x [m] | " + " | ".join(f"{x:.1f}" for x in xs) + " |",
            "|---|" + "---|" * len(xs),
        ]
        for key, vals in tail.items():
            if key == "n_heldback":
                continue
            lines.append(f"| {key} | " + " | ".join(f"{v:.3f}" for v in vals) + " |")
        lines.append("")
    return "\n".join(lines + _markdown_predictors(result)) + "\n"


def _markdown_predictors(result: dict[str, Any]) -> list[str]:
    pr = result["predictors_meta"]
    lines = [
        "## Predictors on the flight",
        "",
        f"{pr['n_samples']} samples (moves of at least {pr['s_thr']:.2f} m within "
        f"{pr['max_gap']:.1f} s), the same for all; intervals: bootstrap over "
        f"{pr['n_blocks_static']} static and {pr['n_blocks_moving']} moving blocks "
        f"(link x {pr['boot_block']:.0f} s), {pr['n_boot']} resamples.",
        "",
        "| predictor | channels | rmse [m] | rmse_zero [m] | skill | 95 % interval | "
        "coverage | NEES | rmse vs measured [m] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in sorted(
        result["predictors"], key=lambda r: (r["channels"] != "static", -(r["skill"] or -9))
    ):
        nees = "-" if row["nees"] is None else f"{row['nees']:.2f}"
        lines.append(
            f"| {row['name']} | {row['channels']} | {row['rmse']:.3f} | "
            f"{row['rmse_zero']:.3f} | {row['skill']:+.3f} | "
            f"[{row['skill_ci'][0]:+.3f}, {row['skill_ci'][1]:+.3f}] | "
            f"{row['coverage']:.2f} | {nees} | {row['rmse_measured']:.3f} |"
        )
    return lines + _markdown_simulated(result)


def _markdown_simulated(result: dict[str, Any]) -> list[str]:
    sim = result.get("simulated")
    lines: list[str] = []
    if sim:
        lines += [
            "",
            f"## Robust variants on simulated readings ({sim['n_seeds']} seeds, 3-D moves among "
            "the anchors, skill on the anchors)",
            "",
            "Gain = robust variant's skill minus its base's, paired per seed: mean [95 % "
            "t-interval] (worst seed).",
            "",
            "| pair | uwb noise | white, same std |",
            "|---|---|---|",
        ]
        for key, u in sim["uwb"]["gain"].items():
            w = sim["white"]["gain"][key]
            lines.append(
                f"| {key} | {u['mean']:+.3f} [{u['ci95'][0]:+.3f}, {u['ci95'][1]:+.3f}] "
                f"({u['worst']:+.3f}) | {w['mean']:+.3f} [{w['ci95'][0]:+.3f}, "
                f"{w['ci95'][1]:+.3f}] ({w['worst']:+.3f}) |"
            )
        lines += ["", "| predictor | skill, uwb | skill, white |", "|---|---|---|"]
        for name, u in sim["uwb"]["skill"].items():
            w = sim["white"]["skill"][name]
            lines.append(
                f"| {name} | {u['mean']:+.3f} [{u['ci95'][0]:+.3f}, {u['ci95'][1]:+.3f}] | "
                f"{w['mean']:+.3f} [{w['ci95'][0]:+.3f}, {w['ci95'][1]:+.3f}] |"
            )
    return lines


_ROW_KEYS = ("name", "channels", "rmse", "rmse_zero", "skill", "skill_ci", "coverage", "nees",
             "rmse_measured")  # fmt: skip


def _predictor_entries(
    rows: list[dict[str, Any]],
    samples: Samples,
    params: RealdataParams,
    s_thr: float,
    max_gap: float,
) -> dict[str, Any]:
    """The ``predictors`` and ``predictors_meta`` entries of ``realdata.json``."""
    return {
        "predictors": [{k: r[k] for k in _ROW_KEYS} for r in rows],
        "predictors_meta": {
            "n_samples": samples.n,
            "n_static": int(samples.static.sum()),
            "n_moving": int((~samples.static).sum()),
            "s_thr": s_thr,
            "max_gap": max_gap,
            "tick_hz": params.tick_hz,
            "boot_block": params.boot_block,
            "n_boot": params.n_boot,
            "n_blocks_static": int(np.unique(samples.block[samples.static]).size),
            "n_blocks_moving": int(np.unique(samples.block[~samples.static]).size),
            "odometry_sigma_v": params.odometry_sigma_v,
            "scenario": params.scenario,
        },
    }


def run_realdata(
    out_dir: Path,
    *,
    data: Path | None = None,
    params: RealdataParams | None = None,
    force: bool = False,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """The whole study (module docstring); writes ``realdata.json``, ``realdata.md`` and
    :data:`FIGURES` atomically into ``out_dir`` and returns the JSON's content.

    Raises
    ------
    dynamics.uwb_data.FlightDataError
        For a file not in the flight format (before anything is written).
    analysis.engine.io.OutputConflictError
        A file of this command's is already there and was not written by the toolkit.
    """
    from analysis.report.realdata_figures import save_realdata_figures

    params = params or RealdataParams()
    out = OutputDir(out_dir, command="realdata", force=force,
                    planned=["realdata.json", "realdata.md", *FIGURES])  # fmt: skip
    t0 = time.perf_counter()

    def stage(text: str) -> None:
        log(f"realdata [{time.perf_counter() - t0:5.1f} s] {text}")

    flight = load_flight(data)
    stage(f"loaded {flight.n_readings} readings from {flight.source}")
    noise = noise_figures(flight)
    fit_mask = time_split(flight.times, params.split_block)
    models = fit_models(flight, fit_mask)
    models_late = fit_models(flight, _late_split(flight.times))
    tails = tail_table(flight, fit_mask, models)
    stage(f"fitted {len(NOISE_FAMILIES)} noise models per link kind, two splits")
    cfg = load_scenario(params.scenario)
    s_thr = params.s_thr if params.s_thr is not None else cfg.estimator.s_thr
    max_gap = params.max_gap if params.max_gap is not None else cfg.estimator_params().t_thr
    rng = np.random.default_rng(params.seed)
    streams = make_streams(flight, params.tick_hz, odometry_sigma_v=params.odometry_sigma_v,
                           rng=np.random.default_rng([params.seed, 2]))  # fmt: skip
    samples = make_samples(flight, streams, s_thr=s_thr, max_gap=max_gap,
                           boot_block=params.boot_block)  # fmt: skip
    names = predictor_names(held_variant=params.held_variant)
    scores = score_predictors(names, streams, samples, cfg)
    rows = summarise_scores(scores, samples, rng, params.n_boot)
    stage(f"scored {len(names)} predictors on {samples.n} samples")
    simulated: dict[str, Any] | None = None
    if params.n_sim_seeds > 0:
        simulated = robust_gains(cfg, flight.anchor_positions, params.n_sim_seeds, params.seed)
        stage(f"robust variants on simulated readings: {params.n_sim_seeds} seeds, uwb and white")
    result: dict[str, Any] = {
        "data": Path(flight.source).name if data is None else str(data),
        "noise": noise,
        "models": models,
        "models_late_split": models_late,
        "split": {
            "fit": f"even {params.split_block:g} s blocks",
            "heldback": "odd blocks",
            "n_fit": int(fit_mask.sum()),
            "n_heldback": int((~fit_mask).sum()),
        },
        "tails": tails,
        "link_bias": link_biases(flight),
        **_predictor_entries(rows, samples, params, s_thr, max_gap),
        "params": dataclasses.asdict(params),
    }
    if simulated is not None:
        result["simulated"] = simulated
    with out.staging() as st:
        (st / "realdata.json").write_text(dumps_json(result) + "\n")
        (st / "realdata.md").write_text(_markdown(result))
        save_realdata_figures(result, flight, fit_mask, st)
    stage(f"wrote realdata.json, realdata.md and {len(FIGURES)} figures to {out_dir}")
    return result


# -- the point fit on the simulator's open-loop scenes ---------------------------------------------

#: Predictors compared with ``point-fit`` on the open-loop scenes (:func:`pointfit_openloop`).
OPENLOOP_COMPARED = ("mp-difference", "mp-lsq", "wls-unit-curved", "field", "point-fit", "rls",
                     "ekf")  # fmt: skip


def pointfit_openloop(
    out_dir: Path,
    *,
    n_agents: int = 16,
    sigma: float = 0.1,
    seed: int = 2026,
    names: Sequence[str] = OPENLOOP_COMPARED,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """The point fit against the open-loop evaluation's estimators on the curves' scenes.

    The static and ``moving-1x`` scenes of the error-vs-noise curve
    (:func:`analysis.studies.openloop.curve_error_vs_range_noise`: full-length scenes, s_thr
    0.35 m, the M/P windows as the closed loop closes them) at one noise level, ``n_agents``
    agents each (the independent realisations of the bootstrap intervals), every predictor
    on the same readings and samples (:func:`analysis.studies.openloop_eval.run_fair`).
    Writes ``openloop.json`` (``rows``: :func:`analysis.studies.openloop_eval.summary_rows`
    per scene) into ``out_dir`` and returns it.
    """
    from analysis.engine.openloop_sim import make_scene
    from analysis.studies.openloop import SCENES, _scene, _t_thr
    from analysis.studies.openloop_eval import run_fair, summary_rows
    from ephemeral.estimator import EstimatorParams

    out = OutputDir(out_dir, command="realdata-pointfit", planned=["openloop.json"])
    rows: list[dict[str, Any]] = []
    for code, scene_name in enumerate(("static", "moving-1x")):
        start = time.perf_counter()
        rng = np.random.default_rng([seed, code])
        scene = _scene(False)
        ratio = SCENES[scene_name]
        params = EstimatorParams(s_thr=0.35, t_thr=_t_thr(0.35, scene), replacement="fresh",
                                 max_age=30.0)  # fmt: skip
        sig = np.full(n_agents, sigma)
        traj = make_scene(rng, n_agents, scene, speed_ratio=ratio)
        res = run_fair(rng, traj, scene, params, sig, estimators=names, speed_ratio=ratio)
        keys: dict[str, float | str] = {"sigma_range": sigma, "s_thr": 0.35, "scene": scene_name}
        rows += summary_rows(rng, res, sig == sigma, keys)
        log(f"realdata-pointfit [{time.perf_counter() - start:5.1f} s] {scene_name}: "
            f"{len(names)} predictors, {n_agents} agents")  # fmt: skip
    doc = {"n_agents": n_agents, "sigma_range": sigma, "seed": seed, "rows": rows}
    out.write_json("openloop.json", doc)
    return doc
