"""The shield-local study: its cases, and the files it makes from its runs' figures."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from analysis.studies.parts import PartPlan
from analysis.studies.shield_local import KEYS, STUDY, local_row


def test_the_part_flies_each_scene_on_and_off_on_the_same_seeds() -> None:
    cases = STUDY.part_cases(PartPlan("large"))
    labels = [c.label for c in cases]
    assert labels[:20] == [f"large-200/{s}/seed{n}" for s in ("on", "off") for n in range(1, 11)]
    assert labels[20:] == [f"large-1000-metric/{s}/seed{n}" for s in ("on", "off")
                           for n in (1, 2, 3)]  # fmt: skip
    quick = STUDY.part_cases(PartPlan("large", quick=True))
    assert [c.label for c in quick] == ["large-200/on/seed1", "large-200/off/seed1",
                                        "large-1000-metric/on/seed1",
                                        "large-1000-metric/off/seed1"]  # fmt: skip
    assert {c.params["duration"] for c in quick} == {5.0}


def _row(seed: int, **over: Any) -> dict[str, Any]:
    row: dict[str, Any] = {k: 0.5 for k in KEYS}
    row.update(seed=seed, n_crashed=seed, cpu_s=1.0, first_crash_s=None, **over)
    return row


def test_the_files_hold_each_scene_with_means_and_the_worst_seed() -> None:
    """Three seeds of large-200 on (crashes 1, 2, 3; closest pairs 0.6, 0.4, 0.5) and one
    off: the means, the worst seeds (most crashes, closest pair) and a table row each."""
    plan = PartPlan("large", seeds=(1, 2, 3), only=("large-200/",))
    results = {f"large-200/on/seed{s}": _row(s, min_distance=d)
               for s, d in ((1, 0.6), (2, 0.4), (3, 0.5))}  # fmt: skip
    results["large-200/off/seed1"] = _row(1, shield_stop_fraction=None)
    files = STUDY.files(plan, results)
    doc = json.loads(files["shield_local_large.json"])
    on = doc["scenes"]["large-200"]["on"]["summary"]
    assert on["n_crashed"]["mean"] == pytest.approx(2.0)
    assert (on["n_crashed"]["worst"], on["n_crashed"]["worst_seed"]) == (3.0, 3)
    assert (on["min_distance"]["worst"], on["min_distance"]["worst_seed"]) == (0.4, 2)
    lo, hi = on["min_distance"]["ci95"]
    assert 0.4 <= lo <= np.mean([0.6, 0.4, 0.5]) <= hi <= 0.6
    assert "shield_stop_fraction" not in doc["scenes"]["large-200"]["off"]["summary"]
    table = files["shield_local_large.md"]
    assert "| large-200 | on | 1, 2, 3 |" in table and "| large-200 | off | 1 |" in table


@pytest.mark.slow
def test_a_short_local_run_has_every_figure() -> None:
    row = local_row("large-1000-metric", True, 0.5, 1)
    assert set(KEYS) <= set(row) and row["n_contacts"] == 0 and row["cpu_s"] > 0.0
