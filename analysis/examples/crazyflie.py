"""The Crazyflie 2.1 model and its low-level controller alone: a 1 m position step.

A drone hovering at 1 m height gets a position set-point 1 m away along x, held for 4 s; the
cascaded controller (:func:`dynamics.llc.llc_command`) and the point-mass-plus-attitude model
(:func:`dynamics.quadrotor.quad_step`) run at 500 Hz through :func:`dynamics.rollout.rollout`.
It prints the step response's rise time (10 % to 90 %), overshoot, 5 % settling time and the
final error, and a coarse table of x against time.

Run: ``python -m analysis.examples.crazyflie``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dynamics import CrazyflieParams, LLCParams, hover_state, init_llc_state, rollout

__all__ = ["DT", "DURATION", "STEP", "main", "step_figures"]

DT = 0.002  # s, the model's 500 Hz sub-step
DURATION = 4.0  # s
STEP = 1.0  # m, along world x


def step_figures(t: np.ndarray, x: np.ndarray, step: float) -> dict[str, float]:
    """Rise time, overshoot and settling time of a step response from 0 to ``step``.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Times, s.
    x : ndarray, shape (T,)
        Response, m, starting at 0.
    step : float
        Set-point, m (> 0).

    Returns
    -------
    dict
        ``rise_time`` (10 % to 90 %, s), ``overshoot`` (% of the step), ``settling_time``
        (last time outside +-5 % of the step, s) and ``final_error`` (m).
    """
    t10 = float(t[np.argmax(x >= 0.1 * step)])
    t90 = float(t[np.argmax(x >= 0.9 * step)])
    outside = np.flatnonzero(np.abs(x - step) > 0.05 * step)
    settle = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < t.size else float(t[0])
    return {
        "rise_time": t90 - t10,
        "overshoot": float(max(0.0, (x.max() - step) / step * 100.0)),
        "settling_time": settle,
        "final_error": float(abs(x[-1] - step)),
    }


def main() -> dict[str, Any]:
    """Fly the step, print and return the figures and the response.

    Returns
    -------
    dict
        The keys of :func:`step_figures`, plus ``t`` (T,) s and ``x`` (T,) m.
    """
    params, llc_params = CrazyflieParams(), LLCParams()
    start = np.array([[0.0, 0.0, 1.0]])  # one drone, m
    quad = hover_state(start, params)
    n_steps = round(DURATION / DT)
    target = start + np.array([STEP, 0.0, 0.0])
    _, _, record = rollout(quad, init_llc_state(quad), target, None, n_steps, DT, params,
                           llc_params, backend="numpy")
    t = DT * np.arange(1, n_steps + 1)
    x = record.pos_W[:, 0, 0]
    figures = step_figures(t, x, STEP)
    print(f"Crazyflie 2.1, {STEP:g} m position step along x, {1 / DT:.0f} Hz, {DURATION:g} s")
    print(f"rise time (10-90 %) {figures['rise_time']:.2f} s, overshoot "
          f"{figures['overshoot']:.1f} %, settling (5 %) {figures['settling_time']:.2f} s, "
          f"final error {figures['final_error'] * 1000:.1f} mm")
    print("t (s)  x (m)")
    for k in range(0, n_steps + 1, n_steps // 8):
        i = max(k - 1, 0)
        print(f"{t[i]:5.2f}  {x[i]:.3f}")
    return {**figures, "t": t, "x": x}


if __name__ == "__main__":
    main()
