"""The generated table of ``papers/large_flocks_notes.md``, from ``figures/large_flock/``.

``large-flock-targets``  the large flocks against the targets, as their TOML flies them and
                         seed-literal (``python -m analysis large-flock --part targets --out
                         papers/figures/large_flock``; :func:`analysis.studies.large_flock.
                         targets_table`).
"""

from __future__ import annotations

import json
from pathlib import Path

from analysis.report.notes import register_table
from analysis.studies.large_flock import targets_table

__all__: list[str] = []


@register_table("large-flock-targets")
def _targets(note_folder: Path) -> list[str]:
    path = note_folder / "figures" / "large_flock" / "large_flock_targets.json"
    return targets_table(json.loads(path.read_text(encoding="utf-8")))
