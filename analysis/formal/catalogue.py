"""Every machine-checked claim of the project, run in one pass: ``proofs.json``.

``python -m analysis proofs --out DIR`` (and the ``proofs`` stage of ``python -m analysis
paper``) call :func:`run_proofs` and write its result. Groups, in order:

``two-agent``
    the seed's two-agent reasoning (:func:`analysis.formal.proofs.claims` over ``GENERAL``);
``shield``
    the shield's induction and vacuity checks for the binary, graded and inferred rules at
    K = 1, 3, 8, 14 (:data:`SHIELD_PROOF_KS`), symbolic parameters;
``shield-lemmas``
    the inference, cap, give-way and escape lemmas for two classes, symbolic parameters;
``deployed``
    the inferred shield's claims at each configuration of
    :func:`analysis.formal.deployed.deployments` (exact rationals).

Each row: ``name`` (unique), ``group``, ``status``, ``claim``, ``assumptions`` (list of
strings), ``deployed`` (bool), ``seconds`` (wall time, for information: no status depends on
it), ``rlimit`` (the z3 resource limit of each solver call), ``resources`` (z3 resource units
spent), ``model`` (a counterexample's or witness's values as strings; K = 1 and the deployed
windows only). Statuses: :data:`STATUSES`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from fractions import Fraction
from pathlib import Path
from typing import Any, Final

from analysis.engine.io import OutputDir, output_dir
from analysis.engine.results import provenance
from analysis.formal import shield_proofs as sp
from analysis.formal.deployed import NON_VACUITY, Deployment, deployed_claims, deployments
from analysis.formal.proofs import GENERAL, ProofResult, claims

__all__ = ["PROOFS_FILE", "SHIELD_PROOF_KS", "STATUSES", "run_proofs", "shield_proof_rows",
           "write_proofs"]

#: The file :func:`write_proofs` writes.
PROOFS_FILE: Final = "proofs.json"

#: Neighbour counts at which the shield's symbolic proofs are run (``shield_design.md``).
SHIELD_PROOF_KS: Final = (1, 3, 8, 14)

#: What each status means.
STATUSES: Final = {
    "proved": "z3: the negated claim is unsatisfiable (every branch)",
    "counterexample": "z3 found values that satisfy the hypotheses and break the claim",
    "unknown": "a solver call ran out of its resource limit (rlimit), or a step of a "
               "composite claim failed",
    "sat": "a question (vacuity witness): the hypotheses hold together for some values",
    "unsat": "a question: the hypotheses never hold together",
    "non-vacuous": "a deployed question: the hypotheses hold together at the deployed numbers",
    "vacuous": "a deployed question: no values satisfy the hypotheses at the deployed numbers "
               "(the rule it is about never acts there; a lemma about it holds vacuously)",
}  # fmt: skip

Progress = Callable[[str], None]

_RULE_ASSUMPTIONS: Final = {"shield": sp.ASSUMPTIONS, "graded": sp.GRADED_ASSUMPTIONS,
                            "inferred": sp.INFERRED_ASSUMPTIONS}  # fmt: skip


def _strings(model: dict[str, Any]) -> dict[str, str]:
    """A model's values as text: exact rationals exactly (:func:`sp.exact_text`)."""
    return {key: sp.exact_text(v) if isinstance(v, Fraction) else str(v)
            for key, v in model.items()}  # fmt: skip


def _words(assumptions: dict[str, str]) -> list[str]:
    return [f"{key}: {text}" for key, text in assumptions.items()]


def _two_agent_row(res: ProofResult, index: int) -> dict[str, Any]:
    return {
        "name": f"two-agent {index:02d} {res.name}", "group": "two-agent", "status": res.status,
        "claim": res.claim,
        "assumptions": ["two agents, one neighbour, exact range predictions, no target term",
                        f"parameter ranges GENERAL: {res.ranges.describe()}"],
        "deployed": False, "seconds": res.seconds, "rlimit": res.rlimit,
        "resources": res.resources, "model": _strings(res.model),
    }  # fmt: skip


def shield_proof_rows() -> list[dict[str, Any]]:
    """The shield's z3 proofs (binary, graded, inferred: induction and vacuity) for each K,
    in the layout of ``proofs.json``'s key ``shield`` (``rule``, ``proof``, ``k``, ``name``,
    ``status``, ``claim``, ``resources``, ``rlimit``, ``seconds``, ``model``).

    A counterexample's or witness's values are kept for K = 1 only (for larger K they run to
    hundreds of variables; the same call gives them).
    """
    rows = []
    for rule in ("shield", "graded", "inferred"):
        for kind in ("separation", "vacuity"):
            for k in SHIELD_PROOF_KS:
                for res in getattr(sp, f"{rule}_{kind}")(k):
                    rows.append({
                        "rule": rule, "proof": kind, "k": res.k, "name": res.name,
                        "status": res.status, "claim": res.claim, "resources": res.resources,
                        "rlimit": res.rlimit, "seconds": res.seconds,
                        "model": _strings(res.model) if k == 1 else {},
                    })  # fmt: skip
    return rows


def _shield_rows(legacy: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{
        "name": f"{r['rule']} {r['proof']} K={r['k']}: {r['name']}", "group": "shield",
        "status": r["status"], "claim": r["claim"],
        "assumptions": [*_words(_RULE_ASSUMPTIONS[r["rule"]]),
                        "parameters symbolic: every dist_thr > 0, e >= 0, stop lengths >= 0"],
        "deployed": False, "seconds": r["seconds"], "rlimit": r["rlimit"],
        "resources": r["resources"], "model": r["model"],
    } for r in legacy]  # fmt: skip


def _lemma_rows() -> list[dict[str, Any]]:
    rows = []
    for fn in (sp.inference_lemma, sp.cap_lemma, sp.give_way_lemma, sp.escape_lemma,
               sp.hearing_lemma):
        for res in fn(2):
            rows.append({
                "name": f"{fn.__name__}(n=2): {res.name}", "group": "shield-lemmas",
                "status": res.status, "claim": res.claim,
                "assumptions": ["two classes, parameters symbolic and ordered "
                                "(0 <= L_0 <= L_1 < L_2, 0 < s_1 < s_2, R >= 0, g > 0)"],
                "deployed": False, "seconds": res.seconds, "rlimit": res.rlimit,
                "resources": res.resources, "model": {},
            })  # fmt: skip
    return rows


def _deployed_rows(dep: Deployment) -> list[dict[str, Any]]:
    values = dep.values
    numbers = ", ".join(f"{key} = {val}" for key, val in values.as_strings().items())
    rows = []
    for group, res in deployed_claims(values):
        question = res.status in ("sat", "unsat")
        status = NON_VACUITY[res.status] if question else res.status
        keep = question and ("window" in res.name or res.name == "all hypotheses together")
        rows.append({
            "name": f"deployed {dep.label}: {group}: {res.name}", "group": "deployed",
            "deployment": dep.label, "part": group, "claim_name": res.name,
            "status": status, "claim": res.claim,
            "assumptions": [*_words(sp.INFERRED_ASSUMPTIONS), f"configuration: {dep.source}",
                            f"at the numbers (m; exact rationals): {numbers}"],
            "deployed": True, "seconds": res.seconds, "rlimit": res.rlimit,
            "resources": res.resources, "model": _strings(res.model) if keep else {},
        })  # fmt: skip
    return rows


def run_proofs(
    progress: Progress | None = None, *, groups: Iterable[str] | None = None
) -> dict[str, Any]:
    """Every claim, as the document ``proofs.json`` holds (without its provenance).

    Parameters
    ----------
    progress
        Called with one line per claim (or per block of a composite run), e.g. ``print`` to
        stderr. None: silent.
    groups
        The groups to run (default all: ``two-agent``, ``shield``, ``shield-lemmas``,
        ``deployed``); the others are left out of the result.

    Returns
    -------
    dict
        ``proofs`` (the rows, see the module docstring), ``shield`` (the symbolic shield rows
        in their older layout, for the notes that cite them), ``deployments`` (label, source
        and exact numbers of each configuration) and ``statuses`` (:data:`STATUSES`).
    """
    chosen = set(groups) if groups is not None else {"two-agent", "shield", "shield-lemmas",
                                                     "deployed"}  # fmt: skip
    unknown = chosen - {"two-agent", "shield", "shield-lemmas", "deployed"}
    if unknown:
        raise ValueError(f"unknown proof groups {sorted(unknown)}; expected two-agent, shield, "
                         "shield-lemmas or deployed")  # fmt: skip
    say = progress if progress is not None else (lambda line: None)
    rows: list[dict[str, Any]] = []

    def emit(new: list[dict[str, Any]]) -> None:
        for row in new:
            say(f"{row['status']:>14}  {row['seconds']:7.2f} s  {row['name']}")
        rows.extend(new)

    if "two-agent" in chosen:
        for i, claim in enumerate(claims(GENERAL), 1):
            emit([_two_agent_row(claim(), i)])
    legacy: list[dict[str, Any]] = []
    if "shield" in chosen:
        legacy = shield_proof_rows()
        emit(_shield_rows(legacy))
    if "shield-lemmas" in chosen:
        emit(_lemma_rows())
    deps = deployments() if "deployed" in chosen else []
    for dep in deps:
        emit(_deployed_rows(dep))
    return {
        "proofs": rows,
        "shield": legacy,
        "deployments": [{"label": d.label, "source": d.source, "values": d.values.as_strings()}
                        for d in deps],
        "statuses": dict(STATUSES),
    }  # fmt: skip


def write_proofs(
    out: str | Path | OutputDir, *, force: bool = False, progress: bool = True
) -> Path:
    """Run every claim and write ``proofs.json`` (with its provenance) into ``out``.

    The output folder's manifest (:class:`analysis.engine.io.OutputDir`) is checked before
    any claim runs: a ``proofs.json`` there that this toolkit did not write is not
    overwritten (``force`` overwrites that one file). Progress: one line per claim on stderr.

    Returns
    -------
    Path
        The file written.
    """
    target = output_dir(out, command="proofs", force=force, planned=[PROOFS_FILE])

    def say(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    doc = run_proofs(say if progress else None)
    doc["provenance"] = provenance()
    return target.write_json(PROOFS_FILE, doc)
