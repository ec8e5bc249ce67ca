"""The Study protocol: cases cached by the code tag, resume, phases, rejected plans."""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

import analysis.studies.study as study_mod
from analysis.cli import build_parser, main
from analysis.engine.io import OutputConflictError
from analysis.studies.registry import STUDIES, get_study
from analysis.studies.study import CACHE, Case, CaseContext, CaseResult, require_ok, run_study


@dataclass(frozen=True)
class SquaresPlan:
    """Squares of 0..n-1, then (second phase) their total plus one."""

    n: int


class Squares:
    """A study of two phases whose run_case logs its calls and may stop at one label."""

    name = "squares-under-test"
    help = "test study"
    workers: int | None = 1

    def __init__(self, stop_at: str | None = None) -> None:
        self.calls: list[str] = []
        self.stop_at = stop_at

    def configure(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--n", type=int, default=3)

    def plan(self, args: argparse.Namespace) -> SquaresPlan:
        if args.n < 1:
            raise ValueError(f"--n must be >= 1, got {args.n}")
        return SquaresPlan(args.n)

    def outputs(self, plan: SquaresPlan) -> list[str]:
        return ["squares.json"]

    def cases(self, plan: SquaresPlan, done: Mapping[str, CaseResult]) -> list[Case]:
        first = [Case(f"x{i}", {"x": i}, (i,)) for i in range(plan.n)]
        if all(c.label in done for c in first):
            total = sum((done[c.label].result or {})["y"] for c in first)
            return [*first, Case("total", {"x": total + 1})]
        return first

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        if case.label == self.stop_at:
            raise KeyboardInterrupt
        self.calls.append(case.label)
        return {"y": int(case.params["x"]) ** 2 if case.label != "total" else case.params["x"]}

    def aggregate(self, plan: SquaresPlan, results: Sequence[CaseResult]) -> dict[str, Any]:
        return {r.case.label: (r.result or {})["y"] for r in results}

    def render(self, plan: SquaresPlan, summary: dict[str, Any], stage: Path) -> None:
        (stage / "squares.json").write_text(json.dumps(summary))

    def describe(self, plan: SquaresPlan, summary: dict[str, Any], out: Path) -> list[str]:
        return []


def _run(study: Squares, out: Path, n: int = 3) -> dict[str, Any]:
    return run_study(study, out, SquaresPlan(n), executor="serial", progress=False)


def test_the_second_phase_sees_the_first_and_the_summary_is_the_hand_sum(tmp_path: Path) -> None:
    summary = _run(Squares(), tmp_path)
    # 0 + 1 + 4 = 5, and the second phase runs with x = 5 + 1
    assert summary == {"x0": 0, "x1": 1, "x2": 4, "total": 6}
    assert json.loads((tmp_path / "squares.json").read_text()) == summary


def test_a_resumed_study_computes_only_the_missing_cases(tmp_path: Path) -> None:
    first = Squares(stop_at="x2")
    with pytest.raises(KeyboardInterrupt):
        _run(first, tmp_path)
    assert first.calls == ["x0", "x1"]
    assert not (tmp_path / "squares.json").exists()
    again = Squares()
    summary = _run(again, tmp_path)
    assert again.calls == ["x2", "total"]
    assert summary == {"x0": 0, "x1": 1, "x2": 4, "total": 6}
    # a third run computes nothing
    third = Squares()
    assert _run(third, tmp_path) == summary and third.calls == []


def test_a_changed_source_tag_starts_a_new_cache(tmp_path: Path, monkeypatch: Any) -> None:
    monkeypatch.setattr(study_mod, "code_tag", lambda: "aaaaaaaaaa")
    _run(Squares(), tmp_path)
    monkeypatch.setattr(study_mod, "code_tag", lambda: "bbbbbbbbbb")
    changed = Squares()
    _run(changed, tmp_path)
    assert changed.calls == ["x0", "x1", "x2", "total"]
    assert sorted(p.name for p in (tmp_path / CACHE).iterdir()) == ["aaaaaaaaaa", "bbbbbbbbbb"]


def test_the_cache_key_is_the_hash_of_the_source(tmp_path: Path) -> None:
    from analysis.engine.sweep import code_tag

    _run(Squares(), tmp_path)
    assert [p.name for p in (tmp_path / CACHE).iterdir()] == [code_tag()]


def test_a_foreign_file_at_an_output_path_is_refused_before_any_case(tmp_path: Path) -> None:
    (tmp_path / "squares.json").write_text("mine")
    study = Squares()
    with pytest.raises(OutputConflictError):
        _run(study, tmp_path)
    assert study.calls == [] and (tmp_path / "squares.json").read_text() == "mine"
    assert not (tmp_path / CACHE).exists()


def test_two_cases_with_one_label_are_refused(tmp_path: Path) -> None:
    class Twice(Squares):
        def cases(self, plan: SquaresPlan, done: Mapping[str, CaseResult]) -> list[Case]:
            return [Case("a", {"x": 1}), Case("a", {"x": 2})]

    with pytest.raises(ValueError, match="two cases"):
        _run(Twice(), tmp_path)


def test_a_case_rejects_bad_seeds_and_non_json_params() -> None:
    with pytest.raises(ValueError, match="seeds"):
        Case("a", {}, (-1,))
    with pytest.raises(ValueError, match="seeds"):
        Case("a", {}, ())
    with pytest.raises(ValueError, match="JSON"):
        Case("a", {"x": object()})
    with pytest.raises(ValueError, match="label"):
        Case("", {})
    case = Case("a", {"x": [1, 2]}, (3, 4))
    assert Case.from_point(case.point().overrides) == case


def test_a_rejected_plan_writes_nothing(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "out"
    assert main(["gps-free", "--out", str(out), "--only", "no such case"]) != 0
    assert "no such case" in capsys.readouterr().err
    assert not out.exists()
    assert main(["gps-free", "--out", str(out), "--duration", "-1"]) != 0
    assert not out.exists()


def test_a_failed_case_is_recorded_and_require_ok_names_it(tmp_path: Path) -> None:
    class Failing(Squares):
        def cases(self, plan: SquaresPlan, done: Mapping[str, CaseResult]) -> list[Case]:
            return [Case(f"x{i}", {"x": i}, (i,)) for i in range(plan.n)]

        def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
            if case.label == "x1":
                raise ValueError("bad point")
            return super().run_case(case, ctx)

        def aggregate(self, plan: SquaresPlan, results: Sequence[CaseResult]) -> dict[str, Any]:
            require_ok(results, "square")
            return {}

    with pytest.raises(RuntimeError, match=r"1 square\(s\) failed, first x1: ValueError: bad"):
        _run(Failing(), tmp_path)
    assert not (tmp_path / "squares.json").exists()
    # the failure is a record: a second run does not retry it
    again = Failing()
    with pytest.raises(RuntimeError):
        _run(again, tmp_path)
    assert again.calls == []



@pytest.mark.parametrize("name", sorted(STUDIES))
def test_every_registered_study_plans_distinct_cases_from_its_quick_options(name: str) -> None:
    study = get_study(name)
    args = build_parser().parse_args([name, "--quick", "--out", "unused"])
    plan = study.plan(args)
    cases = study.cases(plan, {})
    labels = [c.label for c in cases]
    assert cases and len(set(labels)) == len(labels)
    assert study.outputs(plan) and not any(o.startswith(CACHE) for o in study.outputs(plan))
    for case in cases:  # what a worker rebuilds from the cache key is the case itself
        assert Case.from_point(case.point().overrides) == dataclasses.replace(case, cached=True)


def test_an_uncached_case_writes_its_own_files_into_the_output(tmp_path: Path) -> None:
    class Writes(Squares):
        def outputs(self, plan: SquaresPlan) -> list[str]:
            return ["squares.json", "own.txt"]

        def cases(self, plan: SquaresPlan, done: Mapping[str, CaseResult]) -> list[Case]:
            return [Case("own", {"text": "hello"}, cached=False), Case("x0", {"x": 3})]

        def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
            if case.cached:
                assert ctx.files is None
                return {"y": 9}
            assert ctx.files is not None
            (ctx.files / "own.txt").write_text(case.params["text"])
            return {"y": 0}

    summary = _run(Writes(), tmp_path)
    assert summary == {"own": 0, "x0": 9}
    assert (tmp_path / "own.txt").read_text() == "hello"
    assert len(list((tmp_path / CACHE).glob("*/points/*.json"))) == 1  # only the cached case


def test_a_rerun_says_whether_it_resumes(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                         monkeypatch: Any) -> None:
    with pytest.raises(KeyboardInterrupt):
        _run(Squares(stop_at="x2"), tmp_path)
    assert capsys.readouterr().err.splitlines() == [
        "squares-under-test: starting: no cached points yet (3 to run)"]
    _run(Squares(), tmp_path)
    cache = tmp_path / study_mod.cache_dir()
    # x0 and x1 were cached before the interrupt: 2 of the 3 first-phase points reused
    assert capsys.readouterr().err.splitlines() == [
        f"squares-under-test: resuming: reusing 2 of 3 cached points ({cache})"]
    monkeypatch.setattr(study_mod, "cache_dir", lambda: f"{CACHE}/othertag")
    _run(Squares(), tmp_path)
    line = capsys.readouterr().err.strip()
    assert line.startswith("squares-under-test: starting over: none of the 3 points is cached")
    assert f"({cache.name}) is not reused" in line


class PrintedSquares(Squares):
    """The two-phase study with uncached cases and no files (a printed study's shape)."""

    def outputs(self, plan: SquaresPlan) -> list[str]:
        return []

    def cases(self, plan: SquaresPlan, done: Mapping[str, CaseResult]) -> list[Case]:
        return [dataclasses.replace(c, cached=False) for c in super().cases(plan, done)]

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        assert ctx.files is None  # no output folder
        return super().run_case(case, ctx)


def test_a_printed_study_runs_its_phases_in_process_and_writes_nothing(
    tmp_path: Path, monkeypatch: Any
) -> None:
    monkeypatch.chdir(tmp_path)
    study = PrintedSquares()
    summary = study_mod.run_printed(study, SquaresPlan(4), progress=False)
    # 0 + 1 + 4 + 9 = 14, then the second phase with x = 15 (as the cached runner's phases)
    assert summary == {"x0": 0, "x1": 1, "x2": 4, "x3": 9, "total": 15}
    assert study.calls == ["x0", "x1", "x2", "x3", "total"]
    assert list(tmp_path.iterdir()) == []


def test_a_printed_study_refuses_files_and_cached_cases() -> None:
    class Cached(PrintedSquares):
        def cases(self, plan: SquaresPlan, done: Mapping[str, CaseResult]) -> list[Case]:
            return [Case("x0", {"x": 0})]

    with pytest.raises(ValueError, match="writes files: run it with run_study"):
        study_mod.run_printed(Squares(), SquaresPlan(2), progress=False)
    with pytest.raises(ValueError, match="case 'x0' must be uncached"):
        study_mod.run_printed(Cached(), SquaresPlan(2), progress=False)


def test_demo_and_bench_are_printed_studies_whose_commands_print_the_summary(
    capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    import analysis.studies.bench as bench
    from analysis.studies.demo import STUDY as DEMO
    from analysis.studies.demo import DemoPlan

    plan = DEMO.plan(build_parser().parse_args(["demo", "--seed", "2"]))
    assert plan == DemoPlan(seed=2) and DEMO.outputs(plan) == []
    assert main(["demo", "--seed", "2"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == study_mod.run_printed(DEMO, plan, progress=False)
    assert printed["seed"] == 2 and printed["ready"] is True

    monkeypatch.setattr(bench, "bench_case", lambda cfg, n_runs, repeats: {
        "n_drones": cfg.flock.n_drones, "n_runs": n_runs, "repeats": repeats, "rtf": 200.0,
        "drone_seconds_per_second": 20000.0})  # fmt: skip
    assert main(["bench", "--quick", "--repeats", "2", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    names = [name for name, *_ in bench.bench_cases(True)]
    assert [c["case"] for c in out["cases"]] == names
    assert all(c["repeats"] == 2 and c["meets_target"] for c in out["cases"])
    assert [c["n_drones"] for c in out["cases"]][:3] == [15, 15, 200]
