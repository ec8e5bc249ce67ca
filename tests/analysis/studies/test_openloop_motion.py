"""Tests of the moving scenes' motion law and its fit (analysis.studies.openloop_motion).

The fit recovers the parameters of paths drawn from a known law; the scenes follow the law
they are drawn from (same seed, same scene; the agent's path is the static scene's).
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.engine.openloop_sim import SceneParams, make_scene
from analysis.studies.openloop_motion import (
    FLOCK_MOTION,
    fit_motion,
    make_motion_scene,
    model_acf,
    relative_velocities,
    scene_motion,
)
from ephemeral.motion_bound import NeighbourMotion, sample_offsets


def test_fit_recovers_a_known_law() -> None:
    truth = NeighbourMotion(tau=0.6, sigma_v=0.2, omega=1.5)
    dt = 0.06
    y, v = sample_offsets(np.random.default_rng(3), truth, dt, 1500, (60,))
    fit = fit_motion(v - v.mean(axis=0), y - y.mean(axis=0), dt)
    assert fit["tau"] == pytest.approx(0.6, abs=0.1)
    assert fit["omega"] == pytest.approx(1.5, abs=0.2)
    assert fit["sigma_v"] == pytest.approx(0.2, rel=0.05)
    assert fit["sigma_y_axes"][0] == pytest.approx(0.2 / 1.5, rel=0.2)


def test_model_acf_of_the_oscillator_in_closed_form() -> None:
    """Under-damped: rho(t) = exp(-a t) (cos(w t) - a / w sin(w t)), a = 1 / (2 tau)."""
    m = NeighbourMotion(tau=0.45, sigma_v=1.0, omega=1.25)
    t = np.arange(30) * 0.1
    a = 1.0 / (2 * m.tau)
    w = np.sqrt(m.omega**2 - a**2)
    want = np.exp(-a * t) * (np.cos(w * t) - a / w * np.sin(w * t))
    np.testing.assert_allclose(model_acf(m, 0.1, 30), want, atol=1e-10)


def test_relative_velocities_pairs_and_centring() -> None:
    rng = np.random.default_rng(4)
    pos = rng.normal(size=(2, 10, 4, 3))
    vel = rng.normal(size=(2, 10, 4, 3))
    t = np.linspace(0.0, 0.9, 10)
    dv, dy = relative_velocities(t, pos, vel, 0.3)
    assert dv.shape == (7, 2 * 6, 3) and dy.shape == (7, 12, 3)
    np.testing.assert_allclose(dv.mean(axis=0), 0.0, atol=1e-12)
    raw = vel[1, 3:, 3] - vel[1, 3:, 2]  # run 1, pair (2, 3): the last pair of that run
    np.testing.assert_allclose(dv[:, 11], raw - raw.mean(axis=0))


def test_motion_scene_follows_the_law_and_keeps_the_static_scene_path() -> None:
    sc = SceneParams(duration=6.0, warmup=1.0)
    a = make_motion_scene(np.random.default_rng(5), 30, sc, FLOCK_MOTION)
    b = make_motion_scene(np.random.default_rng(5), 30, sc, FLOCK_MOTION)
    np.testing.assert_array_equal(a.p_nb, b.p_nb)
    static = make_scene(np.random.default_rng(5), 30, sc)
    np.testing.assert_array_equal(a.p_self, static.p_self)
    vel = np.diff(a.p_nb, axis=0) / sc.dt
    assert np.std(vel) == pytest.approx(FLOCK_MOTION.sigma_v, rel=0.1)
    off = a.p_nb - static.p_nb
    assert np.std(off) == pytest.approx(FLOCK_MOTION.sigma_v / FLOCK_MOTION.omega, rel=0.15)


def test_scene_motion_scales_the_speed_only() -> None:
    m = scene_motion(0.5)
    assert m.sigma_v == pytest.approx(0.5 * FLOCK_MOTION.sigma_v)
    assert (m.tau, m.omega) == (FLOCK_MOTION.tau, FLOCK_MOTION.omega)
    with pytest.raises(ValueError, match="speed_ratio"):
        scene_motion(-1.0)


def test_the_scenes_and_the_motion_filter_use_the_committed_fit() -> None:
    """FLOCK_MOTION and the motion filter's defaults are the pooled fit of
    papers/figures/curves/neighbour_motion_fit.json (to the digits they carry)."""
    import json
    from pathlib import Path

    from ephemeral.predictors.motion import MotionFilterParams

    root = Path(__file__).resolve().parents[3]
    fit = json.loads((root / "papers/figures/curves/neighbour_motion_fit.json").read_text())
    pooled = fit["pooled"]
    for law in (FLOCK_MOTION, MotionFilterParams()):
        assert law.tau == pytest.approx(pooled["tau"])
        assert law.omega == pytest.approx(pooled["omega"])
        assert law.sigma_v == pytest.approx(pooled["sigma_v"], abs=5e-5)
    assert fit["drones"] == [9, 15] and len(fit["seeds"]) == 3
