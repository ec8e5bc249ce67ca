"""Summaries of a logged run (analysis.engine.results): crashes, contacts, short runs, and
the claims table counting a crash as a failure."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from configs import sim_config

from analysis.engine.results import (
    FlockRun,
    ShortRunWarning,
    contact_summary,
    crash_summary,
    run_summary,
)
from ephemeral.metrics import flock_radius, min_distance

R_DRONE = 0.07


def _run(positions: np.ndarray, times: np.ndarray) -> FlockRun:
    """A FlockRun around given true positions (R, T, N, 3); metrics from ephemeral.metrics."""
    r, t, n, _ = positions.shape
    return FlockRun(
        times=times,
        positions=positions,
        velocities=np.zeros_like(positions),
        setpoints=np.zeros_like(positions),
        explored=np.zeros((r, t, n), dtype=bool),
        ready=np.ones((r, t, n), dtype=bool),
        min_distance=min_distance(positions),
        radius=flock_radius(positions),
        centroid_error=np.zeros((r, t)),
        targets=np.zeros((t, 3)),
        seeds=list(range(r)),
        config={"cost": {"r_drone": R_DRONE}},
        dist_thr=0.28,
        radius_thr=5.0,
    )


def _line_flock(t: np.ndarray, n: int = 4, spacing: float = 1.0, z: float = 2.0) -> np.ndarray:
    pos = np.zeros((1, t.size, n, 3))
    pos[0, :, :, 0] = spacing * np.arange(n)
    pos[0, :, :, 2] = z
    return pos


def test_a_drone_sinking_through_the_ground_is_counted_with_its_time() -> None:
    t = np.linspace(-1.0, 30.0, 311)  # 0.1 s samples
    pos = _line_flock(t)
    pos[0, :, 2, 2] = 2.0 - 0.1 * np.clip(t, 0.0, None)  # drone 2 sinks 0.1 m/s: z = 0 at 20 s
    pos[0, :, 3, 2] = 2.0 - 0.05 * np.clip(t, 0.0, None)  # drone 3: z = 0.5 m at 30 s
    s = run_summary(_run(pos, t), 0, settle_window=10.0)
    assert s["n_crashed"] == 1 and s["crashed"] is True
    ((drone, when),) = s["crash_times"]
    assert drone == 2 and when == pytest.approx(20.0, abs=0.1 + 1e-9)
    assert s["min_altitude"] == pytest.approx(2.0 - 0.1 * 30.0)


def test_a_flock_in_the_air_has_no_crash_and_no_contact() -> None:
    t = np.linspace(-1.0, 30.0, 311)
    s = run_summary(_run(_line_flock(t), t), 0, settle_window=10.0)
    assert (s["n_crashed"], s["crash_times"], s["n_contacts"]) == (0, [], 0)
    assert s["first_contact_time"] is None and s["contact"] is False


def test_contacts_count_pairs_below_two_drone_radii() -> None:
    t = np.arange(0.0, 10.0, 0.5)
    pos = _line_flock(t, n=4, spacing=2.0)
    # drone 1 moves onto drone 0 from 5 s on (gap 0.1 m < 0.14 m); drone 3 to 0.15 m of drone 2
    pos[0, t >= 5.0, 1, 0] = 0.1
    pos[0, :, 3, 0] = 4.15
    s = run_summary(_run(pos, t), 0, settle_window=1.0)
    assert s["n_contacts"] == 1 and s["first_contact_time"] == 5.0
    # the same from the pairwise definition directly, without the min-distance shortcut
    assert contact_summary(t, pos[0], R_DRONE) == {
        "n_contacts": 1, "contact": True, "first_contact_time": 5.0
    }
    pos[0, :, 3, 0] = 4.13  # now the second pair touches too, from the start
    assert contact_summary(t, pos[0], R_DRONE, chunk=3)["n_contacts"] == 2
    assert contact_summary(t, pos[0], R_DRONE, chunk=3)["first_contact_time"] == 0.0
    with pytest.raises(ValueError, match="r_drone must be > 0"):
        contact_summary(t, pos[0], 0.0)


def test_crash_summary_of_a_plane_above_zero() -> None:
    t = np.array([0.0, 1.0, 2.0])
    pos = np.zeros((3, 2, 3))
    pos[:, :, 2] = [[3.0, 3.0], [2.5, 1.9], [1.0, 2.6]]
    assert crash_summary(t, pos, z_ground=2.0)["crash_times"] == [[1, 1.0], [0, 2.0]]


def test_a_run_shorter_than_the_settle_window_warns() -> None:
    t = np.linspace(-1.0, 5.0, 61)
    run = _run(_line_flock(t), t)
    with pytest.warns(ShortRunWarning, match=r"metrics\.settle_window.*radius_ok_fraction"):
        s = run_summary(run, 0, settle_window=20.0)
    assert s["radius_ok_fraction"] is None and s["max_radius_settled"] is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run_summary(run, 0, settle_window=4.0)  # long enough: no warning


def test_log_samples_is_the_length_of_the_simulated_log() -> None:
    from analysis.engine.config import apply_overrides
    from analysis.engine.loop import simulate
    from analysis.engine.results import log_samples

    cfg = sim_config({"flock.n_drones": 2, "timing.duration": 1.3, "timing.hover_time": 0.4})
    assert simulate(cfg, seeds=[0]).times.size == log_samples(cfg)
    k3 = apply_overrides(cfg, {"timing.log_every": 3})
    assert log_samples(k3) == (log_samples(cfg) - 1) // 3 + 1


def test_the_log_check_names_the_decimation_that_fits() -> None:
    from analysis.engine.config import apply_overrides
    from analysis.engine.results import LogTooLargeError, check_log_memory, log_bytes

    cfg = sim_config({"timing.duration": 1e6, "flock.n_drones": 200})
    limit = 4 << 30
    with pytest.raises(LogTooLargeError, match=r"--log-every (\d+) ") as exc:
        check_log_memory(cfg, 1, limit_bytes=limit)
    k = int(str(exc.value).split("--log-every ")[1].split()[0])
    fits = apply_overrides(cfg, {"timing.log_every": k})
    assert check_log_memory(fits, 1, limit_bytes=limit) == log_bytes(fits, 1) <= limit
    tighter = apply_overrides(cfg, {"timing.log_every": k - 1})
    assert log_bytes(tighter, 1) > limit  # k is the smallest that fits
    # the estimate grows with the runs, the drones and the duration, in proportion
    assert log_bytes(cfg, 2) > 1.99 * log_bytes(cfg, 1)
    with pytest.raises(ValueError, match="n_runs"):
        log_bytes(cfg, 0)


def test_the_loop_logs_every_k_th_tick() -> None:
    from analysis.engine.config import apply_overrides
    from analysis.engine.loop import simulate
    from analysis.engine.results import log_samples

    cfg = sim_config({"flock.n_drones": 2, "timing.duration": 1.3, "timing.hover_time": 0.4,
                      "timing.log_every": 3})  # fmt: skip
    run = simulate(cfg, seeds=[0])
    assert run.times.size == log_samples(cfg)
    # the same flight, sampled: every third tick of the full log, bit for bit; the
    # exploration flag of a sample covers the ticks since the previous one
    full = simulate(apply_overrides(cfg, {"timing.log_every": 1}), seeds=[0])
    np.testing.assert_array_equal(run.positions, full.positions[:, ::3])
    np.testing.assert_array_equal(run.times, full.times[::3])
    m = run.times.size - 1  # samples after the first, each covering three ticks
    ex = full.explored[:, 1 : 1 + 3 * m].reshape(1, m, 3, 2).any(axis=2)
    np.testing.assert_array_equal(run.explored[:, 1:], ex)


def test_field_summary_after_the_settle_window_by_hand() -> None:
    # four drones on a line 1 m apart flying +x; from t = 6 s the last one is 50 m away
    t = np.arange(0.0, 10.01, 0.5)
    pos = _line_flock(t)
    pos[0, t >= 6.0, 3, 0] += 50.0
    run = _run(pos, t)
    run.velocities[..., 0] = 1.0
    run.velocities[0, :, 1, 1] = 1.0  # drone 1 flies at 45 degrees: cosines 1/sqrt 2 with it
    run.config = {**run.config, "flock": {"neighbourhood": "metric", "r_h": 1.5}}
    s = run_summary(run, 0, settle_window=4.0)
    series = s["field_series"]
    assert series["t"] == [4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]
    assert series["n_fragments"] == [1, 1, 2, 2, 2, 2, 2]
    assert series["largest_fragment"] == [4, 4, 3, 3, 3, 3, 3]
    path4 = 2.0 - 2.0 * np.cos(np.pi / 4)  # the path of four
    np.testing.assert_allclose(series["lambda2"], [path4] * 2 + [0.0] * 5, atol=1e-12)
    want_order = (3 * 2 * np.sqrt(0.5) + 3 * 2 * 1.0) / 12  # 6 ordered pairs of each kind
    np.testing.assert_allclose(series["order"], want_order, rtol=1e-12)
    assert s["fragments_settled_max"] == 2 and s["largest_fragment_settled_min"] == 3
    assert s["one_fragment_fraction"] == pytest.approx(2 / 7)
    assert s["lambda2_settled_min"] == 0.0
    assert s["lambda2_settled_mean"] == pytest.approx(2 * path4 / 7)


def test_field_summary_of_a_short_run_is_none() -> None:
    from analysis.engine.results import field_summary

    t = np.arange(0.0, 2.01, 0.5)
    s = field_summary(_run(_line_flock(t), t), 0, settle_window=5.0)
    assert s["order_settled"] is None and s["lambda2_settled_min"] is None
    assert s["field_series"]["t"] == []
