"""Crashes and compactness of one reproduction case with the default's shield and without it.

Flies SCENARIO with N drones for 120 s (the reproduction's duration) on seeds FIRST..LAST, once
with the closed-loop default (shield on) and once with ``NO_SHIELD``, in batches of 10 seeds,
and writes one row per seed and variant to OUT (JSON): the reproduction's ``summary.json`` keys
for crashes, contacts, radius_ok, lowest altitude and closest pair. Then prints, per variant,
the runs with a crash or contact, and the paired differences (shield - off) over the seeds with
95 % t-intervals: of "crashed" (0/1) and of radius_ok, the latter both raw and with a crash or
contact counted 0 as in the reproduction's table.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/shield_crashes.py aerial-a-flow 15 1 40 OUT``
"""

from __future__ import annotations

import json
import statistics
import sys
from collections.abc import Callable
from typing import Any

from analysis.engine.claims import t_interval
from analysis.engine.config import NO_SHIELD, apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.studies.reproduce import summary_rows

KEYS = ("seed", "n_crashed", "crash_times", "n_contacts", "radius_ok_fraction", "min_altitude",
        "min_distance")  # fmt: skip
BATCH = 10


def fly(scenario: str, n: int, seeds: list[int]) -> list[dict[str, Any]]:
    base = apply_overrides(load_scenario(scenario), {"flock.n_drones": n, "timing.duration": 120.0})
    rows = []
    for variant, cfg in (("shield", base), ("off", apply_overrides(base, NO_SHIELD))):
        for i in range(0, len(seeds), BATCH):
            batch = seeds[i : i + BATCH]
            run = simulate(cfg, seeds=batch)
            for row in summary_rows(scenario, run, cfg):
                rows.append({"variant": variant, **{k: row[k] for k in KEYS}})
    return rows


def paired(rows: list[dict[str, Any]], f: Callable[[dict[str, Any]], float]) -> str:
    by = {(r["variant"], r["seed"]): r for r in rows}
    seeds = sorted({r["seed"] for r in rows})
    d = [f(by["shield", s]) - f(by["off", s]) for s in seeds]
    mean = statistics.mean(d)
    lo, hi = t_interval(d)
    on = statistics.mean(f(by["shield", s]) for s in seeds)
    off = statistics.mean(f(by["off", s]) for s in seeds)
    ci = f"[{lo:+.3f}, {hi:+.3f}]"
    return f"off {off:.3f} -> on {on:.3f}, paired {mean:+.3f} {ci}"


def main() -> None:
    scenario, n, first, last, out = (sys.argv[1], int(sys.argv[2]), int(sys.argv[3]),
                                     int(sys.argv[4]), sys.argv[5])  # fmt: skip
    rows = fly(scenario, n, list(range(first, last + 1)))
    command = "NUMBA_NUM_THREADS=1 python papers/scripts/shield_crashes.py " + " ".join(
        sys.argv[1:]
    )
    with open(out, "w") as fh:
        json.dump({"command": command, "rows": rows}, fh, indent=1)
    for variant in ("shield", "off"):
        mine = [r for r in rows if r["variant"] == variant]
        crashed = [r["seed"] for r in mine if r["n_crashed"] > 0]
        contact = [r["seed"] for r in mine if r["n_contacts"] > 0]
        print(f"{variant}: crash in {len(crashed)} of {len(mine)} runs (seeds {crashed}), "
              f"contact in {len(contact)} (seeds {contact})")  # fmt: skip

    def failed(r: dict[str, Any]) -> bool:
        return bool(r["n_crashed"] > 0 or r["n_contacts"] > 0)

    print("crashed:", paired(rows, lambda r: float(r["n_crashed"] > 0)))
    print("radius_ok, raw:", paired(rows, lambda r: float(r["radius_ok_fraction"])))
    print("radius_ok, crash or contact = 0:",
          paired(rows, lambda r: 0.0 if failed(r) else float(r["radius_ok_fraction"])))  # fmt: skip


if __name__ == "__main__":
    main()
