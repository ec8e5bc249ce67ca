"""Tests of analysis.formal.deployed: the shield's numbers read from the configuration, the
claims at those numbers, and where the give-way and escape windows close.

The numbers are checked against the scenario's own figures written out by hand (the vehicle's
radius and the metrics' safety margin, the preset's stop lengths, 3 sigma of the range
noise), and the windows' edges against their closed forms derived by hand:
give-way ``2 e < L_1 - L_0``, escape case (a) ``e < L_1 - R``.
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import pytest

from analysis.engine.config import SimConfig, apply_overrides, load_scenario
from analysis.formal.deployed import (
    deployed_claims,
    deployed_shield_params,
    deployments,
    with_range_error,
)
from analysis.formal.shield_proofs import (
    ShieldValues,
    escape_window,
    give_way_window,
    inferred_separation,
)

F = Fraction
#: The closed-loop preset's stop lengths L_0 .. L_5, caps, R and g (ephemeral/presets.py,
#: the cf21 vehicle set), written out.
LENGTHS = (F("0.09"), F("0.12"), F("0.17"), F("0.23"), F("0.30"), F("0.38"))
CAPS = (F("0.05"), F("0.12"), F("0.20"), F("0.30"), F("0.42"))


def test_aerial_a_numbers_are_the_scenarios() -> None:
    v = deployed_shield_params(load_scenario("aerial-a"))
    # dist_thr = 2 r_drone + r_safety = 2 x 0.07 + 0.14; range.sigma = 0 in aerial-a.toml
    assert v.dist_thr == 2 * F("0.07") + F("0.14") == F(7, 25)
    assert v.range_error == 0
    assert v.lengths == LENGTHS and v.caps == CAPS
    assert (v.escape_rest, v.escape_gain) == (F("0.028"), F("0.887"))
    assert v.n_neighbours == 5 - 1  # flock.n_drones = 5


def test_default_error_bound_is_three_sigma_of_its_noise() -> None:
    cfg = SimConfig()
    v = deployed_shield_params(cfg)
    assert cfg.range.sigma == 0.1
    # the float 3 x 0.1 = 0.30000000000000004 exactly, not the decimal 0.3
    assert v.range_error == F(repr(3 * 0.1)) and v.range_error > F("0.3")
    assert float(v.range_error) == pytest.approx(0.3, abs=1e-15)


def test_a_change_of_the_config_flows_into_the_numbers() -> None:
    cfg = apply_overrides(SimConfig(), {"shield.range_error": 0.01, "flock.n_drones": 15,
                                        "shield.escape_rest": 0.03})  # fmt: skip
    v = deployed_shield_params(cfg)
    assert v.range_error == F(1, 100) and v.n_neighbours == 14 and v.escape_rest == F(3, 100)
    labels = [d.label for d in deployments()]
    assert labels == ["aerial-a", "default", "sigma=0.2", "sigma=0.3"]
    errors = [d.values.range_error for d in deployments()]
    assert errors == [0, F(repr(3 * 0.1)), F(repr(3 * 0.2)), F(repr(3 * 0.3))]
    # another source of the numbers (a shield that lowers range_error) changes every row
    lowered = deployments(lambda c: with_range_error(deployed_shield_params(c), F(1, 100)))
    assert {d.values.range_error for d in lowered} == {F(1, 100)}


def test_a_config_without_the_inferred_shield_is_refused() -> None:
    with pytest.raises(ValueError, match="shield off"):
        deployed_shield_params(apply_overrides(SimConfig(), {"shield.enabled": False}))
    with pytest.raises(ValueError, match="give_way"):
        deployed_shield_params(apply_overrides(SimConfig(), {
            "shield.give_way": False, "shield.escape_wait": None, "shield.escape_rest": None,
            "shield.escape_gain": None}))  # fmt: skip


def test_shield_values_are_validated() -> None:
    v = deployed_shield_params(load_scenario("aerial-a"))
    with pytest.raises(TypeError, match="Fraction"):
        dataclasses.replace(v, range_error=0.3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="one longer"):
        dataclasses.replace(v, caps=CAPS[:3])
    with pytest.raises(ValueError, match="n_neighbours"):
        dataclasses.replace(v, n_neighbours=0)
    with pytest.raises(ValueError, match="classes"):
        give_way_window(2, values=v)


@pytest.mark.parametrize("label", ["aerial-a", "default"])
def test_the_induction_is_proved_at_the_deployed_numbers(label: str) -> None:
    v = next(d.values for d in deployments() if d.label == label)
    res = inferred_separation(v.n_neighbours, values=v)
    assert [(p.name, p.status) for p in res] == [
        ("init", "proved"), ("step", "proved"), ("safe", "proved")]  # fmt: skip
    assert all(0 < p.resources < p.rlimit for p in res)


def _recheck_give_way(v: ShieldValues, m: dict[str, Fraction]) -> None:
    """The window's witness, in exact arithmetic: i goes with class c against j at L_0."""
    e, thr, ell = v.range_error, v.dist_thr, v.lengths
    x, y, r, c = m["x"], m["y"], m["r"], int(m["ci"])
    assert abs(x - r) <= e and abs(y - r) <= e
    assert x + 2 * e < thr + e + 2 * ell[1]  # j in the band: i charges it L_0
    assert 1 <= c <= v.n and x - e >= thr + ell[c] + ell[0]


def test_give_way_window_is_empty_at_the_default_and_open_without_noise() -> None:
    by_label = {d.label: d.values for d in deployments()}
    noiseless = give_way_window(5, values=by_label["aerial-a"])
    assert noiseless.status == "sat"
    _recheck_give_way(by_label["aerial-a"], noiseless.model)
    for label in ("default", "sigma=0.2", "sigma=0.3"):
        assert give_way_window(5, values=by_label[label]).status == "unsat", label


def test_give_way_window_closes_where_the_hand_derivation_says() -> None:
    v = deployed_shield_params(load_scenario("aerial-a"))
    edge = (v.lengths[1] - v.lengths[0]) / 2  # 2 e < L_1 - L_0: 0.015 m
    assert edge == F("0.015")
    inside = give_way_window(5, values=with_range_error(v, edge - F(1, 10**6)))
    assert inside.status == "sat"
    _recheck_give_way(with_range_error(v, edge - F(1, 10**6)), inside.model)
    assert give_way_window(5, values=with_range_error(v, edge)).status == "unsat"


def test_escape_window_a_closes_where_the_hand_derivation_says() -> None:
    v = deployed_shield_params(load_scenario("aerial-a"))
    edge = v.lengths[1] - v.escape_rest  # e < L_1 - R: 0.092 m
    assert edge == F("0.092")
    assert escape_window("a", 5, values=with_range_error(v, edge - F(1, 10**6))).status == "sat"
    assert escape_window("a", 5, values=with_range_error(v, edge)).status == "unsat"
    assert escape_window("a", 5, values=with_range_error(v, F("0.3"))).status == "unsat"
    # case (b) (a neighbour charged its window bound) has no upper edge in e
    assert escape_window("b", 5, values=with_range_error(v, F("0.9"))).status == "sat"


def test_deployed_claims_at_the_default() -> None:
    """At 0.3 m the lemmas still hold, the induction is not vacuous, and the give-way and
    escape (a) windows are empty: what the proof table reports."""
    v = deployed_shield_params(SimConfig())
    got = {(group, r.name): r.status for group, r in deployed_claims(v)}
    assert got[("induction", "step")] == "proved"
    assert got[("non-vacuity", "all hypotheses together")] == "sat"
    assert got[("non-vacuity", "give-way window")] == "unsat"
    assert got[("non-vacuity", "escape window (a)")] == "unsat"
    assert got[("non-vacuity", "escape window (b)")] == "sat"
    lemmas = {name: s for (group, name), s in got.items() if group == "lemmas"}
    assert len(lemmas) == 12 and set(lemmas.values()) == {"proved"}
    without = [s for (group, name), s in got.items() if name.startswith("without ")]
    assert len(without) == 7 and set(without) == {"counterexample"}
