"""Machine-checked claims about the seed's two-agent reasoning (Sec. 4.2) with z3.

Setting (all claims)
--------------------
Two agents, one neighbour, exact range predictions (the oracle: the predicted range after a
move q is ``|p - q|`` for the neighbour at relative position p). The cost of Eqs. 15-17 with
``|H| = 1`` and no target term is

    c(x) = w_coh x^2 + w_sep / max(x - a, zero_hat)^2,    a = 2 r_drone + chi_sep,

a function of the predicted range x alone. Dividing by ``w_coh > 0`` does not change the
argmin, so every claim depends on the weights only through ``k = w_sep / w_coh`` and on
``r_drone, chi_sep`` only through the barrier ``a``: the solver works with
``c(x) / w_coh = x^2 + k / m(x)^2``, ``m(x) = max(x - a, zero_hat)``.
The equilibrium ``d_eq`` is the stationary point of c right of the barrier:
``d_eq (d_eq - a)^3 = k``, ``d_eq > a`` (``c'(x) = 0``; it is unique because
``x (x - a)^3`` increases on ``x > a``).
Candidates: Eq. 26 gives moves of length ``n eps_q`` (n = 1..n_q) in 26 directions and the
zero move. When the neighbour lies along one of the 26 directions the set holds the two
line-of-sight moves ``d -> d -+ n eps_q`` exactly. A claim "candidate y beats every
non-lengthening candidate" is proven in the stronger form "c(y) < c(r) for every range
r <= d that any move of length <= n_q eps_q could produce", which covers all 157 candidates
(line of sight, perpendicular ``sqrt(d^2 + s^2)``, diagonal) at once: the argmin then
lengthens d whatever the tie-break (the seed's "last minimum wins").

The solver
----------
``max(., zero_hat)`` is split into its two branches by hand and every branch is a
conjunction of polynomial (in)equalities over the reals, decided by z3's complete nlsat
procedure (``qfnra-nlsat``) within a resource limit (z3's ``rlimit``, a count of solver
operations, not a time). A claim is *proved* when the negation of every branch is
unsatisfiable, has a *counterexample* when one branch is satisfiable (the model is returned)
and is *unknown* when a branch exhausts its resource limit. The status is a function of the
claim, its parameter ranges, ``rlimit`` and the z3 version only: the same on a quiet and on
a busy machine. Composite claims list their steps.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Final

import z3

__all__ = [
    "AUTHORS",
    "GENERAL",
    "NO_TIMEOUT",
    "RLIMIT",
    "ParameterRanges",
    "ProofResult",
    "barrier_argmin_clear",
    "barrier_argmin_near_floor",
    "barrier_triangle",
    "claims",
    "equilibrium_right_of_floor",
    "make_solver",
    "ramp_inside_no_shortening",
    "run_all",
    "two_agent_above",
    "two_agent_above_with_error",
    "two_agent_above_with_target",
    "two_agent_below",
    "two_agent_below_oblique",
    "two_agent_collapse",
    "two_agent_dead_band",
]

Interval = tuple[float, float]


@dataclass(frozen=True)
class ParameterRanges:
    """Closed parameter intervals over which a claim is checked.

    Attributes
    ----------
    w_coh
        Cohesion weight (Eq. 16), dimensionless (cost per m^2), ``0 < lo <= hi``.
    w_sep
        Separation weight (Eq. 17), cost times m^2, ``0 < lo <= hi``.
    chi_sep
        Separation slack (Eq. 17), m, ``0 <= lo <= hi``.
    r_drone
        Drone radius, m, ``0 <= lo <= hi``.
    zero_hat
        Separation floor ``0-hat`` (Eq. 17), m, ``0 < lo <= hi``.
    eps_q
        Candidate spacing (Eq. 26), m, ``0 < lo <= hi``.
    n_q
        Number of steps per direction (Eq. 26), integer >= 1.
    """

    w_coh: Interval
    w_sep: Interval
    chi_sep: Interval
    r_drone: Interval
    zero_hat: Interval
    eps_q: Interval
    n_q: int = 6

    def __post_init__(self) -> None:
        for name in ("w_coh", "w_sep", "chi_sep", "r_drone", "zero_hat", "eps_q"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"{name} must be a finite interval (lo <= hi), got {(lo, hi)}")
            positive = name in ("w_coh", "w_sep", "zero_hat", "eps_q")
            if (positive and lo <= 0) or lo < 0:
                rel = "> 0" if positive else ">= 0"
                raise ValueError(f"{name} lower bound must be {rel}, got {lo}")
        if isinstance(self.n_q, bool) or not isinstance(self.n_q, int) or self.n_q < 1:
            raise ValueError(f"n_q must be an int >= 1, got {self.n_q!r}")

    @property
    def k(self) -> Interval:
        """Range of ``w_sep / w_coh``, m^2 ... times m^2 (the only weight that matters)."""
        return (self.w_sep[0] / self.w_coh[1], self.w_sep[1] / self.w_coh[0])

    @property
    def a(self) -> Interval:
        """Range of the barrier ``2 r_drone + chi_sep``, m."""
        return (2 * self.r_drone[0] + self.chi_sep[0], 2 * self.r_drone[1] + self.chi_sep[1])

    def contains(self, other: ParameterRanges) -> bool:
        """True when every interval of ``other`` lies inside this one (same n_q)."""
        names = ("w_coh", "w_sep", "chi_sep", "r_drone", "zero_hat", "eps_q")
        return other.n_q == self.n_q and all(
            getattr(self, n)[0] <= getattr(other, n)[0] <= getattr(other, n)[1]
            <= getattr(self, n)[1]
            for n in names
        )

    def describe(self) -> str:
        """The ranges as text, for reports."""
        return (
            f"w_coh in {self.w_coh}, w_sep in {self.w_sep}, chi_sep in {self.chi_sep} m, "
            f"r_drone in {self.r_drone} m, zero_hat in {self.zero_hat} m, "
            f"eps_q in {self.eps_q} m, n_q = {self.n_q}"
        )


#: The authors' 2023 parameter set (reference.md, table of Sec. 1) as a point instance.
RLIMIT = 200_000_000
"""Default z3 resource limit per solver call (z3 ``rlimit`` units).

Measured with z3 5.5.0, each claim in its own context with ``rlimit=0`` (unlimited), the
units spent over all calls (``ProofResult.resources``): the costliest claim of the tests,
``two_agent_collapse(GENERAL)``, spends 7.6 million, ``two_agent_below(GENERAL)`` 6.4 million,
``two_agent_above(GENERAL)`` 1.6 million; the limit is 26 times the largest. Resource units
are not seconds: ``two_agent_above(AUTHORS)`` spends 0.4 million units in 15-75 s, depending
on the load, so the limit bounds the work, not the time, of a call. The searches over all
candidates (``two_agent_dead_band``, ``two_agent_below`` with ``d_lo``) went to z3's default
solver, whose nonlinear portfolio cuts its members off by wall-clock time: there
``two_agent_below(GENERAL, d_lo=2 r_drone)`` spent a different count in each run and once ran
for minutes. Every call now goes to nlsat (:func:`make_solver`, no timeout); that search
spends 4.0 million units (``figures/proofs.json``).
"""

AUTHORS = ParameterRanges(
    w_coh=(30.0, 30.0),
    w_sep=(100.0, 100.0),
    chi_sep=(1.35, 1.35),
    r_drone=(0.07, 0.07),
    zero_hat=(1e-6, 1e-6),
    eps_q=(0.07, 0.07),
    n_q=6,
)

#: Ranges around the authors' values used for the general claims.
GENERAL = ParameterRanges(
    w_coh=(1.0, 100.0),
    w_sep=(1.0, 1000.0),
    chi_sep=(0.5, 2.0),
    r_drone=(0.03, 0.2),
    zero_hat=(1e-9, 1e-3),
    eps_q=(0.01, 0.2),
    n_q=6,
)


@dataclass(frozen=True)
class ProofResult:
    """Outcome of one claim.

    Attributes
    ----------
    name
        Identifier of the claim.
    status
        ``"proved"``, ``"counterexample"`` or ``"unknown"`` (a solver call ran out of its
        resource limit ``rlimit``, or a step of a composite failed).
    claim
        The statement, in words and symbols.
    ranges
        The parameter ranges it was checked over.
    model
        For a counterexample: the values (floats) of the solver's model: ``k`` (=
        w_sep / w_coh), ``a`` (= 2 r_drone + chi_sep, m), ``zero_hat``, ``eps_q``, ``d_eq``
        and the claim's own variables (ranges in m). Empty otherwise.
    seconds
        Wall time of all solver calls, s: for information only, the status never depends
        on it.
    steps
        Sub-claims of a composite claim (each a ProofResult). A composite whose step has a
        counterexample is ``"unknown"`` (the proof failed, the claim may still hold) and
        carries that step's model.
    exact
        The counterexample's values as exact fractions (algebraic values such as ``d_eq``
        rounded to 20 digits), for checking it independently.
    rlimit
        The z3 resource limit of each solver call (z3 ``rlimit`` units, dimensionless).
    resources
        z3 resource units the calls spent in all (deterministic for a claim and a z3
        version; :data:`RLIMIT` is set well above the largest).
    """

    name: str
    status: str
    claim: str
    ranges: ParameterRanges
    model: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0
    steps: tuple[ProofResult, ...] = ()
    exact: dict[str, Fraction] = field(default_factory=dict, repr=False)
    rlimit: int = 0
    resources: int = 0

    @property
    def proved(self) -> bool:
        """True when the claim holds over the whole range."""
        return self.status == "proved"


def _q(x: float, ctx: z3.Context) -> z3.ArithRef:
    """Exact rational of a float given in decimal (1e-6 stays 1/10^6), in context ``ctx``."""
    f = Fraction(repr(float(x)))
    return z3.RealVal(f"{f.numerator}/{f.denominator}", ctx)


def _value(v: Any) -> Fraction:
    """A model value as a Fraction (algebraic numbers rounded to 1e-20; a Boolean as 1 or 0)."""
    if z3.is_algebraic_value(v):
        v = v.approx(20)
    if z3.is_true(v):
        return Fraction(1)
    if z3.is_false(v):
        return Fraction(0)
    frac = v.as_fraction()
    return Fraction(frac.numerator, frac.denominator)


class _Vars:
    """The shared real variables and the hypotheses of a parameter range."""

    def __init__(self, ranges: ParameterRanges) -> None:
        # a context of its own: what z3 does with a claim (its variable order, its resource
        # count) must not depend on the claims decided before it in the same process
        self.ctx = z3.Context()
        self.a, self.z, self.eps, self.de = z3.Reals("a zero_hat eps_q d_eq", ctx=self.ctx)
        self.k = self.de * (self.de - self.a) ** 3
        self.n = ranges.n_q
        self.ranges = ranges

        def q(x: float) -> z3.ArithRef:
            return _q(x, self.ctx)

        def box(x: z3.ArithRef, iv: Interval) -> list[z3.BoolRef]:
            lo, hi = iv
            return [x == q(lo)] if lo == hi else [x >= q(lo), x <= q(hi)]

        k_lo, k_hi = ranges.k
        k_box = (
            [self.k == q(ranges.w_sep[0]) / q(ranges.w_coh[0])]
            if k_lo == k_hi
            else [self.k >= q(ranges.w_sep[0]) / q(ranges.w_coh[1]),
                  self.k <= q(ranges.w_sep[1]) / q(ranges.w_coh[0])]
        )
        a_lo, a_hi = ranges.a
        a_box = (
            [self.a == 2 * q(ranges.r_drone[0]) + q(ranges.chi_sep[0])]
            if a_lo == a_hi
            else [self.a >= 2 * q(ranges.r_drone[0]) + q(ranges.chi_sep[0]),
                  self.a <= 2 * q(ranges.r_drone[1]) + q(ranges.chi_sep[1])]
        )
        self.hyps: list[z3.BoolRef] = [
            *a_box,
            *box(self.z, ranges.zero_hat),
            *box(self.eps, ranges.eps_q),
            *k_box,
            self.de > self.a,
        ]

    def cost_cases(
        self, x1: z3.ArithRef, x2: z3.ArithRef
    ) -> list[tuple[list[z3.BoolRef], z3.BoolRef]]:
        """Branches of ``not (c(x1) < c(x2))``: (branch condition, polynomial negation)."""
        out = []
        for free1, free2 in itertools.product((True, False), repeat=2):
            m1 = x1 - self.a if free1 else self.z
            m2 = x2 - self.a if free2 else self.z
            cond = [
                (x1 - self.a > self.z) if free1 else (x1 - self.a <= self.z),
                (x2 - self.a > self.z) if free2 else (x2 - self.a <= self.z),
            ]
            if not (free1 or free2):
                # both floored: same separation term, divide by zero_hat^4 > 0
                out.append((cond, x1 * x1 >= x2 * x2))
                continue
            lhs = x1 * x1 * m1 * m1 * m2 * m2 + self.k * m2 * m2
            rhs = x2 * x2 * m1 * m1 * m2 * m2 + self.k * m1 * m1
            out.append((cond, lhs >= rhs))
        return out

    def cost_not_lt(self, x1: z3.ArithRef, x2: z3.ArithRef) -> z3.BoolRef:
        """``not (c(x1) < c(x2))`` as one polynomial disjunction of the branches of
        :meth:`cost_cases` (no if-then-else: nlsat decides it as it stands)."""
        return z3.Or(*[z3.And(*cond, negated) for cond, negated in self.cost_cases(x1, x2)])

    def named(self) -> dict[str, z3.ArithRef]:
        return {"a": self.a, "zero_hat": self.z, "eps_q": self.eps, "d_eq": self.de,
                "k": self.k}


#: z3's "no time limit" (``UINT_MAX`` milliseconds): set on every solver, so that a global
#: ``z3.set_param("timeout", ...)`` made elsewhere in the process cannot bound a call by time.
NO_TIMEOUT: Final = 4_294_967_295


def make_solver(ctx: z3.Context, rlimit: int, *, tactic: str | None = None) -> z3.Solver:
    """A solver in ``ctx`` bounded by ``rlimit`` resource units and by nothing else.

    Both limits are the solver's own parameters, read at each ``check``: ``rlimit`` counts
    from where the context's counter stands when the call starts (a call's budget does not
    shrink with the calls made before it in the same context), and the timeout is set to
    :data:`NO_TIMEOUT` explicitly, because a solver without it inherits z3's global
    ``timeout`` (``z3.set_param``), which would make the status depend on the machine's load.

    Parameters
    ----------
    ctx
        The claim's z3 context.
    rlimit
        Resource units per ``check``, >= 0 (0: unlimited).
    tactic
        A z3 tactic to build the solver from (``"qfnra-nlsat"``); None: z3's default solver.

    Examples
    --------
    >>> ctx = z3.Context()
    >>> x = z3.Real("x", ctx)
    >>> s = make_solver(ctx, 1000)
    >>> s.add(x * x < 0)
    >>> str(s.check())
    'unsat'
    """
    if isinstance(rlimit, bool) or not isinstance(rlimit, int) or rlimit < 0:
        raise ValueError(f"rlimit must be an int >= 0 resource units, got {rlimit!r}")
    solver = z3.Solver(ctx=ctx) if tactic is None else z3.Tactic(tactic, ctx).solver()
    solver.set("rlimit", rlimit)
    solver.set("timeout", NO_TIMEOUT)
    return solver


def _resources_spent(ctx: z3.Context) -> int:
    """z3's cumulative resource counter of the context ``ctx`` (``rlimit count``).

    Every solver call adds the units it spent; a call with ``rlimit = n`` gives up after ``n``
    units counted from where the counter stood when it started. The count depends only on
    the formula and the z3 version, not on the machine's load.
    """
    stats = z3.Solver(ctx=ctx).statistics()
    return int(stats.get_key_value("rlimit count")) if "rlimit count" in stats.keys() else 0


def _decide(
    name: str,
    claim: str,
    v: _Vars,
    extra_hyps: Sequence[z3.BoolRef],
    branches: Sequence[tuple[list[z3.BoolRef], z3.BoolRef]],
    shown: dict[str, z3.ArithRef],
    rlimit: int,
) -> ProofResult:
    """Prove ``extra_hyps => goal`` where ``branches`` split ``not goal``.

    Each branch goes to nlsat (the ``qfnra-nlsat`` tactic), never to z3's default solver:
    for nonlinear real arithmetic that solver runs a portfolio whose members are cut off by
    wall-clock time (``try_for``), so its answer, its resource count and whether it
    finishes at all depend on the machine's load.
    """
    start = time.perf_counter()
    status = "proved"
    used = 0
    exact: dict[str, Fraction] = {}
    for cond, negated in branches:
        solver = make_solver(v.ctx, int(rlimit), tactic="qfnra-nlsat")
        solver.add(*v.hyps, *extra_hyps, *cond, negated)
        before = _resources_spent(v.ctx)
        answer = solver.check()
        used += _resources_spent(v.ctx) - before
        if answer == z3.sat:
            m = solver.model()
            exact = {key: _value(m.eval(expr, model_completion=True))
                     for key, expr in {**v.named(), **shown}.items()}
            status = "counterexample"
            break
        if answer == z3.unknown:
            status = "unknown"
    model = {key: float(val) for key, val in exact.items()}
    return ProofResult(name, status, claim, v.ranges, model, time.perf_counter() - start,
                       exact=exact, rlimit=int(rlimit), resources=used)


def _compose(name: str, claim: str, ranges: ParameterRanges,
             steps: Sequence[ProofResult]) -> ProofResult:
    statuses = [s.status for s in steps]
    if "counterexample" in statuses:
        # a failed step refutes the proof, not necessarily the claim: report it as unknown
        status = "unknown"
        failed = next(s for s in steps if s.status == "counterexample")
        model, exact = failed.model, failed.exact
    elif "unknown" in statuses:
        status, model, exact = "unknown", {}, {}
    else:
        status, model, exact = "proved", {}, {}
    return ProofResult(name, status, claim, ranges, model, sum(s.seconds for s in steps),
                       tuple(steps), exact, rlimit=max((s.rlimit for s in steps), default=0),
                       resources=sum(s.resources for s in steps))


def equilibrium_right_of_floor(
    ranges: ParameterRanges = AUTHORS, *, rlimit: int = RLIMIT
) -> ProofResult:
    """Prove ``d_eq - a > zero_hat``: the equilibrium is not in the floored region.

    So the stationary point of the unfloored cost is a true minimum of Eq. 17's cost.

    Examples
    --------
    >>> equilibrium_right_of_floor().status
    'proved'
    """
    v = _Vars(ranges)
    return _decide(
        "equilibrium_right_of_floor", "d_eq - (2 r_drone + chi_sep) > zero_hat", v, [],
        [([], v.de - v.a <= v.z)], {}, rlimit,
    )


def two_agent_above(
    ranges: ParameterRanges = AUTHORS,
    *,
    margin_factor: float = 1.0,
    cos_min: float = 1.0,
    rlimit: int = RLIMIT,
) -> ProofResult:
    """Two-agent lemma, far side: above ``d_eq + margin`` the argmin shortens the range.

    Claim: for every d >= d_eq + margin_factor * eps_q, the one-step move toward the
    neighbour (new range y) has lower cost than every range r >= d (the zero move, every
    perpendicular and every lengthening candidate), so the argmin of Eq. 28 shortens d.
    With ``cos_min = 1`` the step is along the line of sight, ``y = d - eps_q``; with
    ``cos_min < 1`` it makes any angle theta with ``cos theta >= cos_min`` with it,
    ``y^2 = d^2 - 2 d eps_q cos theta + eps_q^2`` (the nearest of the 26 directions is
    within about 27.6 deg of any line of sight, ``cos_min = 0.88``).

    Parameters
    ----------
    ranges
        Parameter ranges.
    margin_factor
        Margin in units of eps_q, >= 0.
    cos_min
        Lower bound on the cosine of the step's angle to the line of sight, in (0, 1].
    rlimit
        z3 resource limit per solver call (``rlimit`` units, see :data:`RLIMIT`).

    Examples
    --------
    >>> two_agent_above(GENERAL).status
    'proved'
    """
    if not (math.isfinite(margin_factor) and margin_factor >= 0):
        raise ValueError(f"margin_factor must be finite and >= 0, got {margin_factor}")
    if not (0 < cos_min <= 1):
        raise ValueError(f"cos_min must be in (0, 1], got {cos_min}")
    v = _Vars(ranges)
    d, r, y, ct = z3.Reals("d r y cos_theta", ctx=v.ctx)
    far = [d >= v.de + _q(margin_factor, v.ctx) * v.eps]
    geometry = _decide(
        "above: geometry",
        f"y^2 = d^2 - 2 d eps_q cos(theta) + eps_q^2, cos(theta) in [{cos_min}, 1] "
        "=> d - eps_q <= y < d",
        v, [*far, ct >= _q(cos_min, v.ctx), ct <= 1, y >= 0,
            y * y == d * d - 2 * d * v.eps * ct + v.eps * v.eps],
        [([], z3.Or(y < d - v.eps, y >= d))], {"d": d, "y": y}, rlimit,
    )
    cost = _decide(
        "above: cost",
        f"d >= d_eq + {margin_factor} eps_q, d - eps_q <= y < d <= r => c(y) < c(r)",
        v, [*far, y >= d - v.eps, y < d, r >= d], v.cost_cases(y, r),
        {"d": d, "r": r, "y": y}, rlimit,
    )
    claim = (f"d >= d_eq + {margin_factor} eps_q, one step at cos(theta) >= {cos_min} to the "
             "line of sight (range y) => y < d and c(y) < c(r) for all r >= d")
    return _compose("two_agent_above", claim, ranges, [geometry, cost])


def _decreasing_below_equilibrium(v: _Vars, rlimit: int) -> list[ProofResult]:
    """c strictly decreases on (a + zero_hat, d_eq]: identity plus sign lemma."""
    r, y = z3.Reals("r y", ctx=v.ctx)
    ur, uy = r - v.a, y - v.a
    g = (y + r) * ur * ur * uy * uy - v.k * (ur + uy)
    identity = _decide(
        "decreasing: identity",
        "(c(y) - c(r)) (r-a)^2 (y-a)^2 = (y - r) G(r, y) off the floor",
        v, [ur > v.z, uy > v.z],
        [([], (y * y - r * r) * ur * ur * uy * uy + v.k * (ur * ur - uy * uy) != (y - r) * g)],
        {"r": r, "y": y}, rlimit,
    )
    sign = _decide(
        "decreasing: sign", "a + zero_hat < r < y <= d_eq => G(r, y) < 0",
        v, [ur > v.z, y > r, y <= v.de], [([], g >= 0)], {"r": r, "y": y}, rlimit,
    )
    return [identity, sign]


def two_agent_below(
    ranges: ParameterRanges = AUTHORS,
    *,
    margin_factor: float = 1.0,
    d_lo: float | None = None,
    rlimit: int = RLIMIT,
) -> ProofResult:
    """Two-agent lemma, near side: below ``d_eq - margin`` the argmin lengthens the range.

    Claim: for every d in [d_lo, d_eq - margin_factor * eps_q] some line-of-sight move away
    (range d + n eps_q, 1 <= n <= n_q) has lower cost than every range r in
    [max(0, d - n_q eps_q), d], so the argmin lengthens d.
    The default ``d_lo = a - n_q eps_q + 2 zero_hat`` is where it holds; pass ``d_lo=0.0``
    to search the whole near side (the answer is a counterexample: see
    :func:`two_agent_collapse`).

    Proof steps: (1) for d >= a + zero_hat the one-step move away wins: c decreases on
    (a + zero_hat, d_eq] (identity and sign lemma) when r is off the floor, a direct check
    when r is on it; (2) for d <= a + zero_hat some n puts d + n eps_q in
    [a + 2 zero_hat, a + eps_q + 2 zero_hat] (covering lemma) and any such range beats every
    floored one.

    Examples
    --------
    >>> two_agent_below().status
    'proved'
    """
    if not (math.isfinite(margin_factor) and margin_factor >= 0):
        raise ValueError(f"margin_factor must be finite and >= 0, got {margin_factor}")
    v = _Vars(ranges)
    n_q = ranges.n_q
    d, r, x = z3.Reals("d r x", ctx=v.ctx)
    lo = v.a - n_q * v.eps + 2 * v.z if d_lo is None else _q(d_lo, v.ctx)
    common = [d >= lo, d >= 0, d <= v.de - _q(margin_factor, v.ctx) * v.eps,
              r <= d, r >= 0, r >= d - n_q * v.eps]
    claim = (f"d in [{'a - n_q eps_q + 2 zero_hat' if d_lo is None else d_lo}, "
             f"d_eq - {margin_factor} eps_q] => exists n <= n_q: c(d + n eps_q) < c(r) "
             "for all r in [max(0, d - n_q eps_q), d]")
    shown = {"d": d, "r": r}
    if d_lo is not None:
        # direct search over the whole near side, one free r per step n
        rs = z3.Reals(" ".join(f"r{n}" for n in range(1, n_q + 1)), ctx=v.ctx)
        hyps = [d >= lo, d >= 0, d <= v.de - _q(margin_factor, v.ctx) * v.eps]
        for rn in rs:
            hyps += [rn <= d, rn >= 0, rn >= d - n_q * v.eps]
        negated = z3.And(*[v.cost_not_lt(d + n * v.eps, rn)
                           for n, rn in zip(range(1, n_q + 1), rs, strict=True)])
        return _decide("two_agent_below", claim, v, hyps, [([], negated)],
                       {**shown, **{f"r{n}": rn for n, rn in enumerate(rs, 1)}}, rlimit)

    steps = _decreasing_below_equilibrium(v, rlimit)
    y = d + v.eps
    steps.append(_decide(
        "below: one step away, r floored",
        "a + zero_hat <= d <= d_eq - margin, r <= a + zero_hat => c(d + eps_q) < c(r)",
        v, [*common, d >= v.a + v.z, r - v.a <= v.z],
        [b for b in v.cost_cases(y, r)], shown, rlimit,
    ))
    steps.append(_decide(
        "below: one step away stays left of d_eq",
        "d <= d_eq - margin => r < d + eps_q <= d_eq", v, common,
        [([], z3.Or(y > v.de, r >= y))], shown, rlimit,
    ))
    covering = [z3.And(d + n * v.eps - v.a >= 2 * v.z, d + n * v.eps - v.a <= v.eps + 2 * v.z)
                for n in range(1, n_q + 1)]
    steps.append(_decide(
        "below: covering", "d in [a - n_q eps_q + 2 zero_hat, a + zero_hat] => some n <= n_q "
        "has d + n eps_q - a in [2 zero_hat, eps_q + 2 zero_hat]",
        v, [d >= lo, d <= v.a + v.z], [([], z3.Not(z3.Or(*covering)))], shown, rlimit,
    ))
    steps.append(_decide(
        "below: reach beyond the floor",
        "r <= d <= a + zero_hat, x - a in [2 zero_hat, eps_q + 2 zero_hat] => c(x) < c(r)",
        v, [*common, d <= v.a + v.z, x - v.a >= 2 * v.z, x - v.a <= v.eps + 2 * v.z],
        v.cost_cases(x, r), {**shown, "x": x}, rlimit,
    ))
    return _compose("two_agent_below", claim, ranges, steps)


def two_agent_below_oblique(
    ranges: ParameterRanges = AUTHORS,
    *,
    cos_min: float = 0.88,
    margin_factor: float = 1.0,
    rlimit: int = RLIMIT,
) -> ProofResult:
    """Two-agent lemma, near side, for a line of sight in any direction (off the floor).

    Claim: for every d in [a + zero_hat, d_eq - margin_factor * eps_q] and every line of
    sight, the one-step candidate whose direction makes an angle theta with ``cos theta >=
    cos_min`` with the direction away from the neighbour (range y,
    ``y^2 = d^2 + 2 d eps_q cos theta + eps_q^2``) costs less than every range r in [0, d]:
    the zero move, every perpendicular and every shortening candidate. So the argmin of
    Eq. 28 lengthens d, whatever the line of sight. Of the 26 directions one is within
    about 27.6 deg of any direction (``cos_min = 0.88`` is below its cosine, 0.886; checked
    in ``tests/ephemeral/decision/test_section42.py::test_covering_angle``), and the set is
    symmetric, so one is that close to the direction away.

    :func:`two_agent_below` needs the line of sight along a candidate direction (its
    candidates land exactly on ``d + n eps_q``) and covers the floor zone below
    ``a + zero_hat`` too; this form leaves that zone out (there the flat floor's collapse,
    :func:`two_agent_collapse`, is the finding; the ramp floor's cost there lies above the
    flat floor's, so c(y) < c(r) holds a fortiori for r in it).

    Proof steps: (1) geometry: ``d + cos_min eps_q <= y <= d + eps_q``; (2) c decreases on
    (a + zero_hat, d_eq] (identity and sign lemma of :func:`two_agent_below`), which covers
    r off the floor since ``r <= d < y <= d_eq``; (3) a direct check for r on the floor.

    Examples
    --------
    >>> two_agent_below_oblique().status
    'proved'
    """
    if not (math.isfinite(margin_factor) and margin_factor >= 1):
        raise ValueError(f"margin_factor must be finite and >= 1, got {margin_factor}")
    if not (0 < cos_min <= 1):
        raise ValueError(f"cos_min must be in (0, 1], got {cos_min}")
    v = _Vars(ranges)
    d, r, y, ct = z3.Reals("d r y cos_theta", ctx=v.ctx)
    near = [d >= v.a + v.z, d <= v.de - _q(margin_factor, v.ctx) * v.eps]
    cm = _q(cos_min, v.ctx)
    shown = {"d": d, "r": r, "y": y}
    geometry = _decide(
        "below oblique: geometry",
        f"y^2 = d^2 + 2 d eps_q cos(theta) + eps_q^2, cos(theta) in [{cos_min}, 1] "
        f"=> d + {cos_min} eps_q <= y <= d + eps_q",
        v, [*near, ct >= cm, ct <= 1, y >= 0,
            y * y == d * d + 2 * d * v.eps * ct + v.eps * v.eps],
        [([], z3.Or(y < d + cm * v.eps, y > d + v.eps))], {"d": d, "y": y}, rlimit,
    )
    steps = [geometry, *_decreasing_below_equilibrium(v, rlimit)]
    steps.append(_decide(
        "below oblique: step away stays left of d_eq",
        "d <= d_eq - margin, d < y <= d + eps_q => y <= d_eq",
        v, [*near, y > d, y <= d + v.eps], [([], y > v.de)], shown, rlimit,
    ))
    steps.append(_decide(
        "below oblique: r floored",
        f"a + zero_hat <= d <= d_eq - margin, d + {cos_min} eps_q <= y <= d + eps_q, 0 <= r, "
        "r - a <= zero_hat => c(y) < c(r)",
        v, [*near, y >= d + cm * v.eps, y <= d + v.eps, r >= 0, r - v.a <= v.z],
        v.cost_cases(y, r), shown, rlimit,
    ))
    claim = (f"d in [a + zero_hat, d_eq - {margin_factor} eps_q], one step at "
             f"cos(theta) >= {cos_min} to the direction away (range y) => y > d and "
             "c(y) < c(r) for all r in [0, d]")
    return _compose("two_agent_below_oblique", claim, ranges, steps)


def two_agent_dead_band(
    ranges: ParameterRanges = AUTHORS, *, rlimit: int = RLIMIT
) -> ProofResult:
    """Search: does the argmin leave the zero move for every d above d_eq?

    Claim tested: for every d > d_eq some line-of-sight move toward the neighbour,
    range ``d - n eps_q`` with ``1 <= n <= n_q``, costs strictly less than staying (range
    d). It is false (counterexample expected): just above d_eq every such move overshoots
    to a range whose cost exceeds c(d), so the zero move wins (it is also the last
    candidate, so it wins ties). This dead band is why the lemma needs a margin.

    Examples
    --------
    >>> two_agent_dead_band(GENERAL).status
    'counterexample'
    """
    v = _Vars(ranges)
    d = z3.Real("d", ctx=v.ctx)
    negated = z3.And(*[v.cost_not_lt(d - n * v.eps, d) for n in range(1, ranges.n_q + 1)])
    return _decide(
        "two_agent_dead_band",
        "d > d_eq => exists n <= n_q: c(d - n eps_q) < c(d)",
        v, [d > v.de], [([], negated)], {"d": d}, rlimit,
    )


def two_agent_collapse(
    ranges: ParameterRanges = AUTHORS, *, rlimit: int = RLIMIT
) -> ProofResult:
    """Finding: deep inside the floor the argmin moves straight at the neighbour.

    Claim: if ``n_q eps_q <= d <= a + zero_hat - n_q eps_q`` (every candidate's range is on
    the floor), the move that shortens d by the most, ``n_q eps_q`` along the line of
    sight, has lower cost than every other range in ``(d - n_q eps_q, d + n_q eps_q]``: the
    separation term is the constant ``w_sep / zero_hat^2`` there and cohesion decides.
    For the authors' values this is ``0.42 m <= d <= 1.07 m``.

    Examples
    --------
    >>> two_agent_collapse().status
    'proved'
    """
    v = _Vars(ranges)
    d, x = z3.Reals("d x", ctx=v.ctx)
    s = ranges.n_q * v.eps
    return _decide(
        "two_agent_collapse",
        "n_q eps_q <= d <= a + zero_hat - n_q eps_q => c(d - n_q eps_q) < c(x) "
        "for all x in (d - n_q eps_q, d + n_q eps_q]",
        v, [d >= s, d + s <= v.a + v.z, x > d - s, x <= d + s],
        v.cost_cases(d - s, x), {"d": d, "x": x}, rlimit,
    )


def barrier_triangle(
    ranges: ParameterRanges = AUTHORS, *, rlimit: int = RLIMIT
) -> ProofResult:
    """Separation barrier, geometric part: no candidate can reach the barrier from afar.

    Claim (3-D, any line of sight): neighbour at p with ``|p| = d > a + n_q eps_q``, move
    q with ``|q| <= n_q eps_q`` (every candidate of Eq. 26), predicted range ``r = |p - q|``
    (``r >= 0``, ``r^2 = |p - q|^2``) => ``r > a``.

    Examples
    --------
    >>> barrier_triangle().status
    'proved'
    """
    v = _Vars(ranges)
    px, py, pz, qx, qy, qz = z3.Reals("px py pz qx qy qz", ctx=v.ctx)
    d, sq, dot, r = z3.Reals("d q_norm p_dot_q r", ctx=v.ctx)
    s = ranges.n_q * v.eps
    norms = (px * px + py * py + pz * pz) * (qx * qx + qy * qy + qz * qz)
    cross = (py * qz - pz * qy) ** 2 + (pz * qx - px * qz) ** 2 + (px * qy - py * qx) ** 2
    lagrange = _decide(
        "barrier: Lagrange identity", "|p|^2 |q|^2 - (p.q)^2 = |p x q|^2 (so (p.q)^2 <= d^2 |q|^2)",
        v, [], [([], norms - (px * qx + py * qy + pz * qz) ** 2 != cross)], {}, rlimit,
    )
    reduced = _decide(
        "barrier: ranges",
        "d > a + n_q eps_q, 0 <= |q| <= n_q eps_q, (p.q)^2 <= d^2 |q|^2, "
        "r^2 = d^2 - 2 p.q + |q|^2, r >= 0 => r > a",
        v, [d >= 0, d > v.a + s, sq >= 0, sq <= s, dot * dot <= d * d * sq * sq,
            r >= 0, r * r == d * d - 2 * dot + sq * sq],
        [([], r <= v.a)], {"d": d, "r": r}, rlimit,
    )
    return _compose("barrier_triangle", "d > a + n_q eps_q, |q| <= n_q eps_q => |p - q| > a",
                    ranges, [lagrange, reduced])


def barrier_argmin_near_floor(
    ranges: ParameterRanges = AUTHORS, *, rlimit: int = RLIMIT
) -> ProofResult:
    """Search: can the argmin pick a range inside the barrier while one outside exists?

    Claim tested: for every d, every candidate range ``r_in`` in
    ``[max(0, d - n_q eps_q), a]`` and every alternative ``x`` in
    ``(a, d + n_q eps_q]``, ``c(x) < c(r_in)``. It is false (counterexample expected): an
    alternative within ``zero_hat`` of the barrier is floored too, costs the same
    ``w_sep / zero_hat^2`` and loses on cohesion. The barrier is "finite only because of
    zero_hat": see :func:`barrier_argmin_clear` for the margin that restores it.

    Examples
    --------
    >>> barrier_argmin_near_floor().status
    'counterexample'
    """
    v = _Vars(ranges)
    d, r, x = z3.Reals("d r_in x", ctx=v.ctx)
    s = ranges.n_q * v.eps
    return _decide(
        "barrier_argmin_near_floor",
        "r_in <= a < x => c(x) < c(r_in)",
        v, [d >= 0, r >= 0, r >= d - s, r <= v.a, x > v.a, x <= d + s],
        v.cost_cases(x, r), {"d": d, "r_in": r, "x": x}, rlimit,
    )


def barrier_argmin_clear(
    ranges: ParameterRanges = AUTHORS, *, rlimit: int = RLIMIT
) -> ProofResult:
    """Separation barrier, cost part: an alternative at least 2 zero_hat outside wins.

    Claim: for every d, every candidate range ``r_in`` in ``[max(0, d - n_q eps_q), a]`` and
    every alternative ``x`` in ``[a + 2 zero_hat, d + n_q eps_q]``, ``c(x) < c(r_in)``: the
    argmin never enters the barrier when a candidate 2 zero_hat clear of it exists.

    Examples
    --------
    >>> barrier_argmin_clear().status
    'proved'
    """
    v = _Vars(ranges)
    d, r, x = z3.Reals("d r_in x", ctx=v.ctx)
    s = ranges.n_q * v.eps
    return _decide(
        "barrier_argmin_clear",
        "r_in <= a, a + 2 zero_hat <= x => c(x) < c(r_in)",
        v, [d >= 0, r >= 0, r >= d - s, r <= v.a, x >= v.a + 2 * v.z, x <= d + s],
        v.cost_cases(x, r), {"d": d, "r_in": r, "x": x}, rlimit,
    )


def _cost_diff_cases(
    v: _Vars, x1: z3.ArithRef, x2: z3.ArithRef, rhs: z3.ArithRef
) -> list[tuple[list[z3.BoolRef], z3.BoolRef]]:
    """Branches of ``not (c(x1) - c(x2) < rhs)`` (flat floor), each polynomial."""
    out = []
    for free1, free2 in itertools.product((True, False), repeat=2):
        m1 = x1 - v.a if free1 else v.z
        m2 = x2 - v.a if free2 else v.z
        cond = [
            (x1 - v.a > v.z) if free1 else (x1 - v.a <= v.z),
            (x2 - v.a > v.z) if free2 else (x2 - v.a <= v.z),
        ]
        prod = m1 * m1 * m2 * m2
        diff = (x1 * x1 - x2 * x2) * prod + v.k * (m2 * m2 - m1 * m1)
        out.append((cond, diff >= rhs * prod))
    return out


def two_agent_above_with_error(
    ranges: ParameterRanges = AUTHORS, *, error_factor: float = 0.25, rlimit: int = RLIMIT
) -> ProofResult:
    """Far-side lemma (Sec. 4.2 non-dispersion) when predictions carry a bounded error.

    Claim: every predicted range is within ``e = error_factor * eps_q`` of the true one. For
    ``d - eps_q - e >= d_eq`` the line-of-sight step (true range ``d - eps_q``, predicted
    ``y_hat``) has lower predicted cost than every candidate whose true range r is at least d
    (predicted ``r_hat``): the argmin shortens d. Expected: proved for
    ``error_factor < 1/2``; a counterexample at ``1/2`` (the two predictions can coincide).

    Examples
    --------
    The proof takes z3 about 20 s; ``tests/analysis/formal/test_proofs.py`` proves it for
    :data:`GENERAL` (which contains :data:`AUTHORS`) at ``error_factor=0.25`` and finds the
    counterexample at 0.5. The error bound is checked first:

    >>> two_agent_above_with_error(error_factor=-0.1)
    Traceback (most recent call last):
    ...
    ValueError: error_factor must be finite and >= 0, got -0.1
    """
    if not (math.isfinite(error_factor) and error_factor >= 0):
        raise ValueError(f"error_factor must be finite and >= 0, got {error_factor}")
    v = _Vars(ranges)
    d, r, yh, rh = z3.Reals("d r y_hat r_hat", ctx=v.ctx)
    e = _q(error_factor, v.ctx) * v.eps
    y = d - v.eps
    hyps = [y - e >= v.de, yh >= y - e, yh <= y + e, r >= d, rh >= r - e, rh <= r + e]
    shown = {"d": d, "r": r, "y_hat": yh, "r_hat": rh}
    claim = (f"|prediction error| <= {error_factor} eps_q, d - eps_q - e >= d_eq, r >= d "
             "=> c(y_hat) < c(r_hat)")
    order = _decide(
        "with error: order", "the hypotheses => d_eq <= y_hat < r_hat", v, hyps,
        [([], z3.Or(yh < v.de, yh >= rh))], shown, rlimit,
    )
    if order.status == "counterexample":
        # the predictions can coincide: search that case of the claim for a counterexample
        tie = _decide("two_agent_above_with_error", claim, v, [*hyps, yh == rh],
                      v.cost_cases(yh, rh), shown, rlimit)  # fmt: skip
        return dataclasses.replace(tie, steps=(order,))
    u, w = z3.Reals("u w", ctx=v.ctx)
    mono = _decide(
        "with error: c increases above d_eq", "d_eq <= u < w => c(u) < c(w)", v,
        [u >= v.de, w > u], v.cost_cases(u, w), {"u": u, "w": w}, rlimit,
    )
    return _compose("two_agent_above_with_error", claim, ranges, [order, mono])


def two_agent_above_with_target(
    ranges: ParameterRanges = AUTHORS, *, tau_max: float = 400.0, rlimit: int = RLIMIT
) -> ProofResult:
    """Far-side lemma with the aerial target term (Eq. 18): does the argmin still shorten d?

    Cost per candidate ``c(x) + tau l`` with ``tau = w_tar / w_coh`` in ``[0, tau_max]``
    (the closed-loop default: 12000 / 30 = 400) and l the candidate's target range; two
    candidates at most ``(n_q + 1) eps_q`` apart have target ranges at most that far apart.
    Claim tested: for ``d >= d_eq + eps_q`` the line-of-sight step beats every candidate with
    range ``r >= d``. Expected: a counterexample (a target behind the agent outweighs
    cohesion), so non-dispersion of a pair is not a property of the cost with a target.

    Examples
    --------
    >>> two_agent_above_with_target().status
    'counterexample'
    """
    v = _Vars(ranges)
    d, r, tau, dl = z3.Reals("d r tau l_y_minus_l_r", ctx=v.ctx)
    y = d - v.eps
    reach = (ranges.n_q + 1) * v.eps
    hyps = [d >= v.de + v.eps, r >= d, r <= d + ranges.n_q * v.eps, tau >= 0,
            tau <= _q(tau_max, v.ctx), dl >= -reach, dl <= reach]  # fmt: skip
    return _decide(
        "two_agent_above_with_target",
        f"tau in [0, {tau_max}], |l_y - l_r| <= (n_q + 1) eps_q, d >= d_eq + eps_q, r >= d "
        "=> c(d - eps_q) + tau l_y < c(r) + tau l_r",
        v, hyps, _cost_diff_cases(v, y, r, -tau * dl),
        {"d": d, "r": r, "tau": tau, "l_y_minus_l_r": dl}, rlimit,
    )


def ramp_inside_no_shortening(
    ranges: ParameterRanges = AUTHORS, *, tau_max: float = 400.0, rlimit: int = RLIMIT
) -> ProofResult:
    """Inside the ramp floor, with the target term, the argmin never shortens the range.

    The ramp floor (the closed-loop default): for a gap ``g = x - a <= zero_hat`` the
    separation term is ``w_sep (1 / z^2 + 2 (z - g) / z^3)``, ``z = zero_hat``. Claim: if
    ``d + n_q eps_q <= a + zero_hat`` (every candidate range inside the ramp), the
    line-of-sight step away (range ``d + n_q eps_q``) has lower cost, target term
    included (``tau = w_tar / w_coh`` in ``[0, tau_max]``, target ranges of the two
    candidates at most ``2 n_q eps_q`` apart), than every candidate with range
    ``x in [d - n_q eps_q, d)``. Exact predictions. (Under the flat floor the opposite holds:
    :func:`two_agent_collapse`.) For the authors' values this covers ``d <= 1.07 m``.

    Examples
    --------
    >>> ramp_inside_no_shortening().status
    'proved'
    """
    v = _Vars(ranges)
    d, x, tau, dl = z3.Reals("d x tau l_away_minus_l_x", ctx=v.ctx)
    s = ranges.n_q * v.eps
    z3c = v.z * v.z * v.z

    def scaled(u: z3.ArithRef) -> z3.ArithRef:  # z^3 c(u) / w_coh inside the ramp
        return z3c * u * u + v.k * (3 * v.z - 2 * (u - v.a))

    hyps = [d >= s, d + s <= v.a + v.z, x >= d - s, x < d, tau >= 0,
            tau <= _q(tau_max, v.ctx), dl <= 2 * s, dl >= -2 * s]  # fmt: skip
    goal_neg = scaled(d + s) + tau * z3c * dl >= scaled(x)
    return _decide(
        "ramp_inside_no_shortening",
        f"ramp floor, tau in [0, {tau_max}], d + n_q eps_q <= a + zero_hat, "
        "d - n_q eps_q <= x < d => c(d + n_q eps_q) + tau l_away < c(x) + tau l_x",
        v, hyps, [([], goal_neg)], {"d": d, "x": x, "tau": tau, "dl": dl}, rlimit,
    )


def claims(
    ranges: ParameterRanges = AUTHORS, *, rlimit: int = RLIMIT
) -> list[Callable[[], ProofResult]]:
    """Every claim of this module over ``ranges``, each as a call that decides it (in the
    order of :func:`run_all`), so that a caller can report each as it ends."""
    r, lim = ranges, rlimit
    return [
        lambda: equilibrium_right_of_floor(r, rlimit=lim),
        lambda: two_agent_above(r, rlimit=lim),
        lambda: two_agent_above(r, cos_min=0.88, rlimit=lim),
        lambda: two_agent_dead_band(r, rlimit=lim),
        lambda: two_agent_below(r, rlimit=lim),
        lambda: two_agent_below(r, d_lo=2 * r.r_drone[0], rlimit=lim),
        lambda: two_agent_below_oblique(r, rlimit=lim),
        lambda: two_agent_collapse(r, rlimit=lim),
        lambda: barrier_triangle(r, rlimit=lim),
        lambda: barrier_argmin_near_floor(r, rlimit=lim),
        lambda: barrier_argmin_clear(r, rlimit=lim),
        lambda: two_agent_above_with_error(r, rlimit=lim),
        lambda: two_agent_above_with_error(r, error_factor=0.5, rlimit=lim),
        lambda: two_agent_above_with_target(r, rlimit=lim),
        lambda: ramp_inside_no_shortening(r, rlimit=lim),
    ]


def run_all(ranges: ParameterRanges = AUTHORS, *, rlimit: int = RLIMIT) -> list[ProofResult]:
    """Every claim of this module over ``ranges`` (the report of papers/formal_notes.md).

    Examples
    --------
    >>> [r.status for r in run_all(GENERAL)][:2]  # doctest: +SKIP
    ['proved', 'proved']
    """
    return [claim() for claim in claims(ranges, rlimit=rlimit)]
