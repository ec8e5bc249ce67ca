"""The adversarial search space of the falsifier, its flight and its global optimisers.

The default and wide spaces of :mod:`analysis.studies.falsify` vary starting positions,
i.i.d. noise parameters and seeds: every flight starts at rest, every neighbour flies its own
decision and every reading error is a fresh draw. This space searches the worst cases the
shield's theorem (``ephemeral.shield``, assumptions A1-A4) still admits:

* **drones spawned in motion**: at the switch-on every drone flies at up to the shield's
  ``speed_limit``, in a searched pattern (towards the flock's centroid turned by a heading,
  tilted by an elevation); the spawn grid is then as tight as the generalised A3 allows (see
  :func:`spawn_gap`), and at rest as tight as ``min_rest_gap``;
* **neighbour motion at the allowed limits**: up to all drones are *adversaries* whose
  set-point, after their own shield, is turned straight at their nearest neighbour, its length
  kept (the rule bounds lengths only, so every pair's proof still applies);
* **bounded adversarial range errors**: every neighbour reading carries a deterministic
  error within ``[-range_error, +range_error]`` (A1's bound, which the shield is told): a
  bias, a per-link spread, a sawtooth ramp and a square burst, clipped to the bound; pairs
  read the same error both ways (two-way ranging);
* **the tail, importance-weighted**: with ``tail_prob_max > 0``, a reading falls instead in
  the unsafe tail of the Gaussian model whose ``tail_z`` sigmas are the bound (true
  probability ``p = P(Z > tail_z)`` per reading), drawn with the searched proposal
  probability ``q``; the flight's likelihood ratio ``(p/q)^k ((1-p)/(1-q))^(n-k)`` (k tail
  readings of n) is recorded, so a violation found there has a stated probability
  (:func:`tail_log_weight`). Only the too-long side is drawn: a too-short reading makes the
  shield stop sooner.

The search vector (:func:`dimensions`, one row per dimension with its unit and bounds) maps to
an :class:`AdversarialCase`; :func:`simulate_adversarial` flies it (the stages of
:mod:`analysis.engine.stages`, with the three injections above). :func:`optimise` runs
``scipy.optimize.differential_evolution`` or ``dual_annealing`` over the vector within a
budget of flights; :func:`coverage` says how much of the box the evaluated cases visited.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize
from numpy.typing import NDArray
from scipy.stats import norm, qmc

from analysis.engine.config import SimConfig
from analysis.engine.logger import FlockLogger
from analysis.engine.loop import initial_state, loop_context
from analysis.engine.results import FlockRun, check_log_memory, log_samples
from analysis.engine.stages import (
    act,
    decide,
    evolve,
    hover_command,
    odometry,
    physics,
    sense,
    switch_on,
)
from analysis.engine.world import spawn_grid, spawn_positions, target_at
from ephemeral.metrics import dist_threshold

__all__ = [
    "ADVERSARIAL",
    "ADVERSARIAL_TAIL",
    "OPTIMISERS",
    "AdversarialCase",
    "AdversarialFlight",
    "AdversarialSpace",
    "BudgetSpent",
    "Dimension",
    "case_from_vector",
    "core_errors",
    "coverage",
    "dimensions",
    "initial_velocities",
    "optimise",
    "simulate_adversarial",
    "spawn_gap",
    "tail_log_weight",
]

FloatArray = NDArray[np.float64]

#: The global optimisers of :func:`optimise` (``"hypothesis"`` is the falsifier's own search).
OPTIMISERS = ("de", "anneal")
_GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))  # rad: spreads the links' offsets over [-1, 1]
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0  # spreads the links' phases over [0, 1)
_TAIL_STREAM = 0x7A11  # spawn key of the tail draws' generator (apart from the loop's streams)


@dataclass(frozen=True)
class Dimension:
    """One coordinate of the search vector (bounds inclusive).

    Attributes
    ----------
    name : str
        Field of :class:`AdversarialCase` it sets.
    unit : str
        Its unit (``"m"``, ``"m/s"``, ``"deg"``, ``"s"``, ``"1"`` for dimensionless,
        ``"drones"``, ``"-"`` for a seed).
    lo, hi : float
        Bounds, in ``unit``.
    step : float
        Grid step, in ``unit`` (values are rounded to ``lo + k step``, so cases repeat and are
        cached; 1 for integers).
    doc : str
        What it means.
    """

    name: str
    unit: str
    lo: float
    hi: float
    step: float
    doc: str

    @property
    def n_steps(self) -> int:
        """Number of grid steps from lo to hi."""
        return max(0, math.floor((self.hi - self.lo) / self.step + 1e-9))

    def value(self, k: int) -> float:
        """Grid value number ``k`` (0 .. n_steps), in ``unit``."""
        k = min(max(int(k), 0), self.n_steps)
        return round(self.lo + k * self.step, 6)

    def snap(self, x: float) -> float:
        """The grid value nearest to ``x`` (clipped to the bounds), in ``unit``."""
        return self.value(round((float(x) - self.lo) / self.step))


@dataclass(frozen=True)
class AdversarialSpace:
    """Bounds of the adversarial search (each field's unit in its description).

    Attributes
    ----------
    n_drones : tuple of int
        Flock size |D|, (min, max), min >= 2.
    range_error : float
        A1's bound, m (> 0): the shield is flown with ``shield.range_error`` set to it and
        every deterministic reading error stays within ``[-range_error, range_error]``.
    min_rest_gap : float
        Grid spacing of a flock spawned at rest with no excess, m; must exceed the scenario's
        dist_thr (A3: at rest, every pair at least dist_thr apart).
    gap_excess_max : float
        Largest spacing added to the smallest allowed gap, m (>= 0).
    speed_frac_max : float
        Largest initial speed, as a fraction of the shield's ``speed_limit`` (in [0, 1]).
    elevation_max : float
        Largest tilt of the initial velocities above or below the horizontal, deg (in [0, 90]).
    ramp_period : tuple of float
        Sawtooth period of the reading error's ramp, (min, max), s (> 0).
    burst_period : tuple of float
        Period of the reading error's square burst, (min, max), s (> 0).
    tail_prob_max : float
        Largest proposal probability per reading of a tail reading (in [0, 1)); 0: no tail,
        every reading within the bound (A1 holds).
    tail_z : float
        The bound in sigmas of the Gaussian noise model (> 0): sigma = range_error / tail_z,
        so the true tail probability per reading is ``P(Z > tail_z)``.
    seed_max : int
        Simulation seeds (the loop's random streams: exploration) are drawn from [0, seed_max].
    ensemble : int
        Perturbed replays per case, as :attr:`analysis.studies.falsify.SearchSpace.ensemble`.
    """

    n_drones: tuple[int, int] = (2, 9)
    range_error: float = 0.1
    min_rest_gap: float = 0.35
    gap_excess_max: float = 0.5
    speed_frac_max: float = 1.0
    elevation_max: float = 30.0
    ramp_period: tuple[float, float] = (1.0, 20.0)
    burst_period: tuple[float, float] = (0.5, 10.0)
    tail_prob_max: float = 0.0
    tail_z: float = 3.0
    seed_max: int = 2**20 - 1
    ensemble: int = 0
    optimiser: str = "hypothesis"

    def __post_init__(self) -> None:
        if self.optimiser not in ("hypothesis", *OPTIMISERS):
            raise ValueError(f"optimiser must be one of hypothesis, {', '.join(OPTIMISERS)}; "
                             f"got {self.optimiser!r}")
        lo, hi = self.n_drones
        if not 2 <= lo <= hi:
            raise ValueError(f"n_drones must be (min, max) with 2 <= min <= max, got {(lo, hi)}")
        for name in ("range_error", "min_rest_gap", "tail_z"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not (math.isfinite(self.gap_excess_max) and self.gap_excess_max >= 0):
            raise ValueError(f"gap_excess_max must be >= 0 m, got {self.gap_excess_max!r}")
        if not 0 <= self.speed_frac_max <= 1:
            raise ValueError(f"speed_frac_max must be in [0, 1], got {self.speed_frac_max!r}")
        if not 0 <= self.elevation_max <= 90:
            raise ValueError(f"elevation_max must be in [0, 90] deg, got {self.elevation_max!r}")
        for name in ("ramp_period", "burst_period"):
            a, b = getattr(self, name)
            if not 0 < a <= b:
                raise ValueError(f"{name} must be (min, max) with 0 < min <= max s, got {(a, b)}")
        if not 0 <= self.tail_prob_max < 1:
            raise ValueError(f"tail_prob_max must be in [0, 1), got {self.tail_prob_max!r}")
        if self.seed_max < 0:
            raise ValueError(f"seed_max must be >= 0, got {self.seed_max}")
        if isinstance(self.ensemble, bool) or not isinstance(self.ensemble, int) \
                or self.ensemble < 0:
            raise ValueError(f"ensemble must be an integer >= 0 (perturbed replays), "
                             f"got {self.ensemble!r}")

    @property
    def tail_sigma(self) -> float:
        """Sigma of the Gaussian noise model whose ``tail_z`` sigmas are the bound, m."""
        return self.range_error / self.tail_z

    @property
    def tail_p(self) -> float:
        """True probability per reading of a reading beyond the bound on the long side."""
        return float(norm.sf(self.tail_z))


#: The adversarial space within the theorem's assumptions (no tail: A1 holds).
ADVERSARIAL = AdversarialSpace()
#: The same with the Gaussian model's tail beyond the bound, drawn with a proposal
#: probability of up to 2 % per reading and weighted.
ADVERSARIAL_TAIL = AdversarialSpace(tail_prob_max=0.02)


def dimensions(space: AdversarialSpace) -> list[Dimension]:
    """The search vector's coordinates, in order, each with its unit and bounds.

    Examples
    --------
    >>> [d.name for d in dimensions(ADVERSARIAL)][:3]
    ['n_drones', 'gap_excess', 'speed_frac']
    """
    rp, bp = space.ramp_period, space.burst_period
    dims = [
        Dimension("n_drones", "drones", *space.n_drones, 1, "flock size"),
        Dimension("gap_excess", "m", 0.0, space.gap_excess_max, 0.01,
                  "spawn grid spacing above the smallest allowed gap (spawn_gap)"),
        Dimension("speed_frac", "1", 0.0, space.speed_frac_max, 0.05,
                  "initial speed of every drone, fraction of shield.speed_limit"),
        Dimension("heading", "deg", 0.0, 345.0, 15.0,
                  "initial velocity: the direction to the centroid turned about z by this"),
        Dimension("elevation", "deg", -space.elevation_max, space.elevation_max, 5.0,
                  "initial velocity: tilt above (+) or below the horizontal"),
        Dimension("n_adversaries", "drones", 0, space.n_drones[1], 1,
                  "drones 0 .. k-1 turn every free set-point at their nearest neighbour"),
        Dimension("bias", "1", -1.0, 1.0, 0.05, "error bias, fraction of range_error"),
        Dimension("spread", "1", 0.0, 1.0, 0.05,
                  "per-link error offset amplitude, fraction of range_error"),
        Dimension("ramp", "1", -1.0, 1.0, 0.05,
                  "sawtooth error amplitude, fraction of range_error"),
        Dimension("ramp_period", "s", rp[0], rp[1], 0.5 if rp[1] > rp[0] else 1.0,
                  "sawtooth period"),
        Dimension("burst", "1", -1.0, 1.0, 0.05,
                  "square burst error amplitude, fraction of range_error"),
        Dimension("burst_period", "s", bp[0], bp[1], 0.5 if bp[1] > bp[0] else 1.0,
                  "burst period"),
        Dimension("burst_duty", "1", 0.0, 1.0, 0.05, "share of the burst period it is on"),
    ]
    if space.tail_prob_max > 0:
        dims.append(Dimension("tail_prob", "1", 0.0, space.tail_prob_max,
                              space.tail_prob_max / 40,
                              "proposal probability per reading of a tail reading"))
    dims.append(Dimension("seed", "-", 0, space.seed_max, 1, "simulation seed"))
    return dims


@dataclass(frozen=True)
class AdversarialCase:
    """One point of the adversarial space (hashable; values on the grid of :func:`dimensions`).

    Attributes
    ----------
    n_drones : int
        Flock size.
    gap_excess : float
        Spawn spacing above :func:`spawn_gap`, m.
    speed_frac : float
        Initial speed, fraction of ``shield.speed_limit``.
    heading, elevation : float
        Direction of the initial velocities (turn about z of the direction to the centroid,
        tilt from the horizontal), deg.
    n_adversaries : int
        Drones 0 .. n_adversaries - 1 fly their free set-points at their nearest neighbour.
    bias, spread, ramp, burst : float
        Error terms, fractions of ``range_error`` (see :func:`core_errors`).
    ramp_period, burst_period : float
        s.
    burst_duty : float
        Share of the burst period the burst is on.
    range_error : float
        A1's bound, m (the space's; the shield is told it).
    tail_prob : float
        Proposal probability per reading of a tail reading (0: none).
    tail_z : float
        The bound in sigmas of the Gaussian model.
    seed : int
        Simulation seed.
    rest_gap : float
        Spawn gap at rest, m (:func:`spawn_gap`).
    """

    n_drones: int
    gap_excess: float
    speed_frac: float
    heading: float
    elevation: float
    n_adversaries: int
    bias: float
    spread: float
    ramp: float
    ramp_period: float
    burst: float
    burst_period: float
    burst_duty: float
    range_error: float
    tail_prob: float = 0.0
    tail_z: float = 3.0
    seed: int = 0
    rest_gap: float = 0.35

    def __post_init__(self) -> None:
        if self.n_drones < 2:
            raise ValueError(f"n_drones must be >= 2, got {self.n_drones}")
        if not 0 <= self.n_adversaries <= self.n_drones:
            raise ValueError(f"n_adversaries must be in [0, n_drones={self.n_drones}], got "
                             f"{self.n_adversaries}")
        if not (self.gap_excess >= 0 and 0 <= self.speed_frac <= 1):
            raise ValueError(f"need gap_excess >= 0 m and speed_frac in [0, 1], got "
                             f"{self.gap_excess}, {self.speed_frac}")
        if not (self.ramp_period > 0 and self.burst_period > 0 and 0 <= self.burst_duty <= 1):
            raise ValueError("need ramp_period > 0 s, burst_period > 0 s, burst_duty in [0, 1]")
        if not (self.range_error > 0 and 0 <= self.tail_prob < 1 and self.tail_z > 0
                and self.seed >= 0):
            raise ValueError("need range_error > 0 m, tail_prob in [0, 1), tail_z > 0, seed >= 0")

    @property
    def tail_p(self) -> float:
        """True probability per reading of a tail reading, ``P(Z > tail_z)``."""
        return float(norm.sf(self.tail_z))

    def speed(self, base: SimConfig) -> float:
        """Initial speed of every drone, m/s."""
        return float(self.speed_frac * base.shield.speed_limit)

    def spawn(self, base: SimConfig) -> FloatArray:
        """Spawn positions (n_drones, 3), world frame, m: the scenario's grid centre and height
        at spacing ``spawn_gap + gap_excess``, rounded to 0.1 mm."""
        flock = base.flock
        gap = spawn_gap(base, self.speed(base), self.range_error, self.rest_gap) + self.gap_excess
        pos = spawn_grid(self.n_drones, gap, flock.spawn_height, flock.spawn_center)
        return np.round(pos, 4)

    def overrides(self, base: SimConfig, duration: float) -> dict[str, Any]:
        """The ``section.key`` overrides that turn ``base`` into this case's scenario (the
        motion, the errors and the tail are the flight's, :func:`simulate_adversarial`)."""
        return {
            "flock.n_drones": self.n_drones,
            "flock.spawn_positions": [[float(v) for v in row] for row in self.spawn(base)],
            "shield.range_error": self.range_error,
            "timing.duration": duration,
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-able parameters (``AdversarialCase(**d)`` gives the case back)."""
        return dataclasses.asdict(self)


def spawn_gap(base: SimConfig, speed: float, range_error: float, rest_gap: float = 0.35) -> float:
    """The smallest spawn spacing the theorem's start admits, m.

    At rest (``speed`` 0) A3 asks every pair to be at least dist_thr apart; the space uses
    ``rest_gap`` (above dist_thr). In motion at ``v`` the proof's invariant must hold at the
    switch-on as if both drones had just gone: each may still fly
    ``l(v) = v (tick + delay) + braking_distance v / speed_limit`` (one tick of the loop,
    ``timing.substeps / timing.physics_hz``, and the delay at
    ``v``, then the braking path, linear in the speed as in ``formal_notes.md`` 5), so the
    gap is ``max(rest_gap, dist_thr + range_error + 2 l(v))`` (the binary rule's free range at
    the speed limit). The proof assumes rest at the switch-on; this start is its natural
    generalisation, which the search tests.

    Parameters
    ----------
    base
        Scenario (its ``shield`` section: speed_limit, braking_distance, delay; the tick from
        ``timing``; dist_thr from ``cost`` and ``metrics``).
    speed
        Initial speed, m/s (>= 0).
    range_error
        A1's bound, m.
    rest_gap
        Gap at rest, m.

    Examples
    --------
    >>> from analysis.engine.config import SimConfig
    >>> round(spawn_gap(SimConfig(), 0.4, 0.1), 4)  # 0.28 + 0.1 + 2 (0.4 x 0.058 + 0.18)
    0.7864
    """
    if speed <= 0:
        return float(rest_gap)
    sh = base.shield
    dist_thr = dist_threshold(base.cost.r_drone, base.metrics.r_safety)
    tick = base.timing.substeps / base.timing.physics_hz  # the loop's tick, s
    ell = speed * (tick + sh.delay) + sh.braking_distance * speed / sh.speed_limit
    return float(max(rest_gap, dist_thr + range_error + 2.0 * ell))


def case_from_vector(x: Sequence[float], space: AdversarialSpace) -> AdversarialCase:
    """The case at the search vector ``x`` (one entry per :func:`dimensions` row, in its unit;
    each snapped to its grid and clipped to its bounds)."""
    dims = dimensions(space)
    if len(x) != len(dims):
        raise ValueError(f"x must have {len(dims)} entries (dimensions), got {len(x)}")
    v = {d.name: d.snap(xi) for d, xi in zip(dims, x, strict=True)}
    n = int(v["n_drones"])
    return AdversarialCase(
        n_drones=n, gap_excess=v["gap_excess"], speed_frac=v["speed_frac"],
        heading=v["heading"], elevation=v["elevation"],
        n_adversaries=min(int(v["n_adversaries"]), n), bias=v["bias"], spread=v["spread"],
        ramp=v["ramp"], ramp_period=v["ramp_period"], burst=v["burst"],
        burst_period=v["burst_period"], burst_duty=v["burst_duty"],
        range_error=space.range_error, tail_prob=v.get("tail_prob", 0.0), tail_z=space.tail_z,
        seed=int(v["seed"]), rest_gap=space.min_rest_gap,
    )  # fmt: skip


def case_vector(case: AdversarialCase, space: AdversarialSpace) -> FloatArray:
    """The search vector of ``case`` (inverse of :func:`case_from_vector` on the grid)."""
    d = case.to_dict()
    return np.array([float(d[dim.name]) for dim in dimensions(space)])


def initial_velocities(pos: FloatArray, speed: float, heading: float,
                       elevation: float) -> FloatArray:  # fmt: skip
    """Velocities at the switch-on, (N, 3), world frame, m/s, each of norm ``speed``.

    Drone i flies along the horizontal direction from it to the flock's centroid turned by
    ``heading`` (deg, about +z; a drone on the centroid uses +x), tilted by ``elevation``
    (deg, + up): ``heading = 0`` converges on the centroid, 180 disperses.

    Parameters
    ----------
    pos : (N, 3) float
        Spawn positions, m.
    """
    to_c = pos.mean(axis=0)[None, :2] - pos[:, :2]
    norm_c = np.linalg.norm(to_c, axis=1, keepdims=True)
    h = np.where(norm_c > 1e-9, to_c / np.maximum(norm_c, 1e-12), np.array([[1.0, 0.0]]))
    a, el = math.radians(heading), math.radians(elevation)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    h = h @ rot.T
    d = np.concatenate([math.cos(el) * h, np.full((len(pos), 1), math.sin(el))], axis=1)
    return np.asarray(speed * d, dtype=np.float64)


def _pair_index(others: NDArray[np.intp]) -> NDArray[np.intp]:
    """(N, N-1) index of the unordered pair each neighbour channel belongs to."""
    n = others.shape[0]
    own = np.arange(n)[:, None]
    return np.asarray(np.minimum(own, others) * n + np.maximum(own, others), dtype=np.intp)


def core_errors(t: float, pairs: NDArray[np.intp], case: AdversarialCase) -> FloatArray:
    """Deterministic reading errors at time ``t`` (s after the switch-on), m, within the bound.

    ``e_l(t) = range_error clip(bias + spread u_l + ramp saw(t / ramp_period + f_l)
    + burst [frac(t / burst_period + f_l) < burst_duty], -1, 1)`` with ``u_l = cos(l g)``
    (g the golden angle), ``f_l = frac(l phi)`` (phi the golden ratio's fractional part) and
    ``saw(x) = 2 frac(x) - 1``, for the pair index l of each channel.

    Parameters
    ----------
    t : float
        s.
    pairs : int array
        Pair index per channel (any shape).
    case : AdversarialCase

    Returns
    -------
    float array, ``pairs.shape``
        Errors in [-range_error, range_error], m.
    """
    lf = pairs.astype(np.float64)
    u = np.cos(lf * _GOLDEN_ANGLE)
    f = np.mod(lf * _GOLDEN, 1.0)
    saw = 2.0 * np.mod(t / case.ramp_period + f, 1.0) - 1.0
    on = np.mod(t / case.burst_period + f, 1.0) < case.burst_duty
    x = case.bias + case.spread * u + case.ramp * saw + case.burst * on
    return np.asarray(case.range_error * np.clip(x, -1.0, 1.0), dtype=np.float64)


def tail_log_weight(k: int, n: int, p: float, q: float) -> float:
    """Natural log of the likelihood ratio of a flight's tail pattern, true model over proposal.

    ``n`` readings, ``k`` of them in the tail; the true probability per reading is ``p``, the
    proposal's ``q``: ``k ln(p / q) + (n - k) ln((1 - p) / (1 - q))``. The tail values are
    drawn from the true conditional law under both, so they cancel. With ``q = 0`` (no tail
    drawn, k must be 0) the value is ``n ln(1 - p)``: the log probability that the model puts
    no reading of the flight in the tail.

    Raises
    ------
    ValueError
        ``0 <= k <= n`` violated, ``p`` not in (0, 1), ``q`` not in [0, 1), or ``k > 0`` with
        ``q = 0``.

    Examples
    --------
    >>> round(math.exp(tail_log_weight(1, 2, 0.1, 0.5)), 6)  # (0.1 / 0.5) (0.9 / 0.5)
    0.36
    """
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if not (0 < p < 1 and 0 <= q < 1):
        raise ValueError(f"need p in (0, 1) and q in [0, 1), got p={p}, q={q}")
    if q == 0:
        if k:
            raise ValueError("k > 0 tail readings cannot come from a proposal q = 0")
        return n * math.log1p(-p)
    return k * math.log(p / q) + (n - k) * (math.log1p(-p) - math.log1p(-q))


@dataclass
class AdversarialFlight:
    """A flown adversarial case.

    Attributes
    ----------
    run : FlockRun
        The flight (one run), as :func:`analysis.engine.loop.simulate` returns it.
    readings : int
        Present neighbour readings after the switch-on (the n of the tail's weight).
    tail_readings : int
        Readings drawn in the tail (k).
    log10_weight : float
        log10 of :func:`tail_log_weight` (0 when the space has no tail).
    max_core_error : float
        Largest absolute deterministic error added, m (<= range_error).
    """

    run: FlockRun
    readings: int
    tail_readings: int
    log10_weight: float
    max_core_error: float


def simulate_adversarial(cfg: SimConfig, case: AdversarialCase, *,
                         with_tail: bool = False) -> AdversarialFlight:  # fmt: skip
    """Fly ``cfg`` (one run, seed ``case.seed``) with the case's motion and errors.

    The loop of :func:`analysis.engine.loop.simulate` (hover, then sense -> odometry -> decide
    -> act -> physics per tick) with three injections: at the switch-on every drone gets the
    velocity of :func:`initial_velocities` (from its spawn in ``cfg``); after sensing, every
    present neighbour reading gets :func:`core_errors` (or, with probability ``tail_prob``, a
    tail value ``sigma Z``, ``Z > tail_z`` from the standard normal's conditional law, sigma
    = range_error / tail_z); after the decision, each adversary's set-point is turned at its
    nearest neighbour (true positions; length kept; set in the world frame, which is the
    odometry frame with ``odometry.source = "truth"``).

    Parameters
    ----------
    cfg
        The case's scenario (``case.overrides`` applied; its spawn may be perturbed).
    case
        The case.
    with_tail
        Whether the case belongs to a space that models the tail: then a case with
        ``tail_prob`` 0 has the weight ``n ln(1 - p)`` of :func:`tail_log_weight` (no reading
        in the tail); False and ``tail_prob`` 0: weight 1 (log 0), the tail not modelled.

    Raises
    ------
    ValueError
        ``flock.channels`` is set (the errors are per pair of the full channel layout) or
        ``odometry.source`` is not ``"truth"``.
    """
    if cfg.flock.channels is not None:
        raise ValueError("the adversarial flight needs flock.channels unset (a channel per "
                         "other drone)")
    if cfg.odometry.source != "truth":
        raise ValueError(f"the adversarial flight needs odometry.source = 'truth', got "
                         f"{cfg.odometry.source!r}")
    seeds = [case.seed]
    ctx = loop_context(cfg, seeds)
    n = ctx.n_drones
    n_hover = round(cfg.timing.hover_time / ctx.dt_tick)
    n_ticks = round(cfg.timing.duration / ctx.dt_tick)
    every = cfg.timing.log_every
    check_log_memory(cfg, 1)
    n_log = log_samples(cfg)
    times = ((np.arange(n_log) * every - n_hover) * ctx.dt_tick).astype(np.float64)
    v0 = initial_velocities(spawn_positions(cfg), case.speed(cfg), case.heading, case.elevation)
    pairs = _pair_index(ctx.others)
    adversary = np.arange(n) < case.n_adversaries
    tail_rng = np.random.default_rng(np.random.SeedSequence([case.seed, _TAIL_STREAM]))
    sigma_t, p = case.range_error / case.tail_z, case.tail_p
    readings = tails = 0
    max_core = 0.0

    ls = initial_state(ctx)
    hover_pos = ls.quad.pos.copy()
    log = FlockLogger(times, 1, n)
    log.record(0, ls.quad, target_at(cfg, float(times[0])), None)
    for i in range(1, n_hover + n_ticks + 1):
        t = (i - 1 - n_hover) * ctx.dt_tick
        if i - 1 < n_hover:
            command = hover_command(ctx, hover_pos)
        else:
            if i - 1 == n_hover:
                ls = switch_on(ctx, ls)
                ls = evolve(ls, quad=dataclasses.replace(ls.quad, vel=v0[None].copy()))
            reading, ls = sense(ctx, ls, t)
            ranges = reading.ranges.copy()  # (N, N-1 + 1): neighbours, then the target
            nb = ranges[:, :-1]
            present = ~np.isnan(nb)
            err = core_errors(t, pairs, case)
            max_core = max(max_core, float(np.abs(np.where(present, err, 0.0)).max()))
            if case.tail_prob > 0:
                tail = (tail_rng.random(nb.shape) < case.tail_prob) & present
                z = norm.isf(p * (1.0 - tail_rng.random(nb.shape)))  # Z | Z > tail_z
                err = np.where(tail, sigma_t * z, err)
                tails += int(tail.sum())
            readings += int(present.sum())
            ranges[:, :-1] = np.maximum(nb + err, 0.0)
            reading = dataclasses.replace(reading, ranges=ranges)
            du, ls = odometry(ctx, ls)
            decision, ls = decide(ctx, ls, reading, du)
            if adversary.any():
                decision = _turn_at_nearest(decision, ls.quad.pos[0], adversary)
            command = act(ctx, ls, decision)
        ls = physics(ctx, ls, command, i - 1 < n_hover, t)
        log.accumulate(command)
        if i % every == 0:
            j = i // every
            log.record(j, ls.quad, target_at(cfg, float(times[j])), command)
    run = log.finish(cfg, seeds)
    weight = 0.0
    if with_tail or case.tail_prob > 0:
        weight = tail_log_weight(tails, readings, p, case.tail_prob) / math.log(10.0)
    return AdversarialFlight(run, readings, tails, weight, max_core)


def _turn_at_nearest(decision: Any, pos: FloatArray, adversary: NDArray[np.bool_]) -> Any:
    """The decision with each adversary's set-point (B = N rows) turned at its nearest
    neighbour, its length kept."""
    diff = pos[None, :, :] - pos[:, None, :]  # (N, N, 3): from i to j
    dist = np.linalg.norm(diff, axis=-1) + np.diag(np.full(len(pos), np.inf))
    nearest = np.argmin(dist, axis=1)
    to_nn = diff[np.arange(len(pos)), nearest]
    unit = to_nn / np.maximum(np.linalg.norm(to_nn, axis=1, keepdims=True), 1e-12)
    q = np.asarray(decision.setpoint, dtype=np.float64)
    length = np.linalg.norm(q, axis=1, keepdims=True)
    turned = np.where(adversary[:, None], length * unit, q)
    return dataclasses.replace(decision, setpoint=turned)


class BudgetSpent(Exception):
    """Raised by an objective of :func:`optimise` once the flight budget is spent."""


def optimise(
    objective: Callable[[FloatArray], float],
    dims: Sequence[Dimension],
    method: str,
    *,
    budget: int,
    rng: np.random.Generator,
) -> None:
    """Minimise ``objective`` over the box of ``dims`` with a scipy global optimiser.

    The optimiser sees the unit cube (each coordinate scaled to its bounds); ``objective``
    gets the vector in units and must raise :class:`BudgetSpent` when no flight is left
    (the search then ends; the caller keeps the evaluations). ``"de"``:
    ``differential_evolution`` from a Latin-hypercube population of
    ``max(5, min(20, budget // 3))`` points, ``best1bin``, no polishing (its gradient steps
    would spend flights on a discontinuous objective), tolerance 0 (it runs until the
    budget). ``"anneal"``: ``dual_annealing`` without its local search, from a random
    start, ``maxfun = 20 budget`` calls. Both draw from ``rng`` only, so a seed gives the
    same sequence of vectors.

    Raises
    ------
    ValueError
        ``method`` not in :data:`OPTIMISERS` or ``budget`` < 1.
    """
    if method not in OPTIMISERS:
        raise ValueError(f"method must be one of {OPTIMISERS}, got {method!r}")
    if budget < 1:
        raise ValueError(f"budget must be >= 1 flight, got {budget}")
    lo = np.array([d.lo for d in dims])
    span = np.array([d.hi - d.lo for d in dims])

    def f(u: FloatArray) -> float:
        return float(objective(lo + np.clip(u, 0.0, 1.0) * span))

    bounds = [(0.0, 1.0)] * len(dims)
    try:
        if method == "de":
            m = max(5, min(20, budget // 3))
            init = qmc.LatinHypercube(d=len(dims), rng=rng).random(m)
            scipy.optimize.differential_evolution(
                f, bounds, init=init, popsize=m, maxiter=100 * budget, tol=0.0, atol=0.0,
                polish=False, rng=rng, updating="immediate",
            )
        else:
            scipy.optimize.dual_annealing(
                f, bounds, maxfun=20 * budget, maxiter=100 * budget, no_local_search=True,
                rng=rng, x0=rng.random(len(dims)),
            )
    except BudgetSpent:
        return


def coverage(vectors: Sequence[Sequence[float]], dims: Sequence[Dimension],
             bins: int = 10) -> dict[str, Any]:  # fmt: skip
    """How much of the box the evaluated vectors visited.

    Parameters
    ----------
    vectors : (M, d) float
        Evaluated search vectors, in units.
    dims : the d dimensions.
    bins : int
        Cells per dimension of the marginal measure.

    Returns
    -------
    dict
        ``per_dimension``: for each dimension its name, unit, bounds, the smallest and
        largest value tried, the share of its range between them and the share of its
        ``bins`` equal cells (fewer for a dimension with fewer grid values) that hold a
        value; ``pairs_4x4``: the share of the 16 cells of a 4 x 4 grid over each pair of
        dimensions that hold a vector, averaged over the pairs (a space-filling measure: 1 for
        a design that fills every 2-D projection); ``halves``: the number of distinct cells
        of the 2^d grid that halves every dimension, and that share of 2^d.

    Examples
    --------
    >>> d = [Dimension("a", "m", 0.0, 1.0, 0.1, ""), Dimension("b", "m", 0.0, 1.0, 0.1, "")]
    >>> coverage([[0.0, 0.0], [1.0, 1.0]], d)["halves"]["cells"]
    2
    """
    x = np.asarray(vectors, dtype=np.float64).reshape(-1, len(dims))
    lo = np.array([d.lo for d in dims])
    span = np.array([max(d.hi - d.lo, 1e-300) for d in dims])
    u = np.clip((x - lo) / span, 0.0, 1.0)
    per = []
    for j, d in enumerate(dims):
        nb = max(1, min(bins, d.n_steps + 1))
        cells = np.minimum((u[:, j] * nb).astype(int), nb - 1)
        per.append({
            "name": d.name, "unit": d.unit, "lo": d.lo, "hi": d.hi,
            "tried_min": float(x[:, j].min()) if len(x) else None,
            "tried_max": float(x[:, j].max()) if len(x) else None,
            "range_share": float(u[:, j].max() - u[:, j].min()) if len(x) else 0.0,
            "cells": nb, "cells_visited": int(np.unique(cells).size) if len(x) else 0,
        })  # fmt: skip
    quart = np.minimum((u * 4).astype(int), 3)
    shares = [len({(a, b) for a, b in zip(quart[:, i], quart[:, j], strict=True)}) / 16.0
              for i, j in itertools.combinations(range(len(dims)), 2)]
    halves = {tuple(row) for row in (u >= 0.5).astype(int)}
    return {
        "evaluated": len(x),
        "per_dimension": per,
        "pairs_4x4": float(np.mean(shares)) if shares else 0.0,
        "halves": {"cells": len(halves), "share": len(halves) / 2.0 ** len(dims)},
    }
