"""Tests of analysis.studies.falsify: the search machinery, its files, its errors and the stored
counterexamples (replayed as regression tests)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings

import analysis.studies.falsify as falsify_module
from analysis.cli import main
from analysis.engine.config import NO_SHIELD, apply_overrides, load_scenario
from analysis.engine.io import OutputDir
from analysis.engine.loop import simulate, spawn_grid
from analysis.engine.world import spawn_positions
from analysis.studies.falsify import (
    EXACT,
    PERTURBATION,
    FalsifyCase,
    SearchSpace,
    case_strategy,
    read_counterexample,
    replay_counterexample,
    replay_ensemble,
    run_falsify,
    run_robustness,
    spec_names,
)
from analysis.studies.shield_cost import LIBRARY_BASE

DATA = Path(__file__).resolve().parents[2] / "data" / "counterexamples"
SMALL = SearchSpace(n_drones=(3, 3))
SHORT = 3.0  # s of simulated flight per example in the unit tests


def _pairwise_min(p: np.ndarray) -> float:
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
    return float(np.min(d[~np.eye(len(p), dtype=bool)]))


def test_spec_names_are_the_robustness_keys() -> None:
    names = spec_names()
    for name in ("safety", "compactness", "target_holding", "bounded_violation"):
        assert name in names
    assert "longest_violation" not in names  # a duration, its sign is not satisfaction


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_drones": (1, 3)}, "n_drones"),
        ({"n_drones": (5, 4)}, "n_drones"),
        ({"sigma_step": 0.0}, "sigma_step"),
        ({"s_thr": (0.0, 0.3)}, "s_thr"),
        ({"pair_gap": (0.2, 1.0)}, "pair_gap"),
        ({"jitter_max": 0.5}, "jitter_max"),
        ({"noise_models": ()}, "noise_models"),
        ({"ensemble": -1}, "ensemble"),
        ({"ensemble": True}, "ensemble"),
    ],
)
def test_search_space_rejects_bad_ranges(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SearchSpace(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"layout": "ring"}, "layout"),
        ({"jitter": ((0.0, 0.0, 0.0),)}, "jitter"),
        ({"layout": "close_pair", "jitter": (), "pair_gap": 0.0}, "pair_gap"),
        ({"sigma": -0.1}, "sigma"),
    ],
)
def test_falsify_case_rejects_bad_values(kwargs: dict, match: str) -> None:
    good = dict(n_drones=3, layout="jitter", jitter=((0.0, 0.0, 0.0),) * 3, pair_gap=0.0,
                pair_azimuth=0.0, pair_elevation=0.0, sigma=0.0, noise="white", s_thr=0.3,
                seed=0)
    FalsifyCase(**good)
    with pytest.raises(ValueError, match=match):
        FalsifyCase(**{**good, **kwargs})


def test_a_falsify_case_is_a_study_case_and_back() -> None:
    pair = FalsifyCase(n_drones=4, layout="close_pair", jitter=(), pair_gap=0.35,
                       pair_azimuth=30.0, pair_elevation=-10.0, sigma=0.05, noise="pink",
                       s_thr=0.3, seed=7, outlier_prob=0.01)  # fmt: skip
    jit = FalsifyCase(n_drones=2, layout="jitter", jitter=((0.1, -0.2, 0.0), (0.0, 0.3, 0.05)),
                      pair_gap=0.0, pair_azimuth=0.0, pair_elevation=0.0, sigma=0.0,
                      noise="white", s_thr=0.2, seed=0)  # fmt: skip
    for case in (pair, jit):
        shared = case.as_case()
        assert shared.seeds == (case.seed,) and "seed" not in shared.params
        assert FalsifyCase.from_case(shared) == case
    assert pair.as_case().label != jit.as_case().label


@settings(max_examples=40)
@given(case_strategy(SearchSpace()))
def test_strategy_stays_within_the_documented_ranges(case) -> None:
    space = SearchSpace()
    base = load_scenario("aerial-a")
    assert space.n_drones[0] <= case.n_drones <= space.n_drones[1]
    assert 0.0 <= case.sigma <= space.sigma_max
    assert space.s_thr[0] <= case.s_thr <= space.s_thr[1]
    assert case.noise in space.noise_models
    assert 0 <= case.seed <= space.seed_max
    spawn = case.spawn(base)
    assert spawn.shape == (case.n_drones, 3)
    assert _pairwise_min(spawn) >= space.min_spawn_distance
    spacing = dataclasses.replace(base.flock, n_drones=case.n_drones).grid_spacing
    grid = spawn_grid(case.n_drones, spacing, base.flock.spawn_height, base.flock.spawn_center)
    moved = np.abs(spawn - grid)
    if case.layout == "close_pair":
        assert space.pair_gap[0] <= case.pair_gap <= space.pair_gap[1]
        assert abs(case.pair_elevation) <= space.pair_elevation_max
        # positions are rounded to 0.1 mm per coordinate
        gap = float(np.linalg.norm(spawn[1] - spawn[0]))
        assert gap == pytest.approx(case.pair_gap, abs=2e-4)
        assert np.max(np.delete(moved, 1, axis=0)) <= 1e-4  # only drone 1 leaves the grid
    else:
        assert np.max(moved) <= space.jitter_max * spacing + 1e-4


def test_errors_leave_no_files(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with pytest.raises(ValueError, match=r"unknown spec 'nope'; valid specs: .*safety"):
        run_falsify("nope", budget=1, out_dir=out, progress=False)
    with pytest.raises(ValueError, match="budget"):
        run_falsify("safety", budget=0, out_dir=out, progress=False)
    with pytest.raises(ValueError, match="budget"):
        run_falsify("safety", budget=True, out_dir=out, progress=False)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="duration"):
        run_falsify("safety", budget=1, out_dir=out, progress=False, duration=-1.0)
    with pytest.raises(ValueError, match=r"metrics\.tau"):
        run_falsify("safety", budget=1, out_dir=out, progress=False, duration=0.2,
                    overrides={"metrics.tau": 0.5})
    with pytest.raises(ValueError, match="unknown config key"):
        run_falsify("safety", budget=1, out_dir=out, progress=False, overrides={"x.y": 1})
    with pytest.raises(ValueError, match="noise"):
        run_falsify("safety", budget=1, out_dir=out, progress=False,
                    space=SearchSpace(noise_models=("brown",)))
    assert not out.exists()
    afile = tmp_path / "a_file"
    afile.write_text("x")
    with pytest.raises(ValueError, match="not a directory"):
        run_falsify("safety", budget=1, out_dir=afile, progress=False)
    assert afile.read_text() == "x"


def test_cli_errors_are_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    afile = tmp_path / "f"
    afile.write_text("")
    cases = [
        (["--spec", "nope", "--budget", "1", "--out", str(tmp_path / "a")], "valid specs"),
        (["--spec", "safety", "--budget", "0", "--out", str(tmp_path / "b")], "budget"),
        (["--spec", "safety", "--budget", "1", "--out", str(afile)], "not a directory"),
    ]
    for args, text in cases:
        assert main(["falsify", "--no-progress", *args]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and text in err and err.count("\n") == 1


def test_cli_runs_the_search_with_a_progress_bar(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cli"
    assert main(["falsify", "--spec", "compactness", "--budget", "1", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)  # stdout is the summary, nothing else
    assert result["spec"] == "compactness" and result["budget"] == 1
    assert result["evaluated"] == 1 and len(_rows(out)) == 1
    assert "1/1" in captured.err  # the bar counts simulations against the budget
    assert json.loads((out / "summary.json").read_text()) == result


def _rows(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "evaluations.jsonl").read_text().splitlines()]


def test_small_search_records_every_simulation_and_is_deterministic(tmp_path: Path) -> None:
    kwargs = dict(budget=3, progress=False, duration=SHORT, seed=3, space=SMALL)
    first = run_falsify("safety", out_dir=tmp_path / "a", **kwargs)
    second = run_falsify("safety", out_dir=tmp_path / "b", **kwargs)
    rows = _rows(tmp_path / "a")
    assert 1 <= first["evaluated"] <= 3 and len(rows) == first["evaluated"]
    assert [r["index"] for r in rows] == list(range(len(rows)))
    cases = [json.dumps(r["case"], sort_keys=True) for r in rows]
    assert len(set(cases)) == len(cases)  # each distinct example is simulated once
    for r in rows:
        assert r["robustness"] == r["all_specs"]["safety"]
    values = [r["robustness"] for r in rows]
    assert first["best_robustness"] == min(values)
    assert first["violations"] == sum(v < 0 for v in values)
    rows_b = (tmp_path / "b" / "evaluations.jsonl").read_bytes()
    assert (tmp_path / "a" / "evaluations.jsonl").read_bytes() == rows_b
    # the summaries agree except for the time they were written (a busy machine can put the
    # two searches in different seconds)
    docs = [json.loads((tmp_path / d / "summary.json").read_text()) for d in ("a", "b")]
    for doc in (*docs, first, second):
        doc["provenance"].pop("timestamp")
    assert docs[0] == docs[1] == first == second


def test_counterexamples_are_shrunk_saved_and_replay(tmp_path: Path) -> None:
    # r_tar of 1 mm: every run violates target holding, so every example is a counterexample
    # and shrinking must reach the simplest point of the space.
    out = tmp_path / "cx"
    # a counterexample left by an earlier search in this folder (written by the toolkit) is
    # replaced; a user's file of that name would be refused (tests/test_io.py)
    OutputDir(out, command="falsify").write_text("counterexample_07.toml", "stale")
    result = run_falsify(
        "target_holding", budget=4, out_dir=out, progress=False, duration=SHORT,
        space=SearchSpace(n_drones=(3, 4)),
        overrides={"metrics.r_tar": 1e-3, "metrics.t_hold": 1.0},
    )
    files = sorted(p.name for p in out.glob("counterexample_*.toml"))
    assert files == [c["file"] for c in result["counterexamples"]] and len(files) >= 2
    first = result["counterexamples"][0]["case"]
    assert first["n_drones"] == 3 and first["layout"] == "jitter" and first["seed"] == 0
    assert first["sigma"] == 0.0 and first["s_thr"] == SearchSpace().s_thr[0]
    assert not any(any(row) for row in first["jitter"])
    seen = {json.dumps(c["case"], sort_keys=True) for c in result["counterexamples"]}
    assert len(seen) == len(files)
    cx = read_counterexample(out / files[0])
    assert cx.spec == "target_holding" and cx.seed == 0 and cx.config.name == "counterexample_00"
    assert cx.config.timing.duration == SHORT and cx.config.flock.n_drones == 3
    assert cx.config.metrics.r_tar == 1e-3  # the thresholds travel with the file
    assert cx.robustness < 0
    assert replay_counterexample(out / files[0]) == cx.robustness


def test_a_failing_simulation_stops_the_search_unshrunk(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = []

    def broken(cfg, *, seeds, progress=False):
        calls.append(seeds)
        raise FloatingPointError("boom")

    monkeypatch.setattr(falsify_module, "simulate", broken)
    with pytest.raises(RuntimeError, match="boom"):
        run_falsify("safety", budget=5, out_dir=tmp_path, progress=False, space=SMALL)
    assert len(calls) == 1  # not retried or shrunk as if it were a counterexample
    assert (tmp_path / "evaluations.jsonl").read_text() == ""


def test_read_counterexample_needs_the_header(tmp_path: Path) -> None:
    path = tmp_path / "plain.toml"
    path.write_text('[flock]\nn_drones = 3\n')
    with pytest.raises(ValueError, match="falsify"):
        read_counterexample(path)


# Stored counterexamples found by `python -m analysis falsify` (papers/falsification_notes.md). Each
# entry: file name -> (kind, reason), for the file replayed without the shield (the decision rule
# alone; a file that sets a shield is replayed with it). "limit": a violation of a property the seed
# claims (Sec. 4.2 / 5.2); the test asserts the property and is expected to fail. "expected": a
# violation outside what the seed claims; the test asserts that it still violates. "repaired": found
# under earlier defaults; the test asserts that the current defaults hold the property on it (a
# regression test for the repair). "rate": a violation of a claimed property whose verdict in a
# single run rests on rounding (a 1 um move of the spawn flips it); RATES gives how it is checked
# instead: in a share of perturbed replays (slow tier).
STORED: dict[str, tuple[str, str]] = {
    "safety_two_drones.toml": (
        "repaired",
        "two drones spawned 0.40 m apart, pink noise 0.16 m, came to 0.192 m for 0.41 s while "
        "exploring under the earlier defaults; now they stay 0.12 m above dist_thr (no single "
        "part of the new defaults taken away brings the violation back).",
    ),
    "bounded_violation_two_drones.toml": (
        "repaired",
        "two drones spawned 0.40 m apart (pink noise 0.185 m) explored with no basis and stayed "
        "below dist_thr for 1.80 s under the earlier defaults; now no violation is longer than "
        "tau (robustness +0.23 s; no single part of the new defaults is the repair).",
    ),
    "safety_close_pair_9drones.toml": (
        "repaired",
        "nine noiseless drones, one pair spawned 0.40 m apart, touched (0.098 m) under the "
        "earlier defaults while exploring blindly; with the exploration sign decided once per "
        "move the pair keeps dist_thr, with 0.8 mm to spare.",
    ),
    "compactness_noise_3drones.toml": (
        "repaired",
        "three drones with 0.11 m white range noise: under the earlier defaults the agents lost "
        "their basis and the radius exceeded radius_thr near t = 24 s; with the fresh row "
        "rule it stays 0.36 m inside (without it: 0.24 m outside).",
    ),
    "target_holding_5drones_grid.toml": (
        "repaired",
        "the authors' 5-drone grid, noiseless, seed 0: under the earlier defaults the centroid "
        "slid off the target on stale rows (1.19 m at 30 s); now it stays 0.49 m inside r_tar "
        "(no single part of the new defaults is the repair).",
    ),
    # found under the defaults of the time, without the shield
    "safety_close_pair_3drones.toml": (
        "expected",
        "three noiseless drones, a pair spawned 0.40 m apart: while all three explore with no "
        "basis the pair comes to 0.236 m for 0.41 s, short and above contact (2 r_drone = "
        "0.14 m), as Sec. 5.2 allows.",
    ),
    # found by `falsify --spec compactness --shield off --budget 200 --seed 1 --ensemble 4`
    "compactness_noise_6drones.toml": (
        "rate",
        "six drones on a jittered grid, 0.2 m white range noise, s_thr = 0.21 m, no shield: "
        "the radius exceeds radius_thr in 9 of 21 replays with the spawn moved by 1 um "
        "(perturbation seeds 1 and 7 alike; 14 of 31 with seed 11), by up to 1.1 m; "
        "non-dispersion (Sec. 4.2) does not hold under noise, but which run breaks it is "
        "decided by rounding.",
    ),
    # found by the wide search (--space wide, 200 runs) under the defaults, without the shield
    "safety_close_pair_2drones_wide.toml": (
        "limit",
        "two noiseless drones spawned 0.40 m apart, s_thr = 0.2 m (the shrunk counterexample): "
        "they come to 0.247 m (robustness -0.033 m), so two agents do collide closer than "
        "dist_thr under the rule without the shield (Sec. 4.2 claims they do not); the "
        "shield repairs it.",
    ),
    "safety_contact_9drones_dropouts.toml": (
        "limit",
        "nine drones, a pair spawned 0.40 m apart, 0.08 m white noise, 4 % outliers of zero "
        "excess, 16 % dropouts (the best case of `falsify --space wide --shield off "
        "--ensemble 4`, not shrunk): two drones touch (0.026-0.044 m, robustness -0.236 m to "
        "-0.254 m over the five replays, below 2 r_drone = 0.14 m); the shield repairs it.",
    ),
    # found with the shield on and its error bound broken on purpose (--space exact, ranges
    # read 0.45 m long against a bound of 0 m): outside what the shield's proof claims
    "shield_default_bias_2drones.toml": (
        "expected",
        "two noiseless drones spawned 0.40 m apart, every range read 0.45 m long, the "
        "default's shield with its bound of 0 m (3 sigma of no noise): they come to 0.246 m "
        "(robustness -0.034 m, the same to 1e-6 m in the five replays); with exact readings "
        "the shield keeps 0.115 m of margin. `falsify --space exact --set range.bias=0.45 "
        "--ensemble 4` finds it under the default (11 of 200 runs violate in every replay), "
        "as it must when the bound is broken.",
    ),
    "shield_bias_12drones.toml": (
        "expected",
        "twelve noiseless drones, a pair spawned 0.40 m apart, 15 % dropouts, every range read "
        "0.45 m long, the capped shield with bound 0 m (the best case of its search, not "
        "shrunk): a pair comes to 0.225 m (robustness -0.055 m in all five replays); with "
        "exact readings the shield keeps 0.120 m of margin.",
    ),
}

#: The "rate" counterexamples: file -> (perturbed replays, perturbation seed, fewest violating
#: replays asserted). compactness_noise_6drones violated in 32 of 73 replays measured (44 %);
#: at that rate fewer than 3 of 21 violate with probability 0.0008 (binomial).
RATES: dict[str, tuple[int, int, int]] = {"compactness_noise_6drones.toml": (20, 1, 3)}

#: The capped shield of analysis.studies.shield_cost with a 0 m error bound (the bound of a
#: noiseless file).
SHIELD = {
    **LIBRARY_BASE, "shield.enabled": True, "shield.speed_limit": 0.4,
    "shield.braking_distance": 0.18, "shield.max_step": 0.15, "shield.range_error": 0.0,
}  # fmt: skip
#: The wide search's counterexamples and the capped shield's error bound for each: 0 m for the
#: noiseless pair, 3 sigma = 0.24 m for the contact (0.08 m of white noise).
WIDE_REPAIRS = {
    "safety_close_pair_2drones_wide.toml": SHIELD,
    "safety_contact_9drones_dropouts.toml": {**SHIELD, "shield.range_error": 0.24},
}


@pytest.mark.parametrize("name", sorted(WIDE_REPAIRS))
def test_shield_repairs_the_wide_search_counterexamples(name: str) -> None:
    assert replay_counterexample(DATA / name, WIDE_REPAIRS[name]) >= 0.0


@pytest.mark.parametrize(
    "path",
    [p for p in sorted(DATA.glob("*.toml")) if "[shield]" not in p.read_text(encoding="utf-8")
     and read_counterexample(p).spec in ("safety", "bounded_violation")],
    ids=lambda p: p.stem,
)  # fmt: skip
def test_the_default_holds_every_stored_safety_counterexample(path: Path) -> None:
    """Each safety counterexample found without the shield, replayed under the default
    (the closed-loop preset's shield on, its error bound 3 sigma of the file's noise):
    dist_thr holds; the rule alone violates it (except where later defaults repaired it)."""
    assert replay_counterexample(path) >= 0.0


#: Small flocks of the exact search (no range errors, dropouts up to 20 %), close pairs down to
#: 0.40 m and jittered grids, every run blind at the switch-on: where the shield's bound holds.
_EXACT_SMALL = dataclasses.replace(EXACT, n_drones=(2, 6))


@pytest.mark.slow
@given(case_strategy(_EXACT_SMALL))
def test_the_default_keeps_dist_thr_whenever_its_bound_holds(case: FalsifyCase) -> None:
    """The closed-loop default (its shield on, bound 0 m for exact ranges) keeps every pair at
    least dist_thr apart over the blind start and the first 10 s: the shield's proof, in
    closed loop with the nonlinear drone; the rule alone does not (21 of 200 runs of the wide
    search)."""
    base = load_scenario("aerial-a")
    spawn = case.spawn(base)
    gaps = np.linalg.norm(spawn[:, None] - spawn[None], axis=-1) + np.eye(len(spawn)) * 1e9
    assume(float(gaps.min()) >= _EXACT_SMALL.min_spawn_distance)
    # safety only: the settling window is shortened to the run's length
    cfg = apply_overrides(base, {**case.overrides(base, 10.0), "metrics.settle_window": 5.0})
    assert cfg.agent_policy().shield is not None and cfg.agent_policy().shield.range_error == 0.0
    assert run_robustness(simulate(cfg, seeds=[case.seed]))["safety"] >= 0.0


@pytest.mark.parametrize("name", ["shield_bias_12drones.toml", "shield_default_bias_2drones.toml"])
def test_shield_holds_once_its_error_bound_holds_again(name: str) -> None:
    """The broken-bound counterexamples with exact readings: the shield's proof applies."""
    assert replay_counterexample(DATA / name, {"range.bias": 0.0}) >= 0.0


def _stored_params() -> list:
    params = []
    for path in sorted(DATA.glob("*.toml")):
        kind, reason = STORED.get(path.name, ("limit", "unclassified counterexample"))
        if kind == "rate":
            continue  # its single-run verdict rests on rounding: test_rate_counterexamples
        marks = []
        if kind == "limit":
            marks = [pytest.mark.xfail(strict=True, raises=AssertionError, reason=reason)]
        params.append(pytest.param(path, kind, marks=marks, id=path.stem))
    return params


def _replay_as_found(path: Path) -> float:
    """The counterexample as it was found: without the shield unless the file sets one (the
    decision rule's own limits; the default's shield is checked on them below)."""
    has_shield = "[shield]" in path.read_text(encoding="utf-8")
    return replay_counterexample(path, None if has_shield else NO_SHIELD)


@pytest.mark.parametrize(("path", "kind"), _stored_params())
def test_stored_counterexample(path: Path, kind: str) -> None:
    cx = read_counterexample(path)
    rob = _replay_as_found(path)
    if kind in ("limit", "repaired"):
        assert rob >= 0, f"{cx.spec} still violated: robustness {rob:.4g}"
    else:
        assert rob < 0, f"{cx.spec} no longer violated: robustness {rob:.4g}"


# --- the perturbed-spawn ensemble (verdicts that survive rounding differences) -------------


def test_replay_ensemble_starts_with_the_replay_as_saved() -> None:
    path = DATA / "safety_close_pair_3drones.toml"
    rob = replay_ensemble(path, NO_SHIELD, n_perturbed=0)
    assert rob.shape == (1,)
    assert rob[0] == replay_counterexample(path, NO_SHIELD)  # the other code path


def test_replay_ensemble_moves_only_the_spawn_and_by_the_documented_scale() -> None:
    cx = read_counterexample(DATA / "safety_close_pair_3drones.toml")
    base = spawn_positions(cx.config)
    moved = falsify_module._perturbed(cx.config, cx.seed, 200, seed=3)
    steps = np.stack([spawn_positions(c) - base for c in moved])  # (200, n, 3)
    # N(0, PERTURBATION^2) per coordinate: the sample std within 10 % (1800 draws)
    assert np.std(steps) == pytest.approx(PERTURBATION, rel=0.1)
    assert abs(np.mean(steps)) < 4 * PERTURBATION / np.sqrt(steps.size)
    for c in moved[:3]:  # nothing else changes
        assert dataclasses.replace(c, flock=cx.config.flock) == cx.config
    again = falsify_module._perturbed(cx.config, cx.seed, 200, seed=3)
    assert all(a == b for a, b in zip(moved, again, strict=True))  # same seed, same draws
    other = falsify_module._perturbed(cx.config, cx.seed, 1, seed=4)[0]
    assert other != moved[0]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"n_perturbed": -1}, "n_perturbed"), ({"n_perturbed": True}, "n_perturbed"),
     ({"scale": 0.0}, "scale"), ({"scale": float("nan")}, "scale")],
)  # fmt: skip
def test_replay_ensemble_rejects_bad_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        replay_ensemble(DATA / "safety_two_drones.toml", **kwargs)


def test_the_search_ensemble_keeps_the_largest_robustness(tmp_path: Path) -> None:
    """With an ensemble, a case's robustness is the largest over its replays (a violation in
    every replay), and each replay is the same flight as the perturbed configuration flown on
    its own."""
    space = dataclasses.replace(SMALL, ensemble=2)
    summary = run_falsify("safety", budget=2, out_dir=tmp_path, progress=False, space=space,
                          duration=SHORT)  # fmt: skip
    assert summary["ensemble"] == 2
    rows = [json.loads(line) for line in (tmp_path / "evaluations.jsonl").read_text().splitlines()]
    assert rows
    base = load_scenario("aerial-a")
    for row in rows[:1]:
        values = row["ensemble_robustness"]
        assert len(values) == 3 and row["robustness"] == max(values)
        fields = row["case"]
        case = FalsifyCase(**{**fields, "jitter": tuple(tuple(j) for j in fields["jitter"])})
        cfg = apply_overrides(base, case.overrides(base, SHORT))
        assert values[0] == run_robustness(simulate(cfg, seeds=[case.seed]))["safety"]
        moved = falsify_module._perturbed(cfg, case.seed, 2)
        assert values[2] == run_robustness(simulate(moved[1], seeds=[case.seed]))["safety"]


def test_the_cli_rejects_a_negative_ensemble(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    code = main(["falsify", "--spec", "safety", "--ensemble", "-1", "--out", str(tmp_path / "x")])
    assert code != 0 and "--ensemble must be an integer >= 0" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def _verdict_replays() -> list:
    """Every stored verdict the tests above check, as (file, overrides, violated): the file as
    found, the default on the unshielded safety files, the capped shield on the wide search's
    and the shield with its bound restored on the broken-bound ones."""
    cases = []
    for path in sorted(DATA.glob("*.toml")):
        kind, _ = STORED.get(path.name, ("limit", ""))
        if kind == "rate":
            continue
        has_shield = "[shield]" in path.read_text(encoding="utf-8")
        cases.append(pytest.param(path, None if has_shield else NO_SHIELD, kind != "repaired",
                                  id=f"{path.stem}-as_found"))  # fmt: skip
        spec = read_counterexample(path).spec
        if not has_shield and spec in ("safety", "bounded_violation"):
            cases.append(pytest.param(path, None, False, id=f"{path.stem}-default"))
    for name, shield in WIDE_REPAIRS.items():
        cases.append(pytest.param(DATA / name, shield, False, id=f"{Path(name).stem}-capped"))
    for name in ("shield_bias_12drones.toml", "shield_default_bias_2drones.toml"):
        cases.append(pytest.param(DATA / name, {"range.bias": 0.0}, False,
                                  id=f"{Path(name).stem}-exact"))  # fmt: skip
    return cases


@pytest.mark.slow
@pytest.mark.parametrize(("path", "overrides", "violated"), _verdict_replays())
def test_stored_verdicts_survive_a_perturbed_spawn(
    path: Path, overrides: dict | None, violated: bool
) -> None:
    """Each stored verdict holds in the replay as saved and in four replays with the spawn
    moved by PERTURBATION (1 um): it does not rest on the rounding of one numpy or BLAS
    build (another CPU's kernels flip a decision as such a move does). The draws are fresh
    (perturbation seed 1; the search used seed 0), so a case the search picked for passing
    its own replays is checked on others."""
    rob = replay_ensemble(path, overrides, n_perturbed=4, seed=1)
    if violated:
        assert np.all(rob < 0.0), f"not violated in every replay: {np.round(rob, 4)}"
    else:
        assert np.all(rob >= 0.0), f"violated in a replay: {np.round(rob, 4)}"


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(RATES))
def test_rate_counterexamples_violate_in_a_share_of_perturbed_replays(name: str) -> None:
    """A claimed property that fails, but in which run is decided by rounding: it fails in at
    least the stated number of replays with the spawn moved by 1 um (RATES)."""
    n, seed, fewest = RATES[name]
    path = DATA / name
    has_shield = "[shield]" in path.read_text(encoding="utf-8")
    rob = replay_ensemble(path, None if has_shield else NO_SHIELD, n_perturbed=n, seed=seed)
    assert int(np.sum(rob < 0.0)) >= fewest, f"{np.sum(rob < 0.0)} of {rob.size} violate"


def test_every_stored_file_is_classified() -> None:
    files = {p.name for p in DATA.glob("*.toml")}
    assert files == set(STORED), (files ^ set(STORED))
    assert {n for n, (kind, _) in STORED.items() if kind == "rate"} == set(RATES)
