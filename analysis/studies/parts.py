"""A study in named parts, each a list of cases and the files they make.

The diagnostics studies (:mod:`analysis.studies.shield_diagnostics`,
:mod:`analysis.studies.stop_paths`, :mod:`analysis.studies.vehicle_sets`,
:mod:`analysis.studies.large_flock`, :mod:`analysis.studies.speed_diagnostics`) share one
shape on top of :class:`analysis.studies.study.Study`: ``--part`` picks what is measured,
``--seeds`` and ``--duration`` replace the part's own (``--quick`` picks small ones),
``--only`` runs some cases. A subclass of :class:`PartStudy` names its parts and says, per
part, which cases it flies (:meth:`PartStudy.part_cases`), what one case returns
(:meth:`PartStudy.run_case`) and which files the results make (:meth:`PartStudy.files`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from analysis.engine.io import atomic_write_text, dumps_json
from analysis.studies.study import Case, CaseContext, CaseResult

__all__ = ["PartPlan", "PartStudy", "results_by_label"]


@dataclass(frozen=True)
class PartPlan:
    """What a :class:`PartStudy` runs.

    Attributes
    ----------
    part : str
        A key of the study's ``parts``.
    quick : bool
        The small version of the part (its own small seeds and durations).
    seeds : tuple of int or None
        Seeds replacing the part's own (None: the part's).
    duration : float or None
        s after the switch-on replacing the part's own (None: the part's), > 0.
    only : tuple of str
        Labels (or label prefixes ending in ``/``) to run; empty: every case of the part.
    command : str
        The command line, recorded in the files.

    Raises
    ------
    ValueError
        ``duration`` not > 0, or ``seeds`` empty or with a seed < 0.
    """

    part: str
    quick: bool = False
    seeds: tuple[int, ...] | None = None
    duration: float | None = None
    only: tuple[str, ...] = ()
    command: str = ""

    def __post_init__(self) -> None:
        if self.duration is not None and not self.duration > 0:
            raise ValueError(f"--duration must be > 0 s, got {self.duration}")
        if self.seeds is not None and (not self.seeds or min(self.seeds) < 0):
            raise ValueError(f"--seeds must name at least one seed >= 0, got {self.seeds}")

    def wants(self, label: str) -> bool:
        """Whether the case ``label`` is in the plan (``only``: exact labels or prefixes)."""
        return not self.only or any(label == o or (o.endswith("/") and label.startswith(o))
                                    for o in self.only)  # fmt: skip


def results_by_label(results: Sequence[CaseResult]) -> dict[str, dict[str, Any]]:
    """Every case's result by label.

    Raises
    ------
    RuntimeError
        A case failed (the message names the first one and its error).
    """
    failed = [r for r in results if not r.ok]
    if failed:
        err = failed[0].error or {}
        raise RuntimeError(f"{len(failed)} case(s) failed, first {failed[0].case.label}: "
                           f"{err.get('type')}: {err.get('message')}")  # fmt: skip
    return {r.case.label: dict(r.result or {}) for r in results}


def _seed_list(text: str) -> tuple[int, ...]:
    """``"A-B"`` -> the seeds A..B; ``"N"`` -> the seed N alone."""
    first, _, last = text.partition("-")
    lo, hi = int(first), int(last or first)
    if lo < 0 or hi < lo:
        raise argparse.ArgumentTypeError(f"seeds must be N or A-B with 0 <= A <= B, got {text}")
    return tuple(range(lo, hi + 1))


class PartStudy:
    """Base of a study in parts (module docstring); a subclass sets ``name``, ``help`` and
    ``parts`` (part -> one line) and implements :meth:`part_cases`, :meth:`run_case`,
    :meth:`outputs` and :meth:`files`."""

    name: str = ""
    help: str = ""
    workers: int | None = None
    parts: Mapping[str, str] = {}

    def configure(self, parser: argparse.ArgumentParser) -> None:
        """``--part``, ``--seeds A-B``, ``--duration S`` and ``--only LABEL ...``."""
        first = next(iter(self.parts))
        parser.add_argument("--part", choices=tuple(self.parts), default=first,
                            help="; ".join(f"{k}: {v}" for k, v in self.parts.items())
                            + f" (default {first})")  # fmt: skip
        parser.add_argument(
            "--seeds",
            type=_seed_list,
            default=None,
            metavar="A-B",
            help="seeds replacing the part's own",
        )
        parser.add_argument(
            "--duration",
            type=float,
            default=None,
            metavar="S",
            help="s after the switch-on, replacing the part's own",
        )
        parser.add_argument(
            "--only",
            nargs="*",
            default=None,
            metavar="LABEL",
            help="run only these cases (a label, or a prefix ending in /)",
        )

    def plan(self, args: argparse.Namespace) -> PartPlan:
        """The plan of the command line's options; :class:`ValueError` for bad input."""
        words = [f"python -m analysis {self.name}", f"--part {args.part}"]
        words += ["--quick"] if args.quick else []
        if args.seeds is not None:
            words.append(f"--seeds {args.seeds[0]}-{args.seeds[-1]}")
        if args.duration is not None:
            words.append(f"--duration {args.duration:g}")
        only = tuple(args.only or ())
        words += ["--only", *only] if only else []
        plan = PartPlan(args.part, bool(args.quick), args.seeds, args.duration, only,
                        " ".join(words))  # fmt: skip
        if not self.cases(plan, {}):
            raise ValueError(f"no case of part {args.part} is labelled {list(only)}")
        return plan

    def cases(self, plan: PartPlan, done: Mapping[str, CaseResult]) -> list[Case]:
        """The part's cases that the plan names."""
        del done
        return [c for c in self.part_cases(plan) if plan.wants(c.label)]

    def part_cases(self, plan: PartPlan) -> list[Case]:
        """Every case of ``plan.part`` (before ``only``)."""
        raise NotImplementedError

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        """One case's JSON-able result."""
        raise NotImplementedError

    def outputs(self, plan: PartPlan) -> list[str]:
        """Files the part writes, relative to the output folder."""
        raise NotImplementedError

    def files(self, plan: PartPlan, results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
        """File name -> its content (a str is written as it is, anything else as JSON)."""
        raise NotImplementedError

    def aggregate(self, plan: PartPlan, results: Sequence[CaseResult]) -> dict[str, Any]:
        """``{"command", "part", "files": name -> content}``; raises on a failed case."""
        return {"command": plan.command, "part": plan.part,
                "files": self.files(plan, results_by_label(results))}  # fmt: skip

    def render(self, plan: PartPlan, summary: dict[str, Any], stage: Path) -> None:
        """Write every file of the summary into ``stage``."""
        for name, content in summary["files"].items():
            text = content if isinstance(content, str) else json.dumps(content, indent=1)
            atomic_write_text(stage / name, text if text.endswith("\n") else text + "\n")

    def describe(self, plan: PartPlan, summary: dict[str, Any], out: Path) -> list[str]:
        """One line per file written."""
        return [f"wrote {out / name}" for name in summary["files"]]


def json_text(value: Any) -> str:
    """Strict JSON text (non-finite floats as null), one space of indent per level."""
    return dumps_json(value, indent=1)
