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


def test_the_plan_of_the_options() -> None:
    """--quick is the short look (15 and 50 drones, one timed run) unless --sizes or
    --repeats say otherwise; every size is timed locally, densely up to --dense-up-to; bad
    input is refused before any file."""
    from analysis.cli import build_parser
    from analysis.studies.scaling import STUDY, ScalingPlan

    def plan(*argv: str) -> ScalingPlan:
        return STUDY.plan(build_parser().parse_args(["scaling", "--out", "o", *argv]))

    assert plan() == ScalingPlan((15, 50, 200, 500, 1000), 1000, 10.0, 3)
    assert plan("--quick") == ScalingPlan((15, 50), 1000, 10.0, 1)
    assert plan("--quick", "--sizes", "8", "--repeats", "2") == ScalingPlan((8,), 1000, 10.0, 2)
    labels = [c.label for c in STUDY.cases(plan("--sizes", "4,30", "--dense-up-to", "10"), {})]
    assert labels == ["4 drones, local", "4 drones, dense", "30 drones, local"]
    replot = plan("--replot")
    assert STUDY.outputs(replot) == ["scaling.png"] and not STUDY.cases(replot, {})
    with pytest.raises(ValueError, match="comma-separated integers"):
        plan("--sizes", "4,x")
    with pytest.raises(ValueError, match="repeats >= 1"):
        plan("--repeats", "0")
