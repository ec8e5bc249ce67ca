"""analysis.studies.scaling: the stage-timed loop flies the same flight as simulate, and the
study writes its two files with one row per size and layout."""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis.engine.loop import simulate
from analysis.studies.scaling import STAGES, flock_config, run_scaling, stage_times


def test_stage_timed_loop_is_the_simulated_flight() -> None:
    for local in (True, False):
        cfg = flock_config(12, local=local, duration=1.0)
        spent, run = stage_times(cfg)
        ref = simulate(cfg, seeds=[1])
        np.testing.assert_array_equal(run.positions, ref.positions)
        np.testing.assert_array_equal(run.setpoints, ref.setpoints)
        assert set(spent) == set(STAGES) and all(v >= 0.0 for v in spent.values())
    assert flock_config(12, local=True, duration=1.0).flock.channels == 10
    assert flock_config(6, local=True, duration=1.0).flock.channels == 5
    assert flock_config(6, local=False, duration=1.0).flock.channels is None


@pytest.mark.slow
def test_scaling_writes_json_and_figure(tmp_path) -> None:
    result = run_scaling(tmp_path, sizes=(4, 8), dense_up_to=4, duration=0.5, repeats=1)
    assert [(r["n_drones"], r["layout"]) for r in result["rows"]] == [
        (4, "local"), (4, "dense"), (8, "local")
    ]
    for row in result["rows"]:
        assert row["dominant_stage"] in STAGES and 0.0 < row["dominant_share"] <= 1.0
    assert json.loads((tmp_path / "scaling.json").read_text())["rows"] == result["rows"]
    assert (tmp_path / "scaling.png").stat().st_size > 0


@pytest.mark.slow
def test_replot_redraws_the_figure_from_the_json(tmp_path, monkeypatch) -> None:
    import analysis.report.style as style
    from analysis.studies.scaling import replot_scaling

    run_scaling(tmp_path, sizes=(4,), dense_up_to=4, duration=0.5, repeats=1)
    before = (tmp_path / "scaling.json").read_bytes()
    (tmp_path / "scaling.png").unlink()
    drawn = []
    real = style.save_figure
    monkeypatch.setattr(style, "save_figure",
                        lambda fig, path: drawn.append(fig) or real(fig, path))  # fmt: skip
    assert replot_scaling(tmp_path) == tmp_path / "scaling.png"
    assert (tmp_path / "scaling.png").stat().st_size > 0
    assert (tmp_path / "scaling.json").read_bytes() == before  # no new measurement
    assert len(drawn) == 1 and style.figure_problems(drawn[0]) == []
