"""Tests of the adversarial search space, its flight, its weights and its optimisers."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given, settings

from analysis.engine.config import SimConfig, apply_overrides, load_scenario
from analysis.studies.adversarial import (
    ADVERSARIAL,
    ADVERSARIAL_TAIL,
    AdversarialCase,
    AdversarialSpace,
    BudgetSpent,
    Dimension,
    _turn_at_nearest,
    case_from_vector,
    case_vector,
    core_errors,
    coverage,
    dimensions,
    initial_velocities,
    optimise,
    simulate_adversarial,
    spawn_gap,
    tail_log_weight,
)
from analysis.studies.falsify import read_counterexample, replay_counterexample, run_falsify

#: The planted violation's search: 20 flights of 10 s (about 10 s of wall time here).
PLANTED_BUDGET = 20
PLANTED_DURATION = 10.0

BASE = load_scenario("aerial-a")
DIST_THR = 0.28  # 2 r_drone + r_safety of aerial-a (0.07 + 0.07 + 0.14), seed Eq. 23


def _case(**kw: object) -> AdversarialCase:
    d: dict[str, object] = dict(
             n_drones=2, gap_excess=0.0, speed_frac=0.0, heading=0.0, elevation=0.0,
             n_adversaries=0, bias=0.0, spread=0.0, ramp=0.0, ramp_period=4.0, burst=0.0,
             burst_period=2.0, burst_duty=0.0, range_error=0.1)
    d.update(kw)
    return AdversarialCase(**d)  # type: ignore[arg-type]


def _unit_vectors(space: AdversarialSpace) -> st.SearchStrategy[list[float]]:
    dims = dimensions(space)
    # beyond the box on purpose: the map must clip
    return st.lists(st.floats(-0.5, 1.5), min_size=len(dims), max_size=len(dims)).map(
        lambda u: [d.lo + ui * (d.hi - d.lo) for d, ui in zip(dims, u, strict=True)]
    )


@settings(max_examples=60, deadline=None)
@given(x=_unit_vectors(ADVERSARIAL_TAIL), t=st.floats(0.0, 120.0))
def test_every_case_of_the_space_respects_its_documented_bounds(x: list[float], t: float) -> None:
    space = ADVERSARIAL_TAIL
    case = case_from_vector(x, space)
    for d, v in zip(dimensions(space), case_vector(case, space), strict=True):
        assert d.lo - 1e-9 <= v <= d.hi + 1e-9, d.name
        k = (v - d.lo) / d.step
        assert abs(k - round(k)) < 1e-6, d.name  # on the grid
    assert case.n_adversaries <= case.n_drones
    # spawn: every pair at least the allowed gap apart, which is above dist_thr
    pos = case.spawn(BASE)
    gaps = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.diag(np.full(len(pos), np.inf))
    speed = case.speed(BASE)
    need = 0.35 if speed == 0 else DIST_THR + 0.1 + 2 * (speed * 0.058 + 0.18 * speed / 0.4)
    assert gaps.min() >= need - 1e-3 > DIST_THR
    # initial speeds at most the shield's speed limit, all equal to the case's
    v = initial_velocities(pos, speed, case.heading, case.elevation)
    assert np.allclose(np.linalg.norm(v, axis=1), speed) and speed <= 0.4 + 1e-12
    # the deterministic errors within A1's bound
    others = np.array([[j for j in range(case.n_drones) if j != i] for i in range(case.n_drones)])
    pairs = np.minimum(np.arange(case.n_drones)[:, None], others) * case.n_drones + np.maximum(
        np.arange(case.n_drones)[:, None], others)
    err = core_errors(t, pairs, case)
    assert np.all(np.abs(err) <= case.range_error + 1e-12)
    # two-way ranging: i's error on j is j's error on i
    e_ij = {(i, int(j)): float(err[i, k]) for i in range(case.n_drones)
            for k, j in enumerate(others[i])}
    assert all(math.isclose(e_ij[i, j], e_ij[j, i]) for (i, j) in e_ij)


def test_the_space_rejects_bad_bounds() -> None:
    with pytest.raises(ValueError, match="speed_frac_max must be in"):
        AdversarialSpace(speed_frac_max=1.5)
    with pytest.raises(ValueError, match="range_error must be"):
        AdversarialSpace(range_error=0.0)
    with pytest.raises(ValueError, match="tail_prob_max must be in"):
        AdversarialSpace(tail_prob_max=1.0)
    with pytest.raises(ValueError, match="n_adversaries must be in"):
        _case(n_adversaries=3)
    with pytest.raises(ValueError, match="x must have"):
        case_from_vector([1.0], ADVERSARIAL)


def test_spawn_gap_by_hand() -> None:
    # at 0.4 m/s: one tick (29 physics steps of 2 ms at 17 Hz: 0.058 s) at 0.4 m/s plus the
    # braking 0.18 m, twice, over dist_thr 0.28 m and the bound 0.05 m
    assert spawn_gap(SimConfig(), 0.4, 0.05) == pytest.approx(0.28 + 0.05 + 2 * (0.0232 + 0.18))
    # half the speed: half of both terms
    assert spawn_gap(SimConfig(), 0.2, 0.05) == pytest.approx(0.28 + 0.05 + (0.0232 + 0.18))
    assert spawn_gap(SimConfig(), 0.0, 0.05, rest_gap=0.31) == 0.31


def test_initial_velocities_converge_disperse_and_tilt() -> None:
    pos = np.array([[-1.0, 0.0, 3.0], [1.0, 0.0, 3.0]])
    v = initial_velocities(pos, 0.4, 0.0, 0.0)
    assert np.allclose(v, [[0.4, 0, 0], [-0.4, 0, 0]])  # head-on
    assert np.allclose(initial_velocities(pos, 0.4, 180.0, 0.0), -v, atol=1e-12)
    up = initial_velocities(pos, 0.4, 90.0, 30.0)
    assert np.allclose(up[:, 2], 0.2) and np.allclose(up[0, :2], [0.0, 0.4 * math.cos(math.pi / 6)])


def test_core_errors_by_hand() -> None:
    pairs = np.array([[0]])  # pair 0: offset u = cos 0 = 1, phase f = 0
    c = _case(bias=0.2, spread=0.1, ramp=0.5, ramp_period=4.0, burst=-0.3, burst_period=2.0,
              burst_duty=0.25)
    # t = 1 s: saw = 2 frac(1/4) - 1 = -0.5; burst frac(1/2) = 0.5 >= 0.25: off
    assert core_errors(1.0, pairs, c)[0, 0] == pytest.approx(0.1 * (0.2 + 0.1 - 0.25))
    # t = 0.2 s: saw = 2 (0.05) - 1 = -0.9; burst frac(0.1) < 0.25: on
    assert core_errors(0.2, pairs, c)[0, 0] == pytest.approx(0.1 * (0.2 + 0.1 - 0.45 - 0.3))
    # clipped to the bound
    assert core_errors(0.0, pairs, _case(bias=1.0, burst=1.0, burst_duty=1.0))[0, 0] == 0.1


def test_tail_weights_by_hand() -> None:
    assert math.exp(tail_log_weight(1, 2, 0.1, 0.5)) == pytest.approx(0.1 / 0.5 * 0.9 / 0.5)
    assert math.exp(tail_log_weight(0, 3, 0.1, 0.0)) == pytest.approx(0.9**3)
    # unbiased: the weights average to 1 under the proposal (binomial sum, n = 6)
    p, q, n = 0.00135, 0.02, 6
    mean = sum(math.comb(n, k) * q**k * (1 - q) ** (n - k) * math.exp(tail_log_weight(k, n, p, q))
               for k in range(n + 1))
    assert mean == pytest.approx(1.0, rel=1e-12)
    with pytest.raises(ValueError, match="cannot come from"):
        tail_log_weight(1, 3, 0.1, 0.0)
    with pytest.raises(ValueError, match="0 <= k <= n"):
        tail_log_weight(4, 3, 0.1, 0.2)


def test_a_flight_records_its_readings_and_weight() -> None:
    c = _case(speed_frac=0.5, tail_prob=0.05, tail_z=3.0, gap_excess=0.5, seed=3)
    cfg = apply_overrides(BASE, c.overrides(BASE, 3.0))
    flight = simulate_adversarial(cfg, c)
    # 3 s of 0.058 s ticks (29 physics steps of 2 ms) = 52 ticks, two drones, one neighbour
    # reading each: 104 readings
    assert flight.readings == 104
    assert 0 < flight.tail_readings < 104  # 5 % of 104: P(0) = 0.005
    p = 0.0013498980316301  # P(Z > 3), by table
    k, n = flight.tail_readings, 104
    hand = k * math.log10(p / 0.05) + (n - k) * math.log10((1 - p) / 0.95)
    assert flight.log10_weight == pytest.approx(hand, rel=1e-9)
    assert flight.max_core_error <= 0.1
    # spawned in motion: still at the last hover sample, flying head-on (0.2 m/s along x,
    # drone 0 at -x) one tick after the switch-on
    i0 = int(np.searchsorted(flight.run.times, 0.0))
    assert np.abs(flight.run.velocities[0, i0]).max() < 1e-9
    vx = flight.run.velocities[0, i0 + 1, :, 0]
    assert vx[0] > 0.1 and vx[1] < -0.1
    again = simulate_adversarial(cfg, c)  # same seed, same flight
    assert again.tail_readings == k
    assert np.array_equal(again.run.positions, flight.run.positions)


def test_an_adversary_turns_at_its_nearest_neighbour_keeping_the_length() -> None:
    from ephemeral.agent.state import AgentDecision

    pos = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 3.0, 0]])
    q = np.array([[0.0, 0.1, 0.0], [0.0, 0.0, 0.05], [0.02, 0.0, 0.0]])
    z = np.zeros(3, dtype=bool)
    dec = AgentDecision(q, z, np.zeros(3, dtype=np.intp), z, z, np.zeros(3), ~z, None)
    out = _turn_at_nearest(dec, pos, np.array([True, True, False])).setpoint
    assert np.allclose(out, [[0.1, 0, 0], [-0.05, 0, 0], [0.02, 0, 0]])


def _trace(method: str, seed: int, budget: int = 25) -> list[tuple[float, ...]]:
    dims = [Dimension("a", "m", -1.0, 2.0, 0.01, ""), Dimension("b", "1", 0.0, 1.0, 0.01, "")]
    seen: list[tuple[float, ...]] = []

    def f(x: np.ndarray) -> float:
        if len(seen) >= budget:
            raise BudgetSpent
        seen.append(tuple(float(v) for v in x))
        return float((x[0] - 1.2) ** 2 + (x[1] - 0.3) ** 2)

    optimise(f, dims, method, budget=budget, rng=np.random.default_rng(seed))
    return seen


@pytest.mark.parametrize("method", ["de", "anneal"])
def test_the_optimisers_are_reproducible_and_stay_in_the_box(method: str) -> None:
    a, b, c = _trace(method, 5), _trace(method, 5), _trace(method, 6)
    assert a == b and a != c and len(a) == 25
    assert all(-1.0 <= x <= 2.0 and 0.0 <= y <= 1.0 for x, y in a)
    # it searches: the best of 25 is closer to the minimum (1.2, 0.3) than the first point
    dist = [math.hypot(x - 1.2, y - 0.3) for x, y in a]
    assert min(dist) < dist[0]


def test_coverage_by_hand() -> None:
    dims = [Dimension("a", "m", 0.0, 1.0, 0.01, ""), Dimension("b", "s", 0.0, 2.0, 0.01, ""),
            Dimension("n", "drones", 2, 3, 1, "")]
    cov = coverage([[0.0, 0.0, 2], [0.1, 2.0, 3], [0.95, 1.0, 3]], dims)
    a, b, n = cov["per_dimension"]
    assert (a["tried_min"], a["tried_max"], a["cells_visited"]) == (0.0, 0.95, 3)  # cells 0, 1, 9
    assert b["range_share"] == 1.0 and b["cells_visited"] == 3
    assert n["cells"] == 2 and n["cells_visited"] == 2  # two values: two cells
    # halves: (0,0,0), (0,1,1), (1,1,1): three of 8
    assert cov["halves"] == {"cells": 3, "share": 3 / 8}
    # 4x4 cells per pair: (a,b) 3, (a,n) 3, (b,n) 3 of 16
    assert cov["pairs_4x4"] == pytest.approx(3 / 16)


def test_the_global_search_is_reproducible_and_covers_the_box(tmp_path: Path) -> None:
    runs = [run_falsify("safety", budget=3, out_dir=tmp_path / str(i), progress=False,
                        duration=2.0, seed=4,
                        space=dataclasses.replace(ADVERSARIAL, optimiser="de"))
            for i in range(2)]
    a, b = runs
    assert a["best_case"] == b["best_case"] and a["best_robustness"] == b["best_robustness"]
    assert a["evaluated"] == 3 and a["optimiser"] == "de"
    rows = [json.loads(line) for line in (tmp_path / "0" / "evaluations.jsonl").open()]
    assert [r["robustness"] for r in rows] == [
        json.loads(line)["robustness"] for line in (tmp_path / "1" / "evaluations.jsonl").open()]
    # the best robustness is the smallest of the rows, and its margin is the spawn's
    assert a["best_robustness"] == min(r["robustness"] for r in rows)
    assert all(r["spawn_margin"] > 0 for r in rows)
    # the search's score: the robustness as a share of the spawn margin, the lowest reported
    assert a["best_score"] == pytest.approx(min(r["robustness"] / r["spawn_margin"] for r in rows))
    assert (a["best_score_robustness"] / a["best_score_spawn_margin"]) == pytest.approx(
        a["best_score"])
    assert a["coverage"]["evaluated"] == 3
    assert {d["name"] for d in a["coverage"]["per_dimension"]} == {
        d.name for d in dimensions(ADVERSARIAL)}


def test_a_global_optimiser_needs_the_adversarial_space(tmp_path: Path) -> None:
    from analysis.cli import main

    out = tmp_path / "o"
    code = main(["falsify", "--spec", "safety", "--budget", "1", "--optimiser", "de",
                 "--out", str(out), "--no-progress"])  # fmt: skip
    assert code != 0
    with pytest.raises(ValueError, match="optimiser must be one of"):
        dataclasses.replace(ADVERSARIAL, optimiser="grid")
    assert not out.exists() or not any(out.iterdir())


def test_a_planted_violation_is_found_by_a_small_budget(tmp_path: Path) -> None:
    """Every reading 0.45 m long against a bound of 0.1 m (A1 broken): found and replayed."""
    out = run_falsify("safety", budget=PLANTED_BUDGET, out_dir=tmp_path, progress=False,
                      duration=PLANTED_DURATION, seed=41, space=ADVERSARIAL,
                      overrides={"range.bias": 0.45})
    assert out["violations"] >= 1 and out["best_robustness"] < 0
    cx_file = tmp_path / out["counterexamples"][0]["file"]
    cx = read_counterexample(cx_file)
    assert cx.adversary is not None and cx.config.range.bias == 0.45
    assert replay_counterexample(cx_file) == pytest.approx(cx.robustness, abs=1e-12)
    # the same flight with its bound holding again (no bias) keeps dist_thr
    assert replay_counterexample(cx_file, {"range.bias": 0.0}) > 0




def test_the_cli_runs_the_adversarial_space_with_a_global_optimiser(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from analysis.cli import main

    out = tmp_path / "cli"
    args = ["falsify", "--spec", "safety", "--space", "adversarial-tail", "--optimiser",
            "anneal", "--budget", "2", "--duration", "2", "--seed", "3", "--no-progress",
            "--out", str(out)]
    assert main(args) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["optimiser"] == "anneal" and result["evaluated"] == 2
    assert "tail_prob" in {d["name"] for d in result["dimensions"]}
    rows = [json.loads(line) for line in (out / "evaluations.jsonl").open()]
    # a tail space records each flight's weight: log10 of the hand formula from its counts
    p = 0.0013498980316301
    for r in rows:
        k, n, q = r["tail_readings"], r["readings"], r["case"]["tail_prob"]
        hand = n * math.log10(1 - p) if q == 0 else (
            k * math.log10(p / q) + (n - k) * math.log10((1 - p) / (1 - q)))
        assert r["log10_weight"] == pytest.approx(hand, rel=1e-9, abs=1e-12)


def test_a_tail_space_weighs_a_case_without_tail_draws_by_the_chance_of_none(
    tmp_path: Path,
) -> None:
    """The first Hypothesis example is the smallest case, proposal q = 0: no reading is drawn
    in the tail, and the weight is the model's probability of that, (1 - p)^n."""
    run_falsify("safety", budget=1, out_dir=tmp_path / "tail", progress=False, duration=2.0,
                space=ADVERSARIAL_TAIL)
    run_falsify("safety", budget=1, out_dir=tmp_path / "plain", progress=False, duration=2.0,
                space=ADVERSARIAL)
    (tail,) = [json.loads(line) for line in (tmp_path / "tail" / "evaluations.jsonl").open()]
    (plain,) = [json.loads(line) for line in (tmp_path / "plain" / "evaluations.jsonl").open()]
    assert tail["case"]["tail_prob"] == 0 and tail["tail_readings"] == 0
    p = 0.0013498980316301  # P(Z > 3)
    assert tail["log10_weight"] == pytest.approx(tail["readings"] * math.log10(1 - p))
    assert plain["log10_weight"] == 0.0  # the plain space does not model the tail
