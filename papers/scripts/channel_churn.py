"""How often the channels of a large flock change neighbour, and how many the estimator can
predict: the loop of ``simulate`` stage by stage, and after each tick the share of occupied
neighbour channels that changed neighbour at that tick and the share whose column of P is
known in all three rows (the channel is predicted; otherwise it counts as no change). Prints
the means over 10 s blocks after the switch.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/channel_churn.py SCENARIO DURATION [SEED]``.
"""

from __future__ import annotations

import sys

import numpy as np

from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import initial_state, loop_context
from analysis.engine.stages import act, decide, hover_command, odometry, physics, sense, switch_on


def main() -> None:
    name, duration = sys.argv[1], float(sys.argv[2])
    seed = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    cfg = apply_overrides(load_scenario(name), {"timing.duration": duration})
    ctx = loop_context(cfg, [seed])
    n_hover = round(cfg.timing.hover_time / ctx.dt_tick)
    n_ticks = round(cfg.timing.duration / ctx.dt_tick)
    ls = initial_state(ctx)
    hover_pos = ls.quad.pos.copy()
    block: dict[int, list[tuple[float, float]]] = {}
    for i in range(n_hover + n_ticks):
        t = (i - n_hover) * ctx.dt_tick
        if i < n_hover:
            ls = physics(ctx, ls, hover_command(ctx, hover_pos), True, t)
            continue
        if i == n_hover:
            ls = switch_on(ctx, ls)
        reading, ls = sense(ctx, ls, t)
        du, ls = odometry(ctx, ls)
        decision, ls = decide(ctx, ls, reading, du)
        ls = physics(ctx, ls, act(ctx, ls, decision), False, t)
        assert ls.slots is not None and reading.changed is not None
        occupied = ls.slots.reshape(ctx.n_agents, -1) >= 0
        known = np.isfinite(ls.agents.estimator.P[:, :, :-1]).all(axis=1)
        changed = reading.changed[:, :-1][occupied].mean()
        block.setdefault(int(t // 10.0), []).append((changed, known[occupied].mean()))
    for b, rows in sorted(block.items()):
        ch, kn = np.mean(rows, axis=0)
        print(f"{10 * b:3d}-{10 * b + 10:3d} s: changed per tick {100 * ch:5.2f} %, "
              f"predicted {100 * kn:5.1f} % of occupied channels")


if __name__ == "__main__":
    main()
