"""Tests of analysis.formal.shield_proofs: the shield's induction and its vacuity checks, for
the binary and the graded rule.

Each counterexample is re-checked in exact rational arithmetic, independently of z3: it ends a
tick closer than dist_thr, and it breaks exactly the assumption that was left out.
"""

from __future__ import annotations

from fractions import Fraction

import pytest

from analysis.formal.shield_proofs import (
    ASSUMPTIONS,
    GRADED_ASSUMPTIONS,
    graded_separation,
    graded_vacuity,
    shield_separation,
    shield_vacuity,
)
from ephemeral.agent import ShieldParams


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
