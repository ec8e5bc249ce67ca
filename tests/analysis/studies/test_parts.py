"""The shared shape of the diagnostics studies: plans, case selection, bad input."""

from __future__ import annotations

import argparse

import pytest

from analysis.studies.parts import PartPlan
from analysis.studies.stop_paths import STUDY


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    STUDY.configure(parser)
    return parser.parse_args(list(argv))


def test_only_takes_labels_and_prefixes() -> None:
    plan = PartPlan("brake", only=("speed0.3", "speed1/"))
    assert plan.wants("speed0.3") and not plan.wants("speed0.4")
    assert PartPlan("brake", only=("speed0/",)).wants("speed0/x")
    assert [c.label for c in STUDY.cases(PartPlan("brake", only=("speed0.5",)), {})] == ["speed0.5"]


def test_the_plan_records_the_command_and_its_options() -> None:
    plan = STUDY.plan(_args("--part", "variants", "--quick", "--duration", "5"))
    assert plan == PartPlan("variants", True, None, 5.0, (),
                            "python -m analysis stop-paths --part variants --quick "
                            "--duration 5")  # fmt: skip
    assert STUDY.plan(_args("--seeds", "3-5")).seeds == (3, 4, 5)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"duration": 0.0}, "--duration must be > 0"), ({"seeds": ()}, "--seeds must name"),
     ({"seeds": (-1,)}, "--seeds must name")],
)  # fmt: skip
def test_bad_plans_are_refused(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        PartPlan("brake", **kwargs)  # type: ignore[arg-type]


def test_an_only_that_names_no_case_is_refused() -> None:
    with pytest.raises(ValueError, match="no case of part brake"):
        STUDY.plan(_args("--only", "speed9.9"))
    with pytest.raises(SystemExit):
        _args("--seeds", "5-3")
