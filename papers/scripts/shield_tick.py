"""CPU time per tick of the inferred shield inside ``agent_step``, as ratios measured in one
process.

A 30 s flight of 15 drones (H = 14 neighbour channels) on AERIAL-A with the ``inferred42``
shield of :data:`analysis.studies.shield_cost.VARIANTS` (noiseless, ``shield.range_error``
0), seed 1, records the inputs of every ``agent_step`` call. ROUNDS rounds then replay the
recorded ticks, each round timing in turn (so that load changes hit every form alike):

* ``step``: ``agent_step`` with the shield;
* ``step_off``: ``agent_step`` with the same policy without its shield;
* ``shield``: the inferred shield alone (``ephemeral.shield.tick._shield_inferred``, the one
  compiled pass ``inferred_tick``);
* ``shield_old``: ``_shield_inferred_arrays``, the path of the validated ``shield_inferred``
  and ``shield_escape`` that ``agent_step`` took before the one-pass kernel.

Prints the median process CPU time per tick of each form and the ratios step/step_off and
shield_old/shield.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/shield_tick.py [ROUNDS]`` (default 7).
"""

from __future__ import annotations

import dataclasses
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from analysis.engine import stages
from analysis.engine.config import apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.studies.shield_cost import VARIANTS
from ephemeral.agent import agent_step, step
from ephemeral.shield import tick


def _record() -> tuple[list[tuple[Any, ...]], list[tuple[Any, ...]]]:
    """The (state, obs, policy, rng state, prediction) of every agent_step of the flight, and
    the (shield, records, flock indices, neighbour ranges, set-points, slopes) its shield was
    given."""
    cfg = apply_overrides(load_scenario("aerial-a"), {
        "flock.n_drones": 15, "timing.duration": 30.0, "shield.range_error": 0.0,
        **VARIANTS["inferred42"],
    })  # fmt: skip
    calls: list[tuple[Any, ...]] = []
    shields: list[tuple[Any, ...]] = []

    def spy(state: Any, obs: Any, policy: Any, rng: Any, prediction: Any = None) -> Any:
        calls.append((state, obs, policy, rng.bit_generator.state, prediction))
        return agent_step(state, obs, policy, rng, prediction)

    def shield_spy(*args: Any) -> Any:  # (shield, records, index, nb, setpoint, slopes)
        shields.append(args)
        return real_shield(*args)

    real, real_shield = stages.agent_step, step.shield_tick
    stages.agent_step, step.shield_tick = spy, shield_spy
    try:
        simulate(cfg, seeds=[1])
    finally:
        stages.agent_step, step.shield_tick = real, real_shield
    return calls, shields


def _forms(calls: list[tuple[Any, ...]], shields: list[tuple[Any, ...]]) -> dict[
    str, Callable[[], None]
]:  # fmt: skip
    """One callable per form, each running every recorded tick once."""
    policy = calls[0][2]
    off = dataclasses.replace(policy, shield=None)
    rngs = [np.random.default_rng() for _ in calls]

    def run_step(pol: Any) -> None:
        for (state, obs, _, st, pred), rng in zip(calls, rngs, strict=True):
            rng.bit_generator.state = st
            agent_step(state, obs, pol, rng, pred)

    def run_shield(fn: Callable[..., Any]) -> None:
        for args in shields:
            fn(*args)

    return {
        "step": lambda: run_step(policy), "step_off": lambda: run_step(off),
        "shield": lambda: run_shield(tick._shield_inferred),
        "shield_old": lambda: run_shield(tick._shield_inferred_arrays),
    }  # fmt: skip


def main() -> None:
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 7
    calls, shields = _record()
    forms = _forms(calls, shields)
    for fn in forms.values():
        fn()  # warm-up (numba compilation)
    cpu: dict[str, list[float]] = {name: [] for name in forms}
    for _ in range(rounds):
        for name, fn in forms.items():
            start = time.process_time()
            fn()
            cpu[name].append((time.process_time() - start) / len(calls))
    med = {name: statistics.median(v) for name, v in cpu.items()}
    b, k = calls[0][1].ranges.shape
    print(f"B={b}, K={k}, {len(calls)} ticks, {rounds} rounds; median CPU per tick:")
    for name, value in med.items():
        print(f"  {name}: {value * 1e6:.1f} us")
    print(f"step / step_off: {med['step'] / med['step_off']:.3f}")
    print(f"shield_old / shield: {med['shield_old'] / med['shield']:.2f}")


if __name__ == "__main__":
    main()
