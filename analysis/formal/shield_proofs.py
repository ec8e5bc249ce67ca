"""z3 proof that the range-only shield keeps every pair at least dist_thr apart, for all time.

The shield is :mod:`ephemeral.agent.shield`. The proof is an induction over ticks: an
invariant that holds at the switch-on (:func:`shield_separation`, step ``init``), is kept by
every tick (step ``step``) and implies the separation (step ``safe``). Agent 0 has K
neighbours; each pair (0, j) carries its own bookkeeping, agent 0's flight is shared by all
K pairs, and every agent decides by its own readings. The same argument covers every pair of
the flock (the pairs are alike).

Assumptions (each a hypothesis of the step; see :data:`ASSUMPTIONS`)
--------------------------------------------------------------------
A1 ``range_error``: a present reading is within ``e`` of the true distance at the tick.
A2 ``stop_length``: the path a drone flies from the tick at which it last went (was free) is
   at most ``L`` (``ShieldParams.stop_length``: speed limit, reaction delay, braking).
A3 ``rest``: a drone that has never been free since the switch-on does not move (the hover
   holds it; a zero set-point holds the position it is at).
A4 ``triangle``: the true distance after a tick is at least the distance before minus both
   drones' paths in the tick (geometry; the paths are path lengths, so any time inside the
   tick is covered by taking the paths up to that time).
Rule ``shield``: an agent goes only if each of its readings is present and at least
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
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Final

import z3

from analysis.formal.proofs import _resources_spent, _value

__all__ = [
    "ASSUMPTIONS",
    "GRADED_ASSUMPTIONS",
    "RLIMIT",
    "ShieldProof",
    "graded_separation",
    "graded_vacuity",
    "shield_separation",
    "shield_vacuity",
]

#: z3 resource limit per solver call (``rlimit`` units). Measured with z3 5.5.0: the costliest
#: call of the tests, the graded step for K = 14, spends 0.86 million units
#: (``ShieldProof.resources``; the binary step for K = 14 0.73 million, K = 8 0.21 million);
#: the limit is 58 times the largest.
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

    def __init__(self, k: int) -> None:
        self.ctx = z3.Context()
        c = self.ctx
        self.thr, self.e, self.big_l = (z3.Real(n, c) for n in ("dist_thr", "e", "L"))
        if not self.graded:  # the binary rule's free range, one term for every reading
            self.free = self.thr + self.e + 2 * self.big_l
        self.params = [self.thr > 0, self.e >= 0, self.big_l >= 0]
        self.own = _Agent(c, "0", self.graded)
        self.pairs = [_Pair(c, j, self.own, self.graded) for j in range(1, k + 1)]

    def free_for(self, a: _Agent) -> z3.ArithRef:
        """Smallest reading at which agent ``a`` may go (the rule): ``dist_thr + e + 2 L``."""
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
                out.append(z3.Implies(p.nb.go, z3.And(p.presj, p.readj >= self.free_for(p.nb))))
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
            own_ok = [z3.And(p.pres0, p.read0 >= self.free_for(a0)) for p in self.pairs]
            out.append(z3.Implies(a0.go, z3.And(*own_ok)))
        return out


def _check(name: str, claim: str, k: int, m: _Model, facts: list[z3.BoolRef],
           rlimit: int, *, question: bool = False) -> ShieldProof:  # fmt: skip
    """Decide ``facts``: for a claim (facts = hypotheses and the negated goal) unsat is
    proved; for a question unsat/sat is reported as such."""
    start = time.perf_counter()
    solver = z3.Solver(ctx=m.ctx)
    solver.set("rlimit", int(rlimit))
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


def _induction(m: _Model, k: int, step_claim: str, rlimit: int) -> list[ShieldProof]:
    """The three claims ``init``, ``step`` and ``safe`` of an induction over ticks."""
    inv0 = [m.invariant(p, False) for p in m.pairs]
    inv1 = [m.invariant(p, True) for p in m.pairs]
    init = m.switch_on()
    return [
        _check("init", "switch-on => invariant", k, m, [*init, z3.Not(z3.And(*inv0))], rlimit),
        _check("step", step_claim, k, m, [*inv0, *m.hypotheses(), z3.Not(z3.And(*inv1))],
               rlimit),
        _check("safe", "invariant => r >= dist_thr for every pair", k, m,
               [*m.params, *inv0, z3.Not(z3.And(*[p.r >= m.thr for p in m.pairs]))], rlimit),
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

    def free_for(self, a: _Agent) -> z3.ArithRef:
        """Smallest reading at which agent ``a`` may go with its own class (rule)."""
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
    """The graded shield's induction (:func:`ephemeral.agent.shield.shield_graded`), as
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
             assumptions: dict[str, str], rlimit: int) -> list[ShieldProof]:  # fmt: skip
    """The hypotheses hold together with ``moving()`` (agent 0 moving: a witness), and each
    assumption of ``assumptions`` is needed: without it one tick can end closer than
    dist_thr. (``moving`` is called after the hypotheses are built: z3's resource counts
    depend on the order in which terms are made.)"""
    inv0 = [m.invariant(p, False) for p in m.pairs]
    safe1 = [p.r1 >= m.thr for p in m.pairs]
    out = [_check("all hypotheses together", witness, k, m, [*inv0, *m.hypotheses(), *moving()],
                  rlimit, question=True)]  # fmt: skip
    for name, words in assumptions.items():
        out.append(_check(f"without {name}", f"step without {name}: {words}", k, m,
                          [*inv0, *m.hypotheses(drop=name), z3.Not(z3.And(*safe1))],
                          rlimit))  # fmt: skip
    return out
