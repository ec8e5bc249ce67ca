"""z3 proof that the range-only shield keeps every pair at least dist_thr apart, for all time.

The shield is :mod:`ephemeral.shield`. The proof is an induction over ticks: an
invariant that holds at the switch-on (:func:`shield_separation`, step ``init``), is kept by
every tick (step ``step``) and implies the separation (step ``safe``). Agent 0 has K
neighbours; each pair (0, j) carries its own bookkeeping, agent 0's flight is shared by all
K pairs, and every agent decides by its own readings. The same argument covers every pair of
the flock (the pairs are alike).

Assumptions (each a hypothesis of the step; see :data:`ASSUMPTIONS`)
--------------------------------------------------------------------
- A1 ``range_error``: a present reading is within ``e`` of the true distance at the tick.
- A2 ``stop_length``: the path a drone flies from the tick at which it last went (was free) is
  at most ``L`` (``ShieldParams.stop_length``: speed limit, reaction delay, braking).

- A3 ``rest``: a drone that has never been free since the switch-on does not move (the hover
  holds it; a zero set-point holds the position it is at).

- A4 ``triangle``: the true distance after a tick is at least the distance before minus both
  drones' paths in the tick (geometry; the paths are path lengths, so any time inside the
  tick is covered by taking the paths up to that time).

- Rule ``shield``: an agent goes only if each of its readings is present and at least
  ``F = dist_thr + e + 2 L`` (``ShieldParams.free_range``).

State of a pair (0, j): ``r`` (true distance at the tick, m), ``gone_i`` (agent i has been
free at some tick), ``b_i`` (path since agent i last went, m; since the switch-on if it never
went), ``anchored`` (either has gone), ``R`` (true distance at the last tick at which either
went, m) and ``m_i`` (path of agent i since that tick, m). Invariant::

    b_i <= L;  not gone_i => b_i = 0;  anchored == (gone_0 or gone_j);
    anchored => R >= dist_thr + 2 L and m_i <= b_i and r >= R - m_0 - m_j;
    not anchored => r >= dist_thr.

All parameters are symbolic reals (``dist_thr > 0``, ``e >= 0``, ``L >= 0``): the claim
holds for every value, so for every speed limit, braking distance, tick and delay. The
arithmetic is linear; z3 decides it within a resource limit (``rlimit``).

Vacuity: :func:`shield_vacuity` checks that the assumptions of the step can all hold together
with agent 0 going and moving (a model exists), and that dropping any one of them (A1, A2,
A3 or the rule) lets z3 find a step that breaks the invariant or the separation.

The graded rule (:func:`graded_separation`, :func:`graded_vacuity`): ``L`` is the top class's
stop length ``L_n``; each agent also carries ``lam`` (stop length of its own class at its last
go, m) and picks ``lam_go`` in ``[0, L_n]`` when it goes. A2 becomes A2g (path since the last
go at most ``lam``), the rule ``reading >= dist_thr + e + lam_go + L_n``, the invariant's
anchor bound ``R >= dist_thr + lam_0 + lam_j``.

The graded rule with inferred neighbour classes (:func:`inferred_separation`,
:func:`inferred_vacuity`, :func:`inference_lemma`): agent i charges neighbour j's path at a
bound ``hat_ij`` in ``[0, L_n]`` read from the range instead of at ``L_n``; the rule is
``reading >= dist_thr + e + lam_go + hat``. Each pair carries allowances ``A_0, A_j`` fixed at
its anchor (the last tick at which either went): a goer's is its own class's stop length, a
non-goer's the other agent's bound on it. Invariant: ``anchored => R >= dist_thr + A_0 + A_j,
m_i <= A_i, r >= R - m_0 - m_j``. Hypotheses (:data:`INFERRED_ASSUMPTIONS`): A1, A2g, A3, A4,
the rule, and two facts of the inference, both consequences of A1 and A2g:

- I1 ``class_within_inference``: a drone that goes has an own class whose stop length is at
  most the other drone's bound on it (:func:`inference_lemma` proves it from A1 and the
  definition of :func:`ephemeral.shield.neighbour_classes`);

- I2 ``nongoer_within_inference``: a drone that does not go at a tick flies, from that tick
  until it next goes, at most the other drone's bound on it then (A2g applied to its
  set-points of the last ``memory`` ticks, whose classes I1 bounds at each of those ticks).

The induction is generic in how ``lam_go`` and the bounds ``hat`` are computed. That the
code's own classes and bounds (:func:`ephemeral.shield.shield_inferred`,
:func:`ephemeral.shield.shield_escape`) satisfy I1 and I2 is proved per pair and tick
by four lemmas, with ``T = dist_thr + e + 2 L_1`` (``ShieldParams.give_way_range``):

* normal (a neighbour charged ``L_w``, w the highest ``K(x + 2e)`` of the window): I1 by
  :func:`inference_lemma` (the other's bound at least ``L_(K(y + 2e))``) and, whatever bound
  the goer uses, by :func:`cap_lemma` (its class capped at K of its reading); I2 by A2g over
  the window's ``memory`` ticks, at each of which I1 held.
* give-way (a neighbour that gives way, read with ``x + 2e < T``, recorded as class 0 and
  charged ``L_0``): :func:`give_way_lemma`, it is held and commands zero at that tick (I1 with
  class 0, in both directions of the pair); over a window of such ticks its set-points are
  zero and A2g's class 0 bounds its path by ``L_0`` (I2). The agent that charged ``L_0`` and
  went keeps I1 for the other side by :func:`cap_lemma` (without the cap it would not,
  n >= 2).
* escape (:func:`escape_lemma`, one set-point ``s <= s_1`` after W still ticks, own bound
  ``g s + R``): (a) against a neighbour that gave way and was read in the band at this tick
  and the W - 1 before, charged ``R``: it stood still at each of those ticks (the give-way
  lemma at each), so its path is at most ``R`` (I2), and the class it records for the
  escaper is >= 1, the escape's class (I1 in class form); (b) against any other neighbour,
  charged its window bound: the escaper's class is within that neighbour's record and
  inference, and the neighbour's bound on it is unchanged (I2 as in the normal case). The
  escaper's path after the escape is at most ``g s + R`` (A2g's superposition form below)
  and at most the stop length of its own class (A2g), so in the induction it goes with
  ``lam_go = min(g s + R, L_c')``: the escape's test ``x - e >= dist_thr + (g s + R) + hat'``
  gives the rule, and ``L_c'`` is within the other's bound (I1). ShieldParams also requires
  ``g s_1 + R <= L_1``, so the escape's own bound is within the class-1 stop length that a
  neighbour charges it, without the class form of A2g (``"escape bound within L_1"``).

What remains physical, besides A1, A3, A4: A2g with class 0 (``rest_length``), and A2g in its
superposition form for R and g (:func:`dynamics.control_design.escape_bounds`, from the linear
model): a drone whose last W set-points were zero flies at most ``R``; one that commands ``s``
after W zero set-points at most ``g s + R``.

Local channels (:mod:`ephemeral.shield.links`): an agent hears a few drones, known by their
ids. Each drone it does not hear is charged as one more neighbour read at ``v``, its largest
heard reading, with class n, and given way to. The induction above is unchanged: it is over a
pair and the readings the pair's drones decide on. What has to be shown is that the unheard
column is a reading in the induction's sense. :func:`hearing_lemma` proves, under A1 and

- A6 ``hearing``: a drone an agent does not hear is at least as far from it as every drone it
  hears (a radio that links to the c nearest, with or without a range cut),

that ``v - e`` bounds the unheard pair's true distance (the rule's test on ``v`` is the test
on a reading of that drone, charged ``L_n``), that the own-class cap ``c <= K(v)`` keeps I1
for a drone that hears the agent (``c <= K(y + 2e)``), and that give-way's inference holds on
a link only one drone hears (``y + 2e < T`` implies ``v < T``: the agent is held by its
unheard column). Without A6 the margin fails (a counterexample). A drone heard by neither side
is charged by both at their ``v``: the binary case of the induction with ``hat = L_n``.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Final, Protocol, cast

import z3

from analysis.formal.proofs import _resources_spent, _value, make_solver

__all__ = [
    "ASSUMPTIONS",
    "ESCAPE_CONDITIONS",
    "ESCAPE_PARTS",
    "GRADED_ASSUMPTIONS",
    "HEARING_ASSUMPTION",
    "INFERRED_ASSUMPTIONS",
    "RLIMIT",
    "ShieldProof",
    "ShieldValues",
    "cap_lemma",
    "escape_lemma",
    "escape_window",
    "exact_text",
    "give_way_lemma",
    "give_way_window",
    "graded_separation",
    "graded_vacuity",
    "hearing_lemma",
    "inference_lemma",
    "inferred_separation",
    "inferred_vacuity",
    "shield_separation",
    "shield_vacuity",
]

#: z3 resource limit per solver call (``rlimit`` units). Measured with z3 5.5.0: the costliest
#: call of the tests, the inferred step for K = 14, spends 2.29 million units
#: (``ShieldProof.resources``; the graded step for K = 14 0.86 million, the binary one 0.73
#: million); the limit is 22 times the largest.
RLIMIT: Final = 50_000_000

#: Names of the step's hypotheses, in words.
ASSUMPTIONS: Final = {
    "A1": "a present reading is within range_error of the true distance",
    "A2": "path since the drone last went is at most stop_length",
    "A3": "a drone never free since the switch-on stays at rest",
    "A4": "distance after a tick >= distance before minus both paths (triangle inequality)",
    "shield": "a drone goes only with every reading present and >= free_range",
}


@dataclass(frozen=True)
class ShieldProof:
    """Outcome of one solver question.

    Attributes
    ----------
    name : str
    status : {"proved", "counterexample", "unknown", "sat", "unsat"}
        For claims: proved / counterexample / unknown (resource limit). For vacuity
        questions: ``"sat"`` (the hypotheses can hold together) or ``"unsat"``.
    claim : str
    k : int
        Number of neighbours of agent 0.
    model : dict of str to Fraction
        A counterexample's or witness's values (exact rationals).
    resources : int
        z3 resource units spent (deterministic for a formula and a z3 version).
    rlimit : int
    seconds : float
        For information only.
    """

    name: str
    status: str
    claim: str
    k: int
    model: dict[str, Fraction] = field(default_factory=dict)
    resources: int = 0
    rlimit: int = RLIMIT
    seconds: float = 0.0

    @property
    def proved(self) -> bool:
        """True when the claim holds."""
        return self.status == "proved"


@dataclass(frozen=True)
class ShieldValues:
    """The inferred shield's parameters as exact rationals: the claims at fixed numbers.

    Given to :func:`inferred_separation`, :func:`inferred_vacuity`, :func:`inference_lemma`,
    :func:`cap_lemma`, :func:`give_way_lemma`, :func:`escape_lemma`,
    :func:`give_way_window` and :func:`escape_window`, each symbol of the claim that is a
    parameter is set equal to its value here; the claim then says what it says at those
    numbers only. (:func:`analysis.formal.deployed.deployed_shield_params` reads them from a
    configuration.)

    Attributes
    ----------
    dist_thr : Fraction
        Separation to keep, m, > 0.
    range_error : Fraction
        Bound ``e`` on a reading's error (A1), m, >= 0.
    lengths : tuple of Fraction
        Stop lengths ``L_0, L_1, ..., L_n`` (``rest_length``, then ``stop_lengths``), m,
        each >= 0; n >= 1.
    caps : tuple of Fraction
        Set-point caps ``s_1 .. s_n``, m, each > 0 (one fewer than ``lengths``).
    escape_rest : Fraction
        The escape's ``R``, m, >= 0.
    escape_gain : Fraction
        The escape's ``g``, m per m, > 0.
    n_neighbours : int
        K, neighbours of an agent in the induction, >= 1.

    Raises
    ------
    TypeError
        A value that is not a Fraction (an int K).
    ValueError
        A value out of its range, or ``caps`` not one shorter than ``lengths``.
    """

    dist_thr: Fraction
    range_error: Fraction
    lengths: tuple[Fraction, ...]
    caps: tuple[Fraction, ...]
    escape_rest: Fraction
    escape_gain: Fraction
    n_neighbours: int

    def __post_init__(self) -> None:
        scalars = {"dist_thr": (self.dist_thr, True), "range_error": (self.range_error, False),
                   "escape_rest": (self.escape_rest, False),
                   "escape_gain": (self.escape_gain, True)}  # fmt: skip
        items = [*scalars.items(), *[(f"lengths[{i}]", (x, False))
                                     for i, x in enumerate(self.lengths)],
                 *[(f"caps[{i}]", (x, True)) for i, x in enumerate(self.caps)]]  # fmt: skip
        for name, (value, positive) in items:
            if not isinstance(value, Fraction):
                raise TypeError(f"{name} must be a Fraction (m), got {value!r}")
            if value < 0 or (positive and value == 0):
                raise ValueError(f"{name} must be {'> 0' if positive else '>= 0'}, got {value}")
        if len(self.caps) < 1 or len(self.lengths) != len(self.caps) + 1:
            raise ValueError(f"lengths (L_0 .. L_n) must be one longer than caps (s_1 .. s_n), "
                             f"n >= 1; got {len(self.lengths)} and {len(self.caps)}")
        k = self.n_neighbours
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise ValueError(f"n_neighbours must be an int >= 1, got {k!r}")

    @property
    def n(self) -> int:
        """Number of classes (``len(caps)``)."""
        return len(self.caps)

    def as_strings(self) -> dict[str, object]:
        """The values as exact strings (a finite decimal where there is one, else ``p/q``),
        for a JSON file."""
        return {"dist_thr": exact_text(self.dist_thr),
                "range_error": exact_text(self.range_error),
                "lengths": [exact_text(x) for x in self.lengths],
                "caps": [exact_text(x) for x in self.caps],
                "escape_rest": exact_text(self.escape_rest),
                "escape_gain": exact_text(self.escape_gain),
                "n_neighbours": self.n_neighbours}  # fmt: skip


def exact_text(x: Fraction) -> str:
    """``x`` written exactly: a finite decimal when its denominator has no prime factor but
    2 and 5 (``0.30000000000000004``), else ``p/q``.

    Examples
    --------
    >>> exact_text(Fraction(7, 25)), exact_text(Fraction(1, 3)), exact_text(Fraction(2))
    ('0.28', '1/3', '2')
    """
    den, twos, fives = x.denominator, 0, 0
    while den % 2 == 0:
        den, twos = den // 2, twos + 1
    while den % 5 == 0:
        den, fives = den // 5, fives + 1
    if den != 1:
        return f"{x.numerator}/{x.denominator}"
    digits = max(twos, fives)
    if digits == 0:
        return str(x.numerator)
    scaled = abs(x.numerator) * 10**digits // x.denominator
    sign = "-" if x < 0 else ""
    whole, frac = divmod(scaled, 10**digits)
    return f"{sign}{whole}.{frac:0{digits}d}".rstrip("0")


def _exact(x: Fraction, ctx: z3.Context) -> z3.ArithRef:
    return z3.RealVal(f"{x.numerator}/{x.denominator}", ctx)


def _check_values(n: int, values: ShieldValues | None) -> None:
    if values is not None and values.n != n:
        raise ValueError(f"the values have {values.n} classes, the claim n = {n}")


class _Pair:
    """Symbolic state of pair (0, j) before and after one tick."""

    def __init__(self, ctx: z3.Context, j: int, own: _Agent, graded: bool = False) -> None:
        self.j = j

        def r(name: str) -> z3.ArithRef:
            return z3.Real(f"{name}_{j}", ctx)

        def b(name: str) -> z3.BoolRef:
            return z3.Bool(f"{name}_{j}", ctx)

        self.r, self.r1 = r("r"), r("r_next")
        self.big_r, self.big_r1 = r("R"), r("R_next")
        self.m0, self.m01, self.mj, self.mj1 = r("m0"), r("m0_next"), r("mj"), r("mj_next")
        self.anch, self.anch1 = b("anchored"), b("anchored_next")
        self.read0, self.readj = r("read0"), r("readj")  # agent 0's reading of j; j's of 0
        self.pres0, self.presj = b("present0"), b("presentj")
        self.nb = _Agent(ctx, f"n{j}", graded)
        self.own = own


class _Agent:
    """Symbolic flight of one agent in one tick."""

    def __init__(self, ctx: z3.Context, tag: str, graded: bool = False) -> None:
        self.go = z3.Bool(f"go_{tag}", ctx)
        self.gone, self.gone1 = z3.Bool(f"gone_{tag}", ctx), z3.Bool(f"gone_next_{tag}", ctx)
        self.b, self.b1 = z3.Real(f"b_{tag}", ctx), z3.Real(f"b_next_{tag}", ctx)
        self.ell = z3.Real(f"path_{tag}", ctx)
        if graded:  # stop length of the own class at the last go, after the tick, if it goes
            self.lam, self.lam1 = z3.Real(f"lam_{tag}", ctx), z3.Real(f"lam_next_{tag}", ctx)
            self.lam_go = z3.Real(f"lam_go_{tag}", ctx)


class _Model:
    """The binary rule: every agent's stop length is ``L``."""

    graded = False
    pair_type: type[_Pair] = _Pair

    def __init__(self, k: int) -> None:
        self.ctx = z3.Context()
        c = self.ctx
        self.thr, self.e, self.big_l = (z3.Real(n, c) for n in ("dist_thr", "e", "L"))
        if not self.graded:  # the binary rule's free range, one term for every reading
            self.free = self.thr + self.e + 2 * self.big_l
        self.params = [self.thr > 0, self.e >= 0, self.big_l >= 0]
        self.own = _Agent(c, "0", self.graded)
        self.pairs = [self.pair_type(c, j, self.own, self.graded) for j in range(1, k + 1)]

    def free_for(self, a: _Agent, p: _Pair) -> z3.ArithRef:
        """Smallest reading of pair ``p`` at which agent ``a`` may go (the rule):
        ``dist_thr + e + 2 L``."""
        return self.free

    def at_rest(self, a: _Agent) -> list[z3.BoolRef]:
        """Agent ``a`` at the switch-on: never gone, no path flown."""
        return [z3.Not(a.gone), a.b == 0]

    def switch_on(self) -> list[z3.BoolRef]:
        """The state at the switch-on: every agent at rest, every pair >= dist_thr apart."""
        out = [*self.params, *self.at_rest(self.own)]
        for p in self.pairs:
            out += [*self.at_rest(p.nb), z3.Not(p.anch), p.m0 == 0, p.mj == 0, p.r >= self.thr]
        return out

    def variables(self) -> list[z3.ExprRef]:
        """Every symbol of the model (parameters, agents, pairs)."""
        out: list[z3.ExprRef] = [self.thr, self.e, self.big_l]
        for holder in [self.own, *[p.nb for p in self.pairs], *self.pairs]:
            out += [v for v in vars(holder).values() if isinstance(v, z3.ExprRef)]
        return out

    def invariant(self, p: _Pair, nxt: bool) -> z3.BoolRef:
        a0, aj = p.own, p.nb
        b0, bj = (a0.b1, aj.b1) if nxt else (a0.b, aj.b)
        g0, gj = (a0.gone1, aj.gone1) if nxt else (a0.gone, aj.gone)
        r, big_r = (p.r1, p.big_r1) if nxt else (p.r, p.big_r)
        m0, mj = (p.m01, p.mj1) if nxt else (p.m0, p.mj)
        anch = p.anch1 if nxt else p.anch
        lim = self.big_l
        return z3.And(
            b0 <= lim, bj <= lim, b0 >= 0, bj >= 0,
            z3.Implies(z3.Not(g0), b0 == 0), z3.Implies(z3.Not(gj), bj == 0),
            anch == z3.Or(g0, gj),
            z3.Implies(anch, z3.And(big_r >= self.thr + 2 * lim, m0 <= b0, mj <= bj,
                                    m0 >= 0, mj >= 0, r >= big_r - m0 - mj)),
            z3.Implies(z3.Not(anch), r >= self.thr),
        )  # fmt: skip

    def agent_facts(self, a: _Agent, drop: str) -> list[z3.BoolRef]:
        """One agent's flight in the tick: path bookkeeping, A2 and A3 (unless dropped)."""
        out = [a.ell >= 0, a.b1 == z3.If(a.go, 0, a.b) + a.ell, a.gone1 == z3.Or(a.gone, a.go)]
        if drop != "A2":
            out.append(a.b1 <= self.big_l)
        if drop != "A3":
            out.append(z3.Implies(z3.Not(z3.Or(a.gone, a.go)), a.ell == 0))
        return out

    def hypotheses(self, drop: str = "") -> list[z3.BoolRef]:
        """The step's transition and assumptions (all K pairs), leaving out ``drop``."""
        out: list[z3.BoolRef] = list(self.params)
        a0 = self.own
        for a in [a0] + [p.nb for p in self.pairs]:
            out += self.agent_facts(a, drop)
        for p in self.pairs:
            if drop != "A1":
                for pres, read in ((p.pres0, p.read0), (p.presj, p.readj)):
                    out.append(z3.Implies(pres, z3.And(read - p.r <= self.e, p.r - read <= self.e)))
            if drop != "shield":
                free_j = self.free_for(p.nb, p)
                out.append(z3.Implies(p.nb.go, z3.And(p.presj, p.readj >= free_j)))
            if drop != "A4":
                out.append(p.r1 >= p.r - a0.ell - p.nb.ell)
            out.append(p.r1 >= 0)
            went = z3.Or(a0.go, p.nb.go)
            out += [
                p.anch1 == z3.Or(p.anch, went),
                p.big_r1 == z3.If(went, p.r, p.big_r),
                p.m01 == z3.If(went, a0.ell, p.m0 + a0.ell),
                p.mj1 == z3.If(went, p.nb.ell, p.mj + p.nb.ell),
            ]
        if drop != "shield":  # agent 0 decides by all K readings
            own_ok = [z3.And(p.pres0, p.read0 >= self.free_for(a0, p)) for p in self.pairs]
            out.append(z3.Implies(a0.go, z3.And(*own_ok)))
        return out


class _Symbols(Protocol):
    """What :func:`_check` needs of a model: its z3 context and its symbols."""

    ctx: z3.Context

    def variables(self) -> list[z3.ExprRef]: ...


def _check(name: str, claim: str, k: int, m: _Symbols, facts: list[z3.BoolRef],
           rlimit: int, *, question: bool = False) -> ShieldProof:  # fmt: skip
    """Decide ``facts``: for a claim (facts = hypotheses and the negated goal) unsat is
    proved; for a question unsat/sat is reported as such."""
    start = time.perf_counter()
    solver = make_solver(m.ctx, int(rlimit))
    solver.add(*facts)
    before = _resources_spent(m.ctx)
    answer = solver.check()
    used = _resources_spent(m.ctx) - before
    model: dict[str, Fraction] = {}
    if answer == z3.sat:
        mod = solver.model()
        model = {str(x): _value(mod.eval(x, model_completion=True)) for x in m.variables()}
    if answer == z3.unknown:
        status = "unknown"
    elif question:
        status = "sat" if answer == z3.sat else "unsat"
    else:
        status = "counterexample" if answer == z3.sat else "proved"
    return ShieldProof(name, status, claim, k, model, used, int(rlimit),
                       time.perf_counter() - start)  # fmt: skip


def _induction(m: _Model, k: int, step_claim: str, rlimit: int,
               fixed: Sequence[z3.BoolRef] = ()) -> list[ShieldProof]:  # fmt: skip
    """The three claims ``init``, ``step`` and ``safe`` of an induction over ticks (each with
    the parameter values ``fixed``, if any)."""
    inv0 = [m.invariant(p, False) for p in m.pairs]
    inv1 = [m.invariant(p, True) for p in m.pairs]
    init = m.switch_on()
    return [
        _check("init", "switch-on => invariant", k, m,
               [*init, *fixed, z3.Not(z3.And(*inv0))], rlimit),
        _check("step", step_claim, k, m,
               [*inv0, *m.hypotheses(), *fixed, z3.Not(z3.And(*inv1))], rlimit),
        _check("safe", "invariant => r >= dist_thr for every pair", k, m,
               [*m.params, *inv0, *fixed, z3.Not(z3.And(*[p.r >= m.thr for p in m.pairs]))],
               rlimit),
    ]  # fmt: skip


def shield_separation(k: int = 1, *, rlimit: int = RLIMIT) -> list[ShieldProof]:
    """The induction, as three claims for agent 0 with ``k`` neighbours.

    ``init``: at the switch-on (no agent has gone, no path flown, every pair >= dist_thr
    apart) the invariant holds. ``step``: invariant before a tick and the tick's hypotheses
    (A1-A4 and the rule) give the invariant after it. ``safe``: the invariant gives
    ``r >= dist_thr`` for every pair. Together: no pair (0, j) is ever closer than dist_thr.

    Examples
    --------
    >>> [p.status for p in shield_separation(2)]
    ['proved', 'proved', 'proved']
    """
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ValueError(f"k must be an int >= 1, got {k!r}")
    step = "invariant and tick (A1-A4, rule) => invariant after the tick"
    return _induction(_Model(k), k, step, rlimit)


class _GradedModel(_Model):
    """The graded rule: ``L`` is the top class's stop length ``L_n``; each agent carries the
    stop length ``lam`` of its own class at its last go and picks ``lam_go`` in [0, L_n]."""

    graded = True

    def free_for(self, a: _Agent, p: _Pair) -> z3.ArithRef:
        """Smallest reading of pair ``p`` at which agent ``a`` may go with its own class."""
        return self.thr + self.e + a.lam_go + self.big_l

    def at_rest(self, a: _Agent) -> list[z3.BoolRef]:
        """At the switch-on an agent has no class yet: stop length 0."""
        return [*super().at_rest(a), a.lam == 0]

    def invariant(self, p: _Pair, nxt: bool) -> z3.BoolRef:
        a0, aj = p.own, p.nb
        b0, bj = (a0.b1, aj.b1) if nxt else (a0.b, aj.b)
        l0, lj = (a0.lam1, aj.lam1) if nxt else (a0.lam, aj.lam)
        g0, gj = (a0.gone1, aj.gone1) if nxt else (a0.gone, aj.gone)
        r, big_r = (p.r1, p.big_r1) if nxt else (p.r, p.big_r)
        m0, mj = (p.m01, p.mj1) if nxt else (p.m0, p.mj)
        anch = p.anch1 if nxt else p.anch
        return z3.And(
            b0 >= 0, bj >= 0, b0 <= l0, bj <= lj, l0 <= self.big_l, lj <= self.big_l,
            z3.Implies(z3.Not(g0), b0 == 0), z3.Implies(z3.Not(gj), bj == 0),
            anch == z3.Or(g0, gj),
            z3.Implies(anch, z3.And(big_r >= self.thr + l0 + lj, m0 <= b0, mj <= bj,
                                    m0 >= 0, mj >= 0, r >= big_r - m0 - mj)),
            z3.Implies(z3.Not(anch), r >= self.thr),
        )  # fmt: skip

    def agent_facts(self, a: _Agent, drop: str) -> list[z3.BoolRef]:
        """One agent's flight: path and class bookkeeping, A2g and A3 (unless dropped)."""
        out = [a.ell >= 0, a.b1 == z3.If(a.go, 0, a.b) + a.ell, a.gone1 == z3.Or(a.gone, a.go),
               a.lam1 == z3.If(a.go, a.lam_go, a.lam), a.lam_go >= 0,
               a.lam_go <= self.big_l]  # fmt: skip
        if drop != "A2g":
            out.append(z3.Implies(a.gone1, a.b1 <= a.lam1))
        if drop != "A3":
            out.append(z3.Implies(z3.Not(z3.Or(a.gone, a.go)), a.ell == 0))
        return out


#: Names of the graded step's hypotheses, in words.
GRADED_ASSUMPTIONS: Final = {
    "A1": ASSUMPTIONS["A1"],
    "A2g": "path since the drone last went is at most the stop length of its own class then",
    "A3": ASSUMPTIONS["A3"],
    "A4": ASSUMPTIONS["A4"],
    "shield": "a drone goes only with every reading present and >= dist_thr + e + L_own + L_n",
}


def graded_separation(k: int = 1, *, rlimit: int = RLIMIT) -> list[ShieldProof]:
    """The graded shield's induction (:func:`ephemeral.shield.shield_graded`), as
    :func:`shield_separation`: ``init``, ``step``, ``safe`` for agent 0 with ``k``
    neighbours. Parameters symbolic (``dist_thr > 0``, ``e >= 0``, ``L_n >= 0``), each own
    class's stop length any value in ``[0, L_n]``: it holds for every set of classes.

    Invariant per pair (0, j), with ``lam_i`` the stop length of agent i's own class at its
    last go: ``0 <= b_i <= lam_i <= L_n``; ``anchored => R >= dist_thr + lam_0 + lam_j``,
    ``m_i <= b_i``, ``r >= R - m_0 - m_j``; ``not anchored => r >= dist_thr``.

    Examples
    --------
    >>> [p.status for p in graded_separation(2)]
    ['proved', 'proved', 'proved']
    """
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ValueError(f"k must be an int >= 1, got {k!r}")
    step = "invariant and tick (A1, A2g, A3, A4, rule) => invariant after it"
    return _induction(_GradedModel(k), k, step, rlimit)


def graded_vacuity(k: int = 1, *, rlimit: int = RLIMIT) -> list[ShieldProof]:
    """Non-vacuity of the graded step, as :func:`shield_vacuity`: all hypotheses together
    with agent 0 going and moving on a class below the top (``"sat"``), and a
    counterexample without each of A1, A2g, A3, A4 and the rule.

    Examples
    --------
    >>> [p.status for p in graded_vacuity(1)][:2]
    ['sat', 'counterexample']
    """
    m = _GradedModel(k)
    def moving() -> list[z3.BoolRef]:
        return [m.own.go, m.own.ell > 0, m.own.lam_go < m.big_l, m.e > 0]

    return _vacuity(m, k, "invariant, tick, agent 0 goes on a low class", moving,
                    GRADED_ASSUMPTIONS, rlimit)


def shield_vacuity(k: int = 1, *, rlimit: int = RLIMIT) -> list[ShieldProof]:
    """Non-vacuity of the step: its hypotheses can hold with agent 0 going and moving
    (``"sat"`` expected), and without any one of A1, A2, A3, A4 or the rule one tick from a
    state of the invariant can end closer than dist_thr (``"counterexample"`` expected, the
    model shows how): each assumption is used.

    Examples
    --------
    >>> [p.status for p in shield_vacuity(1)][:2]
    ['sat', 'counterexample']
    """
    m = _Model(k)

    def moving() -> list[z3.BoolRef]:
        return [m.own.go, m.own.ell > 0, m.big_l > 0, m.e > 0]

    return _vacuity(m, k, "invariant, tick, agent 0 goes and moves", moving, ASSUMPTIONS, rlimit)


def _vacuity(m: _Model, k: int, witness: str, moving: Callable[[], list[z3.BoolRef]],
             assumptions: dict[str, str], rlimit: int,
             fixed: Callable[[], list[z3.BoolRef]] | None = None) -> list[ShieldProof]:  # fmt: skip
    """The hypotheses hold together with ``moving()`` (agent 0 moving: a witness), and each
    assumption of ``assumptions`` is needed: without it one tick can end closer than
    dist_thr. (``moving`` and ``fixed``, the parameter values if any, are called after the
    hypotheses are built: z3's resource counts depend on the order in which terms are
    made.)"""
    inv0 = [m.invariant(p, False) for p in m.pairs]
    safe1 = [p.r1 >= m.thr for p in m.pairs]
    hyps = m.hypotheses()
    values = [] if fixed is None else fixed()
    out = [_check("all hypotheses together", witness, k, m, [*inv0, *hyps, *moving(), *values],
                  rlimit, question=True)]  # fmt: skip
    for name, words in assumptions.items():
        out.append(_check(f"without {name}", f"step without {name}: {words}", k, m,
                          [*inv0, *m.hypotheses(drop=name), *values, z3.Not(z3.And(*safe1))],
                          rlimit))  # fmt: skip
    return out


# --- the graded rule with inferred neighbour classes -----------------------------------------


class _InferredPair(_Pair):
    """Pair (0, j) under the inferred rule: each agent's bound on the other's path, and the
    pair's allowances (each agent's path bound counted from the anchor) with their source."""

    def __init__(self, ctx: z3.Context, j: int, own: _Agent, graded: bool = True) -> None:
        super().__init__(ctx, j, own, graded)

        def r(name: str) -> z3.ArithRef:
            return z3.Real(f"{name}_{j}", ctx)

        def b(name: str) -> z3.BoolRef:
            return z3.Bool(f"{name}_{j}", ctx)

        self.hat0, self.hatj = r("hat0"), r("hatj")  # 0's bound on j's path; j's on 0's
        self.al0, self.al01 = r("allow0"), r("allow0_next")
        self.alj, self.alj1 = r("allowj"), r("allowj_next")
        # the allowance is the own class's stop length (the agent went at the anchor), else
        # the other agent's inferred bound
        self.cls0, self.cls01 = b("byclass0"), b("byclass0_next")
        self.clsj, self.clsj1 = b("byclassj"), b("byclassj_next")


class _InferredModel(_GradedModel):
    """The inferred rule: as the graded one, but an agent charges each neighbour's path at
    its bound ``hat`` (inferred from the range, in [0, L_n]) instead of at ``L_n``."""

    pair_type = _InferredPair

    def free_for(self, a: _Agent, p: _Pair) -> z3.ArithRef:
        """Smallest reading of pair ``p`` at which agent ``a`` may go with its own class:
        ``dist_thr + e + lam_go + hat`` with ``hat`` its bound on the other's path."""
        q = cast(_InferredPair, p)
        return self.thr + self.e + a.lam_go + (q.hat0 if a is q.own else q.hatj)

    def invariant(self, p: _Pair, nxt: bool) -> z3.BoolRef:
        q = cast(_InferredPair, p)
        a0, aj = q.own, q.nb
        b0, bj = (a0.b1, aj.b1) if nxt else (a0.b, aj.b)
        l0, lj = (a0.lam1, aj.lam1) if nxt else (a0.lam, aj.lam)
        g0, gj = (a0.gone1, aj.gone1) if nxt else (a0.gone, aj.gone)
        r, big_r = (q.r1, q.big_r1) if nxt else (q.r, q.big_r)
        m0, mj = (q.m01, q.mj1) if nxt else (q.m0, q.mj)
        al0, alj = (q.al01, q.alj1) if nxt else (q.al0, q.alj)
        c0, cj = (q.cls01, q.clsj1) if nxt else (q.cls0, q.clsj)
        anch = q.anch1 if nxt else q.anch
        return z3.And(
            b0 >= 0, bj >= 0, b0 <= l0, bj <= lj, l0 <= self.big_l, lj <= self.big_l,
            z3.Implies(z3.Not(g0), b0 == 0), z3.Implies(z3.Not(gj), bj == 0),
            anch == z3.Or(g0, gj),
            z3.Implies(anch, z3.And(
                big_r >= self.thr + al0 + alj, m0 >= 0, mj >= 0, m0 <= al0, mj <= alj,
                r >= big_r - m0 - mj, z3.Implies(g0, m0 <= b0), z3.Implies(gj, mj <= bj),
                z3.Implies(c0, z3.And(g0, al0 == l0)), z3.Implies(cj, z3.And(gj, alj == lj)))),
            z3.Implies(z3.Not(anch), r >= self.thr),
        )  # fmt: skip

    def hypotheses(self, drop: str = "") -> list[z3.BoolRef]:
        """The graded step's hypotheses with the inferred rule, the allowances' bookkeeping,
        I1 and I2 (each unless dropped)."""
        out = super().hypotheses(drop)
        a0 = self.own
        for p in self.pairs:
            q = cast(_InferredPair, p)
            aj = q.nb
            went = z3.Or(a0.go, aj.go)
            out += [
                q.hat0 >= 0, q.hat0 <= self.big_l, q.hatj >= 0, q.hatj <= self.big_l,
                q.cls01 == z3.If(went, a0.go, q.cls0), q.clsj1 == z3.If(went, aj.go, q.clsj),
                q.al01 == z3.If(went, z3.If(a0.go, a0.lam_go, q.hatj), q.al0),
                q.alj1 == z3.If(went, z3.If(aj.go, aj.lam_go, q.hat0), q.alj),
            ]  # fmt: skip
            if drop != "I1":  # a goer's class is within the other's inferred bound
                out += [z3.Implies(aj.go, aj.lam_go <= q.hat0),
                        z3.Implies(a0.go, a0.lam_go <= q.hatj)]  # fmt: skip
            if drop != "I2":  # a non-goer's path from the anchor is within that bound
                out += [z3.Implies(z3.And(q.anch1, z3.Not(q.cls01)), q.m01 <= q.al01),
                        z3.Implies(z3.And(q.anch1, z3.Not(q.clsj1)), q.mj1 <= q.alj1)]  # fmt: skip
        return out


#: Names of the inferred step's hypotheses, in words. I1 and I2 hold for the code's bounds
#: and classes by :func:`inference_lemma` and :func:`cap_lemma` (normal ticks),
#: :func:`give_way_lemma` (a neighbour charged ``L_0``) and :func:`escape_lemma` (an escape
#: move; it adds A2g's superposition form: after W zero set-points a drone flies at most
#: ``R``, and at most ``g s + R`` if it then commands ``s``).
INFERRED_ASSUMPTIONS: Final = {
    "A1": ASSUMPTIONS["A1"],
    "A2g": GRADED_ASSUMPTIONS["A2g"],
    "A3": ASSUMPTIONS["A3"],
    "A4": ASSUMPTIONS["A4"],
    "I1": "a drone that goes has an own class within the other drone's inferred bound hat",
    "I2": "a drone that does not go flies at most the other's bound hat until it next goes",
    "shield": "a drone goes only with every reading present and >= dist_thr + e + L_own + hat",
}


def _fixed_model(m: _InferredModel, values: ShieldValues | None) -> list[z3.BoolRef]:
    """The induction's parameters at ``values``: ``dist_thr``, ``e`` and ``L_n`` (the own
    classes and the bounds ``hat`` stay any value in ``[0, L_n]``, as in the generic claim)."""
    if values is None:
        return []
    c = m.ctx
    return [m.thr == _exact(values.dist_thr, c), m.e == _exact(values.range_error, c),
            m.big_l == _exact(values.lengths[-1], c)]  # fmt: skip


def inferred_separation(k: int = 1, *, rlimit: int = RLIMIT,
                        values: ShieldValues | None = None) -> list[ShieldProof]:  # fmt: skip
    """The inferred shield's induction (:func:`ephemeral.shield.shield_inferred`), as
    :func:`graded_separation`: ``init``, ``step``, ``safe`` for agent 0 with ``k``
    neighbours. Parameters symbolic (``dist_thr > 0``, ``e >= 0``, ``L_n >= 0``); every own
    class's stop length and every bound ``hat`` any value in ``[0, L_n]``.

    Per pair (0, j) and tick, ``hat0`` is agent 0's bound on j's path (read from 0's range),
    ``hatj`` j's bound on 0's. The pair's anchor is the last tick at which 0 or j went; there
    each agent gets an allowance: a goer its own class's stop length ``lam_go``, a
    non-goer the other's bound on it (``hatj`` for 0, ``hat0`` for j). Invariant, besides the
    graded per-agent facts ``0 <= b_i <= lam_i <= L_n``::

        anchored => R >= dist_thr + A_0 + A_j, 0 <= m_i <= A_i, r >= R - m_0 - m_j,
                    gone_i => m_i <= b_i, (A_i from i's class) => gone_i and A_i = lam_i;
        not anchored => r >= dist_thr.

    Hypotheses of the step (:data:`INFERRED_ASSUMPTIONS`), each a physical fact:

    * A1: the range sensor's error bound, for both readings of every pair;
    * A2g: the low-level controller's stop path: a goer's path since its go is at most its
      own class's stop length ``lam_go``;
    * A3: the hover holds a drone that has never gone;
    * A4: geometry (triangle inequality over the tick's paths);
    * rule: the decision :func:`ephemeral.shield.shield_inferred` takes, on the agent's
      own readings;
    * I1: the inference is sound for a goer, ``lam_go <= hat`` of the other agent
      (:func:`inference_lemma`, from A1 and the definition of the classes);
    * I2: the inference is sound for a non-goer: A2g at the anchor tick applied to its
      set-points of the last ``memory`` ticks, whose classes the other's inference bounds,
      so its path from the anchor until it next goes is at most the other's ``hat``.

    Agent 0 flies one path per tick (``path_0``), shared by its K pairs; its path since the
    anchor is per pair, since the anchors differ.

    Examples
    --------
    >>> [p.status for p in inferred_separation(2)]
    ['proved', 'proved', 'proved']
    """
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ValueError(f"k must be an int >= 1, got {k!r}")
    step = "invariant and tick (A1, A2g, A3, A4, I1, I2, rule) => invariant after it"
    m = _InferredModel(k)
    return _induction(m, k, step, rlimit, _fixed_model(m, values))


def inferred_vacuity(k: int = 1, *, rlimit: int = RLIMIT,
                     values: ShieldValues | None = None) -> list[ShieldProof]:  # fmt: skip
    """Non-vacuity of the inferred step, as :func:`graded_vacuity`: all hypotheses together
    with agent 0 going and moving on a class below the top while every bound it has on a
    neighbour is below ``L_n`` and each of its readings below the graded rule's free range
    (so only the inference lets it go; ``"sat"``), and a counterexample without each of A1,
    A2g, A3, A4, I1, I2 and the rule.

    Examples
    --------
    >>> [p.status for p in inferred_vacuity(1)][:2]
    ['sat', 'counterexample']
    """
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ValueError(f"k must be an int >= 1, got {k!r}")
    m = _InferredModel(k)

    def moving() -> list[z3.BoolRef]:
        a0, top = m.own, m.big_l
        out = [a0.go, a0.ell > 0, a0.lam_go < top]
        if values is None:
            out.append(m.e > 0)
        else:  # at the numbers: a class below the top, each bound a class's stop length
            c, ell = m.ctx, values.lengths
            out.append(z3.Or(*[a0.lam_go == _exact(x, c) for x in ell[1:-1]]))
        for p in m.pairs:
            q = cast(_InferredPair, p)
            out += [q.hat0 < top, q.read0 < m.thr + m.e + a0.lam_go + top]
            if values is not None:
                out.append(z3.Or(*[q.hat0 == _exact(x, m.ctx) for x in values.lengths[:-1]]))
        return out

    def fixed() -> list[z3.BoolRef]:
        return _fixed_model(m, values)

    return _vacuity(m, k, "invariant, tick, agent 0 goes on a low class by inference", moving,
                    INFERRED_ASSUMPTIONS, rlimit, fixed)  # fmt: skip


# --- the inference lemma (I1) ----------------------------------------------------------------


class _Inference:
    """Symbols of the inference lemma for ``n`` classes: stop lengths ``L_0 .. L_n``, the
    true distance ``r``, agent i's reading ``x`` of j and j's reading ``y`` of i, j's own
    class ``c`` (a real in {1 .. n}) and j's bound ``h`` on i's path."""

    def __init__(self, n: int) -> None:
        self.ctx = z3.Context()
        c = self.ctx
        self.n = n
        self.ell = [z3.Real(f"L_{i}", c) for i in range(n + 1)]
        self.thr, self.e, self.r, self.x, self.y, self.h, self.cls = (
            z3.Real(name, c) for name in ("dist_thr", "e", "r", "x", "y", "h", "c")
        )

    def variables(self) -> list[z3.ExprRef]:
        """Every symbol of the lemma."""
        return [*self.ell, self.thr, self.e, self.r, self.x, self.y, self.h, self.cls]

    def count(self, w: z3.ArithRef) -> z3.ArithRef:
        """``N(w)``: the number of classes c in 1 .. n with ``L_c <= w``."""
        return z3.Sum([z3.If(ell <= w, 1, 0) for ell in self.ell[1:]])

    def k_of(self, z: z3.ArithRef) -> tuple[z3.ArithRef, z3.ArithRef]:
        """``K(z)`` (the smallest k in 0 .. n with ``N(z - e - dist_thr - L_k) <= k``) and
        ``L_(K(z))``, as if-then-else chains over k."""
        k: z3.ArithRef = z3.RealVal(self.n, self.ctx)
        ell_k: z3.ArithRef = self.ell[self.n]
        for i in reversed(range(self.n)):
            fits = self.count(z - self.e - self.thr - self.ell[i]) <= i
            k, ell_k = z3.If(fits, i, k), z3.If(fits, self.ell[i], ell_k)
        return k, ell_k

    def facts(self, shift_i: bool, shift_j: bool) -> list[z3.BoolRef]:
        """Hypotheses (classes ordered, A1 for both readings, j goes with class c against
        its bound ``h >= L_(K(y [+ 2e]))``) and the negated claim ``c > K(x [+ 2e])``."""
        ell, e = self.ell, self.e
        own = ell[self.n]
        for i in reversed(range(1, self.n)):
            own = z3.If(self.cls == i, ell[i], own)
        _, ell_seen = self.k_of(self.y + 2 * e if shift_j else self.y)
        k_x, _ = self.k_of(self.x + 2 * e if shift_i else self.x)
        return [
            self.thr > 0, e >= 0, ell[0] >= 0, ell[0] <= ell[1],
            *[a < b for a, b in itertools.pairwise(ell[1:])],
            z3.Abs(self.x - self.r) <= e, z3.Abs(self.y - self.r) <= e,
            z3.Or(*[self.cls == i for i in range(1, self.n + 1)]),
            self.h >= ell_seen, self.y - e >= self.thr + own + self.h,
            self.cls > k_x,
        ]  # fmt: skip


def _fixed(m: _Inference, values: ShieldValues | None) -> list[z3.BoolRef]:
    """The lemma's parameters at ``values``: ``dist_thr``, ``e``, ``L_0 .. L_n`` and, for the
    lemmas of :class:`_Lemma`, the caps, ``R`` and ``g``."""
    if values is None:
        return []
    _check_values(m.n, values)
    c = m.ctx
    out = [m.thr == _exact(values.dist_thr, c), m.e == _exact(values.range_error, c),
           *[ell == _exact(x, c) for ell, x in zip(m.ell, values.lengths, strict=True)]]
    if isinstance(m, _Lemma):
        out += [*[s == _exact(x, c) for s, x in zip(m.caps, values.caps, strict=True)],
                m.rest == _exact(values.escape_rest, c), m.gain == _exact(values.escape_gain, c)]
    return out  # fmt: skip


def inference_lemma(n: int = 2, *, rlimit: int = RLIMIT,
                    values: ShieldValues | None = None) -> list[ShieldProof]:  # fmt: skip
    """The inference lemma I1 for ``n`` classes, and why the ``2 e`` shift is there.

    Stop lengths symbolic, ``0 <= L_0 <= L_1 < ... < L_n``; ``dist_thr > 0``, ``e >= 0``;
    readings ``x`` (agent i's of j) and ``y`` (j's of i) within ``e`` of the true distance
    ``r`` (A1). ``K`` is :func:`ephemeral.shield.neighbour_classes` before its shift:
    the function returns ``K(x + 2 e)``. Claims (the field ``k`` of each result is ``n``):

    ``inference``: if j goes with own class c in 1 .. n, that is
    ``y - e >= dist_thr + L_c + h`` for a bound ``h >= L_(K(y + 2 e))``, then
    ``c <= K(x + 2 e)`` (``"proved"`` expected).
    ``without the shift``: the same with ``K(x)`` and ``K(y)`` and ``e > 0``
    (``"counterexample"`` expected: the shift is needed).
    ``without the shift, e = 0``: as the last with ``e = 0`` (``"proved"``: the shift is
    needed only for the range error).

    Examples
    --------
    >>> [p.status for p in inference_lemma(1)]
    ['proved', 'counterexample', 'proved']
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be an int >= 1, got {n!r}")
    out = []
    for name, shift, e_cond in (("inference", True, None), ("without the shift", False, ">0"),
                                ("without the shift, e = 0", False, "=0")):  # fmt: skip
        m = _Inference(n)
        facts = [*m.facts(shift, shift), *_fixed(m, values)]
        if e_cond is not None:
            facts.append(m.e > 0 if e_cond == ">0" else m.e == 0)
        plus = " + 2e" if shift else ""
        words = f"j goes with class c against h >= L_K(y{plus}) => c <= K(x{plus})"
        out.append(_check(name, words, n, m, facts, rlimit))
    return out


# --- I1 and I2 on the code's hats: the own-class cap, give_way and the escape --------------


class _Lemma(_Inference):
    """Symbols of the cap, give-way and escape lemmas for ``n`` classes: those of
    :class:`_Inference` (``c`` j's class, ``h`` j's bound on i's path), i's class ``ci`` and
    bound ``hi`` on j's path, the caps ``s_1 < ... < s_n`` (m), the escape's rest ``R`` (m),
    gain ``g`` (m/m) and set-point length ``s`` (m), and whether i gives way to j."""

    def __init__(self, n: int) -> None:
        super().__init__(n)
        c = self.ctx
        self.caps = [z3.Real(f"s_{i}", c) for i in range(1, n + 1)]
        self.ci, self.hi, self.rest, self.gain, self.s = (
            z3.Real(name, c) for name in ("ci", "hi", "R", "g", "s")
        )
        self.i_yields = z3.Bool("i_gives_way", c)
        #: ShieldParams.give_way_range, dist_thr + e + 2 L_1
        self.big_t = self.thr + self.e + 2 * self.ell[1]

    def variables(self) -> list[z3.ExprRef]:
        """Every symbol of the lemmas."""
        return [*super().variables(), *self.caps, self.ci, self.hi, self.rest, self.gain,
                self.s, self.i_yields]  # fmt: skip

    def ordered(self) -> list[z3.BoolRef]:
        """Parameters: ``dist_thr > 0``, ``e >= 0``, ``0 <= L_0 <= L_1 < ... < L_n``,
        ``0 < s_1 < ... < s_n``, ``R >= 0``, ``g > 0``, ``s > 0``."""
        ell, caps = self.ell, self.caps
        return [
            self.thr > 0, self.e >= 0, ell[0] >= 0, ell[0] <= ell[1],
            *[a < b for a, b in itertools.pairwise(ell[1:])], caps[0] > 0,
            *[a < b for a, b in itertools.pairwise(caps)], self.rest >= 0, self.gain > 0,
            self.s > 0,
        ]  # fmt: skip

    def a1(self) -> z3.BoolRef:
        """A1 for both readings of the pair."""
        e = self.e
        return z3.And(z3.Abs(self.x - self.r) <= e, z3.Abs(self.y - self.r) <= e)

    def k(self, z: z3.ArithRef) -> z3.ArithRef:
        """``K(z)`` (unshifted)."""
        return self.k_of(z)[0]

    def length_of(self, cls: z3.ArithRef) -> z3.ArithRef:
        """``L_cls`` for a class ``cls`` in 0 .. n."""
        out: z3.ArithRef = self.ell[self.n]
        for i in reversed(range(self.n)):
            out = z3.If(cls == i, self.ell[i], out)
        return out

    def decision(self, cls: z3.ArithRef, read: z3.ArithRef, hat: z3.ArithRef,
                 held: z3.BoolRef) -> list[z3.BoolRef]:  # fmt: skip
        """An agent's class ``cls`` at the tick, on the pair's reading ``read`` (its other
        neighbours only lower it): 0 when ``held`` (no go, no escape); a class c >= 1 only
        with ``read - e >= dist_thr + L_c + hat`` and ``c <= K(read)`` (the own-class cap);
        ``hat`` in ``[L_(K(read + 2e)), L_n]`` (the record of a neighbour it gives way to is
        never zeroed)."""
        n, e = self.n, self.e
        return [
            z3.Or(*[cls == i for i in range(n + 1)]),
            hat >= self.k_of(read + 2 * e)[1], hat <= self.ell[n],
            z3.Implies(cls >= 1, z3.And(z3.Not(held), read - e >= self.thr + self.length_of(cls)
                                        + hat, cls <= self.k(read))),
        ]  # fmt: skip

    def escape_class(self) -> z3.ArithRef:
        """Class of a set-point of length ``s``: the lowest c with ``s <= s_c`` (n + 1 above
        ``s_n``)."""
        out: z3.ArithRef = z3.RealVal(self.n + 1, self.ctx)
        for i in reversed(range(self.n)):
            out = z3.If(self.s <= self.caps[i], i + 1, out)
        return out

    def record_of_i(self) -> z3.ArithRef:
        """j's recorded class for i (``_inferred_window`` with ``give_way`` and the escape):
        0 if i gives way to j and ``y + 2e < T``; ``max(K(y + 2e), 1)`` if j gives way to i
        and ``y < T`` (j is held by i); else ``K(y + 2e)``."""
        seen = self.k(self.y + 2 * self.e)
        t = self.big_t
        return z3.If(z3.And(self.i_yields, self.y + 2 * self.e < t), 0,
                     z3.If(z3.And(z3.Not(self.i_yields), self.y < t),
                           z3.If(seen >= 1, seen, 1), seen))  # fmt: skip


#: A claim's builder: from fresh symbols, its hypotheses and its goal.
_Build = Callable[[_Lemma], tuple[list[z3.BoolRef], z3.BoolRef]]


def _lemma(name: str, words: str, n: int, build: _Build, rlimit: int,
           values: ShieldValues | None = None) -> ShieldProof:  # fmt: skip
    """Decide one claim of ``build`` (hypotheses, goal) on a fresh :class:`_Lemma`, its
    parameters at ``values`` if given."""
    m = _Lemma(n)
    facts, goal = build(m)
    return _check(name, words, n, m, [*facts, *_fixed(m, values), z3.Not(goal)], rlimit)


def _check_n(n: int) -> None:
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be an int >= 1, got {n!r}")


def cap_lemma(n: int = 2, *, rlimit: int = RLIMIT,
              values: ShieldValues | None = None) -> list[ShieldProof]:  # fmt: skip
    """I1 under the own-class cap of :func:`ephemeral.shield.shield_inferred`.

    Symbols as in :func:`inference_lemma`: readings ``x`` (i's of j) and ``y`` (j's of i)
    within ``e`` of ``r`` (A1); ``K`` unshifted. j goes with class c in 1 .. n against a bound
    ``h`` on i (``y - e >= dist_thr + L_c + h``). Claims (``k`` of each result is ``n``):

    ``cap``: with the cap ``c <= K(y)`` and any ``h`` in ``[0, L_n]``, ``c <= K(x + 2e)``
    (``"proved"``: ``y <= x + 2e`` and K does not decrease; the bound j uses does not matter,
    so it holds for the ``L_0`` that ``give_way`` charges).
    ``without the cap``: the same without ``c <= K(y)`` (``"counterexample"``).
    ``without the cap, h >= L_0``: without the cap, ``h`` in ``[L_0, L_n]``
    (``"proved"`` for n = 1, ``"counterexample"`` for n >= 2: j charging i only ``L_0``
    affords a class above what i infers).

    Examples
    --------
    >>> [p.status for p in cap_lemma(2)]
    ['proved', 'counterexample', 'counterexample']
    """
    _check_n(n)

    def build(cap: bool, low_rest: bool) -> _Build:
        def facts(m: _Lemma) -> tuple[list[z3.BoolRef], z3.BoolRef]:
            out = [*m.ordered(), m.a1(), z3.Or(*[m.cls == i for i in range(1, n + 1)]),
                   m.h >= (m.ell[0] if low_rest else 0), m.h <= m.ell[n],
                   m.y - m.e >= m.thr + m.length_of(m.cls) + m.h]  # fmt: skip
            if cap:
                out.append(m.cls <= m.k(m.y))
            return out, m.cls <= m.k(m.x + 2 * m.e)

        return facts

    words = "j goes with class c <= K(y) against any h => c <= K(x + 2e)"
    return [
        _lemma("cap", words, n, build(True, False), rlimit, values),
        _lemma("without the cap", "as cap, without c <= K(y)", n, build(False, False), rlimit,
               values),
        _lemma("without the cap, h >= L_0", "as cap, without c <= K(y), h >= L_0", n,
               build(False, True), rlimit, values),
    ]  # fmt: skip


def give_way_lemma(n: int = 2, *, rlimit: int = RLIMIT,
                   values: ShieldValues | None = None) -> list[ShieldProof]:  # fmt: skip
    """I1 and I2 for ``give_way``: a drone charged ``L_0`` stands still at that tick.

    ``T = dist_thr + e + 2 L_1`` (``ShieldParams.give_way_range``). Agent i records class 0
    (and so charges ``L_0``) for a neighbour j that gives way to it while ``x + 2e < T``; j
    is held (commands zero, does not escape) while it reads a neighbour it gives way to below
    T, and otherwise decides as :meth:`_Lemma.decision` (cap, rule, its bound on i at least
    ``L_(K(y + 2e))``). Claims (``k`` is ``n``):

    ``give way``: j gives way to i, ``x + 2e < T`` => j's class is 0 (``"proved"``; via
    ``y <= x + 2e < T``).
    ``held when it gives way``: the inverse direction, i gives way to j, j records 0 for i
    (``y + 2e < T``) => i's class is 0 (``"proved"``).
    ``without the shift``: i records 0 while ``x < T``, ``e > 0`` (``"counterexample"``: j
    reads ``y >= T`` and goes).
    ``without the shift, e = 0``: as the last with ``e = 0`` (``"proved"``).

    Examples
    --------
    >>> [p.status for p in give_way_lemma(1)]
    ['proved', 'proved', 'counterexample', 'proved']
    """
    _check_n(n)

    def build(mirror: bool, shift: bool, e_cond: str) -> _Build:
        def facts(m: _Lemma) -> tuple[list[z3.BoolRef], z3.BoolRef]:
            # reader of the band test, the other agent's reading, class and bound
            if mirror:
                band_read, read, cls, hat = m.y, m.x, m.ci, m.hi
            else:
                band_read, read, cls, hat = m.x, m.y, m.cls, m.h
            band = (band_read + 2 * m.e if shift else band_read) < m.big_t
            out = [*m.ordered(), m.a1(), band, *m.decision(cls, read, hat, read < m.big_t)]
            if e_cond:
                out.append(m.e > 0 if e_cond == ">0" else m.e == 0)
            return out, cls == 0

        return facts

    return [
        _lemma("give way", "j gives way to i, x + 2e < T => j's class is 0", n,
               build(False, True, ""), rlimit, values),
        _lemma("held when it gives way", "i gives way to j, y + 2e < T => i's class is 0", n,
               build(True, True, ""), rlimit, values),
        _lemma("without the shift", "j gives way to i, x < T, e > 0 => j's class is 0", n,
               build(False, False, ">0"), rlimit, values),
        _lemma("without the shift, e = 0", "j gives way to i, x < T, e = 0 => j's class is 0",
               n, build(False, False, "=0"), rlimit, values),
    ]  # fmt: skip


#: Side conditions of the escape's two cases (:func:`escape_lemma`), in words.
ESCAPE_CONDITIONS: Final = {
    "a": {
        "A1": "both readings of the pair within e of the true distance",
        "escape": "x - e >= dist_thr + (g s + R) + R",
        "band": "j gives way to i and x + 2e < T",
        "short": "s <= s_1",
    },
    "b": {
        "A1": "both readings of the pair within e of the true distance",
        "escape": "x - e >= dist_thr + (g s + R) + hi, hi in [L_0, L_n] i's bound on j",
        "class 1": "K(x) >= 1",
        "not held": "if i gives way to j, x >= T",
        "short": "s <= s_1",
    },
}

#: The parts claimed in each case of :func:`escape_lemma`, in words.
ESCAPE_PARTS: Final = {
    "a": {
        "separation": "r >= dist_thr + (g s + R) + R",
        "j stands still": "j's class is 0 (held by i)",
        "j's record": "j's recorded class for i >= the escape's class",
    },
    "b": {
        "separation": "r >= dist_thr + (g s + R) + hi",
        "i's class": "the escape's class <= K(x + 2e)",
        "j's record": "j's recorded class for i >= the escape's class",
        "j's inference": "the escape's class <= K(y + 2e)",
    },
}


def _escape_facts(m: _Lemma, case: str, part: str,
                  drop: str) -> tuple[list[z3.BoolRef], z3.BoolRef]:  # fmt: skip
    """Hypotheses and goal of one part of one case of the escape, ``drop`` left out (or
    ``"band without the shift"``: ``x < T`` in place of ``x + 2e < T``)."""
    e, thr, x, t = m.e, m.thr, m.x, m.big_t
    own, cls = m.gain * m.s + m.rest, m.escape_class()
    fixed = m.ordered()
    if case == "a":  # j gives way to i; j decides by its reading of i
        fixed += [z3.Not(m.i_yields), *m.decision(m.cls, m.y, m.h, m.y < t)]
        hyps = {"A1": m.a1(), "escape": x - e >= thr + own + m.rest,
                "band": x + 2 * e < t, "short": m.s <= m.caps[0]}  # fmt: skip
        goals = {"separation": m.r >= thr + own + m.rest, "j stands still": m.cls == 0,
                 "j's record": m.record_of_i() >= cls}  # fmt: skip
    else:
        fixed += [m.hi >= m.ell[0], m.hi <= m.ell[m.n]]
        hyps = {"A1": m.a1(), "escape": x - e >= thr + own + m.hi, "class 1": m.k(x) >= 1,
                "not held": z3.Implies(m.i_yields, x >= t),
                "short": m.s <= m.caps[0]}  # fmt: skip
        goals = {"separation": m.r >= thr + own + m.hi, "i's class": cls <= m.k(x + 2 * e),
                 "j's record": m.record_of_i() >= cls,
                 "j's inference": cls <= m.k(m.y + 2 * e)}  # fmt: skip
    if drop == "band without the shift":
        hyps["band"] = x < t
    elif drop:
        del hyps[drop]
    return [*fixed, *hyps.values()], goals[part]


def escape_lemma(n: int = 2, *, rlimit: int = RLIMIT,
                 values: ShieldValues | None = None) -> list[ShieldProof]:  # fmt: skip
    """I1 and I2 at an escape move of :func:`ephemeral.shield.shield_escape`.

    Agent i escapes with a set-point of length ``s`` (``0 < s``; its class the lowest c with
    ``s <= s_c``), its own bound ``g s + R``, against a neighbour j in one of two cases
    (:data:`ESCAPE_CONDITIONS`): (a) j gives way to i and has been in the band for W ticks,
    charged ``R``; (b) otherwise, charged i's bound ``hi`` from the window. j's record of i
    is :meth:`_Lemma.record_of_i`, j's class :meth:`_Lemma.decision` (held below T by a
    neighbour it gives way to). For each case and each part of :data:`ESCAPE_PARTS` the
    claim with all the case's side conditions (name ``"(a) separation"``), then the claim
    without each side condition (``"(a) separation without A1"``), and in case (a) with the
    band test unshifted (``"(a) ... band without the shift"``); last, ``"escape bound
    within L_1"``: ``g s + R <= L_1`` from ``s <= s_1`` and ShieldParams' ``g s_1 + R <=
    L_1`` (proved for every n), and ``"escape bound within L_1 from the top bound"``: from
    an earlier check ``g s_1 + 2 R <= L_n`` alone it does not follow for n >= 2 (a
    counterexample; with that check the class form of A2g had to bound the escape).
    Statuses (``k`` is ``n``) are pinned in the tests; in short: every part holds with its
    case's side conditions, and each side condition is needed by some part. j's charge of i
    after the escape is its recorded class (>= 1, the escape's class), whose stop length
    ``L_1`` covers the escape's bound.

    ``(b) j's record`` does not need ``class 1`` in exact arithmetic (``K(T) >= 1``), but the
    code's floating-point ``T`` can lie below K's class-1 threshold when ``L_0 = L_1``
    (``dist_thr = 0.28``, ``e = 0``, ``L_0 = L_1 = 0.03`` m: the code's ``K(T)`` is 0); there
    the test ``K(x) >= 1`` of :func:`ephemeral.shield.shield_escape` keeps the record
    >= 1, as ``K`` does not decrease in the rounded reading.

    Examples
    --------
    >>> res = {p.name: p.status for p in escape_lemma(1)}
    >>> res["(a) j's record"], res["(b) j's record without short"]
    ('proved', 'counterexample')
    """
    _check_n(n)
    out = []
    for case, conds in ESCAPE_CONDITIONS.items():
        drops = ["", *conds, *(["band without the shift"] if case == "a" else [])]
        for part, words in ESCAPE_PARTS[case].items():
            for drop in drops:
                name = f"({case}) {part}" + (
                    "" if not drop else f", {drop}" if drop.startswith("band w") else
                    f" without {drop}")  # fmt: skip

                def build(m: _Lemma, case: str = case, part: str = part,
                          drop: str = drop) -> tuple[list[z3.BoolRef], z3.BoolRef]:  # fmt: skip
                    return _escape_facts(m, case, part, drop)

                out.append(_lemma(name, words, n, build, rlimit, values))

    def bound(m: _Lemma) -> tuple[list[z3.BoolRef], z3.BoolRef]:
        low = m.gain * m.caps[0] + m.rest <= m.ell[1]
        return [*m.ordered(), m.s <= m.caps[0], low], m.gain * m.s + m.rest <= m.ell[1]

    def bound_top(m: _Lemma) -> tuple[list[z3.BoolRef], z3.BoolRef]:
        top = m.gain * m.caps[0] + 2 * m.rest <= m.ell[m.n]
        return [*m.ordered(), m.s <= m.caps[0], top], m.gain * m.s + m.rest <= m.ell[1]

    out.append(_lemma("escape bound within L_1", "s <= s_1, g s_1 + R <= L_1 => g s + R <= L_1",
                      n, bound, rlimit, values))  # fmt: skip
    out.append(_lemma("escape bound within L_1 from the top bound",
                      "s <= s_1, g s_1 + 2R <= L_n => g s + R <= L_1", n, bound_top,
                      rlimit, values))  # fmt: skip
    return out


# --- non-vacuity of give-way and escape: are their windows non-empty? ----------------------


def give_way_window(n: int = 2, *, rlimit: int = RLIMIT,
                    values: ShieldValues | None = None) -> ShieldProof:  # fmt: skip
    """Can give-way ever let an agent move? A question (``"sat"`` or ``"unsat"``).

    Agent i charges a neighbour j that gives way to it ``L_0`` only while it reads j with
    ``x + 2e < T`` (``T = dist_thr + e + 2 L_1``, :func:`give_way_lemma`), and it goes with a
    class c >= 1 only when ``x - e >= dist_thr + L_c + L_0`` and ``c <= K(x)`` (the cap). The
    question: do A1 (some true distance r within e of both readings), the ordered
    parameters and these hold together? With the class-1 stop length the window is
    ``dist_thr + e + L_1 + L_0 <= x < dist_thr - e + 2 L_1``: non-empty exactly when
    ``2 e < L_1 - L_0``. At the closed-loop default's stop lengths (``L_0 = 0.09``,
    ``L_1 = 0.12`` m) it closes at ``e = 0.015`` m; there give-way is vacuous (the lemma's
    hypotheses never hold, so proving it says nothing).

    Examples
    --------
    >>> give_way_window(1).status
    'sat'
    """
    _check_n(n)
    _check_values(n, values)
    m = _Lemma(n)
    facts = [*m.ordered(), m.a1(), z3.Not(m.i_yields), m.x + 2 * m.e < m.big_t,
             m.hi == m.ell[0], z3.Or(*[m.ci == i for i in range(1, n + 1)]),
             m.x - m.e >= m.thr + m.length_of(m.ci) + m.hi, m.ci <= m.k(m.x)]  # fmt: skip
    words = ("j gives way to i, x + 2e < T, i charges j L_0 and goes with a class c >= 1 "
             "(x - e >= dist_thr + L_c + L_0, c <= K(x)): a model exists")
    return _check("give-way window", words, n, m, [*facts, *_fixed(m, values)], rlimit,
                  question=True)  # fmt: skip


def escape_window(case: str, n: int = 2, *, rlimit: int = RLIMIT,
                  values: ShieldValues | None = None) -> ShieldProof:  # fmt: skip
    """Can the escape of case ``case`` (``"a"`` or ``"b"``) ever happen? A question.

    The hypotheses of :func:`escape_lemma`'s case (every side condition of
    :data:`ESCAPE_CONDITIONS`, the ordered parameters, a set-point ``s > 0``): ``"sat"`` when
    they hold together. In case (a) the escape test ``x - e >= dist_thr + g s + 2 R`` and the
    band ``x + 2e < T`` leave a window exactly when ``2 e + g s + 2 R < 2 L_1`` for some
    ``s > 0``, i.e. ``e < L_1 - R``; at the closed-loop default's ``L_1 = 0.12`` m and
    ``R = 0.028`` m it closes at ``e = 0.092`` m.

    Examples
    --------
    >>> escape_window("a", 1).status
    'sat'
    """
    _check_n(n)
    _check_values(n, values)
    if case not in ESCAPE_CONDITIONS:
        raise ValueError(f"case must be one of {sorted(ESCAPE_CONDITIONS)}, got {case!r}")
    m = _Lemma(n)
    facts, _ = _escape_facts(m, case, next(iter(ESCAPE_PARTS[case])), "")
    words = f"escape case ({case}), all its side conditions, s > 0: a model exists"
    return _check(f"escape window ({case})", words, n, m, [*facts, *_fixed(m, values)], rlimit,
                  question=True)  # fmt: skip


# --- local channels: the drones an agent does not hear (ephemeral.shield.links) ------------

#: The hearing assumption of the local form, in words (:mod:`ephemeral.shield.links`).
HEARING_ASSUMPTION: Final = {
    "A6": "a drone an agent does not hear is at least as far from it (true distance) as every "
          "drone it hears (a radio that links to the c nearest, with or without a range cut)",
}


class _Hearing(_Lemma):
    """Symbols of :func:`hearing_lemma`: those of :class:`_Lemma` (``r`` the true distance
    of the unheard pair, ``y`` j's reading of i, ``c`` i's class) and the two heard drones'
    true distances ``d_a``, ``d_b`` and readings ``x_a``, ``x_b`` (m)."""

    def __init__(self, n: int) -> None:
        super().__init__(n)
        self.d_a, self.d_b, self.x_a, self.x_b = (
            z3.Real(name, self.ctx) for name in ("d_a", "d_b", "x_a", "x_b")
        )

    def variables(self) -> list[z3.ExprRef]:
        """Every symbol of the lemma."""
        return [*super().variables(), self.d_a, self.d_b, self.x_a, self.x_b]


def hearing_lemma(n: int = 2, *, rlimit: int = RLIMIT,
                  values: ShieldValues | None = None) -> list[ShieldProof]:  # fmt: skip
    """The charge for unheard drones (:mod:`ephemeral.shield.links`) keeps I1, I2 and the
    separation's margin.

    Agent i hears two drones a and b (true distances ``d_a``, ``d_b``, readings ``x_a``,
    ``x_b`` within ``e``, A1) and not drone j (true distance ``r``); it charges j at
    ``v = max(x_a, x_b)`` with class n, and gives way to it. Drone j may hear i (reading
    ``y``, A1). A6: ``r >= d_a`` and ``r >= d_b``. ``T = dist_thr + e + 2 L_1``. Claims
    (``k`` of each result is ``n``):

    ``unheard margin``: ``v - e <= r`` (so the rule's test on v bounds the true distance
    to j as a reading of j would; ``"proved"``).
    ``unheard margin without A6``: the same without A6 (``"counterexample"``).
    ``unheard cap``: i going with class c in 1 .. n under its own-class cap ``c <= K(v)``
    goes with ``c <= K(y + 2e)``, the class j infers for i (I1; ``"proved"``).
    ``unheard give-way``: ``y + 2e < T`` implies ``v < T``: when j counts on i standing still
    (i gives way to j, :func:`give_way_lemma`), i is held by its unheard column
    (``"proved"``).

    Examples
    --------
    >>> [p.status for p in hearing_lemma(2)]
    ['proved', 'counterexample', 'proved', 'proved']
    """
    _check_n(n)

    def build(goal: str, a5: bool) -> Callable[[_Hearing], tuple[list[z3.BoolRef], z3.BoolRef]]:
        def facts(m: _Hearing) -> tuple[list[z3.BoolRef], z3.BoolRef]:
            d_a, d_b, x_a, x_b = m.d_a, m.d_b, m.x_a, m.x_b
            v = z3.If(x_a >= x_b, x_a, x_b)
            e = m.e
            out = [*m.ordered(), z3.Abs(x_a - d_a) <= e, z3.Abs(x_b - d_b) <= e, d_a >= 0,
                   d_b >= 0, z3.Abs(m.y - m.r) <= e]  # fmt: skip
            if a5:
                out += [m.r >= d_a, m.r >= d_b]
            if goal == "margin":
                return out, v - e <= m.r
            if goal == "cap":
                out += [z3.Or(*[m.cls == i for i in range(1, n + 1)]), m.cls <= m.k(v)]
                return out, m.cls <= m.k(m.y + 2 * e)
            out.append(m.y + 2 * e < m.big_t)
            return out, v < m.big_t

        return facts

    out = []
    for name, words, goal, a5 in (
        ("unheard margin", "A1, A6 => v - e <= r", "margin", True),
        ("unheard margin without A6", "A1 => v - e <= r", "margin", False),
        ("unheard cap", "A1, A6, c <= K(v) => c <= K(y + 2e)", "cap", True),
        ("unheard give-way", "A1, A6, y + 2e < T => v < T", "give-way", True),
    ):
        m = _Hearing(n)
        facts, claim = build(goal, a5)(m)
        out.append(_check(name, words, n, m, [*facts, *_fixed(m, values), z3.Not(claim)],
                          rlimit))  # fmt: skip
    return out
