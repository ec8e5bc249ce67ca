"""The reproduction report's predictor section: one column per noise level, gaps marked."""

from __future__ import annotations

import json
from pathlib import Path

from analysis.report.paper import _section_predictors


def _cell(name: str, sigma: float, radius: float, ready: float | None) -> dict[str, object]:
    return {"predictor": name, "n_drones": 9, "noise": "white", "sigma": sigma,
            "radius_ok_fraction_median": radius, "radius_ok_fraction_p10": radius - 0.1,
            "radius_ok_fraction_p90": radius, "ready_fraction_median": ready}


def test_a_predictor_flown_in_fewer_cells_keeps_the_columns_aligned(tmp_path: Path) -> None:
    cells = [_cell("oracle", s, 1.0, 1.0) for s in (0.0, 0.1, 0.3)]
    cells += [_cell("field", 0.1, 0.4, 0.97), _cell("estimator", 0.3, 0.9, None)]
    cells.append({**_cell("oracle", 0.1, 1.0, 1.0), "n_drones": 5})  # other sizes: not here
    (tmp_path / "predictors").mkdir()
    (tmp_path / "predictors" / "study.json").write_text(json.dumps({"cells": cells}))
    lines = _section_predictors(tmp_path)
    rows = {ln.split("|")[1].strip(): ln for ln in lines if ln.startswith("| ") and "---" not in ln}
    header = rows.pop("predictor")
    assert header.count("|") == 6  # name, three noise levels, readiness
    assert all(row.count("|") == 6 for row in rows.values())
    assert rows["field"].split("|")[2:5] == [" - ", " 0.400 [0.300, 0.400] ", " - "]
    assert rows["field"].split("|")[5].strip() == "0.97"
    assert rows["estimator"].split("|")[5].strip() == "-"  # no readiness at 0.1 m
    assert rows["oracle"].split("|")[2].strip() == "1.000 [0.900, 1.000]"
