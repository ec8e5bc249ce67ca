"""Modules of the studies that moved keep their old path for one release, with a warning."""

from __future__ import annotations

import importlib

import pytest


@pytest.mark.parametrize(
    ("old", "name", "new"),
    [
        ("analysis.studies.openloop_sim", "make_scene", "analysis.engine.openloop_sim"),
        ("analysis.studies.openloop_sim", "OPENLOOP_BASELINES", "analysis.engine.openloop_sim"),
    ],
)
def test_an_old_path_resolves_to_the_new_home_with_a_warning(old: str, name: str, new: str) -> None:
    module = importlib.import_module(old)
    with pytest.warns(DeprecationWarning, match=f"{old}.{name} moved to {new}.{name}"):
        value = getattr(module, name)
    assert value is getattr(importlib.import_module(new), name)


def test_an_old_path_refuses_names_it_never_had() -> None:
    module = importlib.import_module("analysis.studies.openloop_sim")
    with pytest.raises(AttributeError):
        module.no_such_name  # noqa: B018


def test_the_paper_runner_moved_out_of_the_report() -> None:
    import analysis.report.paper as old

    with pytest.warns(DeprecationWarning, match="analysis.report.paper.run_paper moved to "
                      "analysis.studies.paper.run_paper"):  # fmt: skip
        runner = old.run_paper
    from analysis.studies.paper import run_paper

    assert runner is run_paper
