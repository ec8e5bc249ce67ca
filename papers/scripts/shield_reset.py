"""The graded shield with the integrator reset on stop against graded12 and the shield off.

Variants ``off``, ``graded12``, ``graded12r``, ``graded16r`` of
:data:`analysis.studies.shield_cost.VARIANTS` on the same seeds: the moving target (9
drones, the scenario's 220 s) on seeds 0-9 and 30-49, AERIAL-A with 9 and 15 drones (60 s)
on seeds 0-9; noiseless ranges (``shield.range_error`` 0). Writes one JSON file per scene
and seed set into OUT_DIR (per-seed rows and the summary, paired differences against
``off`` and ``graded12``), each with the command that produced it.

With ``caponly`` as a second argument it runs instead ``off``, ``graded12`` and two caps
without a shield in effect (one class, stop length 0: the free range is dist_thr itself, so
no separation guarantee), ``caponly12`` and ``caponly16`` (0.12 and 0.16 m), on the moving
target, seeds 0-9 and 30-49: what the cap alone costs.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/shield_reset.py OUT_DIR [caponly]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from analysis.studies.shield_cost import LIBRARY_BASE, TRIAL_RUNS, VARIANTS, TrialRun, write_trial

NAMES = ("off", "graded12", "graded12r", "graded16r")


def _cap_only(cap: float) -> dict[str, object]:
    return {**LIBRARY_BASE, "shield.enabled": True, "shield.caps": (cap,),
            "shield.stop_lengths": (0.0,), "shield.memory": 1}  # fmt: skip


def main() -> None:
    cap_only = sys.argv[2:] == ["caponly"]
    variants = {k: VARIANTS[k] for k in NAMES}
    runs: tuple[TrialRun, ...] = TRIAL_RUNS
    if cap_only:
        variants = {"off": VARIANTS["off"], "graded12": VARIANTS["graded12"],
                    "caponly12": _cap_only(0.12), "caponly16": _cap_only(0.16)}  # fmt: skip
        runs = tuple((f"caponly_{r[0]}", *r[1:]) for r in TRIAL_RUNS[:2])
    command = f"NUMBA_NUM_THREADS=1 python papers/scripts/shield_reset.py {' '.join(sys.argv[1:])}"
    write_trial(Path(sys.argv[1]), "shield_reset", variants, runs, command)


if __name__ == "__main__":
    main()
