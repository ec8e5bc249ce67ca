"""The shield's risk on a configured flight (analysis.engine.shield_risk) and its summary."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.engine.config import ConfigError, apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.monitors import TraceRecorder, shield_stop_fraction
from analysis.engine.results import run_summary
from analysis.engine.shield_risk import reading_tail, window_tail
from dynamics.sensors import RangeSensorParams, init_range_state, range_measure


def _errors(p: RangeSensorParams, n: int, k: int, seed: int) -> np.ndarray:
    """Reading errors of n independent links, k readings each, drawn by the sensor model."""
    rng = np.random.default_rng(seed)
    state = init_range_state((n, 1), p, rng)  # one link bias per link
    out = np.empty((n, k))
    for j in range(k):
        out[:, j] = range_measure(np.full((n, 1), 5.0), state, p, rng)[:, 0] - 5.0
    return out


@pytest.mark.parametrize("k", [1, 4])
def test_the_uwb_law_of_a_reading_and_a_window_matches_the_sensor(k: int) -> None:
    p = RangeSensorParams(noise="uwb")
    n = 200_000
    mean = _errors(p, n, k, seed=k).mean(axis=1)
    tail = window_tail(p, k)
    for m in (0.1, 0.3, 0.6):
        for emp, pred in ((np.mean(mean > m), tail.beyond(m)), (np.mean(mean < -m),
                                                                tail.below(m))):  # fmt: skip
            se = math.sqrt(max(pred * (1 - pred), 1e-12) / n)
            assert abs(emp - pred) <= 5 * se + 2e-6, (k, m, emp, pred)


def test_correlated_or_outlying_noise_has_no_law_for_the_budget() -> None:
    base = apply_overrides(load_scenario("aerial-a"), {"range.sigma": 0.1})
    with pytest.raises(ConfigError, match="outlier"):
        apply_overrides(base, {"range.outlier_prob": 0.01, "shield.delta": 1e-3}).shield_risk()
    with pytest.raises(ConfigError, match="independent readings"):
        apply_overrides(base, {"range.noise": "pink", "shield.window": 3}).shield_risk()
    assert reading_tail(RangeSensorParams(noise="pink", sigma=0.1)).stds[0] == pytest.approx(
        RangeSensorParams(noise="pink", sigma=0.1).noise_std
    )
    with pytest.raises(ConfigError, match="window"):
        apply_overrides(base, {"shield.window": 5, "shield.range_error": 0.05})
    with pytest.raises(ConfigError, match="delta"):
        apply_overrides(base, {"shield.delta": 1.5})
    with pytest.raises(ConfigError, match="held reading"):  # 5 Hz readings, 17 Hz ticks
        apply_overrides(base, {"range.rate_hz": 5.0, "shield.delta": 1e-3}).shield_risk()


def test_the_risk_of_a_flight_solved_by_hand() -> None:
    cfg = apply_overrides(load_scenario("aerial-a"), {"flock.n_drones": 9,
                                                      "timing.duration": 20.0,
                                                      "range.sigma": 0.1})  # fmt: skip
    three = cfg.shield_risk()
    # 9 agents x 8 channels x round(20 / (29 x 0.002)) = 345 ticks
    assert three.n_readings == 9 * 8 * 345 and three.source == "3 sigma"
    assert three.range_error == pytest.approx(0.3)
    assert three.per_reading == pytest.approx(0.0026998, rel=1e-4)  # 2 (1 - Phi(3))
    assert three.flight == pytest.approx(0.0026998 * 24840, rel=1e-4)
    budget = apply_overrides(cfg, {"shield.delta": 1e-3}).shield_risk()
    assert budget.flight == pytest.approx(1e-3, rel=1e-6)
    # the margin: 2 (1 - Phi(z)) = 1e-3 / 24840, z from the inverse normal (scipy, another path)
    from scipy.stats import norm

    assert budget.range_error == pytest.approx(0.1 * norm.isf(0.5e-3 / 24840), rel=1e-6)
    window = apply_overrides(cfg, {"shield.delta": 1e-3, "shield.window": 3}).shield_risk()
    motion = 1.7 * 0.058 * 1.0
    assert window.range_error == pytest.approx(
        motion + 0.1 / math.sqrt(3) * norm.isf(0.5e-3 / 24840), rel=1e-6
    )
    exact = apply_overrides(cfg, {"range.sigma": 0.0}).shield_risk()
    assert exact.range_error == 0.0 and exact.flight == 0.0


def test_the_summary_counts_the_stops_the_monitors_see() -> None:
    cfg = apply_overrides(load_scenario("aerial-a"), {"flock.n_drones": 5,
                                                      "timing.duration": 12.0,
                                                      "range.sigma": 0.2})  # fmt: skip
    rec = TraceRecorder()
    run = simulate(cfg, seeds=[3, 4], observer=rec)
    m = cfg.metrics
    trace = rec.trace()
    for r in range(2):
        s = run_summary(run, r, settle_window=0.0, r_tar=m.r_tar, t_hold=m.t_hold, tau=m.tau)
        assert s["shield_stop_fraction"] == pytest.approx(shield_stop_fraction(trace, r))
        assert 0.0 < s["shield_stop_fraction"] < 1.0
        assert s["shield_risk_spent"] == pytest.approx(cfg.shield_risk().flight)
    off = simulate(apply_overrides(cfg, {"shield.enabled": False}), seeds=[3])
    s = run_summary(off, 0, settle_window=0.0, r_tar=m.r_tar, t_hold=m.t_hold, tau=m.tau)
    assert s["shield_stop_fraction"] is None and s["shield_risk_spent"] is None


def test_a_saved_run_keeps_its_shield_counts(tmp_path) -> None:  # type: ignore[no-untyped-def]
    cfg = apply_overrides(load_scenario("aerial-a"), {"flock.n_drones": 5,
                                                      "timing.duration": 4.0,
                                                      "range.sigma": 0.1})  # fmt: skip
    run = simulate(cfg, seeds=[0])
    from analysis.engine.results import FlockRun

    back = FlockRun.load(run.save(tmp_path / "run"))
    assert back.shield_ticks == run.shield_ticks > 0
    assert np.array_equal(back.shield_stops, run.shield_stops)
    assert back.shield == run.shield


def test_the_range_rate_monitor_against_a_plain_loop() -> None:
    from analysis.engine.monitors import assumptions_held, monitor_summary, range_rate_monitor

    cfg = apply_overrides(load_scenario("aerial-a"), {"flock.n_drones": 5,
                                                      "timing.duration": 6.0,
                                                      "range.sigma": 0.1,
                                                      "shield.relative_speed": 0.4})  # fmt: skip
    rec = TraceRecorder()
    simulate(cfg, seeds=[2], observer=rec)
    trace = rec.trace()
    m = range_rate_monitor(trace, 0)
    assert m is not None
    pos, t = trace.positions[0], trace.times
    held, worst = 0, 0.0
    for i in range(1, t.shape[0]):
        ok = True
        for a in range(5):
            for b in range(a + 1, 5):
                d1 = float(np.linalg.norm(pos[i, a] - pos[i, b]))
                d0 = float(np.linalg.norm(pos[i - 1, a] - pos[i - 1, b]))
                rate = abs(d1 - d0) / (t[i] - t[i - 1])
                worst = max(worst, rate)
                ok &= rate <= 0.4 * (1 + 1e-9)
        held += ok
    assert m["held"] == pytest.approx(held / (t.shape[0] - 1))
    assert m["max_rate"] == pytest.approx(worst)
    assert 0.0 < m["held"] < 1.0  # the tight bound is broken at some ticks, kept at others
    shares = assumptions_held(monitor_summary(trace, 0))
    assert shares["A5"] == m["held"] and shares["A3"] is True and shares["A4"] == 1.0


def test_with_a_window_a1_is_checked_on_the_windows_mean() -> None:
    """The recorder's window error is the mean of the last k readings minus the distance now,
    recomputed here from the raw errors and the true positions by a plain loop."""
    from analysis.engine.monitors import reading_monitor

    k = 3
    cfg = apply_overrides(load_scenario("aerial-a"), {"flock.n_drones": 3,
                                                      "timing.duration": 3.0,
                                                      "range.sigma": 0.1,
                                                      "shield.window": k})  # fmt: skip
    rec = TraceRecorder()
    simulate(cfg, seeds=[5], observer=rec)
    tr = rec.trace()
    assert tr.window_error is not None and tr.window_error.shape == tr.error.shape
    pos, err, w = tr.positions[0], tr.error[0], tr.window_error[0]

    def dist(t: int, i: int, c: int) -> float:
        j = c + (c >= i)  # the channel order of ChannelLayout
        return float(np.linalg.norm(pos[t, i] - pos[t, j]))

    assert np.isnan(w[: k - 1]).all()
    for t in range(k - 1, pos.shape[0]):
        for i in range(3):
            for c in range(2):
                readings = [dist(s, i, c) + err[s, i, c] for s in range(t - k + 1, t + 1)]
                assert w[t, i, c] == pytest.approx(np.mean(readings) - dist(t, i, c), abs=1e-12)
    m = reading_monitor(tr, r=0)
    assert m["n_readings"] == int(np.isfinite(w).sum()) < int(np.isfinite(err).sum())
