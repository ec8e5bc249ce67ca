"""The reproduction on the study protocol: its experiments are the study's cases, one to one."""

from __future__ import annotations

import dataclasses

import pytest

from analysis.studies import reproduce
from analysis.studies.registry import get_study
from analysis.studies.study import Case as StudyCase


@pytest.mark.parametrize("quick", [True, False])
def test_every_experiment_is_one_uncached_case_and_back(quick: bool) -> None:
    """Each experiment of default_cases becomes one uncached case labelled by its file stem,
    and the case gives the experiment back (what run_case flies); also through a cache key."""
    experiments = reproduce.default_cases(quick)
    cases = reproduce.STUDY.cases(quick, {})
    assert [c.label for c in cases] == [e.label for e in experiments]
    assert not any(c.cached for c in cases)
    for experiment, case in zip(experiments, cases, strict=True):
        assert reproduce.Case.from_case(case) == experiment
        again = StudyCase.from_point(case.point().overrides)
        assert reproduce.Case.from_case(again) == experiment
    named = [e for e in experiments if e.name is not None]
    assert bool(named) == (not quick)  # the oracle twins, full mode only
    for e in named:
        assert reproduce.Case.from_case(e.as_case()).overrides == (("search.predictor", "oracle"),)


def test_reproduce_is_the_registered_study_and_plans_its_files() -> None:
    study = get_study("reproduce")
    assert study is reproduce.STUDY
    assert study.outputs(True) == reproduce.planned_files(True)
    assert len(study.outputs(True)) == 3 + 5 * len(reproduce.default_cases(True))


def test_a_cached_run_of_an_experiment_is_refused() -> None:
    """The experiment writes its run and figures: without a folder for them it refuses."""
    case = dataclasses.replace(reproduce.default_cases(True)[0].as_case(), cached=True)
    with pytest.raises(ValueError, match="writes files: it runs uncached"):
        reproduce.STUDY.run_case(case, reproduce.study.CaseContext())
