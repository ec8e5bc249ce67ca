"""Numbers in the notes: every quoted figure is its results file's, and every reference resolves."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from analysis.report.notes import (
    NoteReferenceError,
    check_notes,
    code_constant,
    format_value,
    note_files,
    number_counts,
    references,
    render_text,
    resolve,
)

ROOT = Path(__file__).resolve().parents[3]

DATA = {
    "cells": [
        {"predictor": "mp", "sigma": 0.1, "r": 0.91234, "ok": True},
        {"predictor": "ekf", "sigma": 0.1, "r": 0.69912, "ok": False},
        {"predictor": "ekf", "sigma": 0.3, "r": 0.25, "ok": False},
    ],
    "summary": {"off": {"mean": 0.847}, "on": {"mean": 0.8}},
}


def _folder(tmp_path: Path) -> Path:
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "study.json").write_text(json.dumps(DATA))
    (tmp_path / "figures" / "rows.csv").write_text("n,noise,rmse\n5,white,0.125\n9,white,0.25\n")
    return tmp_path


def test_keys_select_items_filter_map_and_reduce() -> None:
    assert resolve(DATA, "cells/predictor=ekf,sigma=0.1/r") == 0.69912
    assert resolve(DATA, "cells/1/predictor") == "ekf"
    assert resolve(DATA, "cells/?predictor=ekf/len") == 2
    assert resolve(DATA, "cells/?predictor=ekf/r/max") == 0.69912
    assert resolve(DATA, "cells/*/r/min") == 0.25
    assert resolve(DATA, "cells/?ok=true/len") == 1
    assert resolve(DATA, "cells/?r>=0.5/len") == 2
    assert resolve(DATA, "cells/?r>5/len") == 0  # an empty selection counts as none
    assert resolve(DATA, "summary/*/mean/mean") == pytest.approx(0.8235)
    assert resolve(DATA, "summary/off/mean") == 0.847  # a key named like a reduction is a key


@pytest.mark.parametrize(
    ("key", "match"),
    [
        ("cells/predictor=ekf/r", "matches 2 items"),
        ("cells/predictor=ukf/r", "matches 0 items"),
        ("summary/missing", "no key 'missing'"),
        ("cells/7", "outside 3 items"),
        ("cells/*/r", "ends on a list"),
        ("cells/*/predictor/max", "not a number"),
    ],
)
def test_a_key_that_does_not_resolve_says_why(key: str, match: str) -> None:
    with pytest.raises(NoteReferenceError, match=match):
        resolve(DATA, key)


def test_the_text_sets_the_format_unless_the_title_does() -> None:
    assert format_value(0.69912, None, "0.6") == "0.70"[:3]
    assert format_value(0.69912, None, "0.000") == "0.699"
    assert format_value(0.0175, None, "+0.01") == "+0.02"
    assert format_value(0.835, "*100 .0f", "anything") == "84"
    assert format_value(21.0, None, "3") == "21"
    with pytest.raises(NoteReferenceError, match="not an integer"):
        format_value(2.5, "d", "2")
    with pytest.raises(NoteReferenceError, match="not a number"):
        format_value(0.5, None, "about half")


def test_render_fills_reference_and_inline_links_and_leaves_other_links(tmp_path: Path) -> None:
    folder = _folder(tmp_path)
    note = (
        "The EKF reaches [0.5][ekf] ([1.0][ekf] again), the M/P basis "
        "[0.0](figures/study.json#cells/predictor=mp/r); 9 drones: "
        "[0.0](figures/rows.csv#n=9/rmse \".3f\") m. See [the study](figures/study.json) and "
        "[the seed](https://example.org/#x).\n\n"
        "[ekf]: figures/study.json#cells/predictor=ekf,sigma=0.1/r\n"
    )
    out = render_text(note, folder)
    assert out.startswith("The EKF reaches [0.7][ekf] ([0.7][ekf] again), the M/P basis "
                          "[0.9](figures/study.json#cells/predictor=mp/r); 9 drones: "
                          "[0.250](figures/rows.csv")  # fmt: skip
    assert "[the study](figures/study.json)" in out and "[the seed](https://" in out
    assert [r.line for _, r in references(note)] == [1, 1, 1, 1]
    assert render_text(out, folder) == out  # rendering is idempotent


def test_a_wrong_number_makes_the_note_stale_and_a_bad_key_an_error(tmp_path: Path) -> None:
    folder = _folder(tmp_path)
    good = folder / "good.md"
    good.write_text("[0.847](figures/study.json#summary/off/mean)\n")
    wrong = folder / "wrong.md"
    wrong.write_text("[0.848](figures/study.json#summary/off/mean)\n")
    broken = folder / "broken.md"
    broken.write_text("text\n\n[x][k] m\n\n[k]: figures/missing.json#a/b\n")
    stale = check_notes([good, wrong, broken])
    assert set(stale) == {wrong, broken}
    assert stale[wrong] == "[0.847](figures/study.json#summary/off/mean)\n"
    assert stale[broken].startswith("error: line 3: [x] figures/missing.json#a/b: no results")


def test_every_note_quotes_its_results_files_exactly() -> None:
    """The committed notes are up to date: ``python -m analysis notes --write`` changes nothing."""
    stale = check_notes(note_files(ROOT))
    assert not stale, {str(p.relative_to(ROOT)): t[:300] for p, t in stale.items()}


def test_numbers_are_counted_outside_code_and_definitions(tmp_path: Path) -> None:
    folder = _folder(tmp_path)
    note = (
        "EKF [0.0][e] and 0.25 m, `0.5` and [the file](figures/study.json) 1.5.\n"
        "Hypothesis 6.173.2 and F31 are no decimal numbers.\n\n"
        "```\n2.5\n```\n\n<!-- table: numbers -->\nstale\n<!-- end table -->\n\n"
        "[e]: figures/study.json#cells/predictor=ekf,sigma=0.1/r\n"
    )
    # 0.25 and 1.5 (before a full stop) are plain; the link, code, a version, the block are not
    assert number_counts(note) == (1, 2)
    out = render_text(note, folder)
    assert "[0.7][e]" in out and "1 quoted from results files" in out and "2 plain" in out
    assert render_text(out, folder) == out
    note_path = folder / "n.md"
    note_path.write_text(out.replace("0.25 m", "0.25 m and 3.5 m"))  # one plain number more
    assert "3 plain" in check_notes([note_path])[note_path]


def test_a_definition_the_parser_would_skip_is_an_error(tmp_path: Path) -> None:
    note = "[0.7][e]\n\n[e]: figures/study.json#cells/predictor=ekf, sigma=0.1/r\n"
    with pytest.raises(NoteReferenceError, match="no definition"):
        render_text(note, _folder(tmp_path))


def test_the_notes_quote_numbers_from_results_files() -> None:
    """The check is not vacuous: the notes hold references and generated tables, every
    note says how many of its numbers are quoted, and references point into papers/figures
    (results), at a shipped scenario file or a stored counterexample (a parameter, from the
    file that sets it) or at the module that declares a cited constant."""
    texts = {p: p.read_text(encoding="utf-8") for p in note_files(ROOT)}
    assert sum(number_counts(t)[0] for t in texts.values()) > 1000
    for path, text in texts.items():
        if path.parent.name == "papers" and path.name != "reproduction.md":
            assert "<!-- table: numbers -->" in text, path.name
    refs = [(p, r) for p, t in texts.items() for _, r in references(t)]
    assert len(refs) > 100
    for path, ref in refs:
        target = (path.parent / ref.source).resolve()
        setting = target.suffix == ".toml" and target.parent in (
            ROOT / "analysis" / "scenarios", ROOT / "tests" / "data" / "counterexamples")
        constant = target.suffix == ".py" and target.relative_to(ROOT).parts[0] in (
            "ephemeral", "dynamics", "analysis")
        results = (ROOT / "papers" / "figures") in target.parents
        assert setting or constant or results, (path.name, ref)


def test_a_parameter_is_quoted_from_the_toml_file_that_sets_it(tmp_path: Path) -> None:
    (tmp_path / "scenario.toml").write_text('[range]\nsigma = 0.15\nnoise = "white"\n')
    note = "The readings carry [0.00][sigma] m of noise.\n\n[sigma]: scenario.toml#range/sigma\n"
    assert render_text(note, tmp_path).startswith("The readings carry [0.15][sigma] m")
    bad = note.replace("range/sigma", "range/mu")
    with pytest.raises(NoteReferenceError):
        render_text(bad, tmp_path)


def test_a_cited_constant_is_quoted_from_its_declaration_in_the_code(tmp_path: Path) -> None:
    """A dataclass field gives its default (a factory's value too), an attribute its value;
    checked against the objects built directly."""
    from ephemeral.agent.policy import AgentPolicy
    from ephemeral.decision.costs import CostWeights

    costs = ROOT / "ephemeral" / "decision" / "costs.py"
    policy = ROOT / "ephemeral" / "agent" / "policy.py"
    assert code_constant(costs, "CostWeights/chi_sep") == CostWeights().chi_sep
    assert code_constant(policy, "AgentPolicy/estimator") == AgentPolicy().estimator
    assert code_constant(policy, "AgentPolicy/estimator/t_thr") == AgentPolicy().estimator.t_thr
    assert code_constant(policy, "CLOSED_LOOP_WEIGHTS/w_tar") == AgentPolicy().cost.weights.w_tar
    from analysis.formal.proofs import GENERAL

    proofs = ROOT / "analysis" / "formal" / "proofs.py"
    assert code_constant(proofs, "GENERAL/a/1") == 2 * GENERAL.r_drone[1] + GENERAL.chi_sep[1]
    note = ("The slack is [9.99][chi] m.\n\n"
            "[chi]: ../ephemeral/decision/costs.py#CostWeights/chi_sep\n")
    rendered = render_text(note, ROOT / "papers")
    assert rendered.startswith("The slack is [1.35][chi] m.")
    assert number_counts(rendered) == (1, 0)
    # a file of the same module name in another tree is not the one imported: refused
    other = tmp_path / "ephemeral" / "decision"
    other.mkdir(parents=True)
    for folder in (other, other.parent):
        (folder / "__init__.py").write_text("")
    (other / "costs.py").write_text("class CostWeights:\n    chi_sep = 9.99\n")
    (tmp_path / "papers").mkdir()
    with pytest.raises(NoteReferenceError, match="imports from"):
        render_text(note, tmp_path / "papers")
    with pytest.raises(NoteReferenceError, match="no name 'chi'"):
        code_constant(costs, "CostWeights/chi")
    with pytest.raises(NoteReferenceError, match="no source file"):
        code_constant(tmp_path / "missing.py", "X")
