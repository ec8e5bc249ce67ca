"""Diagnosis of the range-only filters inside the closed loop: the probe and its measures."""

from __future__ import annotations

import numpy as np

from analysis.studies.predictor_diagnostics import VARIANTS, Probe, _angle, diagnose
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors.relative_cv import CVFilterParams, RelativeCVPredictor

DT = 1.0 / 17.0
CAND = np.array([[0.1, 0.0, 0.0], [0.0, -0.1, 0.0], [0.0, 0.0, 0.0]])


def _feed(pred: object, nb: np.ndarray, steps: int = 8) -> np.ndarray:
    """An agent making three 0.4 m exploration legs beside a fixed neighbour; returns the
    agent's final position. ``pred`` gets the truth first when it takes it (the probe)."""
    pos, t = np.zeros(3), 0.0
    moves = [np.zeros(3)] + [0.05 * e for e in np.eye(3) for _ in range(steps)]
    for step in moves:
        pos = pos + step
        if hasattr(pred, "set_geometry"):
            pred.set_geometry(pos[None], nb[None, None])
        pred.observe(t, [[np.linalg.norm(nb - pos)]], step[None])
        pred.predict(CAND)
        t += DT
    return pos


def _filter() -> RelativeCVPredictor:
    return RelativeCVPredictor(1, 1, EstimatorParams(t_thr=4.0, w_expl=0.4),
                               CVFilterParams(sigma_range=0.01))


def test_angle_between_directions() -> None:
    a = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [1.0, 1.0, 0.0]])
    b = np.array([[3.0, 0.0, 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(_angle(a, b), [0.0, 180.0, 45.0], atol=1e-6)


def test_probe_passes_predictions_through_and_measures_them() -> None:
    nb = np.array([2.0, 1.0, 0.5])
    twin, probe = _filter(), Probe(_filter(), truth_start=False)
    _feed(twin, nb)
    pos = _feed(probe, nb)
    np.testing.assert_array_equal(probe.predict(CAND), twin.predict(CAND))
    rel = nb - pos
    last = probe.rows[-1]
    exact = np.linalg.norm(rel - CAND, axis=1) - np.linalg.norm(rel)
    assert np.isclose(last["chg_rms"], np.sqrt(np.mean(exact**2)))
    x = twin.positions()[0, 0]  # one channel: it is the last (target) slot
    cos = x @ rel / (np.linalg.norm(x) * np.linalg.norm(rel))
    assert np.isclose(last["bearing_tg"], np.degrees(np.arccos(cos)), atol=1e-6)
    assert last["bearing_tg"] > 0  # the M/P start carries the secant error


def test_truth_start_puts_a_new_channel_at_the_true_position() -> None:
    nb = np.array([2.0, 1.0, 0.5])
    probe = Probe(_filter(), truth_start=True)
    start_t = None
    pos, t = np.zeros(3), 0.0
    for step in [np.zeros(3)] + [0.05 * e for e in np.eye(3) for _ in range(8)]:
        pos = pos + step
        probe.set_geometry(pos[None], nb[None, None])
        before = probe.inner.active.copy()
        probe.observe(t, [[np.linalg.norm(nb - pos)]], step[None])
        if probe.inner.active.any() and not before.any():
            start_t = t
            np.testing.assert_allclose(probe.inner.positions()[0, 0], nb - pos, atol=1e-12)
        t += DT
    assert start_t is not None


def test_diagnose_reports_every_measure_on_a_short_run() -> None:
    assert "ekf, forced ready, true start" in VARIANTS and VARIANTS["ekf, forced ready, "
                                                                    "true start"][1]
    out = diagnose({"search.predictor": "ekf", "flock.n_drones": 3, "timing.duration": 4.0,
                    "timing.hover_time": 0.5, "predictor.filter_ready_std": 1e9}, False, [1])
    assert 0.0 <= out["ready"] <= 1.0 and out["chg_rms"] > 0
    assert 0.0 <= out["bearing_tg"] <= 180.0 and out["n_runs"] == 1
    assert out["worst_seed"] == 1
