"""The findings document holds every finding of the index, each with tests that exist; the
findings read from committed results still hold in them."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[3]
PAPERS = ROOT / "papers"


def _index() -> dict[str, str]:
    """Finding id -> the index's "test or command" cell (papers/README.md)."""
    rows = re.findall(r"^\| (F\d+) \|.*\|([^|]*)\|$", (PAPERS / "README.md").read_text(), re.M)
    return {fid: cell.strip() for fid, cell in rows}


def _sections() -> dict[str, str]:
    text = (PAPERS / "findings.md").read_text(encoding="utf-8")
    parts = re.split(r"^## (F\d+)\. ", text, flags=re.M)
    return {fid: body.split("\n## ")[0] for fid, body in zip(parts[1::2], parts[2::2], strict=True)}


def test_findings_md_holds_every_finding_of_the_index_in_order() -> None:
    index, sections = _index(), _sections()
    assert len(index) >= 31
    assert list(sections) == list(index) == [f"F{k}" for k in range(1, len(index) + 1)]


def test_every_finding_names_tests_that_exist() -> None:
    """Each section's "Checked by" line is the index's cell; every test file and test it
    names exists (a finding measured only by a study names its command too)."""
    index = _index()
    for fid, body in _sections().items():
        checked = re.search(r"^Checked by: (.*)$", body, re.M)
        assert checked is not None, f"{fid} has no 'Checked by' line"
        assert checked.group(1).strip() == index[fid], fid
        files = re.findall(r"(tests/[\w/]+\.py)((?:::\w+)*)", checked.group(1))
        assert files, f"{fid} names no test"
        for path, names in files:
            assert (ROOT / path).is_file(), (fid, path)
            source = (ROOT / path).read_text(encoding="utf-8")
            for name in names.split("::")[1:]:
                assert re.search(rf"^\s*(def|class) {name}\b", source, re.M), (fid, name)


def _tuning_runs(variant: str) -> list[dict[str, Any]]:
    doc = json.loads((PAPERS / "figures" / "tuning" / "mitigations.json").read_text())
    runs = [r for r in doc["runs"] if r["variant"] == variant]
    assert len(runs) == len(doc["plan"]["seeds"]) * 6  # 3 sizes x 2 noises
    return runs


def test_f15_earlier_defaults_lost_compactness_and_the_current_ones_hold_it() -> None:
    """F15 on the committed tuning study: the earlier defaults (+sign) fall below 0.95 of
    radius_ok in a quarter of the runs and crash; the default has no run below 0.95, no crash."""
    earlier, default = _tuning_runs("+sign"), _tuning_runs("default")
    assert sum(r["radius_ok_fraction"] < 0.95 for r in earlier) >= len(earlier) // 4
    assert sum(bool(r["crashed"]) for r in earlier) > 0
    assert min(r["radius_ok_fraction"] for r in default) >= 0.95
    assert not any(r["crashed"] for r in default)


def test_f19_without_ageing_the_centroid_creeps_off_the_target() -> None:
    """F19: with the pair rule and no ageing the centroid ends metres off the target; the
    default keeps every run within 1 m, and removing only the ageing doubles its worst."""
    worst = {v: max(r["centroid_target_error"] for r in _tuning_runs(v))
             for v in ("+sign", "pair+ramp", "default", "-age")}  # fmt: skip
    assert worst["+sign"] > 10 and worst["pair+ramp"] > 10
    assert worst["default"] < 1.0 < 2 * worst["default"] < worst["-age"]


def test_f25_the_default_search_finds_no_safety_violation() -> None:
    """F25 as the committed search of ``python -m analysis paper`` ran it: under the default
    (shield on) no run of the safety search violates it."""
    doc = json.loads((PAPERS / "figures" / "falsify" / "summary.json").read_text())
    assert doc["spec"] == "safety" and doc["overrides"] == {}
    assert doc["evaluated"] == doc["budget"] > 0 and doc["violations"] == 0
    assert doc["best_robustness"] > 0 and doc["counterexamples"] == []


@pytest.mark.parametrize("rule", ["shield", "graded", "inferred"])
def test_the_committed_shield_proofs_hold_and_are_not_vacuous(rule: str) -> None:
    """figures/proofs.json holds the shield's proofs (stage ``proofs``): for every K the
    induction is proved, the hypotheses can hold together, and dropping any one of them
    (or the shield) gives a counterexample."""
    rows = [r for r in json.loads((PAPERS / "figures" / "proofs.json").read_text())["shield"]
            if r["rule"] == rule]  # fmt: skip
    ks = sorted({r["k"] for r in rows})
    assert ks == [1, 3, 8, 14]
    for k in ks:
        at_k = [r for r in rows if r["k"] == k]
        induction = {r["name"]: r["status"] for r in at_k if r["proof"] == "separation"}
        assert induction == {"init": "proved", "step": "proved", "safe": "proved"}, (rule, k)
        vacuity = {r["name"]: r["status"] for r in at_k if r["proof"] == "vacuity"}
        assert vacuity.pop("all hypotheses together") == "sat", (rule, k)
        assert "without shield" in vacuity and set(vacuity.values()) == {"counterexample"}
