"""Linear stop path per metre of set-point for four ways to stop (papers/formal_notes.md 5.1).

From rest a unit set-point at tick 0, moves of zero length on ticks 1 .. d, stops from tick
d + 1 on; entry d is the path from tick d on (the per-step paths P[d] of
:func:`dynamics.control_design.stop_path_per_step`). The stops: ``plain`` (zero displacement,
re-anchored every tick, today's), ``reset`` (the same with the velocity integrator zeroed at
every stopped tick), ``anchored`` (hold the position of the first stopped tick) and
``anchored_reset`` (that, with the integrator zeroed at every stopped tick). Prints, per axis
and combined as ``hypot(P_x, P_z)``, the sum over d < D, the part beyond d = 10 and P[0], m/m.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/stop_variants.py [D] [HORIZON_S]``
(default 1000 ticks, 120 s).
"""

from __future__ import annotations

import sys

import control
import numpy as np

from dynamics.control_design import hold_statespace
from dynamics.params import CrazyflieParams, LLCParams

VARIANTS = {"plain": (False, False), "reset": (False, True),
            "anchored": (True, False), "anchored_reset": (True, True)}  # fmt: skip


def per_step(axis: str, anchored: bool, reset: bool, n_d: int, horizon: float) -> np.ndarray:
    """(n_d,) per-step paths, m/m; one column per d, simulated tick by tick."""
    dt, sub = 0.002, 29
    sysd = control.c2d(hold_statespace(CrazyflieParams(), LLCParams(), axis), dt, method="zoh")
    phi, gam = np.asarray(sysd.A), np.asarray(sysd.B)[:, 0]
    d = np.arange(n_d)
    x = np.zeros((phi.shape[0], n_d))
    anchor = np.zeros(n_d)
    path = np.zeros(n_d)
    for j in range(round(horizon / (sub * dt))):
        stopped = j > d
        if reset:
            x[-1] = np.where(stopped, 0.0, x[-1])
        anchor = np.where(j == d + 1, x[0], anchor)
        x_sp = np.where(stopped & anchored, anchor, x[0]) + (j == 0)
        for _ in range(sub):
            v0 = np.abs(x[1])
            x = phi @ x + np.outer(gam, x_sp)
            path += np.where(j >= d, 0.5 * (v0 + np.abs(x[1])) * dt, 0.0)
    return path


def main() -> None:
    n_d = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    horizon = float(sys.argv[2]) if len(sys.argv) > 2 else 120.0
    for name, (anchored, reset) in VARIANTS.items():
        px = per_step("x", anchored, reset, n_d, horizon)
        pz = per_step("z", anchored, False, n_d, horizon)  # z keeps its integrator
        pzr = per_step("z", anchored, reset, n_d, horizon)
        for label, p in (("x", px), ("z", pz), ("xz (z kept)", np.hypot(px, pz)),
                         ("xz (z reset)", np.hypot(px, pzr))):  # fmt: skip
            print(f"{name:15s} {label:12s} sum {p.sum():.3f}  beyond d=10 {p[10:].sum():.3f}"
                  f"  P[0] {p[0]:.4f}")  # fmt: skip


if __name__ == "__main__":
    main()
