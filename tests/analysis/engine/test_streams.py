"""Random streams per run and per role: a seed names one run, alone or inside any batch."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.streams import ROLES, RunStreams, Streams

_FIELDS = ("positions", "velocities", "setpoints", "explored", "ready")


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))


@pytest.mark.parametrize(
    "scenario, extra",
    [
        ("aerial-a-pink", {"flock.n_drones": 5}),  # pink range noise, M/P, exploration
        (
            "aerial-g",  # altimeter, IMU odometry with velocity aiding and calibration
            {
                "odometry.source": "imu",
                "odometry.velocity_aiding_sigma": 0.05,
                "odometry.calibrate_bias": True,
                "range.outlier_prob": 0.05,
                "range.dropout_prob": 0.05,
            },
        ),
        ("aerial-a", {"search.predictor": "rls", "range.sigma": 0.05}),
        ("aerial-a-flow", {"flock.n_drones": 5}),  # IMU fused with the flow deck
    ],
)
def test_seed_alone_equals_seed_inside_a_batch(scenario: str, extra: dict[str, object]) -> None:
    cfg = apply_overrides(
        load_scenario(scenario), {"timing.duration": 3.0, "timing.hover_time": 0.5, **extra}
    )
    alone = simulate(cfg, seeds=[7])
    batch = simulate(cfg, seeds=[5, 6, 7])
    for name in _FIELDS:
        assert _same(getattr(alone, name)[0], getattr(batch, name)[2]), name
    # and the batch's runs differ from each other (each seed its own noise)
    assert not _same(batch.positions[0], batch.positions[2])


@pytest.mark.slow
def test_cli_seed_alone_equals_seed_inside_runs(tmp_path: Path) -> None:
    """``simulate --seed 7`` is the run labelled seed 7 of ``--seed 5 --runs 3``, bit for bit."""
    common = [sys.executable, "-m", "analysis", "simulate", "--scenario", "aerial-a-white",
              "--duration", "2", "--set", "timing.hover_time=0.5", "--no-progress"]
    subprocess.run([*common, "--seed", "7", "--out", str(tmp_path / "one")], check=True,
                   capture_output=True)
    subprocess.run([*common, "--seed", "5", "--runs", "3", "--out", str(tmp_path / "three")],
                   check=True, capture_output=True)
    one = np.load(tmp_path / "one" / "run.npz")
    three = np.load(tmp_path / "three" / "run.npz")
    seeds = json.loads((tmp_path / "three" / "run.json").read_text())["seeds"]
    k = seeds.index(7)
    for name in _FIELDS:
        assert _same(one[name][0], three[name][k]), name


def test_run_streams_blocks_come_from_each_runs_generator() -> None:
    def gens(*seeds: int) -> list[np.random.Generator]:
        return [np.random.default_rng(s) for s in seeds]

    both = RunStreams(gens(1, 2), axis=1).standard_normal((4, 2, 3))
    assert _same(both[:, 1:2], np.random.default_rng(2).standard_normal((4, 1, 3)))
    flat = RunStreams(gens(1, 2), axis=0).random((6, 3))  # (R N, 3) with N = 3
    assert _same(flat[:3], np.random.default_rng(1).random((3, 3)))
    exp = RunStreams(gens(3, 4)).exponential(2.0, (2, 5))
    assert _same(exp[1], np.random.default_rng(4).exponential(2.0, (1, 5))[0])


def test_run_streams_refuse_what_they_cannot_split() -> None:
    rs = RunStreams([np.random.default_rng(0), np.random.default_rng(1)])
    with pytest.raises(ValueError, match="run axis"):
        rs.standard_normal((3, 2))  # 3 rows cannot be split between 2 runs
    with pytest.raises(TypeError, match="size"):
        rs.random()
    with pytest.raises(TypeError, match="integers"):
        rs.integers(0, 5, size=2)
    with pytest.raises(ValueError, match="at least one"):
        RunStreams([])


def test_roles_are_independent_streams() -> None:
    a, b = Streams.for_seeds([3]), Streams.for_seeds([3])
    a.explore.standard_normal((5, 3))  # drawing exploration directions ...
    # ... does not move the range noise
    assert _same(a.range.standard_normal((1, 4)), b.range.standard_normal((1, 4)))
    draws = {role: getattr(Streams.for_seeds([3]), role).random((1, 2)) for role in ROLES}
    assert len({d.tobytes() for d in draws.values()}) == len(ROLES)
    with pytest.raises(ValueError, match=">= 0"):
        Streams.for_seeds([-1])


def test_appending_the_flowdeck_role_left_the_earlier_streams_as_they_were() -> None:
    """The first seven roles draw what ``SeedSequence(seed).spawn(7)`` gave before."""
    assert ROLES[-1] == "flowdeck" and len(ROLES) == 8
    streams = Streams.for_seeds([3])
    before = np.random.SeedSequence(3).spawn(7)
    for i, role in enumerate(ROLES[:7]):
        want = np.random.default_rng(before[i]).standard_normal((1, 1, 4))
        assert np.array_equal(getattr(streams, role).standard_normal((1, 1, 4)), want), role
