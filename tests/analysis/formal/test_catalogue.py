"""Tests of analysis.formal.catalogue and ``python -m analysis proofs``: the JSON schema, the
outputs manifest, and z3's determinism (a status and a resource count that depend on the
claim only: not on the claims before it in the process, nor on a global z3 timeout).
"""

from __future__ import annotations

import functools
import json
from fractions import Fraction
from pathlib import Path
from typing import Any

import pytest
import z3

from analysis.cli import main
from analysis.engine.config import SimConfig
from analysis.engine.io import MANIFEST
from analysis.formal import catalogue
from analysis.formal.deployed import deployed_shield_params, deployments, with_range_error
from analysis.formal.proofs import (
    AUTHORS,
    GENERAL,
    make_solver,
    two_agent_below,
    two_agent_dead_band,
)
from analysis.formal.shield_proofs import give_way_window, inferred_separation

ROW_KEYS = {"name", "status", "claim", "assumptions", "deployed", "seconds", "rlimit"}


def _small_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """The command with the deployed group at one deployment (the full run takes minutes)."""
    one = deployments()[:1]
    monkeypatch.setattr(catalogue, "deployments", lambda: one)
    real = catalogue.run_proofs
    monkeypatch.setattr(catalogue, "run_proofs", functools.partial(real, groups=["deployed"]))


def _check_rows(rows: list[dict[str, Any]]) -> None:
    assert rows and len({r["name"] for r in rows}) == len(rows)  # names are unique
    for r in rows:
        assert ROW_KEYS <= set(r), r["name"]
        assert r["status"] in catalogue.STATUSES
        assert isinstance(r["deployed"], bool) and r["deployed"] == (r["group"] == "deployed")
        assert isinstance(r["assumptions"], list) and all(isinstance(a, str)
                                                         for a in r["assumptions"])  # fmt: skip
        assert r["seconds"] >= 0 and isinstance(r["rlimit"], int) and r["rlimit"] > 0
        assert 0 < r["resources"] < r["rlimit"]


def test_the_command_writes_proofs_json_with_its_schema(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _small_run(monkeypatch)
    assert main(["proofs", "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "proofs.json").read_text())
    assert set(doc) == {"proofs", "shield", "deployments", "statuses", "provenance"}
    assert doc["provenance"]["package"] == "ephemeral-flocking"
    _check_rows(doc["proofs"])
    assert {r["group"] for r in doc["proofs"]} == {"deployed"}
    (dep,) = doc["deployments"]
    assert dep["label"] == "aerial-a" and dep["values"]["dist_thr"] == "0.28"
    windows = {r["claim_name"]: r["status"] for r in doc["proofs"]
               if r["deployed"] and "window" in r["claim_name"]}  # fmt: skip
    assert windows == {"give-way window": "non-vacuous", "escape window (a)": "non-vacuous",
                       "escape window (b)": "non-vacuous"}  # fmt: skip
    # one progress line per claim on stderr
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == len(doc["proofs"])
    assert all(r["name"] in line for r, line in zip(doc["proofs"], err, strict=True))
    manifest = json.loads((tmp_path / MANIFEST).read_text())
    assert "proofs.json" in json.dumps(manifest)


def test_the_command_does_not_overwrite_a_file_it_did_not_write(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[int] = []

    def tiny(progress: Any = None) -> dict[str, Any]:  # what is written does not matter here
        calls.append(1)
        return {"proofs": [{"name": "x", "status": "proved"}]}

    monkeypatch.setattr(catalogue, "run_proofs", tiny)
    (tmp_path / "proofs.json").write_text("my notes")
    assert main(["proofs", "--out", str(tmp_path), "--no-progress"]) == 2
    assert (tmp_path / "proofs.json").read_text() == "my notes" and calls == []
    assert main(["proofs", "--out", str(tmp_path), "--no-progress", "--force"]) == 0
    assert json.loads((tmp_path / "proofs.json").read_text())["proofs"]
    # its own file it rewrites without --force
    assert main(["proofs", "--out", str(tmp_path), "--no-progress"]) == 0


def test_unknown_groups_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown proof groups"):
        catalogue.run_proofs(groups=["two-agents"])


def test_the_committed_proofs_hold_the_deployed_rows() -> None:
    """papers/figures/proofs.json (``python -m analysis proofs --out papers/figures``): every
    group, the deployed induction proved everywhere, the windows open without noise and
    closed from the default's 0.3 m on."""
    path = Path(__file__).resolve().parents[3] / "papers" / "figures" / "proofs.json"
    doc = json.loads(path.read_text())
    _check_rows(doc["proofs"])
    assert [d["label"] for d in doc["deployments"]] == ["aerial-a", "default", "sigma=0.2",
                                                         "sigma=0.3"]  # fmt: skip
    rows = [r for r in doc["proofs"] if r["deployed"]]
    step = {r["deployment"]: r["status"] for r in rows if r["claim_name"] == "step"}
    assert set(step.values()) == {"proved"} and len(step) == 4
    gw = {r["deployment"]: r["status"] for r in rows if r["claim_name"] == "give-way window"}
    assert gw == {"aerial-a": "non-vacuous", "default": "vacuous", "sigma=0.2": "vacuous",
                  "sigma=0.3": "vacuous"}  # fmt: skip
    assert {r["group"] for r in doc["proofs"]} == {"two-agent", "shield", "shield-lemmas",
                                                   "deployed"}  # fmt: skip


# -- determinism -------------------------------------------------------------------------


def test_a_deployed_claim_twice_and_interleaved_gives_the_same_status_and_count() -> None:
    v = deployed_shield_params(SimConfig())
    first = inferred_separation(v.n_neighbours, values=v)
    other = two_agent_dead_band(AUTHORS)  # another claim in between
    window = give_way_window(5, values=with_range_error(v, Fraction(0)))
    second = inferred_separation(v.n_neighbours, values=v)
    again = give_way_window(5, values=with_range_error(v, Fraction(0)))
    assert [(p.status, p.resources) for p in first] == [(p.status, p.resources) for p in second]
    assert (window.status, window.resources, window.model) == (
        again.status, again.resources, again.model)  # fmt: skip
    assert other.status == "counterexample" and first[1].status == "proved"


def test_a_global_z3_timeout_does_not_bound_a_claim() -> None:
    """A solver inherits z3's global ``timeout`` unless it sets its own; every solver of the
    proofs sets none (``NO_TIMEOUT``), so under a 1 ms global timeout a claim that takes
    z3 far longer gets the same status and count, and a solver of :func:`make_solver`
    decides a problem that takes nlsat tens of milliseconds."""
    base = two_agent_dead_band(AUTHORS)
    z3.set_param("timeout", 1)
    try:
        bounded = two_agent_dead_band(AUTHORS)
        ctx = z3.Context()
        x, y, w = z3.Reals("x y w", ctx=ctx)
        ours = make_solver(ctx, 10**8, tactic="qfnra-nlsat")
        ours.add(x**3 + y**3 == w**3 + 3, x * y * w > 2, x + y + w < 1, x * x + y * y < 7 * w)
        own = ours.check()
    finally:
        z3.set_param("timeout", 4294967295)
    assert (bounded.status, bounded.resources) == (base.status, base.resources)
    assert base.resources > 1000
    assert own == z3.unsat


def test_make_solver_checks_its_limit() -> None:
    with pytest.raises(ValueError, match="rlimit"):
        make_solver(z3.Context(), -1)


@pytest.mark.slow
def test_the_near_side_search_is_deterministic() -> None:
    """``two_agent_below(GENERAL, d_lo=2 r_drone)`` went to z3's default solver, whose
    nonlinear portfolio cuts its members off by wall-clock time: its resource count changed
    from run to run in one process and one run under load gave up. Now nlsat decides it:
    the same counterexample and count twice, with another claim between them."""
    first = two_agent_below(GENERAL, d_lo=2 * GENERAL.r_drone[0])
    two_agent_dead_band(GENERAL)
    second = two_agent_below(GENERAL, d_lo=2 * GENERAL.r_drone[0])
    assert first.status == second.status == "counterexample"
    assert first.resources == second.resources and first.exact == second.exact
