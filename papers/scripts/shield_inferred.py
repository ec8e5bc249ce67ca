"""The inferred-class shield against graded12 and the shield off, on the same seeds.

Variants ``off``, ``graded12`` and the entries of
:data:`analysis.studies.shield_cost.INFERRED` (``inferred20``, ``inferred42r``,
``inferred42g``, ``inferred42``): the moving target (9 drones, the scenario's 220 s) on seeds
0-29 and 50-79 (looked at while the rule was designed: the escape's direction rule came after
a look at seeds 50, 51 and 72) and 80-109 (fresh, for confirmation), AERIAL-A
with 9 and 15 drones (60 s) on seeds 0-9, noiseless ranges (``shield.range_error`` 0); and
AERIAL-A with white range noise of 0.1 m (9 drones, 60 s, seeds 0-9) with
``shield.range_error`` 0.3 m (3 sigma: not a bound). Writes one JSON file per scene and seed
set into OUT_DIR (per-seed rows, the summary, paired differences against ``off`` and
``graded12``), each with the command that produced it; files already there are kept. Last,
the moving target with 0.1 m white range noise (``moving-target-white``, seeds 80-99) for
``off``, ``graded12`` and ``inferred42`` with ``shield.range_error`` 0.3 and 0.1 m.

Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/shield_inferred.py OUT_DIR``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from analysis.studies.shield_cost import INFERRED, VARIANTS, TrialRun, write_trial

NAMES = ("off", "graded12", *(spec[0] for spec in INFERRED))
RUNS: tuple[TrialRun, ...] = (
    ("moving_seeds0-29", "moving-target", 9, None, range(30)),
    ("moving_seeds50-79", "moving-target", 9, None, range(50, 80)),
    ("moving_seeds80-109", "moving-target", 9, None, range(80, 110)),
    ("aerial9_seeds0-9", "aerial-a", 9, 60.0, range(10)),
    ("aerial15_seeds0-9", "aerial-a", 15, 60.0, range(10)),
)
NOISY: tuple[TrialRun, ...] = (("white9_seeds0-9", "aerial-a-white", 9, 60.0, range(10)),)
#: The moving target with 0.1 m white range noise, seeds 80-99, ``off``, ``graded12`` and
#: ``inferred42`` only, with the shield's ``range_error`` 0.3 m (3 sigma) and 0.1 m (1 sigma).
NOISY_MOVING: tuple[tuple[float, TrialRun], ...] = tuple(
    (err, (f"movingwhite_e{err}_seeds80-99", "moving-target-white", 9, None, range(80, 100)))
    for err in (0.3, 0.1)
)


def main() -> None:
    variants = {k: VARIANTS[k] for k in NAMES}
    out = Path(sys.argv[1])
    command = f"NUMBA_NUM_THREADS=1 python papers/scripts/shield_inferred.py {sys.argv[1]}"
    write_trial(out, "shield_inferred", variants, RUNS, command)
    write_trial(out, "shield_inferred", variants, NOISY, command, range_error=0.3)
    few = {k: VARIANTS[k] for k in ("off", "graded12", "inferred42")}
    for err, run in NOISY_MOVING:
        write_trial(out, "shield_inferred", few, (run,), command, range_error=err)


if __name__ == "__main__":
    main()
