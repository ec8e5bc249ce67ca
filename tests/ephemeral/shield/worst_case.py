"""The worst-case kinematic flock that every shield rule's guarantee is tested against.

One harness (:func:`fly`) for the four rules (binary, graded, inferred, inferred with give-way
and escape). The flock obeys the rule's assumptions and nothing more:

* readings err by ``read_error`` times a sign drawn from ``signs`` (each direction of a pair
  on its own), and drop out with probability ``dropout``;
* after every tick a drone may still fly a path allowance that the rule's assumption grants
  (A2 for the binary rule, A2g per own class for the graded one, A2g with class 0 for the
  inferred one, plus the escape bounds for the escape), and it flies it straight at its
  nearest neighbour (or at one drawn drone), stopped or not, at most ``step_frac`` of the
  rule's top stop length a tick, and with probability ``hold`` nothing on a tick;
* drones start at rest (A3).

The ways to break an assumption on purpose are fields of :class:`Adversary` (``extra``,
``escape_extra``, ``rest_extra``, ``escape_alone``, ``ahead``) and the ``forget`` option of
:class:`Inferred` (a neighbour record that forgets). Each rule keeps the
order of its random draws, so a seed names the same flight it named before the harnesses were
merged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ephemeral.agent import ShieldParams
from ephemeral.shield import shield_escape, shield_graded, shield_inferred, shield_setpoint

__all__ = [
    "Adversary",
    "Binary",
    "Escape",
    "Flight",
    "Graded",
    "Inferred",
    "fly",
    "min_over_tick",
    "nearest",
    "order",
    "own_class",
    "pairwise",
    "shield_tick",
    "towards",
]


def pairwise(p: np.ndarray) -> np.ndarray:
    """(n, n) distances between the rows of ``p``."""
    return np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)


def nearest(p: np.ndarray) -> np.ndarray:
    """(n,) index of each drone's nearest other drone."""
    return np.argmin(pairwise(p) + np.diag(np.full(len(p), np.inf)), axis=1)


def towards(p: np.ndarray, aim: np.ndarray) -> np.ndarray:
    """(n, 3) unit directions from each drone to drone ``aim[i]`` (the worst-case approach)."""
    way = p[aim] - p
    return way / np.maximum(np.linalg.norm(way, axis=1, keepdims=True), 1e-12)


def min_over_tick(p0: np.ndarray, p1: np.ndarray) -> float:
    """Smallest pair distance while every drone moves on a straight segment p0 -> p1."""
    d0 = p0[:, None, :] - p0[None, :, :]
    dv = (p1 - p0)[:, None, :] - (p1 - p0)[None, :, :]
    vv = np.einsum("ijk,ijk->ij", dv, dv)
    s = np.clip(-np.einsum("ijk,ijk->ij", d0, dv) / np.where(vv > 0, vv, 1.0), 0.0, 1.0)
    d = np.linalg.norm(d0 + s[..., None] * dv, axis=-1)
    n = len(p0)
    return float(d[~np.eye(n, dtype=bool)].min())


def own_class(lengths: list[np.ndarray], caps: np.ndarray, memory: int) -> np.ndarray:
    """Own class of each drone at the last tick, from its last ``memory`` set-point lengths
    (an independent count of the rule's record)."""
    recent = np.array(lengths[-memory:])  # (<= memory, n)
    cls = np.where(recent > 0.0, np.searchsorted(caps * (1 + 1e-12), recent) + 1, 0)
    return cls.max(axis=0)


def order(n: int) -> np.ndarray:
    """(n, n - 1) bool ``ahead`` of step.py's ``_ahead`` for flock indices 0 .. n - 1
    (channel c of drone i carries drone ``c + (c >= i)``; a drone gives way to lower ones)."""
    return np.asarray(np.arange(n - 1)[None, :] < np.arange(n)[:, None], dtype=np.bool_)


def shield_tick(
    meas: np.ndarray, want: np.ndarray, rec: dict[str, np.ndarray], params: ShieldParams,
    ahead: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """One tick of the inferred shield with give-way and the escape, as step.py chains them
    (:func:`shield_inferred`, then :func:`shield_escape`): the set-points, who escaped and who
    stopped. ``rec`` (``recent``, ``seen``, ``quiet``, ``band``) is advanced in place."""
    q, stop_inf, recent, seen = shield_inferred(meas, want, rec["recent"], rec["seen"], params,
                                                ahead)  # fmt: skip
    q, stopped, recent, (quiet, band) = shield_escape(
        meas, want, (q, stop_inf, recent), rec["seen"], (rec["quiet"], rec["band"]), params,
        ahead,
    )  # fmt: skip
    rec.update(recent=recent, seen=seen, quiet=quiet, band=band)
    return q, stop_inf & ~stopped, stopped


@dataclass(frozen=True)
class Adversary:
    """How the worst-case flock flies; with the defaults it obeys every assumption.

    ``step_frac`` (per drone) of the rule's top stop length at most per tick, ``hold`` (per
    drone) the probability of flying nothing on a tick (rules that coast only), readings err
    by the flight's ``read_error`` times a sign of ``signs``, dropped with probability
    ``dropout``; chosen moves random of length ``shortest`` to 1.5 ``s_n`` (m; graded rules).
    The ways to break the bounds: ``extra`` (m) flown after a go beyond the stop length (A2,
    A2g), ``escape_extra`` (m) after an escape beyond ``g s + R``, ``rest_extra`` (m) beyond
    ``R`` for a drone still for W ticks, ``escape_alone`` (after an escape a drone keeps
    ``g s + R`` even where its class window allows less), ``ahead`` an order other than
    step.py's. ``aim`` (per drone):
    the drone each flies at (None: the nearest).
    """

    signs: tuple[float, ...] = (-1.0, 1.0, 0.5)
    dropout: float = 0.0
    step_frac: np.ndarray | float = 1.0
    hold: np.ndarray | float = 0.0
    shortest: float = 0.0
    aim: np.ndarray | None = None
    extra: float = 0.0
    escape_extra: float = 0.0
    rest_extra: float = 0.0
    escape_alone: bool = False
    ahead: np.ndarray | None = None


@dataclass
class Flight:
    """What a flight did: closest approach (m), drone-ticks stopped by give-way (a neighbour
    it gives way to read below ``give_way_range``), escapes, and the tick of each."""

    worst: float
    gave_way: int = 0
    escapes: int = 0
    escape_ticks: list[int] = field(default_factory=list)

    @property
    def first_escape(self) -> int:
        """The tick of the first escape, -1 if none."""
        return self.escape_ticks[0] if self.escape_ticks else -1


class Binary:
    """The binary rule (:func:`shield_setpoint`): a drone that went may fly ``stop_length``
    (A2), at most ``speed_limit * tick`` a tick."""

    coasts = False

    def __init__(self, params: ShieldParams) -> None:
        self.params = params

    def start(self, n: int, adv: Adversary) -> None:
        """Reset the records for a flock of ``n``."""

    def moves(self, rng: np.random.Generator, n: int, adv: Adversary) -> np.ndarray:
        return rng.normal(size=(n, 3))

    def top(self, adv: Adversary) -> float:
        return self.params.speed_limit * self.params.tick

    def decide(self, meas: np.ndarray, want: np.ndarray, flight: Flight, k: int) -> np.ndarray:
        """The set-points' lengths of this tick (0 for a stopped drone)."""
        q, stopped = shield_setpoint(meas, want, self.params)
        self.stopped = stopped
        return np.linalg.norm(q, axis=1)

    def allow(self, budget: np.ndarray, lengths: np.ndarray, adv: Adversary) -> np.ndarray:
        return np.where(self.stopped, budget, self.params.stop_length + adv.extra)


class Graded(Binary):
    """The graded rule (:func:`shield_graded`): a drone that went may fly the stop length of
    its own class then (A2g), at most ``step_frac L_n`` a tick."""

    def start(self, n: int, adv: Adversary) -> None:
        p = self.params
        assert p.caps is not None and p.stop_lengths is not None
        self.caps, self.ell = np.asarray(p.caps), np.asarray(p.stop_lengths)
        self.recent = np.zeros((n, p.memory - 1), dtype=np.intp)
        self.lengths: list[np.ndarray] = [np.zeros(n)] * p.memory

    def moves(self, rng: np.random.Generator, n: int, adv: Adversary) -> np.ndarray:
        want = rng.normal(size=(n, 3))
        size = rng.uniform(adv.shortest, 1.5 * self.caps[-1], size=(n, 1))
        return want * (size / np.linalg.norm(want, axis=1, keepdims=True))

    def top(self, adv: Adversary) -> float:
        return float(self.ell[-1]) + adv.extra

    def decide(self, meas: np.ndarray, want: np.ndarray, flight: Flight, k: int) -> np.ndarray:
        q, self.stopped, self.recent = shield_graded(meas, want, self.recent, self.params)
        self.lengths.append(np.linalg.norm(q, axis=1))
        return self.lengths[-1]

    def allow(self, budget: np.ndarray, lengths: np.ndarray, adv: Adversary) -> np.ndarray:
        own = own_class(self.lengths, self.caps, self.params.memory)
        went = ~self.stopped & (own > 0)
        return np.where(went, self.ell[np.maximum(own, 1) - 1] + adv.extra, budget)


class Inferred(Graded):
    """The inferred rule (:func:`shield_inferred`): after each tick a drone may fly the stop
    length of its class window (``L_0`` when its last ``memory`` set-points were zero) when it
    went, else the smaller of that and what it had left (A2g with class 0); drones coast.
    ``forget``: the neighbour record is reset to zeros after every tick (a broken rule)."""

    coasts = True

    def __init__(self, params: ShieldParams, *, forget: bool = False) -> None:
        super().__init__(params)
        self.forget = forget

    def start(self, n: int, adv: Adversary) -> None:
        super().start(n, adv)
        self.ell = self.params.class_lengths  # L_0 .. L_n
        self.seen = np.zeros((n, self.params.memory - 1, n - 1), dtype=np.intp)

    def decide(self, meas: np.ndarray, want: np.ndarray, flight: Flight, k: int) -> np.ndarray:
        q, _, self.recent, self.seen = shield_inferred(
            meas, want, self.recent, self.seen, self.params
        )
        if self.forget:
            self.seen = np.zeros_like(self.seen)
        self.lengths.append(np.linalg.norm(q, axis=1))
        return self.lengths[-1]

    def window(self) -> np.ndarray:
        """(n,) stop length of each drone's class window, m."""
        return self.ell[own_class(self.lengths, self.caps, self.params.memory)]

    def allow(self, budget: np.ndarray, lengths: np.ndarray, adv: Adversary) -> np.ndarray:
        allowed = self.window() + adv.extra
        return np.where(lengths > 0.0, allowed, np.minimum(budget, allowed))


class Escape(Inferred):
    """The inferred rule chained with give-way and the escape (:func:`shield_escape`), as
    ``ephemeral.agent.step`` chains them: after an escape with a move of length s a drone may
    fly ``g s + R`` (or its class window, if smaller), and a drone still for W ticks keeps at
    most ``R``."""

    def start(self, n: int, adv: Adversary) -> None:
        super().start(n, adv)
        p = self.params
        assert p.escape_wait is not None
        self.wait = p.escape_wait
        self.rest, self.gain = float(p.escape_rest or 0.0), float(p.escape_gain or 0.0)
        self.lengths = [np.zeros(n)] * max(p.memory, self.wait)
        self.ahead = order(n) if adv.ahead is None else adv.ahead
        self.quiet, self.band = np.zeros(n, np.intp), np.zeros((n, n - 1), np.intp)
        self.still = np.full(n, self.wait)  # still since ever (A3)

    def top(self, adv: Adversary) -> float:
        return float(self.ell[-1]) + adv.escape_extra + adv.rest_extra

    def tick(self, meas: np.ndarray, want: np.ndarray) -> tuple[np.ndarray, ...]:
        """One tick of the shield (:func:`shield_tick`) with this flight's records."""
        rec = {"recent": self.recent, "seen": self.seen, "quiet": self.quiet, "band": self.band}
        out = shield_tick(meas, want, rec, self.params, self.ahead)
        self.recent, self.seen, self.quiet, self.band = (rec[k] for k in rec)
        return out

    def decide(self, meas: np.ndarray, want: np.ndarray, flight: Flight, k: int) -> np.ndarray:
        q, self.escaped, stopped = self.tick(meas, want)
        held = np.any(self.ahead & ~(meas >= self.params.give_way_range), axis=1)
        flight.gave_way += int(np.sum(stopped & held))
        flight.escapes += int(self.escaped.sum())
        if self.escaped.any():
            flight.escape_ticks.append(k)
        self.lengths.append(np.linalg.norm(q, axis=1))
        return self.lengths[-1]

    def allow(self, budget: np.ndarray, lengths: np.ndarray, adv: Adversary) -> np.ndarray:
        window = self.window()
        self.still = np.where(lengths > 0.0, 0, self.still + 1)
        budget = np.where(lengths > 0.0, window, np.minimum(budget, window))
        after = self.gain * lengths + self.rest  # the escape bound, and A2g's unless alone
        after = after if adv.escape_alone else np.minimum(after, window)
        budget = np.where(self.escaped, after + adv.escape_extra, budget)
        limit = np.minimum(budget, self.rest + adv.rest_extra)
        return np.where(self.still >= self.wait, limit, budget)


def fly(
    p: np.ndarray, rule: Binary, rng: np.random.Generator, ticks: int, read_error: float,
    adv: Adversary | None = None,
) -> Flight:  # fmt: skip
    """The worst-case flock (module docstring) under ``rule`` for ``ticks`` ticks.

    Parameters
    ----------
    p : (n, 3) float
        Start positions, m (at rest).
    rule
        :class:`Binary`, :class:`Graded`, :class:`Inferred` or :class:`Escape` with its
        :class:`ShieldParams`.
    rng
        The flight's random source (signs, dropouts, chosen moves, holds, in that order).
    ticks
        Number of decision ticks.
    read_error
        Size of each reading's error, m (times a sign of ``adv.signs``).
    adv
        How the flock flies (default: within every assumption).

    Returns
    -------
    Flight
        The closest approach over the flight (on the straight segments of each tick) and the
        give-way and escape counts.
    """
    adv = adv or Adversary()
    n = len(p)
    rule.start(n, adv)
    others = np.array([[j for j in range(n) if j != i] for i in range(n)])
    budget = np.zeros(n)  # at rest at the start (A3)
    frac = np.broadcast_to(np.asarray(adv.step_frac, dtype=float), (n,))
    hold = np.broadcast_to(np.asarray(adv.hold, dtype=float), (n,))
    top = rule.top(adv)
    flight = Flight(worst=float(pairwise(p)[~np.eye(n, dtype=bool)].min()))
    for k in range(ticks):
        true_r = pairwise(p)[np.arange(n)[:, None], others]  # row i: i's view of the others
        meas = true_r + read_error * rng.choice(np.asarray(adv.signs), size=true_r.shape)
        meas[rng.random(true_r.shape) < adv.dropout] = np.nan
        want = rule.moves(rng, n, adv)
        lengths = rule.decide(meas, want, flight, k)
        budget = rule.allow(budget, lengths, adv)
        way = towards(p, nearest(p) if adv.aim is None else adv.aim)
        step = np.minimum(frac * top, budget)
        if rule.coasts:
            step = step * (rng.random(n) >= hold)
        p_new = p + step[:, None] * way
        budget = budget - step
        flight.worst = min(flight.worst, min_over_tick(p, p_new))
        p = p_new
    return flight
