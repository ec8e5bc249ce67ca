"""Vehicle-sets study: each set's shipped shield bounds cover those derived for it, and the
flock part's paired differences are the rows' own."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy import stats

from analysis.studies.parts import PartPlan
from analysis.studies.study import run_study
from analysis.studies.vehicle_sets import STUDY
from dynamics.params import VEHICLE_NAMES, VEHICLE_PRESETS


def test_every_set_ships_bounds_at_least_its_derived_ones(tmp_path: Path) -> None:
    run_study(STUDY, tmp_path, PartPlan("bounds"), executor="serial", progress=False)
    rows = {
        r["name"]: r for r in json.loads((tmp_path / "vehicle_bounds.json").read_text())["rows"]
    }
    assert list(rows) == list(VEHICLE_NAMES)
    for name, r in rows.items():
        p = VEHICLE_PRESETS[name]
        assert r["hover_thrust"] == p.mass * p.gravity  # m g, Eq. of the hover balance
        d, s = r["derived"], r["shipped"]
        assert all(a >= b for a, b in zip(s["stop_lengths"], d["stop_lengths"], strict=True))
        for key in ("rest_length", "escape_rest", "escape_gain"):
            assert s[key] >= d[key], (name, key)
    assert rows["cf21"]["default_holds"]  # the default's shield is cf21's


def test_the_flock_part_pairs_each_set_with_cf21_seed_by_seed(tmp_path: Path) -> None:
    plan = PartPlan("flock", quick=True, seeds=(0, 1, 2), duration=21.0)
    run_study(STUDY, tmp_path, plan, executor="serial", progress=False)
    doc = json.loads((tmp_path / "vehicle_flock.json").read_text())
    ref = doc["rows"]["cf21"]
    for name in VEHICLE_NAMES[1:]:
        mine = doc["rows"][name]
        assert [r["seed"] for r in mine] == [r["seed"] for r in ref] == [0, 1, 2]
        d = np.array([a["closest"] - b["closest"] for a, b in zip(mine, ref, strict=True)])
        got = doc["paired"][name]["closest"]
        assert got["paired_diff"] == np.mean(d)
        half = stats.t.ppf(0.975, d.size - 1) * d.std(ddof=1) / np.sqrt(d.size)
        np.testing.assert_allclose(got["ci95"], [d.mean() - half, d.mean() + half], rtol=1e-9)
        assert got["worst"] == min(r["closest"] for r in mine)
