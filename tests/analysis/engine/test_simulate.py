"""Closed-loop simulation: flock forms, determinism, save/load, modes, helpers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from configs import sim_config

from analysis.engine.config import SimConfig, load_scenario
from analysis.engine.loop import others_index, simulate, spawn_grid, target_at
from analysis.engine.results import FlockRun, run_summary
from analysis.engine.world import true_ranges


def _short(name: str = "aerial-a", **over: object) -> SimConfig:
    base: dict[str, object] = {"timing.duration": 4.0, "timing.hover_time": 0.5}
    base.update(over)
    return sim_config(base, name)


@pytest.fixture(scope="module")
def flock5() -> tuple[SimConfig, FlockRun]:
    """5 drones, noiseless, default method, 40 s after the switch-on."""
    cfg = sim_config({"timing.duration": 40.0}, "aerial-a")
    return cfg, simulate(cfg, seeds=[1, 2])


def test_five_drones_form_a_flock(flock5: tuple[SimConfig, FlockRun]) -> None:
    """Seed Sec. 5.2: the flock forms and stays compact, dist_thr held, after settling."""
    cfg, run = flock5
    settled = run.times >= cfg.metrics.settle_window
    for r in range(run.n_runs):
        assert np.all(run.radius[r, settled] <= run.radius_thr)
        assert np.all(run.min_distance[r, run.times >= 0] >= run.dist_thr)
        s = run_summary(run, r, settle_window=cfg.metrics.settle_window)
        assert s["settle_time"] is not None and s["settle_time"] < cfg.metrics.settle_window
        assert s["centroid_target_error"] < run.radius_thr


def test_flock_radius_threshold_is_not_trivially_loose(flock5: tuple[SimConfig, FlockRun]) -> None:
    """radius_thr is less than twice the settled flock's radius: the same formation spread
    to twice its size around its centroid fails the compactness check (Eq. 25)."""
    _cfg, run = flock5
    p = run.positions[0, -1]
    c = p.mean(axis=0)
    from ephemeral.metrics import flock_radius

    assert flock_radius(p) <= run.radius_thr
    assert flock_radius(c + 2.0 * (p - c)) > run.radius_thr


def test_hover_holds_spawn_positions(flock5: tuple[SimConfig, FlockRun]) -> None:
    cfg, run = flock5
    hover = run.times < 0
    spawn = spawn_grid(5, cfg.flock.grid_spacing, cfg.flock.spawn_height, cfg.flock.spawn_center)
    dev = np.abs(run.positions[:, hover] - spawn).max()
    assert dev < 1e-3
    assert not run.explored[:, hover].any()


def test_same_seeds_bit_identical_and_different_seeds_differ() -> None:
    cfg = _short(**{"range.sigma": 0.05})
    a = simulate(cfg, seeds=[3, 4])
    b = simulate(cfg, seeds=[3, 4])
    c = simulate(cfg, seeds=[5, 6])
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.setpoints, b.setpoints)
    assert not np.array_equal(a.positions, c.positions)


def test_runs_in_a_batch_are_independent() -> None:
    """Two seeds in one call: the runs are not copies of each other."""
    run = simulate(_short(**{"range.sigma": 0.05}), seeds=[1, 2])
    assert not np.allclose(run.positions[0], run.positions[1])


def test_save_load_round_trip(tmp_path: Path) -> None:
    run = simulate(_short(), seeds=[1])
    path = run.save(tmp_path / "sub" / "run")
    assert path.suffix == ".npz" and path.with_suffix(".json").exists()
    back = FlockRun.load(path)
    for name in (
        "times",
        "positions",
        "velocities",
        "setpoints",
        "explored",
        "ready",
        "min_distance",
        "radius",
        "centroid_error",
        "targets",
    ):
        assert np.array_equal(getattr(run, name), getattr(back, name)), name
    assert back.config == run.config and back.seeds == run.seeds
    assert back.dist_thr == run.dist_thr and back.radius_thr == run.radius_thr
    with np.load(path, allow_pickle=False) as data:  # no object arrays inside
        assert all(data[k].dtype != object for k in data.files)


def test_bad_seeds_rejected() -> None:
    with pytest.raises(ValueError, match="at least one seed"):
        simulate(_short(), seeds=[])
    with pytest.raises(ValueError, match="distinct"):
        simulate(_short(), seeds=[1, 1])


def test_oracle_predictor_never_explores_and_keeps_separation() -> None:
    cfg = _short(**{"search.predictor": "oracle", "flock.n_drones": 9, "timing.duration": 15.0})
    run = simulate(cfg, seeds=[1])
    assert not run.explored.any()
    offset = 2 * cfg.cost.r_drone + cfg.cost.chi_sep
    assert run.min_distance[0, run.times >= 0].min() > offset - 0.05


def test_imu_odometry_runs_and_differs_from_truth() -> None:
    truth = simulate(_short(), seeds=[1])
    imu = simulate(_short(**{"odometry.source": "imu", "odometry.calibrate_bias": True}), seeds=[1])
    assert np.all(np.isfinite(imu.positions))
    assert not np.array_equal(truth.positions, imu.positions)


def test_cyclic_schedule_moves_one_agent_at_a_time() -> None:
    cfg = _short(**{"search.schedule": "cyclic", "search.slice_time": 1.0, "timing.duration": 3.0})
    run = simulate(cfg, seeds=[1])
    after = run.times > 0
    moving = np.linalg.norm(run.setpoints[0, after], axis=-1) > 0
    assert moving.sum(axis=-1).max() <= 1


def test_velocity_action_and_local_neighbourhoods_run() -> None:
    for over in (
        {"search.action": "velocity"},
        {"flock.neighbourhood": "metric", "flock.r_h": 2.5},
        {"flock.neighbourhood": "topological", "flock.k": 2},
        {"search.use_calm": True, "cost.w_calm": 50.0},
    ):
        run = simulate(_short(**over), seeds=[1])
        assert np.all(np.isfinite(run.positions))


@pytest.mark.parametrize("name", ["aerial-g", "maritime"])
def test_vertical_cases_hold_their_reference(name: str) -> None:
    cfg = sim_config({"timing.duration": 25.0}, name)
    run = simulate(cfg, seeds=[1])
    z = run.positions[0, -1, :, 2].mean()
    ref = cfg.cost.zeta_elev if name == "aerial-g" else cfg.flock.surface_z - cfg.cost.zeta_elev
    assert abs(z - ref) < 1.0


def test_moving_target_path() -> None:
    cfg = load_scenario("moving-target")
    assert np.array_equal(target_at(cfg, 0.0), [0.0, 0.0, 5.0])
    assert np.array_equal(target_at(cfg, 20.0), [10.0, 0.0, 5.0])
    assert np.array_equal(target_at(cfg, 150.0), [10.0, 10.0, 5.0])


def test_spawn_grid_and_ranges() -> None:
    g = spawn_grid(15, 1.5, 2.0, (1.0, -1.0))
    assert g.shape == (15, 3)
    assert np.allclose(g[:, :2].mean(0), [1.0, -1.0]) and np.allclose(g[:, 2], 2.0)
    dists = np.linalg.norm(g[:, None] - g[None], axis=-1)
    assert np.isclose(dists[~np.eye(15, dtype=bool)].min(), 1.5)
    idx = others_index(4)
    assert idx.tolist() == [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(2, 4, 3))
    tgt = np.array([0.5, 0.0, 1.0])
    r = true_ranges(pos, tgt, idx)
    for run in range(2):
        for i in range(4):
            for c, j in enumerate(idx[i]):
                assert np.isclose(r[run, i, c], np.linalg.norm(pos[run, j] - pos[run, i]))
            assert np.isclose(r[run, i, -1], np.linalg.norm(pos[run, i] - tgt))


def test_cost_once_lets_the_initial_exploration_finish() -> None:
    """15 noiseless drones all explore from t = 0. Re-deciding the sign at every step flips
    the moves back and forth on the neighbours' motion, so few windows reach s_thr; deciding
    once per move, most agents have a basis within 5 s."""
    ready = {}
    for mode in ("cost", "cost-once"):
        cfg = _short(**{"flock.n_drones": 15, "timing.duration": 5.0,
                        "search.explore_sign": mode})
        run = simulate(cfg, seeds=[3])
        ready[mode] = float(run.ready[0, -1].mean())
    assert ready["cost-once"] >= 0.8
    assert ready["cost"] <= 0.5


@pytest.mark.parametrize("name", ["rls", "ekf"])
def test_baseline_predictors_run_in_closed_loop(name: str) -> None:
    """The baselines of analysis.engine.predictors drive the loop; agents explore until ready."""
    cfg = _short(**{"search.predictor": name, "range.sigma": 0.05, "timing.duration": 6.0})
    run = simulate(cfg, seeds=[1])
    assert np.all(np.isfinite(run.positions)) and np.all(np.isfinite(run.setpoints))
    after = run.times > 0
    assert run.explored[0, after].any()  # excitation before the baseline is ready
    assert not run.explored[0, -5:].all()  # and not for ever


def test_the_ground_stops_a_flock_pulled_underground() -> None:
    """A target 4 m below the ground pulls the flock down: every drone crashes at z = 0, is
    held there for the rest of the run and the summary counts it."""
    cfg = _short(**{"flock.target": [0.0, 0.0, -4.0], "flock.spawn_height": 1.0,
                    "timing.duration": 12.0, "search.predictor": "oracle"})
    run = simulate(cfg, seeds=[1])
    z = run.positions[0, :, :, 2]
    assert z.min() >= -1e-9  # never below the plane
    summary = run_summary(run, 0, settle_window=5.0)
    assert summary["n_crashed"] == cfg.flock.n_drones
    first = int(np.argmax((z <= 1e-9).all(axis=1)))
    assert first > 0 and (z[first:] <= 1e-9).all()  # once down, down for good


@pytest.mark.slow
@pytest.mark.parametrize("name", ["mp-lsq", "wls-transported", "field"])
def test_mp_family_variants_fly_in_closed_loop(name: str) -> None:
    """The M/P variants of ephemeral.estimator.variants drive the loop through the protocol."""
    cfg = _short(**{"search.predictor": name, "range.sigma": 0.05, "timing.duration": 8.0})
    run = simulate(cfg, seeds=[2])
    assert np.isfinite(run.positions).all() and np.isfinite(run.setpoints).all()
    after = run.times > 0
    assert run.explored[0, after].any() and not run.explored[0, -5:].all()
    assert run.min_distance[0, after].min() > 2 * cfg.cost.r_drone
