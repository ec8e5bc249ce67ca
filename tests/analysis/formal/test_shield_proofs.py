"""Tests of analysis.formal.shield_proofs: the shield's induction and its vacuity checks, for
the binary, the graded and the inferred rule, the inference lemma, and the cap, give-way and
escape lemmas (I1 and I2 on the code's bounds).

Each counterexample is re-checked in exact rational arithmetic, independently of z3: it ends a
tick closer than dist_thr, and it breaks exactly the assumption that was left out.
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest

from analysis.formal.shield_proofs import (
    ASSUMPTIONS,
    ESCAPE_CONDITIONS,
    ESCAPE_PARTS,
    GRADED_ASSUMPTIONS,
    INFERRED_ASSUMPTIONS,
    cap_lemma,
    escape_lemma,
    give_way_lemma,
    graded_separation,
    graded_vacuity,
    hearing_lemma,
    inference_lemma,
    inferred_separation,
    inferred_vacuity,
    shield_separation,
    shield_vacuity,
)
from ephemeral.agent import ShieldParams
from ephemeral.shield import neighbour_classes, shield_inferred


@pytest.mark.parametrize("k", [1, 3, 8, 14])
def test_induction_is_proved_for_k_neighbours(k: int) -> None:
    res = shield_separation(k)
    assert [(p.name, p.status) for p in res] == [
        ("init", "proved"), ("step", "proved"), ("safe", "proved"),
    ]  # fmt: skip
    assert all(0 < p.resources < p.rlimit for p in res)


def test_induction_is_deterministic() -> None:
    """The resource count (not the time) is a function of the formula: the same twice."""
    a, b = shield_separation(3), shield_separation(3)
    assert [p.resources for p in a] == [p.resources for p in b]


def test_bad_k_is_rejected() -> None:
    with pytest.raises(ValueError, match="k must be"):
        shield_separation(0)


def _agents(m: dict[str, Fraction], k: int) -> list[str]:
    return ["0", *[f"n{j}" for j in range(1, k + 1)]]


def _violated(name: str, m: dict[str, Fraction], k: int) -> bool:
    """Whether the model breaks assumption ``name`` (exact arithmetic)."""
    e, big_l = m["e"], m["L"]
    free = m["dist_thr"] + e + 2 * big_l
    pairs = range(1, k + 1)
    if name == "A1":
        return any(
            m[f"{pres}_{j}"] == 1 and abs(m[f"{read}_{j}"] - m[f"r_{j}"]) > e
            for j in pairs
            for pres, read in (("present0", "read0"), ("presentj", "readj"))
        )
    if name == "A2":
        return any(m[f"b_next_{a}"] > big_l for a in _agents(m, k))
    if name == "A3":
        return any(
            m[f"gone_{a}"] == 0 and m[f"go_{a}"] == 0 and m[f"path_{a}"] > 0
            for a in _agents(m, k)
        )
    if name == "A4":
        return any(m[f"r_next_{j}"] < m[f"r_{j}"] - m["path_0"] - m[f"path_n{j}"] for j in pairs)
    own_ok = all(m[f"present0_{j}"] == 1 and m[f"read0_{j}"] >= free for j in pairs)
    nb_ok = all(m[f"go_n{j}"] == 0 or (m[f"presentj_{j}"] == 1 and m[f"readj_{j}"] >= free)
                for j in pairs)  # fmt: skip
    return (m["go_0"] == 1 and not own_ok) or not nb_ok


@pytest.mark.parametrize("k", [1, 3])
def test_every_assumption_is_needed_and_all_can_hold(k: int) -> None:
    res = shield_vacuity(k)
    together, dropped = res[0], res[1:]
    assert together.status == "sat"
    m = together.model
    assert m["go_0"] == 1 and m["path_0"] > 0 and m["L"] > 0 and m["e"] > 0
    assert not any(_violated(n, m, k) for n in ASSUMPTIONS)  # a witness of all of them
    assert [p.name for p in dropped] == [f"without {n}" for n in ASSUMPTIONS]
    for name, p in zip(ASSUMPTIONS, dropped, strict=True):
        assert p.status == "counterexample", p
        m = p.model
        assert any(m[f"r_next_{j}"] < m["dist_thr"] for j in range(1, k + 1)), name
        assert _violated(name, m, k), name
        others = [o for o in ASSUMPTIONS if o != name]
        assert not any(_violated(o, m, k) for o in others), (name, m)


def test_the_rule_in_the_proof_is_the_shields() -> None:
    """The proof's free range ``dist_thr + e + 2 L`` is what ShieldParams computes."""
    p = ShieldParams(dist_thr=0.3, range_error=0.07, speed_limit=0.5, braking_distance=0.2,
                     tick=0.05, delay=0.02)  # fmt: skip
    assert p.stop_length == pytest.approx(0.5 * 0.07 + 0.2)
    assert p.free_range == pytest.approx(0.3 + 0.07 + 2 * (0.5 * 0.07 + 0.2))


# --- the graded rule -------------------------------------------------------------------------


@pytest.mark.parametrize("k", [1, 3, 8, 14])
def test_graded_induction_is_proved_for_k_neighbours(k: int) -> None:
    res = graded_separation(k)
    assert [(p.name, p.status) for p in res] == [
        ("init", "proved"), ("step", "proved"), ("safe", "proved"),
    ]  # fmt: skip
    assert all(0 < p.resources < p.rlimit for p in res)


def _graded_violated(name: str, m: dict[str, Fraction], k: int) -> bool:
    """Whether the model breaks graded assumption ``name`` (exact arithmetic)."""
    e, top = m["e"], m["L"]
    pairs, agents = range(1, k + 1), _agents(m, k)
    if name == "A2g":
        return any(
            (m[f"gone_{a}"] == 1 or m[f"go_{a}"] == 1) and m[f"b_next_{a}"] > m[f"lam_next_{a}"]
            for a in agents
        )
    if name != "shield":
        return _violated(name, m, k)

    def free(a: str) -> Fraction:
        return m["dist_thr"] + e + m[f"lam_go_{a}"] + top

    own_ok = all(m[f"present0_{j}"] == 1 and m[f"read0_{j}"] >= free("0") for j in pairs)
    nb_ok = all(m[f"go_n{j}"] == 0 or (m[f"presentj_{j}"] == 1 and m[f"readj_{j}"] >= free(f"n{j}"))
                for j in pairs)  # fmt: skip
    return (m["go_0"] == 1 and not own_ok) or not nb_ok


@pytest.mark.parametrize("k", [1, 3])
def test_graded_assumptions_are_each_needed_and_can_all_hold(k: int) -> None:
    res = graded_vacuity(k)
    together, dropped = res[0], res[1:]
    assert together.status == "sat"
    m = together.model
    assert m["go_0"] == 1 and m["path_0"] > 0 and m["lam_go_0"] < m["L"] and m["e"] > 0
    assert not any(_graded_violated(n, m, k) for n in GRADED_ASSUMPTIONS)
    assert [p.name for p in dropped] == [f"without {n}" for n in GRADED_ASSUMPTIONS]
    for name, p in zip(GRADED_ASSUMPTIONS, dropped, strict=True):
        assert p.status == "counterexample", p
        m = p.model
        assert any(m[f"r_next_{j}"] < m["dist_thr"] for j in range(1, k + 1)), name
        assert _graded_violated(name, m, k), name
        others = [o for o in GRADED_ASSUMPTIONS if o != name]
        assert not any(_graded_violated(o, m, k) for o in others), (name, m)


def test_the_graded_rule_in_the_proof_is_the_shields() -> None:
    """The proof's bound ``dist_thr + e + lam_go + L_n`` is ShieldParams.free_ranges."""
    p = ShieldParams(dist_thr=0.3, range_error=0.07, caps=(0.05, 0.1, 0.2),
                     stop_lengths=(0.1, 0.15, 0.3), memory=4)  # fmt: skip
    assert p.free_ranges.tolist() == pytest.approx([0.3 + 0.07 + ell + 0.3 for ell in
                                                    (0.1, 0.15, 0.3)])  # fmt: skip


# --- the graded rule with inferred neighbour classes -----------------------------------------


@pytest.mark.parametrize("k", [1, 3, 8, 14])
def test_inferred_induction_is_proved_for_k_neighbours(k: int) -> None:
    res = inferred_separation(k)
    assert [(p.name, p.status) for p in res] == [
        ("init", "proved"), ("step", "proved"), ("safe", "proved"),
    ]  # fmt: skip
    assert all(0 < p.resources < p.rlimit for p in res)


def test_inferred_claims_are_deterministic() -> None:
    """Resource counts of the inferred step and of the lemma are the same twice."""
    a, b = inferred_separation(3), inferred_separation(3)
    assert [p.resources for p in a] == [p.resources for p in b]
    c, d = inference_lemma(2), inference_lemma(2)
    assert [p.resources for p in c] == [p.resources for p in d]


def test_inferred_bad_k_is_rejected() -> None:
    with pytest.raises(ValueError, match="k must be"):
        inferred_separation(0)
    with pytest.raises(ValueError, match="k must be"):
        inferred_vacuity(True)  # type: ignore[arg-type]


def _inferred_violated(name: str, m: dict[str, Fraction], k: int) -> bool:
    """Whether the model breaks inferred assumption ``name`` (exact arithmetic; the
    allowances after the tick recomputed from the state before it)."""
    pairs = range(1, k + 1)
    if name == "I1":
        return any(
            (m[f"go_n{j}"] == 1 and m[f"lam_go_n{j}"] > m[f"hat0_{j}"])
            or (m["go_0"] == 1 and m["lam_go_0"] > m[f"hatj_{j}"])
            for j in pairs
        )
    if name == "I2":
        for j in pairs:
            went = m["go_0"] == 1 or m[f"go_n{j}"] == 1
            if not (went or m[f"anchored_{j}"] == 1):
                continue
            for a, side, other_hat in (("0", "0", f"hatj_{j}"), (f"n{j}", "j", f"hat0_{j}")):
                by_class = m[f"go_{a}"] == 1 if went else m[f"byclass{side}_{j}"] == 1
                allow = m[other_hat] if went else m[f"allow{side}_{j}"]
                if not by_class and m[f"m{side}_next_{j}"] > allow:
                    return True
        return False
    if name != "shield":
        return _graded_violated(name, m, k)

    def ok(a: str, pres: str, read: str, hat: str) -> bool:
        need = m["dist_thr"] + m["e"] + m[f"lam_go_{a}"] + m[hat]
        return m[pres] == 1 and m[read] >= need

    own_ok = all(ok("0", f"present0_{j}", f"read0_{j}", f"hat0_{j}") for j in pairs)
    nb_ok = all(m[f"go_n{j}"] == 0 or ok(f"n{j}", f"presentj_{j}", f"readj_{j}", f"hatj_{j}")
                for j in pairs)  # fmt: skip
    return (m["go_0"] == 1 and not own_ok) or not nb_ok


@pytest.mark.parametrize("k", [1, 3])
def test_inferred_assumptions_are_each_needed_and_can_all_hold(k: int) -> None:
    res = inferred_vacuity(k)
    together, dropped = res[0], res[1:]
    assert together.status == "sat"
    m, top, pairs = together.model, together.model["L"], range(1, k + 1)
    assert m["go_0"] == 1 and m["path_0"] > 0 and m["lam_go_0"] < top and m["e"] > 0
    # every bound below L_n, every reading below the graded rule's free range: only the
    # inference lets agent 0 go
    assert all(m[f"hat0_{j}"] < top for j in pairs)
    assert all(m[f"read0_{j}"] < m["dist_thr"] + m["e"] + m["lam_go_0"] + top for j in pairs)
    assert not any(_inferred_violated(n, m, k) for n in INFERRED_ASSUMPTIONS)
    assert [p.name for p in dropped] == [f"without {n}" for n in INFERRED_ASSUMPTIONS]
    for name, p in zip(INFERRED_ASSUMPTIONS, dropped, strict=True):
        assert p.status == "counterexample", p
        m = p.model
        assert any(m[f"r_next_{j}"] < m["dist_thr"] for j in pairs), name
        assert _inferred_violated(name, m, k), name
        others = [o for o in INFERRED_ASSUMPTIONS if o != name]
        assert not any(_inferred_violated(o, m, k) for o in others), (name, m)


# --- the inference lemma ---------------------------------------------------------------------


def _k_exact(z: Fraction, ell: list[Fraction], e: Fraction, thr: Fraction) -> int:
    """K(z): the smallest k in 0 .. n with #{c >= 1 : L_c <= z - e - dist_thr - L_k} <= k."""
    n = len(ell) - 1
    for k in range(n + 1):
        if sum(1 for c in range(1, n + 1) if ell[c] <= z - e - thr - ell[k]) <= k:
            return k
    raise AssertionError("k = n always qualifies")  # pragma: no cover


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_inference_lemma_holds_with_the_shift_and_fails_without(n: int) -> None:
    res = inference_lemma(n)
    assert [(p.name, p.status) for p in res] == [
        ("inference", "proved"), ("without the shift", "counterexample"),
        ("without the shift, e = 0", "proved"),
    ]  # fmt: skip
    assert all(0 < p.resources < p.rlimit and p.k == n for p in res)
    m = res[1].model  # re-checked in exact arithmetic, by the definition of K
    ell = [m[f"L_{i}"] for i in range(n + 1)]
    e, thr, c = m["e"], m["dist_thr"], m["c"]
    assert 0 <= ell[0] <= ell[1] and all(a < b for a, b in itertools.pairwise(ell[1:]))
    assert e > 0 and thr > 0
    assert abs(m["x"] - m["r"]) <= e and abs(m["y"] - m["r"]) <= e  # A1
    assert c.denominator == 1 and 1 <= c <= n
    assert m["h"] >= ell[_k_exact(m["y"], ell, e, thr)]  # j's bound on i, unshifted
    assert m["y"] - e >= thr + ell[int(c)] + m["h"]  # j goes with class c
    assert c > _k_exact(m["x"], ell, e, thr)  # beyond i's unshifted inference


def test_inference_lemma_rejects_bad_n() -> None:
    with pytest.raises(ValueError, match="n must be"):
        inference_lemma(0)


def _dyadic_params(
    rng: np.random.Generator,
) -> tuple[ShieldParams, list[Fraction], tuple[float, ...]]:
    """Inferred-rule parameters on a grid of 1/16 m (exact in floating point), ``L_0 .. L_n``
    as Fractions and the caps (m)."""
    n = int(rng.integers(1, 5))
    steps = np.cumsum(rng.integers(1, 6, size=n))  # L_1 < ... < L_n in sixteenths
    rest = int(rng.integers(0, steps[0] + 1))
    thr, e = int(rng.integers(1, 8)), int(rng.integers(0, 5))
    caps = tuple(0.05 * (i + 1) for i in range(n))
    p = ShieldParams(dist_thr=thr / 16, range_error=e / 16, caps=caps,
                     stop_lengths=tuple(float(s) / 16 for s in steps), memory=1, infer=True,
                     rest_length=rest / 16)  # fmt: skip
    return p, [Fraction(int(v), 16) for v in (rest, *steps)], caps


def test_neighbour_classes_is_k_of_the_shifted_reading() -> None:
    """neighbour_classes returns K(x + 2e) (exact reference above; NaN: class n), ties
    included (the grid makes readings land on class boundaries)."""
    rng = np.random.default_rng(20261215)
    ties = 0
    for _ in range(200):
        p, ell, _ = _dyadic_params(rng)
        e, thr = Fraction(p.range_error), Fraction(p.dist_thr)
        x = rng.integers(0, 64, size=(3, 5)) / 16
        x[rng.random(x.shape) < 0.1] = np.nan
        got = neighbour_classes(x, p)
        for (b, h), v in np.ndenumerate(x):
            if np.isnan(v):
                assert got[b, h] == len(ell) - 1
                continue
            z = Fraction(v) + 2 * e
            assert got[b, h] == _k_exact(z, ell, e, thr), (p, v)
            ties += any(c == z - e - thr - lk for c in ell[1:] for lk in ell)
    assert ties > 50


def test_the_inferred_rule_in_the_proof_is_the_shields() -> None:
    """shield_inferred lets an agent go with the largest class c with
    ``x - e >= dist_thr + L_c + hat`` (``hat = L_(K(x + 2e))``, the proof's rule), and the
    class it goes with is at most the neighbour's inference from any reading within 2e (I1,
    on the code)."""
    rng = np.random.default_rng(7)
    for _ in range(100):
        p, ell, caps = _dyadic_params(rng)
        e, thr, n = Fraction(p.range_error), Fraction(p.dist_thr), len(ell) - 1
        y = rng.integers(0, 80, size=20) / 16  # j's readings of its one neighbour i
        q, stopped, _, _ = shield_inferred(
            y[:, None], np.tile([caps[-1], 0.0, 0.0], (y.size, 1)),
            np.zeros((y.size, 0), int), np.zeros((y.size, 0, 1), int), p)  # fmt: skip
        for i, v in enumerate(y):
            hat = ell[_k_exact(Fraction(v) + 2 * e, ell, e, thr)]
            want = max([c for c in range(1, n + 1) if Fraction(v) - e >= thr + ell[c] + hat],
                       default=0)  # fmt: skip
            assert bool(stopped[i]) == (want == 0), (p, v)
            if want:
                assert np.linalg.norm(q[i]) == pytest.approx(caps[want - 1])
            # i reads x within 2e of y: its inference bounds the class j went with
            for d in range(-2 * int(16 * e), 2 * int(16 * e) + 1):
                x = Fraction(v) + Fraction(d, 16)
                if x >= 0:
                    seen = int(neighbour_classes(np.array([[float(x)]]), p)[0, 0])
                    assert want <= seen, (p, v, x)


# --- I1 and I2 on the code's bounds: the own-class cap, give_way and the escape -------------


class _Exact:
    """A lemma's model in exact arithmetic: the definitions of the shield's rule restated
    here (K by :func:`_k_exact`), independently of z3 and of the code."""

    def __init__(self, m: dict[str, Fraction], n: int) -> None:
        self.m, self.n = m, n
        self.ell = [m[f"L_{i}"] for i in range(n + 1)]
        self.caps = [m[f"s_{i}"] for i in range(1, n + 1)]
        self.e, self.thr, self.r, self.x, self.y = (m[k] for k in ("e", "dist_thr", "r", "x", "y"))
        self.t = self.thr + self.e + 2 * self.ell[1]

    def k(self, z: Fraction) -> int:
        return _k_exact(z, self.ell, self.e, self.thr)

    def ordered(self) -> bool:
        ell, caps, m = self.ell, self.caps, self.m
        return (self.thr > 0 and self.e >= 0 and 0 <= ell[0] <= ell[1]
                and all(a < b for a, b in itertools.pairwise(ell[1:])) and caps[0] > 0
                and all(a < b for a, b in itertools.pairwise(caps)) and m["R"] >= 0
                and m["g"] > 0 and m["s"] > 0)  # fmt: skip

    def a1(self) -> bool:
        return abs(self.x - self.r) <= self.e and abs(self.y - self.r) <= self.e

    def decision(self, cls: Fraction, read: Fraction, hat: Fraction) -> bool:
        """The rule of a drone held below T by the other (it gives way to it)."""
        n, e = self.n, self.e
        if cls.denominator != 1 or not 0 <= cls <= n:
            return False
        if not self.ell[self.k(read + 2 * e)] <= hat <= self.ell[n]:
            return False
        c = int(cls)
        return c == 0 or (read >= self.t and read - e >= self.thr + self.ell[c] + hat
                          and c <= self.k(read))  # fmt: skip

    def escape_class(self) -> int:
        return next((c for c in range(1, self.n + 1) if self.m["s"] <= self.caps[c - 1]),
                    self.n + 1)  # fmt: skip

    def record(self) -> int:
        """j's recorded class for i, as _inferred_window computes it with the escape on."""
        seen, yields = self.k(self.y + 2 * self.e), self.m["i_gives_way"] == 1
        if yields and self.y + 2 * self.e < self.t:
            return 0
        return max(seen, 1) if not yields and self.y < self.t else seen

    def escape(self, case: str) -> tuple[bool, dict[str, bool], dict[str, bool]]:
        """Fixed facts, side conditions and parts of :func:`escape_lemma`'s case."""
        m, e, thr, x, t = self.m, self.e, self.thr, self.x, self.t
        own, cls = m["g"] * m["s"] + m["R"], self.escape_class()
        short = m["s"] <= self.caps[0]
        if case == "a":
            fixed = m["i_gives_way"] == 0 and self.decision(m["c"], self.y, m["h"])
            conds = {"A1": self.a1(), "escape": x - e >= thr + own + m["R"],
                     "band": x + 2 * e < t, "short": short}  # fmt: skip
            parts = {"separation": self.r >= thr + own + m["R"], "j stands still": m["c"] == 0,
                     "j's record": self.record() >= cls}  # fmt: skip
        else:
            fixed = self.ell[0] <= m["hi"] <= self.ell[self.n]
            conds = {"A1": self.a1(), "escape": x - e >= thr + own + m["hi"],
                     "class 1": self.k(x) >= 1, "not held": m["i_gives_way"] == 0 or x >= t,
                     "short": short}  # fmt: skip
            parts = {"separation": self.r >= thr + own + m["hi"],
                     "i's class": cls <= self.k(x + 2 * e), "j's record": self.record() >= cls,
                     "j's inference": cls <= self.k(self.y + 2 * e)}  # fmt: skip
        return self.ordered() and fixed, conds, parts


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_cap_lemma_holds_and_the_cap_is_needed(n: int) -> None:
    res = cap_lemma(n)
    low_rest = "proved" if n == 1 else "counterexample"
    assert [(p.name, p.status) for p in res] == [
        ("cap", "proved"), ("without the cap", "counterexample"),
        ("without the cap, h >= L_0", low_rest),
    ]  # fmt: skip
    assert all(0 < p.resources < p.rlimit and p.k == n for p in res)
    for p, low in ((res[1], Fraction(0)), *([(res[2], None)] if n > 1 else [])):
        ex = _Exact(p.model, n)
        c, h = p.model["c"], p.model["h"]
        assert ex.ordered() and ex.a1()
        assert c.denominator == 1 and 1 <= c <= n
        assert (ex.ell[0] if low is None else low) <= h <= ex.ell[n]
        assert ex.y - ex.e >= ex.thr + ex.ell[int(c)] + h  # j goes with class c
        assert c > ex.k(ex.y)  # beyond the cap
        assert c > ex.k(ex.x + 2 * ex.e)  # and beyond i's inference


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_give_way_lemma_holds_in_both_directions_and_needs_the_shift(n: int) -> None:
    res = give_way_lemma(n)
    assert [(p.name, p.status) for p in res] == [
        ("give way", "proved"), ("held when it gives way", "proved"),
        ("without the shift", "counterexample"), ("without the shift, e = 0", "proved"),
    ]  # fmt: skip
    assert all(0 < p.resources < p.rlimit and p.k == n for p in res)
    ex = _Exact(res[2].model, n)  # i records 0 for j (x < T) while j goes
    assert ex.ordered() and ex.a1() and ex.e > 0
    assert ex.x < ex.t <= ex.x + 2 * ex.e  # the shifted test would not have recorded 0
    assert ex.decision(ex.m["c"], ex.y, ex.m["h"]) and ex.m["c"] >= 1 and ex.y >= ex.t


#: Which side conditions each part of the escape needs (dropping any other one still proves
#: it); the unshifted band test breaks exactly the parts that need the band.
_ESCAPE_NEEDS = {
    ("a", "separation"): {"A1", "escape"},
    ("a", "j stands still"): {"A1", "band"},
    ("a", "j's record"): {"short"},
    ("b", "separation"): {"A1", "escape"},
    ("b", "i's class"): {"class 1", "short"},
    ("b", "j's record"): {"A1", "not held", "short"},
    ("b", "j's inference"): {"A1", "class 1", "short"},
}


def _expected_escape(n: int) -> list[tuple[str, str]]:
    out = []
    for case, conds in ESCAPE_CONDITIONS.items():
        for part in ESCAPE_PARTS[case]:
            need = _ESCAPE_NEEDS[(case, part)]
            out.append((f"({case}) {part}", "proved"))
            out += [(f"({case}) {part} without {c}", "counterexample" if c in need else "proved")
                    for c in conds]  # fmt: skip
            if case == "a":
                status = "counterexample" if "band" in need else "proved"
                out.append((f"({case}) {part}, band without the shift", status))
    return [*out, ("escape bound within L_1", "proved"),
            ("escape bound within L_1 from the top bound",
             "proved" if n == 1 else "counterexample")]  # fmt: skip


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_escape_lemma_holds_and_each_side_condition_is_needed(n: int) -> None:
    res = escape_lemma(n)
    assert [(p.name, p.status) for p in res] == _expected_escape(n)
    assert all(0 < p.resources < p.rlimit and p.k == n for p in res)
    assert set(itertools.chain(*_ESCAPE_NEEDS.values())) == {
        c for conds in ESCAPE_CONDITIONS.values() for c in conds
    }  # every side condition is needed by some part
    for p in res[:-1]:
        if p.status != "counterexample":
            continue
        case, rest = p.name[1], p.name[4:]
        part = next(q for q in ESCAPE_PARTS[case] if rest.startswith(q))
        fixed, conds, parts = _Exact(p.model, n).escape(case)
        assert fixed and not parts[part], p.name
        if rest.endswith("band without the shift"):
            ex = _Exact(p.model, n)
            assert ex.x < ex.t and not conds["band"], p.name
            dropped = "band"
        else:
            dropped = rest.split(" without ")[1]
            assert not conds[dropped], p.name
        assert all(v for c, v in conds.items() if c != dropped), (p.name, conds)
    if n > 1:  # the escape's own bound above L_1 though ShieldParams accepts it
        ex = _Exact(res[-1].model, n)
        g, s, rest_ = ex.m["g"], ex.m["s"], ex.m["R"]
        assert ex.ordered() and s <= ex.caps[0] and g * ex.caps[0] + 2 * rest_ <= ex.ell[n]
        assert g * s + rest_ > ex.ell[1]


@pytest.mark.parametrize("n", [1, 2, 3])
def test_the_hearing_lemma_holds_and_needs_a6(n: int) -> None:
    """The unheard drones' charge: margin, cap and give-way proved; without A6 z3's
    counterexample puts the unheard drone closer than a heard one, and its numbers break
    the margin (checked here in exact arithmetic)."""
    res = {p.name: p for p in hearing_lemma(n)}
    assert [p.status for p in res.values()] == ["proved", "counterexample", "proved", "proved"]
    m = res["unheard margin without A6"].model
    x_a, x_b, r, e = m["x_a"], m["x_b"], m["r"], m["e"]
    assert max(x_a, x_b) - e > r and (m["d_a"] > r or m["d_b"] > r)


def test_lemmas_are_deterministic_and_reject_bad_n() -> None:
    for f in (cap_lemma, give_way_lemma, escape_lemma, hearing_lemma):
        a, b = f(2), f(2)
        assert [p.resources for p in a] == [p.resources for p in b]
        with pytest.raises(ValueError, match="n must be"):
            f(0)


def test_the_lemmas_record_and_decision_are_the_shields() -> None:
    """What the lemmas encode of the code is the code: with give_way and the escape on, the
    class shield_inferred records for a neighbour is :meth:`_Exact.record` (0 for one that
    gives way in the band, at least 1 for one this agent gives way to below T, else
    K(y + 2e)), and the class it goes with is the largest c with ``y - e >= dist_thr + L_c +
    hat`` and ``c <= K(y)``, 0 while held (readings on a grid of 1/16 m, exact in floats)."""
    rng = np.random.default_rng(20261216)
    held_seen = zeroed = 0
    for _ in range(100):
        base, ell, caps = _dyadic_params(rng)
        p = ShieldParams(dist_thr=base.dist_thr, range_error=base.range_error, caps=caps,
                         stop_lengths=base.stop_lengths, memory=2, infer=True,
                         rest_length=base.rest_length, give_way=True, escape_wait=2,
                         escape_rest=0.0, escape_gain=1.0)  # fmt: skip
        n = len(ell) - 1
        y = rng.integers(0, 80, size=24) / 16  # j's readings of its one neighbour i
        ahead = rng.random(y.size) < 0.5  # j gives way to i
        _, stopped, rec, seen = shield_inferred(
            y[:, None], np.tile([caps[-1], 0.0, 0.0], (y.size, 1)), np.zeros((y.size, 1), int),
            np.zeros((y.size, 1, 1), int), p, ahead[:, None])  # fmt: skip
        for b, v in enumerate(y):
            model = {f"L_{i}": ell[i] for i in range(n + 1)}
            model |= {f"s_{i + 1}": Fraction(1) for i in range(n)}
            model |= {"e": Fraction(p.range_error), "dist_thr": Fraction(p.dist_thr),
                      "r": Fraction(v), "x": Fraction(v), "y": Fraction(v),
                      "i_gives_way": Fraction(int(not ahead[b]))}  # fmt: skip
            ex = _Exact(model, n)
            want_rec = ex.record()
            assert seen[b, 0, 0] == want_rec, (p, v, ahead[b])
            held = bool(ahead[b]) and ex.y < ex.t
            hat = ell[want_rec]
            free = [c for c in range(1, n + 1)
                    if ex.y - ex.e >= ex.thr + ell[c] + hat and c <= ex.k(ex.y)]  # fmt: skip
            want = 0 if held else max(free, default=0)
            assert rec[b, -1] == want and bool(stopped[b]) == (want == 0), (p, v, ahead[b])
            held_seen += held and ex.k(ex.y + 2 * ex.e) == 0
            zeroed += (not ahead[b]) and ex.y + 2 * ex.e < ex.t and ex.k(ex.y + 2 * ex.e) > 0
    assert held_seen > 20 and zeroed > 20  # both give-way branches of the record were hit


def test_class_1_is_redundant_for_the_record_in_exact_arithmetic_only() -> None:
    """``(b) j's record without class 1`` is proved: with exact sums a neighbour read at
    ``y + 2e >= T`` has ``K(y + 2e) >= K(T) >= 1``. In floating point ``T`` (summed as
    ``dist_thr + e + 2 L_1``) can fall below K's class-1 threshold (summed as
    ``dist_thr + e + L_1 + L_0``) when ``L_0 = L_1``, so shield_escape's test ``K(x) >= 1``
    is what keeps the record >= 1 there (it is monotone in the rounded reading)."""
    assert {p.name: p.status for p in escape_lemma(1)}["(b) j's record without class 1"] == (
        "proved"
    )
    p = ShieldParams(dist_thr=0.28, range_error=0.0, caps=(0.05, 0.1), stop_lengths=(0.03, 0.13),
                     memory=2, infer=True, rest_length=0.03, give_way=True)  # fmt: skip
    t = p.give_way_range
    assert neighbour_classes(np.array([[t]]), p)[0, 0] == 0  # the code: K(T) = 0
    ell = [Fraction(v) for v in (0.03, 0.03, 0.13)]  # the parameters' exact values
    exact_t = Fraction(0.28) + 2 * ell[1]
    assert _k_exact(exact_t, ell, Fraction(0), Fraction(0.28)) == 1  # exactly: K(T) = 1
