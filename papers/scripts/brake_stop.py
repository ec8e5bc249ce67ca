"""Stop paths of the braking stop and of the position-hold stop on the nonlinear model.

For speeds 0.3-1.0 m/s, over the 26 directions of :func:`dynamics.brake.directions26`, 120 s
horizon: the longest braking path (velocity set-point zero) from steady flight and from the
level state with zero integrators (the linear model's start), the longest position-hold stop
path (every tick the set-point is the drone's position) from the same two states, and the
longest path from steady flight with one last go tick of 0.2 m along the flight before the
brake. Prints one line per speed.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/brake_stop.py``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dynamics.brake import brake_paths, directions26, steady_flight
from dynamics.llc import LLCState, init_llc_state
from dynamics.params import CrazyflieParams, LLCParams
from dynamics.quadrotor import QuadState, hover_state
from dynamics.rollout import rollout

P, LP, DT, SUB, HORIZON = CrazyflieParams(), LLCParams(), 0.002, 29, 120.0


def _hold(q: QuadState, llc: LLCState) -> float:
    path = np.zeros(q.shape[0])
    for _ in range(round(HORIZON / (SUB * DT))):
        q_next, llc, rec = rollout(q, llc, q.pos.copy(), None, SUB, DT, P, LP)
        full = np.concatenate([q.pos[None], rec.pos_W])
        path += np.linalg.norm(np.diff(full, axis=0), axis=-1).sum(axis=0)
        q = q_next
    return float(path.max())


def main() -> None:
    d = directions26()
    print("speed m/s | brake steady, level | hold steady, level | go 0.2 + brake steady [m]")
    for speed in (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0):
        v = speed * d
        b_s = brake_paths(v, seconds=HORIZON)[0].max()
        b_l = brake_paths(v, seconds=HORIZON, steady=False)[0].max()
        go = brake_paths(v, go_W=0.2 * d, seconds=HORIZON)[0].max()
        level = dataclasses.replace(hover_state(np.zeros_like(v), P), vel=v.copy())
        h_s = _hold(*steady_flight(v, P, LP))
        h_l = _hold(level, init_llc_state(level))
        print(f"{speed:.1f} | {b_s:.4f}, {b_l:.4f} | {h_s:.4f}, {h_l:.4f} | {go:.4f}", flush=True)


if __name__ == "__main__":
    main()
