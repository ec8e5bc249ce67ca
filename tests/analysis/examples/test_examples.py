"""The runnable examples: each runs and its result holds a property checked independently."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from analysis.examples import EXAMPLES, crazyflie, estimator, flock

ROOT = Path(__file__).resolve().parents[3]


def test_every_example_is_a_module_with_main() -> None:
    import importlib

    for name in EXAMPLES:
        module = importlib.import_module(f"analysis.examples.{name}")
        assert callable(module.main), name


def test_readme_lists_every_example() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Examples\n", 1)[1].split("\n## ", 1)[0]
    for name in EXAMPLES:
        assert f"python -m analysis.examples.{name}" in section, name


def test_estimator_example_from_the_command_line_predicts_the_geometry() -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "analysis.examples.estimator"], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=120, check=True)
    match = re.search(r"at \[([-\d., ]+)\] m", proc.stdout)
    assert match is not None, proc.stdout
    error = re.search(r"largest \|predicted - exact\|: ([\d.]+) m", proc.stdout)
    assert error is not None and float(error.group(1)) < 0.05


def test_estimator_example_prediction_is_the_first_order_change() -> None:
    result = estimator.main(seed=0)
    p = result["position"]
    # independent: exact range changes and the Jacobian of |b - p| at p (rows -unit vectors)
    diff = estimator.BEACONS - p
    dist = np.linalg.norm(diff, axis=1)
    exact = np.stack([np.linalg.norm(estimator.BEACONS - (p + u), axis=1) - dist
                      for u in estimator.CANDIDATES])
    jac = -diff / dist[:, None]
    first_order = estimator.CANDIDATES @ jac.T
    np.testing.assert_allclose(result["exact"], exact, atol=1e-12)
    assert np.abs(result["predicted"] - exact).max() < 0.05
    assert np.abs(result["predicted"] - first_order).max() < 0.05
    assert result["ticks"] < 40


def test_step_figures_on_a_first_order_response() -> None:
    # x = 1 - exp(-t / tau): rise 10-90 % = tau ln 9, no overshoot, 5 % settling at tau ln 20
    tau, dt = 0.3, 1e-4
    t = np.arange(0.0, 3.0, dt)
    fig = crazyflie.step_figures(t, 1.0 - np.exp(-t / tau), 1.0)
    assert fig["rise_time"] == pytest.approx(tau * np.log(9.0), abs=2 * dt)
    assert fig["overshoot"] == 0.0
    assert fig["settling_time"] == pytest.approx(tau * np.log(20.0), abs=2 * dt)


def test_crazyflie_example_reaches_the_step() -> None:
    result = crazyflie.main()
    x = result["x"]
    assert result["final_error"] < 0.005
    assert 0.0 <= result["overshoot"] < 10.0
    assert np.isclose(result["overshoot"], max(0.0, (x.max() - 1.0) * 100.0))
    assert 0.2 < result["rise_time"] < 2.0
    assert result["settling_time"] < crazyflie.DURATION


def test_flock_example_keeps_its_drones_apart() -> None:
    result = flock.main(seed=0)
    pos = result["run"].positions[0]  # (T, N, 3)
    gaps = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
    n = pos.shape[1]
    closest = gaps[:, ~np.eye(n, dtype=bool)].min()
    assert result["min_distance"] == pytest.approx(closest, rel=1e-9)
    assert result["min_distance"] > result["dist_thr"]
    assert result["n_drones"] == flock.OVERRIDES["flock.n_drones"]
    assert result["ready"] == result["n_drones"]


def test_predictor_example_catches_the_damped_predictor() -> None:
    pytest.importorskip("hypothesis")
    from analysis.examples import predictor

    result = predictor.main(max_examples=10)
    assert set(result["DampedMP"].values()) == {"pass"}
    damped = result["CautiousMP"]
    assert damped.pop("linear_exactness") == "fail"
    assert set(damped.values()) == {"pass"}
    assert [r.property for r in result["failures"]] == ["linear_exactness"]
