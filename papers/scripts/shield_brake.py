"""The binary shield whose stop brakes (a velocity set-point of zero) against graded12 and off.

Variants ``off``, ``graded12``, ``brake15``, ``brake20``, ``brake25`` of
:data:`analysis.studies.shield_cost.VARIANTS` on the same seeds: the moving target (9 drones,
the scenario's 220 s) on seeds 0-9 and 30-49, AERIAL-A with 9 and 15 drones (60 s) on seeds
0-9; noiseless ranges (``shield.range_error`` 0). Writes one JSON file per scene and seed set
into OUT_DIR (per-seed rows and the summary, paired differences against ``off`` and
``graded12``), each with the command that produced it. A file that exists is kept.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/shield_brake.py OUT_DIR``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from analysis.studies.shield_cost import TRIAL_RUNS, VARIANTS, write_trial

NAMES = ("off", "graded12", "brake15", "brake20", "brake25")


def main() -> None:
    variants = {k: VARIANTS[k] for k in NAMES}
    command = f"NUMBA_NUM_THREADS=1 python papers/scripts/shield_brake.py {' '.join(sys.argv[1:])}"
    write_trial(Path(sys.argv[1]), "shield_brake", variants, TRIAL_RUNS, command)


if __name__ == "__main__":
    main()
