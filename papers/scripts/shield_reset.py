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

import json
import sys
from pathlib import Path

from analysis.studies.shield_cost import VARIANTS, shield_cost, summarise

NAMES = ("off", "graded12", "graded12r", "graded16r")
RUNS = (  # file stem, scene, drones, duration s (None: the scenario's), seeds
    ("moving_seeds0-9", "moving-target", 9, None, range(10)),
    ("moving_seeds30-49", "moving-target", 9, None, range(30, 50)),
    ("aerial9_seeds0-9", "aerial-a", 9, 60.0, range(10)),
    ("aerial15_seeds0-9", "aerial-a", 15, 60.0, range(10)),
)


def _cap_only(cap: float) -> dict[str, object]:
    return {"shield.enabled": True, "shield.caps": (cap,), "shield.stop_lengths": (0.0,),
            "shield.memory": 1}  # fmt: skip


def main() -> None:
    out_dir = Path(sys.argv[1])
    out_dir.mkdir(parents=True, exist_ok=True)
    cap_only = sys.argv[2:] == ["caponly"]
    variants = {k: VARIANTS[k] for k in NAMES}
    runs = RUNS
    if cap_only:
        variants = {"off": VARIANTS["off"], "graded12": VARIANTS["graded12"],
                    "caponly12": _cap_only(0.12), "caponly16": _cap_only(0.16)}  # fmt: skip
        runs = tuple((f"caponly_{r[0]}", *r[1:]) for r in RUNS[:2])
    command = f"NUMBA_NUM_THREADS=1 python papers/scripts/shield_reset.py {' '.join(sys.argv[1:])}"
    for stem, scene, n, duration, seeds in runs:
        path = out_dir / f"shield_reset_{stem}.json"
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
