"""The plain-words run summary (analysis.report.claims_text) against the numbers it reads."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from analysis.cli import main
from analysis.report.claims_text import (
    CLAIMS,
    STATUSES,
    Verdict,
    format_verdict,
    judge_run,
    overview_lines,
    run_lines,
)


def _row(**changes: Any) -> dict[str, Any]:
    """A row where every claim holds, with ``changes`` applied."""
    row: dict[str, Any] = {
        "scenario": "aerial-a", "n_drones": 5, "seed": 1, "dist_thr": 0.28, "radius_thr": 2.0,
        "min_distance": 0.41, "dist_ok_fraction": 1.0, "longest_violation": 0.0,
        "settle_time": 3.5, "radius_ok_fraction": 1.0, "max_radius_settled": 1.6,
        "centroid_target_error": 0.3, "settle_window": 20.0, "tau": 1.0, "r_tar": 1.0,
        "t_hold": 10.0, "duration": 40.0,
        "robustness": {"target_holding": 0.6, "bounded_violation_time": 1.0},
    }  # fmt: skip
    row.update(changes)
    return row


def _status(row: dict[str, Any]) -> dict[str, str]:
    return {v.claim: v.status for v in judge_run(row)}


def test_a_good_run_holds_every_claim_with_its_numbers() -> None:
    lines = run_lines(_row())
    assert lines[0] == "aerial-a, 5 drones, seed 1:"
    assert lines[1] == "  no collision: holds (min distance 0.41 m >= dist_thr 0.28 m)"
    assert [line.split(":")[0].strip() for line in lines[1:]] == list(CLAIMS)
    assert all(": holds (" in line for line in lines[1:])


def test_a_collision_fails_with_the_distance_and_the_share_below() -> None:
    row = _row(min_distance=0.12, dist_ok_fraction=0.977, longest_violation=0.4)
    verdicts = {v.claim: v for v in judge_run(row)}
    assert verdicts["no collision"].status == "fails"
    assert "0.12 m < dist_thr 0.28 m" in verdicts["no collision"].reason
    assert "2.3 % of the time" in verdicts["no collision"].reason
    assert verdicts["violations brief"].status == "holds"  # the seed's weaker claim
    assert verdicts["violations brief"].reason == "longest violation 0.40 s < tau 1 s"


def test_distance_exactly_at_the_threshold_is_no_collision() -> None:
    assert _status(_row(min_distance=0.28))["no collision"] == "holds"  # Eq. 23 uses >=


def test_long_violation_fails_the_brief_claim() -> None:
    row = _row(min_distance=0.1, dist_ok_fraction=0.8, longest_violation=2.5)
    assert _status(row)["violations brief"] == "fails"
    assert "2.50 s >= tau 1 s" in format_verdict(judge_run(row)[1])


def test_dispersed_flock_fails_forms_and_compact() -> None:
    row = _row(settle_time=None, radius_ok_fraction=0.0, max_radius_settled=6.4)
    verdicts = {v.claim: v for v in judge_run(row)}
    assert verdicts["flock forms"].status == "fails"
    assert verdicts["compact"].status == "fails"
    assert "6.40 m > radius_thr 2.00 m after the 20 s settling window" in verdicts["compact"].reason


def test_short_run_leaves_compactness_not_judged() -> None:
    row = _row(radius_ok_fraction=None, max_radius_settled=None, duration=3.0)
    verdict = judge_run(row)[3]
    assert verdict.status == "not judged" and "20 s" in verdict.reason
    assert "over the last 3 s" in judge_run(row)[4].reason  # t_hold capped at the run length


def test_target_claim_follows_the_stl_robustness_sign() -> None:
    assert _status(_row())["holds target"] == "holds"
    row = _row(robustness={"target_holding": -2.0}, centroid_target_error=3.0)
    assert _status(row)["holds target"] == "fails"
    assert "3.00 m off at the end" in judge_run(row)[4].reason


def test_thresholds_fall_back_to_the_config() -> None:
    row = _row(min_distance=0.1, longest_violation=0.5)
    for key in ("tau", "settle_window", "r_tar", "t_hold"):
        del row[key]
    row["config"] = {"metrics": {"tau": 0.25, "settle_window": 15.0, "r_tar": 2.0,
                                 "t_hold": 5.0}}  # fmt: skip
    text = "\n".join(run_lines(row))
    assert "longest violation 0.50 s >= tau 0.25 s" in text
    assert "after the 15 s settling window" in text and "r_tar 2.00 m over the last 5 s" in text


@st.composite
def rows(draw: st.DrawFn) -> dict[str, Any]:
    thr = draw(st.floats(0.05, 1.0))
    dmin = draw(st.floats(0.0, 3.0))
    longest = 0.0 if dmin >= thr else draw(st.floats(0.01, 30.0))
    settled = draw(st.booleans())
    rthr = draw(st.floats(0.5, 5.0))
    rmax = draw(st.floats(0.1, 10.0)) if settled else None
    return _row(
        dist_thr=thr, min_distance=dmin, longest_violation=longest,
        dist_ok_fraction=1.0 if dmin >= thr else draw(st.floats(0.0, 0.999)),
        radius_thr=rthr, max_radius_settled=rmax,
        radius_ok_fraction=None if rmax is None else (1.0 if rmax <= rthr else 0.5),
        settle_time=draw(st.one_of(st.none(), st.floats(0.0, 40.0))),
        robustness={"target_holding": draw(st.floats(-5.0, 1.0).filter(lambda v: v != 0.0))},
    )  # fmt: skip


@given(rows())
def test_every_status_agrees_with_the_numbers(row: dict[str, Any]) -> None:
    status = _status(row)
    assert list(status) == list(CLAIMS) and set(status.values()) <= set(STATUSES)
    assert (status["no collision"] == "holds") == (row["min_distance"] >= row["dist_thr"])
    assert (status["violations brief"] == "holds") == (row["longest_violation"] < row["tau"])
    assert (status["flock forms"] == "holds") == (row["settle_time"] is not None)
    if row["max_radius_settled"] is None:
        assert status["compact"] == "not judged"
    else:
        assert (status["compact"] == "holds") == (row["max_radius_settled"] <= row["radius_thr"])
    assert (status["holds target"] == "holds") == (row["robustness"]["target_holding"] > 0)


@given(st.lists(rows(), min_size=1, max_size=8), st.integers(1, 4))
def test_overview_counts_add_up(batch: list[dict[str, Any]], max_listed: int) -> None:
    lines = overview_lines(batch, max_listed=max_listed)
    heads = [line for line in lines if not line.startswith("  ")]
    assert [h.split(":")[0] for h in heads] == list(CLAIMS)
    for k, head in enumerate(heads):
        statuses = [judge_run(r)[k].status for r in batch]
        assert f"holds in {statuses.count('holds')} of {len(batch)} runs" in head
        failed = statuses.count("fails")
        assert (f"fails in {failed}" in head) == (failed > 0)
        start = lines.index(head) + 1
        details = []
        for line in lines[start:]:
            if not line.startswith("  "):
                break
            details.append(line)
        named = [d for d in details if not d.startswith("  and ")]
        assert len(named) == min(failed, max_listed)
        if failed > max_listed:
            assert details[-1] == f"  and {failed - max_listed} more"


def test_bad_arguments_are_rejected() -> None:
    with pytest.raises(ValueError, match="at least one row"):
        overview_lines([])
    with pytest.raises(ValueError, match="max_listed must be >= 1"):
        overview_lines([_row()], max_listed=0)
    with pytest.raises(ValueError, match="claim must be one of"):
        Verdict("nope", "holds", "")
    with pytest.raises(ValueError, match="status must be one of"):
        Verdict("compact", "maybe", "")


def test_simulate_prints_the_claims_in_plain_words_on_stderr(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["simulate", "--scenario", "aerial-a", "--drones", "3", "--duration", "3",
            "--set", "timing.hover_time=0.5", "--out", str(tmp_path / "o"), "--no-progress"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    for line in captured.out.splitlines():
        json.loads(line)  # stdout stays JSON lines; the words go to stderr
    out = captured.err
    assert "aerial-a, 3 drones, seed 1:" in out
    for claim in CLAIMS:
        assert f"  {claim}: " in out
    assert "compact: not judged" in out  # 3 s is shorter than the 20 s settling window


def test_a_crash_fails_every_claim_and_a_contact_the_collision_claims() -> None:
    from analysis.report.claims_text import judge_run

    good = {"min_distance": 0.9, "dist_thr": 0.28, "dist_ok_fraction": 1.0,
            "longest_violation": 0.0, "radius_thr": 2.4, "radius_ok_fraction": 1.0,
            "max_radius_settled": 2.0, "settle_time": 5.0, "centroid_target_error": 0.3,
            "settle_window": 20.0, "r_tar": 1.0, "t_hold": 10.0, "tau": 1.0,
            "duration": 60.0, "robustness": {"target_holding": 0.7}}
    assert all(v.status == "holds" for v in judge_run(good))
    crashed = judge_run({**good, "n_crashed": 1, "crash_times": [[2, 31.5]]})
    assert all(v.status == "fails" and "crashed" in v.reason for v in crashed)
    touched = {v.claim: v for v in judge_run({**good, "n_contacts": 1,
                                              "first_contact_time": 4.2})}
    assert touched["no collision"].status == "fails"
    assert touched["violations brief"].status == "fails"
    assert touched["compact"].status == "holds"
