"""Falsification: a Hypothesis-driven search for runs that violate a flock specification.

The seed gives no formal guarantee of non-collision or non-dispersion (its
Section 4.2 argues informally, for two agents); this module tries to break the specifications
of :mod:`analysis.formal.stl` by searching, within the documented ranges of :class:`SearchSpace`,
over the flock size, the spawn configuration (a jittered grid, or two drones spawned close),
the range noise (scale and white/pink model), the estimator's movement threshold ``s_thr`` and
the simulation seed.

Each evaluated example is one short closed-loop simulation (:func:`analysis.engine.loop.simulate`,
one seed) judged by :func:`analysis.formal.stl.evaluate_specs` over the samples after the switch-on.
The search is Hypothesis's: ``hypothesis.find`` with the generate, target and shrink phases,
``hypothesis.target`` on the negated robustness (so the search climbs towards violations), no
example database and a seeded random source. A violation (robustness < 0) is shrunk to a
simpler one, which is saved as a small scenario file. After a shrunk counterexample, a new
round looks for a different one while budget remains; the counterexamples already saved count
as passing in later rounds.

Budget: the number of simulations. Every distinct example is simulated once (results are
cached by parameters, so the shrinker's repeats are free); once the budget is spent, new
examples are treated as not violating and are not simulated, which ends the search.

The adversarial spaces (:data:`ADVERSARIAL`, :data:`ADVERSARIAL_TAIL`,
:mod:`analysis.studies.adversarial`) search spawns in motion, neighbours flying at their
nearest neighbour and bounded adversarial range errors; there the search minimises the
robustness as a share of the case's spawn margin (< 0 exactly for a violation), and besides
Hypothesis a scipy global optimiser can search their vector (``optimiser="de"`` or
``"anneal"``; its best violating case is saved unshrunk). Their counterexample files hold the
case in the ``# falsify:`` line (``adversary``), from which :func:`replay_counterexample`
flies it again.

Outputs in ``out_dir``: ``evaluations.jsonl`` (one row per simulated example, appended and
flushed as it runs), ``counterexample_XX.toml`` (loadable by
:func:`analysis.engine.config.load_scenario`; the searched keys and the ``metrics`` thresholds are
always written; a ``# falsify:`` comment line holds the spec, the simulation seed and the
robustness, see :func:`read_counterexample`) and ``summary.json``.
The same arguments give the same files (the only exception: Hypothesis stops shrinking after
five minutes of wall time, which a very large budget could reach).
"""

from __future__ import annotations

import dataclasses
import json
import math
import random
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import hypothesis
import hypothesis.strategies as st
import numpy as np
from hypothesis import Phase, Verbosity
from hypothesis.errors import NoSuchExample, Unsatisfiable, UnsatisfiedAssumption
from numpy.typing import NDArray
from tqdm.auto import tqdm

from analysis.engine.config import SimConfig, apply_overrides, config_to_dict, load_scenario
from analysis.engine.io import OutputDir, atomic_write_text, dumps_json, output_dir, strict_json
from analysis.engine.loop import simulate, spawn_grid
from analysis.engine.results import FlockRun, provenance, run_summary
from analysis.engine.streams import Streams
from analysis.engine.sweep import point_key
from analysis.engine.world import spawn_positions
from analysis.formal.stl import SpecThresholds, evaluate_specs
from analysis.studies.adversarial import (
    ADVERSARIAL,
    ADVERSARIAL_TAIL,
    AdversarialCase,
    AdversarialSpace,
    BudgetSpent,
    case_from_vector,
    case_vector,
    coverage,
    dimensions,
    optimise,
    simulate_adversarial,
)
from analysis.studies.study import Case
from ephemeral.metrics import dist_threshold

__all__ = [
    "ADVERSARIAL",
    "ADVERSARIAL_TAIL",
    "EXACT",
    "PERTURBATION",
    "WIDE",
    "Counterexample",
    "FalsifyCase",
    "SearchSpace",
    "case_strategy",
    "read_counterexample",
    "replay_counterexample",
    "replay_ensemble",
    "run_falsify",
    "run_robustness",
    "spec_names",
]

#: Keys of :func:`analysis.formal.stl.evaluate_specs` that are not robustness values (sign is not
#: satisfaction), so they cannot be falsified.
_NOT_ROBUSTNESS = frozenset({"longest_violation"})
_HEADER = "# falsify: "
_MAX_ROUNDS = 10
_TARGET_CLAMP = 1e6  # hypothesis.target needs a finite score
#: Spawn perturbation of :func:`replay_ensemble` and of the search's ensemble, m: far below
#: any physical length of the scene, far above rounding (1e-16 relative), so that a verdict
#: which survives it does not rest on the rounding of one BLAS or numpy build.
PERTURBATION = 1e-6


def spec_names() -> list[str]:
    """Names of the specifications that can be falsified (robustness keys of evaluate_specs).

    Examples
    --------
    >>> "safety" in spec_names() and "longest_violation" not in spec_names()
    True
    """
    th = SpecThresholds(dist_thr=1.0, radius_thr=1.0, r_tar=1.0)
    ones = np.ones(2)
    keys = evaluate_specs(np.array([0.0, 1.0]), ones, ones, ones, th)
    return sorted(k for k in keys if k not in _NOT_ROBUSTNESS)


@dataclass(frozen=True)
class SearchSpace:
    """Ranges of the falsification search (all bounds inclusive).

    Attributes
    ----------
    n_drones : tuple of int
        Flock size |D|, (min, max); min >= 2.
    sigma_max : float
        Largest range-noise scale ``range.sigma``, m (the search covers [0, sigma_max]).
    sigma_step : float
        Grid step of sigma, m.
    noise_models : tuple of str
        Range-noise models ``range.noise`` to try (``"white"``, ``"pink"``, ...).
    s_thr : tuple of float
        Movement threshold ``estimator.s_thr`` (seed Sec. 2.1 step 3), (min, max), m.
    s_thr_step : float
        Grid step of s_thr, m.
    jitter_max : float
        Largest spawn jitter per axis, as a fraction of the grid spacing (dimensionless);
        each drone's spawn is moved by up to ``jitter_max * spacing`` along x, y and z.
    jitter_step : float
        Grid step of the jitter fraction (dimensionless).
    pair_gap : tuple of float
        Close-pair layout: distance at which drone 1 is spawned from drone 0, (min, max), m.
    pair_gap_step : float
        Grid step of the gap, m.
    pair_elevation_max : float
        Close-pair layout: largest elevation of the pair's axis above or below the
        horizontal, degrees (the azimuth covers the full circle).
    angle_step : float
        Grid step of the pair's azimuth and elevation, degrees.
    seed_max : int
        Simulation seeds are drawn from [0, seed_max].
    min_spawn_distance : float
        Spawns with two drones closer than this are rejected, m; must exceed the scenario's
        collision threshold, so that no counterexample is a collision at spawn.
    outlier_prob_max : float
        Largest outlier probability per reading ``range.outlier_prob`` (the search covers
        [0, outlier_prob_max] in steps of ``prob_step``); 0 (default): not searched.
    outlier_magnitude_max : float
        Largest mean outlier excess ``range.outlier_magnitude``, m (steps of ``sigma_step``).
    dropout_prob_max : float
        Largest dropout probability per reading ``range.dropout_prob``; 0: not searched.
    prob_step : float
        Grid step of the probabilities (dimensionless).
    ensemble : int
        Not a range but how each case is judged: perturbed replays per case (>= 0). Each case
        is also simulated ``ensemble`` times with its spawn moved by :data:`PERTURBATION`
        (:func:`replay_ensemble`), and its robustness is the largest over the
        ``1 + ensemble`` replays, so a counterexample violates in every one of them (a
        verdict that survives rounding differences); a case then costs ``1 + ensemble``
        simulations (``budget`` counts cases). 0 (default): the case alone.
    """

    n_drones: tuple[int, int] = (3, 9)
    sigma_max: float = 0.2
    sigma_step: float = 0.005
    noise_models: tuple[str, ...] = ("white", "pink")
    s_thr: tuple[float, float] = (0.2, 0.5)
    s_thr_step: float = 0.01
    jitter_max: float = 0.2
    jitter_step: float = 0.01
    pair_gap: tuple[float, float] = (0.4, 1.0)
    pair_gap_step: float = 0.01
    pair_elevation_max: float = 60.0
    angle_step: float = 15.0
    seed_max: int = 2**20 - 1
    min_spawn_distance: float = 0.35
    outlier_prob_max: float = 0.0
    outlier_magnitude_max: float = 0.0
    dropout_prob_max: float = 0.0
    prob_step: float = 0.01
    ensemble: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.ensemble, bool) or not isinstance(self.ensemble, int) \
                or self.ensemble < 0:
            raise ValueError(f"ensemble must be an integer >= 0 (perturbed replays), "
                             f"got {self.ensemble!r}")
        lo, hi = self.n_drones
        if not 2 <= lo <= hi:
            raise ValueError(f"n_drones must be (min, max) with 2 <= min <= max, got {(lo, hi)}")
        for name in ("sigma_step", "s_thr_step", "jitter_step", "pair_gap_step", "angle_step",
                     "min_spawn_distance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("sigma_max", "jitter_max", "pair_elevation_max"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not self.noise_models:
            raise ValueError("noise_models must name at least one model")
        if not 0 < self.s_thr[0] <= self.s_thr[1]:
            raise ValueError(f"s_thr must be (min, max) with 0 < min <= max m, got {self.s_thr}")
        if not self.min_spawn_distance <= self.pair_gap[0] <= self.pair_gap[1]:
            raise ValueError(
                "pair_gap must be (min, max) with min_spawn_distance <= min <= max m, "
                f"got {self.pair_gap}"
            )
        if self.jitter_max >= 0.5:
            raise ValueError(f"jitter_max must be < 0.5 of the spacing, got {self.jitter_max}")
        if self.seed_max < 0:
            raise ValueError(f"seed_max must be >= 0, got {self.seed_max}")
        for name in ("outlier_prob_max", "dropout_prob_max"):
            if not 0 <= getattr(self, name) < 1:
                raise ValueError(f"{name} must be in [0, 1), got {getattr(self, name)}")
        if not self.outlier_magnitude_max >= 0:
            raise ValueError(
                f"outlier_magnitude_max must be >= 0 m, got {self.outlier_magnitude_max}"
            )
        if not self.prob_step > 0:
            raise ValueError(f"prob_step must be > 0, got {self.prob_step}")


#: The wide search: 2-15 drones, range noise up to 0.1 m (white or pink), outliers (up to 5 %
#: of readings, mean excess up to 0.1 m) and dropouts (up to 20 % of readings), close pairs
#: and jittered grids; every run starts blind (no agent has a basis at the switch-on).
WIDE = SearchSpace(
    n_drones=(2, 15), sigma_max=0.1, outlier_prob_max=0.05, outlier_magnitude_max=0.1,
    dropout_prob_max=0.2,
)  # fmt: skip

#: The wide search without range errors (dropouts kept): where the shield's error bound of
#: 0 m holds.
EXACT = dataclasses.replace(WIDE, sigma_max=0.0, outlier_prob_max=0.0, outlier_magnitude_max=0.0)


@dataclass(frozen=True)
class FalsifyCase:
    """One point of the search space (hashable; values already on the search grid).

    Attributes
    ----------
    n_drones : int
        Flock size.
    layout : str
        ``"jitter"`` (grid with per-drone offsets) or ``"close_pair"`` (grid, drone 1 moved
        next to drone 0).
    jitter : tuple of tuple of float
        ``"jitter"``: offsets (x, y, z) per drone as fractions of the grid spacing; empty for
        ``"close_pair"``.
    pair_gap : float
        ``"close_pair"``: distance of drone 1 from drone 0, m (0 for ``"jitter"``).
    pair_azimuth, pair_elevation : float
        ``"close_pair"``: direction from drone 0 to drone 1, degrees (world frame).
    sigma : float
        Range-noise scale, m.
    noise : str
        Range-noise model.
    s_thr : float
        Estimator movement threshold, m.
    seed : int
        Simulation seed.
    outlier_prob, outlier_magnitude, dropout_prob : float
        Range outliers (probability per reading, mean excess in m) and dropouts
        (probability per reading); 0 unless the search space searches them.
    """

    n_drones: int
    layout: str
    jitter: tuple[tuple[float, float, float], ...]
    pair_gap: float
    pair_azimuth: float
    pair_elevation: float
    sigma: float
    noise: str
    s_thr: float
    seed: int
    outlier_prob: float = 0.0
    outlier_magnitude: float = 0.0
    dropout_prob: float = 0.0

    def __post_init__(self) -> None:
        if self.n_drones < 2:
            raise ValueError(f"n_drones must be >= 2, got {self.n_drones}")
        if self.layout not in ("jitter", "close_pair"):
            raise ValueError(f"layout must be 'jitter' or 'close_pair', got {self.layout!r}")
        if self.layout == "jitter" and len(self.jitter) != self.n_drones:
            raise ValueError(
                f"jitter needs one (x, y, z) row per drone ({self.n_drones}), got "
                f"{len(self.jitter)}"
            )
        if self.layout == "close_pair" and not self.pair_gap > 0:
            raise ValueError(f"pair_gap must be > 0 m, got {self.pair_gap}")
        if not (self.sigma >= 0 and self.s_thr > 0 and self.seed >= 0):
            raise ValueError(
                f"need sigma >= 0 m, s_thr > 0 m and seed >= 0, got {self.sigma}, "
                f"{self.s_thr}, {self.seed}"
            )

    def spawn(self, base: SimConfig) -> NDArray[np.float64]:
        """Spawn positions (n_drones, 3), world frame, m, rounded to 0.1 mm.

        The grid is the scenario's (``flock.spawn_center``, ``flock.spawn_height`` and the
        spacing for this flock size), whatever ``flock.spawn_positions`` the scenario has.
        """
        flock = dataclasses.replace(base.flock, n_drones=self.n_drones, spawn_positions=())
        spacing = flock.grid_spacing
        pos = spawn_grid(self.n_drones, spacing, flock.spawn_height, flock.spawn_center)
        if self.layout == "jitter":
            pos = pos + spacing * np.asarray(self.jitter, dtype=float).reshape(-1, 3)
        else:
            az, el = np.radians(self.pair_azimuth), np.radians(self.pair_elevation)
            axis = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            pos[1] = pos[0] + self.pair_gap * axis
        return np.round(pos, 4)

    def overrides(self, base: SimConfig, duration: float) -> dict[str, Any]:
        """The ``section.key`` overrides that turn the scenario ``base`` into this case."""
        spawn = self.spawn(base)
        return {
            "flock.n_drones": self.n_drones,
            "flock.spawn_positions": [[float(v) for v in row] for row in spawn],
            "range.sigma": self.sigma,
            "range.noise": self.noise,
            "estimator.s_thr": self.s_thr,
            "range.outlier_prob": self.outlier_prob,
            "range.outlier_magnitude": self.outlier_magnitude,
            "range.dropout_prob": self.dropout_prob,
            "timing.duration": duration,
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-able parameters."""
        return json.loads(json.dumps(dataclasses.asdict(self)))  # type: ignore[no-any-return]

    def as_case(self) -> Case:
        """The point as a study case (:class:`analysis.studies.study.Case`): its parameters
        without the seed, which is the case's one seed; labelled by its content."""
        params = {k: v for k, v in self.to_dict().items() if k != "seed"}
        label = f"{self.layout} n{self.n_drones} seed {self.seed} " + point_key(params, self.seed)
        return Case(label, params, (self.seed,))

    @classmethod
    def from_case(cls, case: Case) -> FalsifyCase:
        """The point a study case holds (inverse of :meth:`as_case`)."""
        p = dict(case.params)
        jitter = tuple(tuple(float(v) for v in row) for row in p.pop("jitter"))
        return cls(jitter=jitter, seed=int(case.seeds[0]), **p)  # type: ignore[arg-type]


def _grid(lo: float, step: float, k: int) -> float:
    return round(lo + k * step, 6)


def adversarial_strategy(space: AdversarialSpace) -> st.SearchStrategy[AdversarialCase]:
    """Hypothesis strategy over :class:`~analysis.studies.adversarial.AdversarialCase`: one
    grid index per dimension of :func:`~analysis.studies.adversarial.dimensions`, each
    shrinking towards its lower bound (the smallest flock, the tightest spawn at rest, no
    adversary, the most negative error terms, seed 0)."""
    dims = dimensions(space)

    @st.composite
    def cases(draw: st.DrawFn) -> AdversarialCase:
        x = [d.value(draw(st.integers(0, d.n_steps))) for d in dims]
        return case_from_vector(x, space)

    return cases()


def case_strategy(
    space: SearchSpace | AdversarialSpace,
) -> st.SearchStrategy[FalsifyCase] | st.SearchStrategy[AdversarialCase]:
    """Hypothesis strategy over :class:`FalsifyCase` within ``space`` (or, for an
    :class:`~analysis.studies.adversarial.AdversarialSpace`, :func:`adversarial_strategy`).

    Every value shrinks towards the simplest case: the smallest flock, the plain grid, no
    noise, the smallest s_thr and seed 0.

    Examples
    --------
    >>> isinstance(case_strategy(SearchSpace(n_drones=(3, 4))), st.SearchStrategy)
    True
    """
    if isinstance(space, AdversarialSpace):
        return adversarial_strategy(space)
    n_sigma = math.floor(space.sigma_max / space.sigma_step + 1e-9)
    n_sthr = math.floor((space.s_thr[1] - space.s_thr[0]) / space.s_thr_step + 1e-9)
    n_jit = math.floor(space.jitter_max / space.jitter_step + 1e-9)
    n_gap = math.floor((space.pair_gap[1] - space.pair_gap[0]) / space.pair_gap_step + 1e-9)
    n_el = math.floor(space.pair_elevation_max / space.angle_step + 1e-9)
    n_az = max(1, math.ceil(360.0 / space.angle_step - 1e-9))
    n_out = math.floor(space.outlier_prob_max / space.prob_step + 1e-9)
    n_mag = math.floor(space.outlier_magnitude_max / space.sigma_step + 1e-9)
    n_drop = math.floor(space.dropout_prob_max / space.prob_step + 1e-9)

    @st.composite
    def cases(draw: st.DrawFn) -> FalsifyCase:
        n = draw(st.integers(*space.n_drones))
        close = draw(st.booleans())
        jitter: tuple[tuple[float, float, float], ...] = ()
        gap = az = el = 0.0
        if close:
            gap = _grid(space.pair_gap[0], space.pair_gap_step, draw(st.integers(0, n_gap)))
            az = _grid(0.0, space.angle_step, draw(st.integers(0, n_az - 1)))
            el = _grid(0.0, space.angle_step, draw(st.integers(-n_el, n_el)))
        else:
            ks = draw(st.lists(st.integers(-n_jit, n_jit), min_size=3 * n, max_size=3 * n))
            vals = [_grid(0.0, space.jitter_step, k) for k in ks]
            jitter = tuple((vals[3 * i], vals[3 * i + 1], vals[3 * i + 2]) for i in range(n))
        return FalsifyCase(
            n_drones=n,
            layout="close_pair" if close else "jitter",
            jitter=jitter,
            pair_gap=gap,
            pair_azimuth=az,
            pair_elevation=el,
            sigma=_grid(0.0, space.sigma_step, draw(st.integers(0, n_sigma))),
            noise=draw(st.sampled_from(space.noise_models)),
            s_thr=_grid(space.s_thr[0], space.s_thr_step, draw(st.integers(0, n_sthr))),
            seed=draw(st.integers(0, space.seed_max)),
            # drawn only when searched, so that other spaces draw as before
            outlier_prob=_grid(0.0, space.prob_step, draw(st.integers(0, n_out))) if n_out else 0.0,
            outlier_magnitude=(
                _grid(0.0, space.sigma_step, draw(st.integers(0, n_mag))) if n_out and n_mag
                else 0.0
            ),
            dropout_prob=_grid(0.0, space.prob_step, draw(st.integers(0, n_drop))) if n_drop
            else 0.0,
        )  # fmt: skip

    return cases()


def run_robustness(run: FlockRun, r: int = 0) -> dict[str, float]:
    """Robustness of every specification for run ``r``, judged from the switch-on (t >= 0).

    The thresholds are the run's own config: dist_thr and radius_thr (seed Eqs. 23, 25),
    ``metrics.settle_window`` (compactness deadline), ``metrics.r_tar`` and ``metrics.t_hold``
    (target holding), ``metrics.tau`` (bounded violation); the values are those of
    :func:`analysis.engine.results.run_summary`, so they match every ``summary.json``.

    Parameters
    ----------
    run
        A simulated flock (:func:`analysis.engine.loop.simulate`).
    r
        Index of the Monte Carlo run.

    Returns
    -------
    dict of str to float
        The keys of :func:`analysis.formal.stl.evaluate_specs` (m, or s for the time forms).
    """
    m = run.config["metrics"]
    summary = run_summary(run, r, settle_window=float(m["settle_window"]), r_tar=float(m["r_tar"]),
                          t_hold=float(m["t_hold"]), tau=float(m["tau"]))
    return {k: float(v) for k, v in summary["robustness"].items()}


def _json_float(x: float) -> float | None:
    return x if math.isfinite(x) else None


@dataclass
class _Evaluator:
    """Holds the search state: cache, budget count, the open evaluations file, the best."""

    base: SimConfig
    spec: str
    budget: int
    duration: float
    space: SearchSpace | AdversarialSpace
    sink: IO[str]
    bar: Any
    cache: dict[Any, float] = field(default_factory=dict)
    spread: dict[Any, list[float]] = field(default_factory=dict)
    known: set[Any] = field(default_factory=set)
    best: tuple[float, Any] | None = None
    violations: int = 0
    error: tuple[Any, Exception] | None = None
    vectors: list[list[float]] = field(default_factory=list)
    extra: dict[Any, dict[str, Any]] = field(default_factory=dict)
    best_score: tuple[float, Any] | None = None

    def score(self, case: Any, value: float) -> float:
        """What the search minimises: the robustness; in an adversarial space the robustness
        as a share of the case's spawn margin (its smallest spawn gap minus dist_thr, > 0):
        1 where the closest pair never came closer than it spawned, < 0 exactly where the
        spec is violated. The share does not reward a tight spawn whose drones never move."""
        record = self.extra.get(case)
        return value if record is None else value / record["spawn_margin"]

    @property
    def count(self) -> int:
        return len(self.cache)

    def _flight(self, case: Any, cfg: SimConfig) -> tuple[FlockRun, dict[str, Any]]:
        """One flight of ``case`` from ``cfg`` and, for an adversarial case, its record."""
        if not isinstance(case, AdversarialCase):
            return simulate(cfg, seeds=[case.seed]), {}
        tail_space = isinstance(self.space, AdversarialSpace) and self.space.tail_prob_max > 0
        flight = simulate_adversarial(cfg, case, with_tail=tail_space)
        record = {"readings": flight.readings, "tail_readings": flight.tail_readings,
                  "log10_weight": flight.log10_weight,
                  "max_core_error": flight.max_core_error}
        return flight.run, record

    def robustness(self, case: Any) -> float | None:
        """The spec's robustness of ``case`` (simulated once), None past the budget."""
        if case in self.cache:
            return self.cache[case]
        if self.count >= self.budget:
            return None
        spawn = case.spawn(self.base)
        diff = spawn[:, None, :] - spawn[None, :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff)) + np.diag(np.full(len(spawn), np.inf))
        if isinstance(self.space, SearchSpace):
            hypothesis.assume(float(dist.min()) >= self.space.min_spawn_distance)
        cfg = apply_overrides(self.base, case.overrides(self.base, self.duration))
        run, record = self._flight(case, cfg)
        rob = run_robustness(run)
        values = [rob[self.spec]]
        for moved in _perturbed(cfg, case.seed, self.space.ensemble):
            values.append(run_robustness(self._flight(case, moved)[0])[self.spec])
        value = max(values)  # a violation counts only where every replay violates
        if isinstance(case, AdversarialCase):
            record["spawn_margin"] = float(dist.min()) - dist_threshold(
                self.base.cost.r_drone, self.base.metrics.r_safety)
            self.vectors.append([float(v) for v in case_vector(case, self.space)])  # type: ignore[arg-type]
            record["score"] = _json_float(value / record["spawn_margin"])
            self.extra[case] = record
            if self.best_score is None or value / record["spawn_margin"] < self.best_score[0]:
                self.best_score = (value / record["spawn_margin"], case)
        self.cache[case] = value
        self.spread[case] = values
        if self.best is None or value < self.best[0]:
            self.best = (value, case)
        self.violations += value < 0
        row = {
            "index": self.count - 1,
            "spec": self.spec,
            "robustness": _json_float(value),
            "case": case.to_dict(),
            "all_specs": {k: _json_float(v) for k, v in rob.items()},
            **record,
        }
        if self.space.ensemble:
            row["ensemble_robustness"] = [_json_float(v) for v in values]
        self.sink.write(dumps_json(row, indent=None) + "\n")
        self.sink.flush()
        self.bar.update(1)
        return value

    def violates(self, case: Any) -> bool:
        """Condition for ``hypothesis.find``: a new violation of the spec.

        A simulation that raises ends the search: the error is kept (and re-raised by the
        caller) instead of being shrunk by Hypothesis as if it were a counterexample.
        """
        if self.error is not None:
            return False
        try:
            value = self.robustness(case)
        except UnsatisfiedAssumption:
            raise
        except Exception as exc:
            self.error = (case, exc)
            return False
        if value is None:
            return False
        score = self.score(case, value)
        hypothesis.target(float(np.clip(-score, -_TARGET_CLAMP, _TARGET_CLAMP)), label=self.spec)
        return value < 0 and case not in self.known


def _search_rounds(ev: _Evaluator, seed: int) -> Iterator[Any]:
    """Yield shrunk counterexamples, one per Hypothesis round, while budget remains."""
    strategy = case_strategy(ev.space)
    for rnd in range(_MAX_ROUNDS):
        if ev.count >= ev.budget:
            return
        before = ev.count
        rng = random.Random(int(np.random.SeedSequence([seed, rnd]).generate_state(1)[0]))
        config = hypothesis.settings(
            max_examples=ev.budget,
            database=None,
            deadline=None,
            derandomize=False,
            phases=[Phase.generate, Phase.target, Phase.shrink],
            verbosity=Verbosity.quiet,
            print_blob=False,
        )
        try:
            found = hypothesis.find(strategy, ev.violates, settings=config, random=rng)
        except NoSuchExample:
            found = None
        except Unsatisfiable as exc:
            raise ValueError(
                "the search space gives no spawn configuration with all drones at least "
                f"min_spawn_distance={getattr(ev.space, 'min_spawn_distance', None)} m apart "
                "for this scenario"
            ) from exc
        if ev.error is not None:
            bad, err = ev.error
            raise RuntimeError(f"simulation failed for {bad.to_dict()}: {err!r}") from err
        if found is not None:
            ev.known.add(found)
            yield found
        if ev.count == before:
            return


#: Spawn key of the global optimisers' generator (apart from Hypothesis's rounds).
_OPTIMISER_STREAM = 0x0DE


def _global_search(ev: _Evaluator, optimiser: str, seed: int) -> Iterator[Any]:
    """Run a scipy global optimiser (:func:`analysis.studies.adversarial.optimise`) over the
    adversarial vector until the budget is spent; yield the lowest violating case, if any
    (not shrunk: the optimiser has no shrink phase)."""
    space = ev.space
    assert isinstance(space, AdversarialSpace)
    rng = np.random.default_rng(np.random.SeedSequence([seed, _OPTIMISER_STREAM]))
    calls = 0

    def objective(x: NDArray[np.float64]) -> float:
        nonlocal calls
        calls += 1
        if calls > 50 * ev.budget:  # the optimiser keeps returning to cached cases
            raise BudgetSpent
        case = case_from_vector(list(x), space)
        try:
            value = ev.robustness(case)
        except Exception as exc:
            raise RuntimeError(f"simulation failed for {case.to_dict()}: {exc!r}") from exc
        if value is None:
            raise BudgetSpent
        return float(np.clip(ev.score(case, value), -_TARGET_CLAMP, _TARGET_CLAMP))

    optimise(objective, dimensions(space), optimiser, budget=ev.budget, rng=rng)
    if ev.best is not None and ev.best[0] < 0:
        yield ev.best[1]


def _flat(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _toml_value(value: Any) -> str:
    if value is None:
        return '"none"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def _write_counterexample(
    path: Path, cfg: SimConfig, keep: set[str], header: dict[str, Any], comment: str
) -> None:
    """Write ``cfg`` as the keys in ``keep`` plus those that differ from the defaults.

    The searched keys are always written, so the file does not rely on their defaults. The
    written file is loaded back and compared with ``cfg``.
    """
    ours = _flat(config_to_dict(cfg))
    default = _flat(config_to_dict(SimConfig()))
    sections: dict[str, list[str]] = {}
    for key, value in ours.items():
        if key == "name" or (key not in keep and value == default.get(key)):
            continue
        sec, name = key.split(".", 1)
        sections.setdefault(sec, []).append(f"{name} = {_toml_value(value)}")
    lines = [f"# {comment}", _HEADER + json.dumps(header), f"name = {json.dumps(cfg.name)}"]
    for sec, rows in sections.items():
        lines += ["", f"[{sec}]", *rows]
    atomic_write_text(path, "\n".join(lines) + "\n")
    if config_to_dict(load_scenario(path)) != config_to_dict(cfg):
        raise RuntimeError(f"{path} does not load back to the configuration it was written from")


@dataclass(frozen=True)
class Counterexample:
    """A saved counterexample: the config to simulate and how to judge it.

    Attributes
    ----------
    config : SimConfig
        The scenario (load_scenario of the file); its ``metrics`` section holds the
        thresholds.
    spec : str
        The violated specification.
    seed : int
        The simulation seed.
    robustness : float
        The robustness found by the search (m, or s for time forms).
    streams : {"per-run", "shared"}
        How the seed was turned into random draws: ``"per-run"`` (the loop's per-run,
        per-role streams) or ``"shared"`` (one generator for the whole call, as the loop drew
        before per-run streams; files without the field were made that way).
    adversary : dict or None
        A counterexample of an adversarial space: the
        :class:`~analysis.studies.adversarial.AdversarialCase` (its ``to_dict``) whose motion
        and errors the replay flies (:func:`~analysis.studies.adversarial.simulate_adversarial`);
        None: a plain flight.
    """

    config: SimConfig
    spec: str
    seed: int
    robustness: float
    streams: str = "per-run"
    adversary: dict[str, Any] | None = None


def read_counterexample(path: str | Path) -> Counterexample:
    """Read a ``counterexample_XX.toml`` written by :func:`run_falsify`.

    Raises
    ------
    ValueError
        If the file has no ``# falsify:`` line (ConfigError if the scenario is invalid).
    """
    path = Path(path)
    cfg = load_scenario(path)
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith(_HEADER):
            head = json.loads(line[len(_HEADER):])
            return Counterexample(cfg, str(head["spec"]), int(head["seed"]),
                                  float(head["robustness"]), str(head.get("streams", "shared")),
                                  head.get("adversary"))
    raise ValueError(f"{path} has no '{_HEADER.strip()}' line; not a counterexample file")


def _replay_config(cx: Counterexample, overrides: Mapping[str, Any] | None) -> SimConfig:
    return cx.config if overrides is None else apply_overrides(cx.config, dict(overrides))


def _replay(cx: Counterexample, cfg: SimConfig) -> float:
    if cx.adversary is not None:
        flight = simulate_adversarial(cfg, AdversarialCase(**cx.adversary))
        return run_robustness(flight.run)[cx.spec]
    streams = None
    if cx.streams == "shared":
        streams = Streams.shared(np.random.default_rng(np.random.SeedSequence([cx.seed])))
    run = simulate(cfg, seeds=[cx.seed], streams=streams)
    return run_robustness(run)[cx.spec]


def replay_counterexample(path: str | Path, overrides: Mapping[str, Any] | None = None) -> float:
    """Simulate a saved counterexample again; returns its spec's robustness now.

    ``overrides`` (``section.key`` values) change the saved configuration first, e.g. to
    replay it with the shield on.

    Examples
    --------
    >>> rob = replay_counterexample("tests/data/counterexamples/safety_00.toml")  # doctest: +SKIP
    """
    cx = read_counterexample(path)
    return _replay(cx, _replay_config(cx, overrides))


def _perturbed(
    cfg: SimConfig, sim_seed: int, n: int, scale: float = PERTURBATION, seed: int = 0
) -> list[SimConfig]:
    """``n`` copies of ``cfg`` with every spawn coordinate moved by N(0, ``scale``^2), m; the
    draws depend on ``seed`` and the simulation seed only (the search and a replay agree)."""
    if n == 0:
        return []
    spawn = spawn_positions(cfg)
    rng = np.random.default_rng(np.random.SeedSequence([seed, sim_seed]))
    out = []
    for _ in range(n):
        moved = spawn + scale * rng.standard_normal(spawn.shape)
        rows = tuple(tuple(float(v) for v in row) for row in moved)
        out.append(apply_overrides(cfg, {"flock.spawn_positions": rows}))
    return out


def replay_ensemble(
    path: str | Path,
    overrides: Mapping[str, Any] | None = None,
    *,
    n_perturbed: int = 4,
    scale: float = PERTURBATION,
    seed: int = 0,
) -> NDArray[np.float64]:
    """The counterexample replayed as saved and with its spawn moved by tiny amounts.

    The closed loop is chaotic at its discrete decisions (the argmin over candidates, the
    thresholds of the estimator and the shield): another build of numpy or another CPU's BLAS
    kernels rounds differently, a decision flips, and the run goes another way. A stored
    verdict is evidence only if it survives such a flip; this ensemble provokes them. Each
    perturbed replay moves every spawn coordinate by an independent normal draw of std ``scale``
    (same simulation seed, same random streams).

    Parameters
    ----------
    path
        A counterexample file (:func:`run_falsify`).
    overrides
        ``section.key`` values applied to the saved configuration first.
    n_perturbed
        Number of perturbed replays (>= 0).
    scale
        Standard deviation of the spawn perturbation, m (> 0).
    seed
        Seed of the perturbation draws (not of the simulation, which stays the file's).

    Returns
    -------
    (1 + n_perturbed,) float
        The spec's robustness: entry 0 the replay as saved, then the perturbed ones.

    Raises
    ------
    ValueError
        ``n_perturbed`` < 0 or ``scale`` not a finite number > 0.
    """
    if isinstance(n_perturbed, bool) or not isinstance(n_perturbed, int) or n_perturbed < 0:
        raise ValueError(f"n_perturbed must be an integer >= 0, got {n_perturbed!r}")
    if not (math.isfinite(scale) and scale > 0.0):
        raise ValueError(f"scale must be a finite number > 0 m, got {scale!r}")
    cx = read_counterexample(path)
    cfg = _replay_config(cx, overrides)
    out = [_replay(cx, c) for c in (cfg, *_perturbed(cfg, cx.seed, n_perturbed, scale, seed))]
    return np.asarray(out, dtype=np.float64)


def _validate(spec: str, budget: int, out_dir: Path, duration: float, seed: int) -> None:
    valid = spec_names()
    if spec not in valid:
        raise ValueError(f"unknown spec {spec!r}; valid specs: {', '.join(valid)}")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ValueError(f"budget must be an integer >= 1 (simulations), got {budget!r}")
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"out_dir {out_dir} exists and is not a directory")
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite number > 0 s, got {duration}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")


def _search_base(
    scenario: str, overrides: Mapping[str, Any] | None, duration: float,
    space: SearchSpace | AdversarialSpace,
) -> SimConfig:  # fmt: skip
    """The scenario every example of :func:`run_falsify` starts from, with its search checked
    (the duration, the space's gaps and, for the adversarial space, its needs) before any
    file is made."""
    base = apply_overrides(load_scenario(scenario), dict(overrides or {}))
    if not duration > base.metrics.tau:
        raise ValueError(f"duration must be > metrics.tau={base.metrics.tau} s, got {duration}")
    dist_thr = dist_threshold(base.cost.r_drone, base.metrics.r_safety)
    if isinstance(space, AdversarialSpace):
        if not dist_thr < space.min_rest_gap:
            raise ValueError(f"space.min_rest_gap={space.min_rest_gap} m must exceed the "
                             f"scenario's collision threshold {dist_thr} m")
        if base.flock.channels is not None or base.odometry.source != "truth":
            raise ValueError("the adversarial space needs flock.channels unset and "
                             "odometry.source = 'truth'")
    else:
        for model in space.noise_models:  # an unknown model fails here, before any file is made
            apply_overrides(base, {"range.noise": model})
        if not dist_thr < space.min_spawn_distance:
            raise ValueError(
                f"space.min_spawn_distance={space.min_spawn_distance} m must exceed the "
                f"scenario's collision threshold {dist_thr} m"
            )
    return base


def _counterexample_text(
    ev: _Evaluator, case: Any, spec: str, scenario: str, adversarial: bool
) -> tuple[dict[str, Any], str]:
    """The header fields and the comment of a counterexample file of :func:`run_falsify`."""
    value = ev.cache[case]
    header: dict[str, Any] = {"spec": spec, "seed": case.seed, "robustness": value,
                              "streams": "per-run"}  # fmt: skip
    if ev.space.ensemble:
        header["ensemble"] = ev.space.ensemble
        header["ensemble_robustness"] = ev.spread[case]
    if adversarial:
        header["adversary"] = case.to_dict()
        header["log10_weight"] = ev.extra[case]["log10_weight"]
        comment = (f"Counterexample to '{spec}' (robustness {value:.4g}) from "
                   f"scenario {scenario!r}, adversarial flight (the header's "
                   "'adversary'); replay with falsify.replay_counterexample.")
    else:
        comment = (f"Counterexample to '{spec}' (robustness {value:.4g}) from "
                   f"scenario {scenario!r}; simulate with seeds=[{case.seed}].")
    return header, comment


def run_falsify(
    spec: str,
    *,
    budget: int,
    out_dir: Path | OutputDir,
    progress: bool = True,
    scenario: str = "aerial-a",
    duration: float = 30.0,
    seed: int = 0,
    space: SearchSpace | AdversarialSpace | None = None,
    overrides: Mapping[str, Any] | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """Search for runs of ``scenario`` that violate the specification ``spec``.

    Parameters
    ----------
    spec
        One of :func:`spec_names` (``safety``, ``compactness``, ``target_holding``,
        ``bounded_violation``, ``bounded_violation_time``).
    budget
        Number of simulations (>= 1); each is one seed of ``duration`` seconds.
    out_dir
        Output directory (created). Receives ``summary.json``, ``evaluations.jsonl`` (one
        JSON line per simulation, kept when the search stops early) and
        ``counterexample_XX.toml``; earlier counterexample files in it that this toolkit
        wrote (unchanged since) are removed, and nothing else is touched.
    progress
        Show a progress bar (simulations, total = budget) on stderr.
    scenario
        Shipped scenario name or TOML path: the base of every example.
    duration
        Simulated time after the switch-on, s (must exceed ``metrics.tau``).
    seed
        Seed of the search's random source (not a simulation seed).
    space
        Search ranges (default :class:`SearchSpace`; or an
        :class:`~analysis.studies.adversarial.AdversarialSpace` such as :data:`ADVERSARIAL`,
        whose ``optimiser`` picks the search: ``"hypothesis"`` (Hypothesis's generate, target
        and shrink rounds), ``"de"`` or ``"anneal"`` (scipy's differential evolution or dual
        annealing over the search vector, :func:`analysis.studies.adversarial.optimise`, its
        generator seeded from ``seed``; the lowest violating case is saved, unshrunk)).
    overrides
        ``section.key`` overrides applied to the scenario before the search, e.g. the
        thresholds ``metrics.r_tar`` or ``metrics.tau``.
    force
        Overwrite files at this command's paths that the toolkit did not write.

    Returns
    -------
    dict
        The content of ``summary.json``: spec, budget, evaluated, violations, best_robustness,
        best_case, counterexamples (file, robustness, seed, case), thresholds, search space,
        provenance; for an adversarial space also ``optimiser``, ``dimensions`` (name, unit,
        bounds, step, meaning), ``coverage`` (:func:`analysis.studies.adversarial.coverage`),
        ``best_spawn_margin`` (the best case's smallest spawn gap minus dist_thr, m),
        ``best_log10_weight`` (its tail weight, 0 without a tail) and the case of the lowest
        search score (``best_score``: robustness over spawn margin, see the evaluator;
        ``best_score_case``, ``best_score_robustness``, ``best_score_spawn_margin``); each
        evaluation row also holds ``spawn_margin`` and ``score``.

    Raises
    ------
    ValueError
        Unknown spec (the message lists the valid ones), budget < 1, out_dir a file,
        duration <= metrics.tau, negative seed, a scenario whose collision threshold is not
        below ``space.min_spawn_distance`` (``space.min_rest_gap``); ConfigError (a
        ValueError) for an unknown or invalid scenario or override.
    RuntimeError
        A simulation raised; the search stops at once and the files written so far stay.
    analysis.engine.io.OutputConflictError
        A file at one of those paths (or an earlier ``counterexample_XX.toml``) was not
        written by the toolkit and ``force`` is False; raised before any simulation.

    Examples
    --------
    >>> out = run_falsify("safety", budget=2, out_dir=Path("/tmp/fz"), progress=False,
    ...                   duration=3.0)  # doctest: +SKIP
    >>> out["evaluated"]  # doctest: +SKIP
    2
    """
    space = SearchSpace() if space is None else space
    folder = out_dir.folder if isinstance(out_dir, OutputDir) else Path(out_dir)
    _validate(spec, budget, folder, duration, seed)
    adversarial = isinstance(space, AdversarialSpace)
    optimiser = space.optimiser if isinstance(space, AdversarialSpace) else "hypothesis"
    base = _search_base(scenario, overrides, duration, space)
    # earlier counterexamples of this folder: refused when foreign, replaced when ours
    stale = sorted(p.name for p in folder.glob("counterexample_[0-9][0-9].toml"))
    out = output_dir(
        out_dir, command="falsify", force=force,
        planned=["summary.json", "evaluations.jsonl", *stale],
    )
    for name in stale:
        out.retire(name)
    # the searched keys and the thresholds are always written, whatever their defaults
    keep = {f"metrics.{f.name}" for f in dataclasses.fields(base.metrics)}
    written: list[dict[str, Any]] = []
    bar = tqdm(total=budget, desc=f"falsify {spec}", unit="sim", disable=not progress)
    with (
        out.staging(keep_on_error=True) as stage,
        open(stage / "evaluations.jsonl", "w", encoding="utf-8") as sink,
    ):
        ev = _Evaluator(base, spec, budget, duration, space, sink, bar)
        rounds = (_search_rounds(ev, seed) if optimiser == "hypothesis"
                  else _global_search(ev, optimiser, seed))
        try:
            for idx, case in enumerate(rounds):
                name = f"counterexample_{idx:02d}"
                case_keys = case.overrides(base, duration)
                cfg = apply_overrides(base, {**case_keys, "name": name})
                value = ev.cache[case]
                header, comment = _counterexample_text(ev, case, spec, scenario, adversarial)
                _write_counterexample(stage / f"{name}.toml", cfg, keep | set(case_keys),
                                      header, comment)
                written.append({"file": f"{name}.toml", "robustness": value, "seed": case.seed,
                                "case": case.to_dict()})
        finally:
            bar.close()
    summary: dict[str, Any] = {
        "spec": spec,
        "budget": budget,
        "evaluated": ev.count,
        "violations": ev.violations,
        "best_robustness": None if ev.best is None else _json_float(ev.best[0]),
        "best_case": None if ev.best is None else ev.best[1].to_dict(),
        "counterexamples": written,
        "scenario": scenario,
        "overrides": dict(overrides or {}),
        "duration": duration,
        "seed": seed,
        "ensemble": space.ensemble,
        "thresholds": config_to_dict(base)["metrics"],
        "search_space": json.loads(json.dumps(dataclasses.asdict(space))),
        "evaluations": "evaluations.jsonl",
        "provenance": provenance(),
    }
    if isinstance(space, AdversarialSpace):
        dims = dimensions(space)
        best_extra = {} if ev.best is None else ev.extra[ev.best[1]]
        summary.update({
            "optimiser": optimiser,
            "dimensions": [dataclasses.asdict(d) for d in dims],
            "coverage": coverage(ev.vectors, dims),
            "best_spawn_margin": best_extra.get("spawn_margin"),
            "best_log10_weight": best_extra.get("log10_weight"),
            "best_score": None if ev.best_score is None else _json_float(ev.best_score[0]),
            "best_score_case": None if ev.best_score is None else ev.best_score[1].to_dict(),
            "best_score_robustness": None if ev.best_score is None
            else ev.cache[ev.best_score[1]],
            "best_score_spawn_margin": None if ev.best_score is None
            else ev.extra[ev.best_score[1]]["spawn_margin"],
        })  # fmt: skip
    out.write_json("summary.json", summary)
    return strict_json(summary)  # type: ignore[no-any-return]
