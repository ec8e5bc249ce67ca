"""The shield in closed-loop flight: its assumptions hold in the runs, and the study pairs seeds.

Assumptions of :mod:`ephemeral.shield` checked on the nonlinear closed loop (capped
variant of :data:`analysis.studies.shield_cost.VARIANTS`, noiseless AERIAL-A scene, 9 drones):
A1 (reading error within ``range_error`` = 0: the scene's range model has no noise, bias,
outliers or dropouts), A2 (speed within ``speed_limit`` and path after a non-zero set-point
within ``stop_length``), A3 (at rest at the switch-on, pairs apart by at least dist_thr) and the
conclusion (no sample below dist_thr, no contact). The graded variants: A2g per own class
(the path after a move within that class's stop length) and the conclusion.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from configs import sim_config

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import FlockRun, contact_summary
from analysis.studies.shield_cost import (
    BRAKE,
    GRADED,
    GRADED_RESET,
    INFERRED,
    VARIANTS,
    escape_excess,
    longest_stop_path,
    rest_path,
    shield_cost,
    stop_paths_by_class,
    summarise,
)
from dynamics.brake import brake_paths, directions26
from dynamics.control_design import escape_bounds, graded_stop_lengths, velocity_peak_gain
from dynamics.params import LLCParams

SEEDS = [0, 1, 2]
TICK = 0.058  # s, the scenes' decision tick (29 sub-steps at 500 Hz)


@pytest.fixture(scope="module")
def shielded():  # type: ignore[no-untyped-def]
    over = {"flock.n_drones": 9, "timing.duration": 30.0, "shield.range_error": 0.0,
            **VARIANTS["capped"]}  # fmt: skip
    cfg = sim_config(over, "aerial-a")
    return cfg, simulate(cfg, seeds=SEEDS)


def test_assumed_bounds_hold_in_flight(shielded) -> None:  # type: ignore[no-untyped-def]
    cfg, run = shielded
    shield = cfg.agent_policy().shield
    assert shield is not None
    rng = cfg.range
    # A1: exact readings, so an error bound of 0 m holds
    assert (rng.sigma, rng.bias, rng.scale_bias, rng.outlier_prob, rng.dropout_prob) == (
        0.0, 0.0, 0.0, 0.0, 0.0,
    )  # fmt: skip
    after = run.times >= 0.0
    speed = np.linalg.norm(run.velocities[:, after], axis=-1)
    assert speed.max() <= shield.speed_limit  # A2, speed
    for r in range(len(SEEDS)):
        assert longest_stop_path(run, r) <= shield.stop_length  # A2, path
    at_switch = int(np.flatnonzero(after)[0])
    assert np.linalg.norm(run.velocities[:, at_switch], axis=-1).max() < 1e-6  # A3, rest
    assert run.min_distance[:, at_switch].min() >= shield.dist_thr  # A3, apart


def test_no_pair_closer_than_dist_thr(shielded) -> None:  # type: ignore[no-untyped-def]
    cfg, run = shielded
    after = run.times >= 0.0
    assert run.min_distance[:, after].min() >= cfg.agent_policy().shield.dist_thr
    for r in range(len(SEEDS)):
        c = contact_summary(run.times, run.positions[r], cfg.vehicle.r_drone,
                            run.min_distance[r])  # fmt: skip
        assert c["n_contacts"] == 0


def test_longest_stop_path_counts_the_path_after_a_move(shielded) -> None:  # type: ignore[no-untyped-def]
    """An independent count, drone by drone: path summed from each move to the next."""
    _, run = shielded
    after = run.times >= 0.0
    worst = 0.0
    for i in range(run.positions.shape[2]):
        pos = run.positions[1][after][:, i]
        moving = np.any(run.setpoints[1][after][:, i] != 0.0, axis=-1)
        path, started = 0.0, False
        for t in range(len(pos) - 1):
            if moving[t]:
                path, started = 0.0, True
            path += float(np.linalg.norm(pos[t + 1] - pos[t]))
            if started:
                worst = max(worst, path)
    assert worst > 0.0
    assert longest_stop_path(run, 1) == pytest.approx(worst, rel=1e-9)


def test_study_pairs_the_seeds_and_reports_differences() -> None:
    variants = {"off": VARIANTS["off"], "capped": VARIANTS["capped"]}
    rows = shield_cost("aerial-a", [3, 4], n_drones=5, duration=20.0, variants=variants)
    assert [r["seed"] for r in rows["off"]] == [r["seed"] for r in rows["capped"]] == [3, 4]
    s = summarise(rows)
    assert "paired_diff_ci95" in s["capped"]["min_distance"]
    assert "paired_diff_ci95" not in s["off"]["min_distance"]
    lo, hi = s["capped"]["max_speed"]["ci95"]
    assert lo <= s["capped"]["max_speed"]["mean"] <= hi


def test_summary_pairs_against_a_second_reference() -> None:
    """``also``: the paired difference against another variant, from the rows themselves."""
    rows = {name: [{"seed": float(k), "min_distance": v} for k, v in enumerate(vals)]
            for name, vals in (("off", [0.5, 0.6, 0.7]), ("a", [0.7, 0.9, 0.8]),
                               ("b", [0.8, 1.0, 1.0]))}  # fmt: skip
    s = summarise(rows, also=("a",))
    lo, hi = s["b"]["min_distance"]["paired_diff_vs_a_ci95"]
    assert lo < 0.1 + 0.1 / 3 < hi  # mean of 0.1, 0.1, 0.2
    assert hi - lo == pytest.approx(2 * 4.302653 * (0.1 / 3**0.5) / 3**0.5, rel=1e-5)
    assert "paired_diff_vs_a_ci95" not in s["a"]["min_distance"]
    assert "paired_diff_vs_a_ci95" in s["off"]["min_distance"]


def _graded_run(name: str):  # type: ignore[no-untyped-def]
    over = {"flock.n_drones": 9, "timing.duration": 30.0, "shield.range_error": 0.0,
            **VARIANTS[name]}  # fmt: skip
    cfg = sim_config(over, "aerial-a")
    return cfg, simulate(cfg, seeds=SEEDS)


@pytest.mark.parametrize("name", [g[0] for g in (*GRADED, *GRADED_RESET)])
def test_graded_variants_hold_a2g_per_class_in_flight(name: str) -> None:
    cfg, run = _graded_run(name)
    shield = cfg.agent_policy().shield
    assert shield is not None and shield.caps is not None and shield.stop_lengths is not None
    after = run.times >= 0.0
    for r in range(len(SEEDS)):
        paths = stop_paths_by_class(run, r, shield.caps, shield.memory)
        assert np.all(paths <= np.asarray(shield.stop_lengths))  # A2g, per own class
    assert run.min_distance[:, after].min() >= shield.dist_thr
    lengths = np.linalg.norm(run.setpoints[:, after], axis=-1)
    assert lengths.max() <= shield.caps[-1] * (1 + 1e-9)  # the top cap holds


@pytest.mark.slow
def test_graded_stop_lengths_are_the_linear_bound_rounded_up() -> None:
    """Each graded variant's stop lengths are at least the linear model's at its memory."""
    for name, caps, lengths in GRADED:
        memory = VARIANTS[name]["shield.memory"] if len(caps) > 1 else 1
        ell = graded_stop_lengths(caps, memory)
        assert np.all(np.asarray(lengths) >= ell), name
        assert np.all(np.asarray(lengths) <= ell + 0.01), name


@pytest.mark.slow
def test_reset_variants_stop_lengths_are_the_reset_bound_rounded_up() -> None:
    """The variants with ``reset_on_stop`` use the bound with the reset (below the plain one)."""
    for name, caps, lengths in GRADED_RESET:
        assert VARIANTS[name]["shield.reset_on_stop"] is True
        ell = graded_stop_lengths(caps, VARIANTS[name]["shield.memory"], reset_on_stop=True)
        assert np.all(np.asarray(lengths) >= ell), name
        assert np.all(np.asarray(lengths) <= ell + 0.01), name


def _independent_stop_paths(run, r: int, caps: tuple[float, ...], memory: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Per drone, tick by tick: the own class from the last ``memory`` set-point lengths, the
    path summed from each move to the next; the worst path per own class."""
    after = run.times >= 0.0
    worst = np.zeros(len(caps))
    for i in range(run.positions.shape[2]):
        pos = run.positions[r][after][:, i]
        norm = np.linalg.norm(run.setpoints[r][after][:, i], axis=-1)
        cls = [0 if x == 0.0 else 1 + sum(x > c * (1 + 1e-9) for c in caps) for x in norm]
        path, own = 0.0, 0
        for t in range(len(pos) - 1):
            if norm[t] > 0.0:
                path, own = 0.0, max(cls[max(0, t - memory + 1) : t + 1])
            path += float(np.linalg.norm(pos[t + 1] - pos[t]))
            if own:
                worst[own - 1] = max(worst[own - 1], path)
    return worst


def _constructed_run(setpoint_norms: np.ndarray, steps: np.ndarray, hover: int = 3):  # type: ignore[no-untyped-def]
    """A FlockRun of drones flying along x: ``setpoint_norms`` (T, N) set-point lengths and
    ``steps`` (T - 1, N) path lengths per tick after the switch, ``hover`` ticks before it
    (set-points there are non-zero, and must not count)."""
    t_after, n = setpoint_norms.shape
    times = np.arange(-hover, t_after) * TICK
    x = np.concatenate([np.zeros((hover + 1, n)), np.cumsum(steps, axis=0)])
    pos = np.zeros((1, times.size, n, 3))
    pos[0, :, :, 0] = x
    pos[0, :, :, 1] = np.arange(n) * 2.0
    sp = np.zeros_like(pos)
    sp[0, :hover, :, 0] = 0.5  # before the switch: ignored
    sp[0, hover:, :, 0] = setpoint_norms
    return FlockRun(
        times=times, positions=pos, velocities=np.zeros_like(pos), setpoints=sp,
        explored=np.zeros((1, times.size, n), bool), ready=np.ones((1, times.size, n), bool),
        min_distance=np.full((1, times.size), 2.0), radius=np.ones((1, times.size)),
        centroid_error=np.zeros((1, times.size)), targets=np.zeros((times.size, 3)),
        seeds=[0], config={}, dist_thr=0.28, radius_thr=3.0,
    )  # fmt: skip


def test_stop_paths_by_class_counts_each_move_under_its_own_class() -> None:
    """A flight built to hold moves of both classes (caps 0.05 / 0.15 m, memory 3): the worst
    paths per own class, solved by hand, equal both the function's and an independent count.

    Drone 0: a class-1 move at tick 0, then rest until a class-2 move at tick 4, then rest to
    the end. Drone 1: a class-2 move (at the cap, within its 1e-9 tolerance), a class-1 move at
    tick 2 that is still own class 2 (the class-2 move is inside the memory), and a class-1
    move at tick 6 that is own class 1 again.
    """
    caps, memory = (0.05, 0.15), 3
    norms = np.zeros((10, 2))
    norms[[0, 4], 0] = (0.04, 0.10)
    norms[[0, 2, 6], 1] = (0.15 * (1 + 1e-10), 0.03, 0.05)
    steps = np.column_stack([np.linspace(0.01, 0.09, 9), np.full(9, 0.02)])
    run = _constructed_run(norms, steps)
    # by hand: drone 0 class 1 = steps 0..3, class 2 = steps 4..8; drone 1 class 2 = steps
    # 0..1 then 2..5 (own class 2 at tick 2), class 1 = steps 6..8
    by_hand = np.array([max(steps[:4, 0].sum(), steps[6:, 1].sum()),
                        max(steps[4:, 0].sum(), steps[2:6, 1].sum())])  # fmt: skip
    np.testing.assert_allclose(stop_paths_by_class(run, 0, caps, memory), by_hand, rtol=1e-12)
    np.testing.assert_allclose(_independent_stop_paths(run, 0, caps, memory), by_hand,
                               rtol=1e-12)  # fmt: skip
    # one class is the plain longest path after a move
    single = stop_paths_by_class(run, 0, (1.0,), 1)
    assert single[0] == pytest.approx(longest_stop_path(run, 0), rel=1e-12)
    assert single[0] == pytest.approx(max(by_hand), rel=1e-12)


def test_stop_paths_by_class_agree_with_the_independent_count_in_flight() -> None:
    """The same two counts on the nonlinear closed loop (graded15, 9 drones): equal, whichever
    classes the flight happens to contain."""
    _, run = _graded_run("graded15")
    caps, memory = (0.05, 0.15), int(VARIANTS["graded15"]["shield.memory"])
    worst = _independent_stop_paths(run, 0, caps, memory)
    assert worst.max() > 0.0
    np.testing.assert_allclose(stop_paths_by_class(run, 0, caps, memory), worst, rtol=1e-9)


def _brake_stop_paths(cap: float, speed: float, steady: bool) -> np.ndarray:
    """Nonlinear stop paths of the brake variant with ``cap`` from speeds 0.3 m/s .. ``speed``
    in 26 directions (120 s): the path from the last go tick (set-point ``cap`` along, against
    or none) until rest; and (steady flight only) the plain brake plus the go tick's bound."""
    d = directions26()
    speeds = np.arange(0.3, speed + 1e-9, 0.1)
    v = np.concatenate([s * d for s in speeds])
    dirs = np.concatenate([d] * len(speeds))
    out = [brake_paths(v, seconds=120.0, steady=steady)[0]]
    for sign in (1.0, -1.0):
        out.append(brake_paths(v, go_W=sign * cap * dirs, seconds=120.0, steady=steady)[0])
    return np.concatenate(out)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "cap", "speed", "braking"), BRAKE)
def test_brake_variants_stop_lengths_bound_the_nonlinear_stop_from_steady_flight(
    name: str, cap: float, speed: float, braking: float
) -> None:
    """A2 with the brake: from steady flight at any speed up to the variant's speed limit, the
    path since the last go (one tick at the cap along, against, or no go tick) is within
    ``speed_limit tick + braking_distance``, and not vacuously (at least 0.3 of it)."""
    v = VARIANTS[name]
    assert v["shield.brake_on_stop"] is True and v["shield.max_step"] == cap
    assert v["shield.speed_limit"] == speed and v["shield.braking_distance"] == braking
    gain = max(velocity_peak_gain(axis="x"), velocity_peak_gain(axis="z"))
    assert gain * LLCParams().kp_pos * (cap + speed * TICK) <= speed  # the cap's speed bound
    stop = speed * TICK + braking
    paths = _brake_stop_paths(cap, speed, steady=True)
    assert paths.max() <= stop, name
    assert paths.max() >= 0.3 * stop, name


@pytest.mark.xfail(strict=True, reason=(
    "from the level state with zero integrators (the linear model's start) the brake flies "
    "further than from steady flight: brake15 0.180 m from 0.4 m/s (direction "
    "(-1, -1, 0)/sqrt(2)) plus the tick's 0.023 m against the stop length 0.153 m; "
    "papers/shield_design.md Section 2"
))
def test_brake15_stop_length_bounds_the_stop_from_a_level_start() -> None:
    paths = _brake_stop_paths(0.15, 0.4, steady=False)
    assert paths.max() <= 0.4 * TICK + 0.13


def test_brake_variant_holds_a2_and_separation_in_flight() -> None:
    """brake15 on AERIAL-A with 15 drones (noiseless, seeds 0-2, 30 s): the fastest drone is
    within the speed limit, the longest path after a move within the stop length, no pair
    below dist_thr and no contact; and the shield did stop agents."""
    rows = shield_cost("aerial-a", SEEDS, n_drones=15, duration=30.0,
                       variants={"brake15": VARIANTS["brake15"]})["brake15"]  # fmt: skip
    for row in rows:
        assert row["max_speed"] <= VARIANTS["brake15"]["shield.speed_limit"]
        assert row["a2_excess"] <= 0.0
        assert row["min_distance"] >= 0.28
        assert row["n_contacts"] == 0
    assert max(r["zero_setpoint_fraction"] for r in rows) > 0.0


@pytest.mark.parametrize("name", [spec[0] for spec in INFERRED])
def test_inferred_variants_hold_their_bounds_in_flight(name: str) -> None:
    """A2g per own class, A2g for class 0 (the path after ``memory`` zero set-points within
    ``rest_length``), and the separation, in flight (AERIAL-A, 9 drones, 30 s, 3 seeds)."""
    cfg, run = _graded_run(name)
    shield = cfg.agent_policy().shield
    assert shield is not None and shield.caps is not None and shield.stop_lengths is not None
    assert shield.rest_length is not None
    for r in range(len(SEEDS)):
        paths = stop_paths_by_class(run, r, shield.caps, shield.memory)
        assert np.all(paths <= np.asarray(shield.stop_lengths))
        assert 0.0 < rest_path(run, r, shield.memory) <= shield.rest_length
    after = run.times >= 0.0
    assert run.min_distance[:, after].min() >= shield.dist_thr


def test_escape_holds_its_bounds_in_flight() -> None:
    """The recommended variant on the moving target, seed 19 (two drones stop each other below
    ``dist_thr + L_0 + L_1`` within 10 s and escape): escapes happen, each path after one is
    within ``gain |s| + rest``, the path after W zero set-points within ``rest``, and no pair
    comes below dist_thr."""
    over = {"flock.n_drones": 9, "timing.duration": 40.0, "shield.range_error": 0.0,
            **VARIANTS["inferred42"]}  # fmt: skip
    cfg = sim_config(over, "moving-target")
    run = simulate(cfg, seeds=[19])
    shield = cfg.agent_policy().shield
    assert shield is not None and shield.escape_wait is not None
    assert shield.escape_rest is not None and shield.escape_gain is not None
    worst, count = escape_excess(run, 0, shield.escape_wait, shield.escape_gain,
                                 shield.escape_rest)  # fmt: skip
    assert count >= 3
    assert worst <= 0.0
    assert 0.0 < rest_path(run, 0, shield.escape_wait) <= shield.escape_rest
    assert run.min_distance[0, run.times >= 0.0].min() >= shield.dist_thr


@pytest.mark.slow
def test_inferred_bounds_are_the_linear_bounds_rounded_up() -> None:
    """Stop and rest lengths are graded_stop_lengths of (0, *caps) rounded up to 0.01 m (L_0
    first); the escape's rest and gain are escape_bounds rounded up to 0.001."""
    for name, caps, lengths, rest, reset, _, escape in INFERRED:
        ell = graded_stop_lengths((0.0, *caps), int(VARIANTS[name]["shield.memory"]),
                                  reset_on_stop=reset)  # fmt: skip
        got = np.array([rest, *lengths])
        assert np.all(got >= ell) and np.all(got <= ell + 0.01), name
        if escape is not None:
            wait, e_rest, e_gain = escape
            want = escape_bounds(caps[-1], wait, reset_on_stop=reset)
            assert want[0] <= e_rest <= want[0] + 0.001, name
            assert want[1] <= e_gain <= want[1] + 0.001, name


def test_rest_and_escape_paths_count_as_a_plain_loop() -> None:
    """An independent count of :func:`rest_path` and :func:`escape_excess` on a flight with
    stops: per drone and tick, the still window, the path to the next move, the bound."""
    _, run = _graded_run("inferred42")
    after = run.times >= 0.0
    norm = np.linalg.norm(run.setpoints[0][after], axis=-1)
    pos = run.positions[0][after]
    wait, gain, rest = 5, 0.9, 0.01
    worst_rest, worst_esc, count = 0.0, -np.inf, 0
    for i in range(norm.shape[1]):
        hist = [0.0] * wait + list(norm[:, i])
        for t in range(norm.shape[0]):
            nxt = next((u for u in range(t + 1, norm.shape[0]) if norm[u, i] > 0), len(pos) - 1)
            path = sum(float(np.linalg.norm(pos[u + 1, i] - pos[u, i])) for u in range(t, nxt))
            if all(x == 0.0 for x in hist[t + 1 : t + wait + 1]):
                worst_rest = max(worst_rest, path)
            if norm[t, i] > 0 and all(x == 0.0 for x in hist[t : t + wait]):
                count += 1
                worst_esc = max(worst_esc, path - (gain * norm[t, i] + rest))
    assert count > 0 and worst_rest > 0
    assert rest_path(run, 0, wait) == pytest.approx(worst_rest, rel=1e-9)
    got, n = escape_excess(run, 0, wait, gain, rest)
    assert n == count
    assert got == pytest.approx(worst_esc, rel=1e-9)


def test_the_default_shield_is_the_measured_inferred42() -> None:
    """The closed-loop default flies the rules the study measured as ``inferred42``, and a
    variant's config does not depend on the default (``off`` is the rule unshielded)."""
    from ephemeral.presets import CLOSED_LOOP_SHIELD

    base = load_scenario("aerial-a")
    measured = apply_overrides(base, VARIANTS["inferred42"]).shield
    assert measured == dataclasses.replace(base.shield, range_error=measured.range_error)
    for name, value in VARIANTS["inferred42"].items():
        key = name.split(".", 1)[1]
        if key != "enabled":
            assert getattr(CLOSED_LOOP_SHIELD, key) == value, key
    off = apply_overrides(base, VARIANTS["off"]).shield
    assert not off.enabled and off.caps is None and not off.infer and not off.give_way
