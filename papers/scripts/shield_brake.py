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

import json
import sys
from pathlib import Path

from analysis.studies.shield_cost import VARIANTS, shield_cost, summarise

NAMES = ("off", "graded12", "brake15", "brake20", "brake25")
RUNS = (  # file stem, scene, drones, duration s (None: the scenario's), seeds
    ("moving_seeds0-9", "moving-target", 9, None, range(10)),
    ("moving_seeds30-49", "moving-target", 9, None, range(30, 50)),
    ("aerial9_seeds0-9", "aerial-a", 9, 60.0, range(10)),
    ("aerial15_seeds0-9", "aerial-a", 15, 60.0, range(10)),
)


def main() -> None:
    out_dir = Path(sys.argv[1])
    out_dir.mkdir(parents=True, exist_ok=True)
    variants = {k: VARIANTS[k] for k in NAMES}
    command = f"NUMBA_NUM_THREADS=1 python papers/scripts/shield_brake.py {' '.join(sys.argv[1:])}"
    for stem, scene, n, duration, seeds in RUNS:
        path = out_dir / f"shield_brake_{stem}.json"
        if path.exists():  # written by an earlier run of this script: keep it
            continue
        rows = shield_cost(scene, list(seeds), n_drones=n, duration=duration, variants=variants)
        doc = {
            "command": command,
            "scene": scene, "n_drones": n, "duration": duration, "seeds": list(seeds),
            "summary": summarise(rows, also=("graded12",)), "rows": rows,
        }  # fmt: skip
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc, indent=1))
        tmp.replace(path)
        print(path, flush=True)


if __name__ == "__main__":
    main()
