"""The generated proof tables of the notes, from ``figures/proofs.json``.

``figures/proofs.json`` is written by ``python -m analysis proofs --out DIR`` (and the
``proofs`` stage of ``python -m analysis paper``; :mod:`analysis.formal.catalogue`). Tables:

``proofs-two-agent``
    the seed's two-agent lemmas over the ranges ``GENERAL``: claim, status, z3 units;
``proofs-shield``
    the shield's induction and vacuity checks per rule and K (symbolic parameters);
``proofs-deployed``
    the inferred shield's claims at the numbers each configuration deploys, one column per
    configuration: the induction, its non-vacuity, the give-way and escape windows, the lemmas.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

from analysis.report.notes import TABLES

__all__ = ["proofs_deployed", "proofs_shield", "proofs_two_agent"]

_PROOFS = "figures/proofs.json"

TableFn = Callable[[Path], list[str]]


def table(name: str) -> Callable[[TableFn], TableFn]:
    """Register ``fn`` as the generated table ``name`` (as :func:`.note_tables.table`, which
    imports this module: importing it back would be a cycle)."""

    def register(fn: TableFn) -> TableFn:
        TABLES[name] = fn
        return fn

    return register


def _doc(folder: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((folder / _PROOFS).read_text(encoding="utf-8"))
    return doc


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _units(n: int) -> str:
    return f"{n / 1e6:.2f} M" if n >= 100_000 else f"{n:,}"


@table("proofs-two-agent")
def proofs_two_agent(folder: Path) -> list[str]:
    """The two-agent lemmas (group ``two-agent``): name, statement, status, z3 units."""
    lines = ["| # | claim | statement | status | z3 units |", "|---|---|---|---|---|"]
    for row in _doc(folder)["proofs"]:
        if row["group"] != "two-agent":
            continue
        number, name = row["name"].split(" ")[1:3]
        lines.append(f"| {number} | `{name}` | `{_cell(row['claim'])}` | {row['status']} | "
                     f"{_units(row['resources'])} |")  # fmt: skip
    return lines


@table("proofs-shield")
def proofs_shield(folder: Path) -> list[str]:
    """The shield's symbolic proofs (key ``shield``): per rule, the induction's status and
    step's z3 units at each K, and the vacuity checks' statuses."""
    rows = _doc(folder)["shield"]
    ks = sorted({r["k"] for r in rows})
    head = " / ".join(str(k) for k in ks)
    lines = [f"| rule | induction (init, step, safe) at K = {head} | step's z3 units | "
             "all hypotheses together | without one assumption |", "|---|---|---|---|---|"]
    for rule in dict.fromkeys(r["rule"] for r in rows):
        mine = [r for r in rows if r["rule"] == rule]
        ind = [r for r in mine if r["proof"] == "separation"]
        by_k = {k: {r["status"] for r in ind if r["k"] == k} for k in ks}
        status = " / ".join(next(iter(s)) if len(s) == 1 else "mixed" for s in by_k.values())
        steps = " / ".join(_units(r["resources"]) for r in ind if r["name"] == "step")
        vac = [r for r in mine if r["proof"] == "vacuity"]
        wit = {r["status"] for r in vac if r["name"] == "all hypotheses together"}
        drops = [r for r in vac if r["name"] != "all hypotheses together"]
        cex = sum(r["status"] == "counterexample" for r in drops)
        lines.append(f"| {rule} | {status} | {steps} | {' / '.join(sorted(wit))} | "
                     f"{cex} of {len(drops)} counterexample |")  # fmt: skip
    return lines


def _deployed_status(rows: list[dict[str, Any]]) -> str:
    statuses = [r["status"] for r in rows]
    if not statuses:
        return "-"
    if len(set(statuses)) == 1:
        return statuses[0] if len(statuses) == 1 else f"{statuses[0]} ({len(statuses)})"
    counts: dict[str, int] = defaultdict(int)
    for s in statuses:
        counts[s] += 1
    return ", ".join(f"{n} {s}" for s, n in counts.items())


@table("proofs-deployed")
def proofs_deployed(folder: Path) -> list[str]:
    """The deployed claims, one column per configuration (its range_error and K in the head);
    a window that is empty at the numbers is ``vacuous`` (**bold**)."""
    doc = _doc(folder)
    deps = doc["deployments"]
    rows = [r for r in doc["proofs"] if r["deployed"]]
    head = " | ".join(f"{d['label']}: e = {float(_frac(d['values']['range_error'])):.3g} m, "
                      f"K = {d['values']['n_neighbours']}" for d in deps)  # fmt: skip
    lines = [f"| claim at the deployed numbers | {head} |", "|---" * (len(deps) + 1) + "|"]
    groups: list[tuple[str, Callable[[dict[str, Any]], bool]]] = [
        ("induction: init, step, safe", lambda r: r["part"] == "induction"),
        ("non-vacuity: all hypotheses together, agent 0 moving",
         lambda r: r["claim_name"] == "all hypotheses together"),
        ("each assumption needed (a counterexample without it)",
         lambda r: r["claim_name"].startswith("without ")),
        ("give-way window non-empty", lambda r: r["claim_name"] == "give-way window"),
        ("escape window (a) non-empty (a neighbour that gives way)",
         lambda r: r["claim_name"] == "escape window (a)"),
        ("escape window (b) non-empty (any other neighbour)",
         lambda r: r["claim_name"] == "escape window (b)"),
        ("lemmas: inference, cap, give-way, escape parts, escape bound",
         lambda r: r["part"] == "lemmas"),
    ]  # fmt: skip
    for label, pick in groups:
        cells = []
        for d in deps:
            text = _deployed_status([r for r in rows if r["deployment"] == d["label"] and pick(r)])
            cells.append(f"**{text}**" if text == "vacuous" else text)
        lines.append(f"| {label} | {' | '.join(cells)} |")
    # the windows' edges in e, derived by hand (shield_proofs.give_way_window, escape_window)
    edges: tuple[tuple[str, Callable[[dict[str, Any]], float]], ...] = (
             ("give-way window open for e below (L_1 - L_0) / 2",
              lambda v: (_frac(v["lengths"][1]) - _frac(v["lengths"][0])) / 2),
             ("escape window (a) open for e below L_1 - R",
              lambda v: _frac(v["lengths"][1]) - _frac(v["escape_rest"])))  # fmt: skip
    for label, edge in edges:
        cells = [f"{edge(d['values']):.3f} m" for d in deps]
        lines.append(f"| {label} | {' | '.join(cells)} |")
    return lines


def _frac(text: str) -> float:
    """An exact value of ``proofs.json`` (a decimal or ``p/q``) as a float."""
    if "/" in text:
        num, den = text.split("/")
        return int(num) / int(den)
    return float(text)
