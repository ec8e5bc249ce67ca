"""Generated tables of ``findings.md``, ``mitigations_notes.md``, ``authors_notes.md`` and
``realdata_notes.md`` (``<!-- table: NAME -->`` blocks of :mod:`.notes`).

Each function takes the folder of the note and returns the table's markdown lines, read from
the results files under ``figures/``. A table here holds figures that are derived from a
results file (a difference, a minimum over rows), so that the note quotes them rather than
writing them by hand.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from analysis.report.note_tables import table

__all__ = ["realdata_model_gains"]

_REALDATA = "figures/realdata/realdata.json"
#: The Gaussian of the model fits (``white``: the toolkit's white noise with a bias).
_GAUSSIAN = "white"


def _load(folder: Path, name: str) -> Any:
    return json.loads((folder / name).read_text(encoding="utf-8"))


@table("realdata-model-gains")
def realdata_model_gains(folder: Path) -> list[str]:
    """Per link kind: the held-back log-likelihood per reading (nats) of the Gaussian, the best
    model and its gain over the Gaussian, and the smallest gain of any other family (the
    alternating split of ``realdata.json``'s ``models``)."""
    models = _load(folder, _REALDATA)["models"]
    lines = ["| link | Gaussian | best model | its gain | smallest gain of the other families |",
             "|---|---|---|---|---|"]  # fmt: skip
    for link in dict.fromkeys(m["link"] for m in models):
        rows = [m for m in models if m["link"] == link]
        gauss = next(m["loglik_per_reading"] for m in rows if m["name"] == _GAUSSIAN)
        others = [m for m in rows if m["name"] != _GAUSSIAN]
        best = max(others, key=lambda m: m["loglik_per_reading"])
        least = min(m["loglik_per_reading"] for m in others) - gauss
        lines.append(f"| {link} | {gauss:.3f} | {best['name']} | "
                     f"{best['loglik_per_reading'] - gauss:+.2f} | {least:+.2f} |")  # fmt: skip
    return lines
