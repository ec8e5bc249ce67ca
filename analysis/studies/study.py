"""One shape for every study: plan -> cases -> run one case -> aggregate -> render.

A study answers one question with many simulations. It is written as a :class:`Study`:

* ``plan(args)`` turns the command line's options into the study's plan (a frozen
  dataclass of the study's own), rejecting bad input with :class:`ValueError`;
* ``cases(plan, done)`` lists the :class:`Case` objects to run; ``done`` holds the results
  so far by label, so that a study in two phases (tune, then score with the tuned setting)
  names its second phase once the first is done. :func:`run_study` calls it until every
  case it names has a result;
* ``run_case(case, ctx)`` runs one case and returns its JSON-able result; it must depend on
  nothing but the case (a seed names one run);
* ``aggregate(plan, results)`` turns the results, in case order, into the study's summary;
* ``render(plan, summary, stage)`` writes the study's files (tables, figures, JSON) into a
  staging folder, which :func:`run_study` moves into the output folder when it is complete.

Cases are cached: each finished case is one JSON file under ``cache/<code tag>/`` of the
output folder (:func:`analysis.engine.sweep.run_points`; the result is held as JSON text, so
it reads back exactly as ``run_case`` returned it, keys in their order), the one cache key of
every study
being :func:`analysis.engine.sweep.code_tag`, the hash of the source the result depends on
(uncommitted edits included). An interrupted study resumes and computes only the missing
cases; a changed code base starts a new folder. A case with ``cached=False`` runs in this
process and may write files of its own (``ctx.files``, moved into the output folder when the
case is done), for a case whose output is files rather than a JSON result.

Every study is reached the same way, ``python -m analysis <name>`` (:mod:`analysis.cli`
builds one command per study of :data:`analysis.studies.registry.STUDIES`).

A study that writes no files (``outputs(plan)`` empty; ``bench`` and ``demo``, which print
their summary as JSON) runs through :func:`run_printed` instead: every case uncached, in
this process, no output folder and no render; its command prints the summary.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

from analysis.engine.io import OutputDir, output_dir, strict_json
from analysis.engine.sweep import SweepPoint, code_tag, count_cached, point_key, run_points
from analysis.studies.registry import STUDIES, get_study, load_study

__all__ = [
    "CACHE",
    "Case",
    "CaseContext",
    "CaseResult",
    "QuickFlagStudy",
    "Study",
    "cache_dir",
    "key_sorted",
    "load_study",
    "require_ok",
    "resume_line",
    "run_printed",
    "run_study",
]

#: Folder of the case cache inside a study's output folder.
CACHE = "cache"

PlanT = TypeVar("PlanT")


@dataclass(frozen=True)
class Case:
    """One unit of work of a study.

    Attributes
    ----------
    label : str
        Name of the case, unique within the study's cases (a row of its table).
    params : mapping
        What the case runs, JSON-able (scenario, overrides, flock size, ...).
    seeds : tuple of int
        Seeds flown together in one batch (each names one run whatever the batch), >= 0.
    cached : bool
        Run through the cache (and the sweep's executors); False: in this process, with a
        folder for the case's own files.
    """

    label: str
    params: Mapping[str, Any] = field(default_factory=dict)
    seeds: tuple[int, ...] = (0,)
    cached: bool = True

    def __post_init__(self) -> None:
        if not self.label:
            raise ValueError("a case needs a non-empty label")
        if not self.seeds or any(int(s) != s or s < 0 for s in self.seeds):
            raise ValueError(f"seeds must be integers >= 0, at least one, got {self.seeds}")
        try:
            json.dumps(strict_json(dict(self.params)), allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"case {self.label!r}: params must be JSON values ({exc})") from exc

    def point(self) -> SweepPoint:
        """The case as a sweep point (its cache record's key)."""
        over = {"label": self.label, "params": strict_json(dict(self.params)),
                "seeds": [int(s) for s in self.seeds]}  # fmt: skip
        return SweepPoint(over, int(self.seeds[0]), point_key(over, int(self.seeds[0])))

    @classmethod
    def from_point(cls, overrides: Mapping[str, Any]) -> Case:
        """The case a sweep point holds (inverse of :meth:`point`)."""
        return cls(str(overrides["label"]), dict(overrides["params"]),
                   tuple(int(s) for s in overrides["seeds"]))  # fmt: skip


@dataclass(frozen=True)
class CaseContext:
    """What :meth:`Study.run_case` gets besides the case.

    Attributes
    ----------
    files : Path or None
        A folder for the case's own files (an uncached case); None for a cached case.
    progress : bool
        Whether the case may show progress on stderr (uncached cases only).
    """

    files: Path | None = None
    progress: bool = False


@dataclass(frozen=True)
class CaseResult:
    """The outcome of one case: its result, or the error it raised."""

    case: Case
    result: dict[str, Any] | None
    error: dict[str, Any] | None = None

    @property
    def ok(self) -> bool:
        """True when the case finished without error."""
        return self.error is None


class Study(Protocol[PlanT]):
    """A study: plan -> cases -> run one case -> aggregate -> render (module docstring).

    Attributes
    ----------
    name : str
        Its command, ``python -m analysis <name>``, and its registry key.
    help : str
        One line for ``python -m analysis --help``.
    workers : int or None
        Worker processes of its cached cases (None: one per core).
    """

    name: str
    help: str
    workers: int | None

    def configure(self, parser: argparse.ArgumentParser) -> None:
        """Add the study's own options (``--quick``, ``--out``, ``--force``,
        ``--no-progress`` and the executor options are added for every study)."""

    def plan(self, args: argparse.Namespace) -> PlanT:
        """The plan the options ask for; :class:`ValueError` for bad input."""

    def outputs(self, plan: PlanT) -> list[str]:
        """Files the study writes, relative to its output folder (checked before any run)."""

    def cases(self, plan: PlanT, done: Mapping[str, CaseResult]) -> list[Case]:
        """Every case of the plan, given the results so far (by label)."""

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        """One case's JSON-able result."""

    def aggregate(self, plan: PlanT, results: Sequence[CaseResult]) -> dict[str, Any]:
        """The summary of the results (in case order)."""

    def render(self, plan: PlanT, summary: dict[str, Any], stage: Path) -> None:
        """Write the study's files of :meth:`outputs` into ``stage``."""

    def describe(self, plan: PlanT, summary: dict[str, Any], out: Path) -> list[str]:
        """Lines for stdout once the study is written (what it found, where)."""


class QuickFlagStudy:
    """Base of a study whose plan is the ``--quick`` flag alone (no options of its own)."""

    workers: int | None = None

    def configure(self, parser: argparse.ArgumentParser) -> None:
        """No options besides the common ones."""
        del parser

    def plan(self, args: argparse.Namespace) -> bool:
        """The plan: True for ``--quick``."""
        return bool(args.quick)


def key_sorted(value: Any) -> Any:
    """``value`` with the keys of every dict in it sorted, at every depth (the order in which
    a study that read its results back from sweep records has always written them; with
    :func:`analysis.engine.io.strict_json`, such a record's exact content).

    Examples
    --------
    >>> key_sorted({"b": 1, "a": [{"d": 0, "c": 1}]})
    {'a': [{'c': 1, 'd': 0}], 'b': 1}
    """
    if isinstance(value, Mapping):
        return {k: key_sorted(value[k]) for k in sorted(value)}
    if isinstance(value, list | tuple):
        return [key_sorted(v) for v in value]
    return value


def require_ok(results: Sequence[CaseResult], what: str = "case") -> None:
    """Raise for the first failed case of ``results``, if any.

    Raises
    ------
    RuntimeError
        ``"<n> <what>(s) failed, first <label>: <type>: <message>"``.
    """
    failed = [r for r in results if not r.ok]
    if failed:
        err = failed[0].error or {}
        raise RuntimeError(f"{len(failed)} {what}(s) failed, first {failed[0].case.label}: "
                           f"{err.get('type')}: {err.get('message')}")  # fmt: skip


def cache_dir() -> str:
    """The cache folder of a study's cases, relative to its output folder:
    ``cache/<code tag>``."""
    return f"{CACHE}/{code_tag()}"


#: Key of a case record's result: the result as JSON text, so that it reads back exactly as it
#: was returned, its keys in their order and non-finite floats kept (a sweep record's own
#: dicts are written key-sorted, with null for a non-finite float).
_RESULT = "json"


def _plain(value: Any) -> Any:
    """``value`` with numpy scalars and arrays made Python, tuples made lists; non-finite
    floats kept (JSON text writes them as NaN and Infinity)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _encoded(result: Mapping[str, Any]) -> dict[str, Any]:
    return {_RESULT: json.dumps(_plain(dict(result)))}


def _decoded(record_result: Mapping[str, Any]) -> dict[str, Any]:
    value: dict[str, Any] = json.loads(record_result[_RESULT])
    return value


def _registered_case(name: str, overrides: dict[str, Any], seed: int) -> dict[str, Any]:
    """Worker entry: run one case of the registered study ``name`` (a sweep point)."""
    del seed  # the case carries its seeds
    return _encoded(get_study(name).run_case(Case.from_point(overrides), CaseContext()))


def _uncached(study: Study[Any], case: Case, out: OutputDir, progress: bool) -> CaseResult:
    with out.staging() as stage:
        result = study.run_case(case, CaseContext(files=stage, progress=progress))
    return CaseResult(case, dict(result))


def _run_cached(study: Study[Any], cases: Sequence[Case], cache: Path, executor: str,
                scheduler: str | None, progress: bool) -> dict[str, CaseResult]:  # fmt: skip
    if study.name not in _registry_names():
        executor = "serial"  # an unregistered study (a test's) cannot reach a worker
    fn = partial(_registered_case, study.name)
    if executor == "serial":
        fn = partial(_direct_case, study)
    res = run_points(fn, [c.point() for c in cases], cache,
                     executor=executor, scheduler=scheduler, workers=study.workers,
                     progress=progress)  # fmt: skip
    by_key = {c.point().key: c for c in cases}
    out_results: dict[str, CaseResult] = {}
    for rec in res.rows:
        case = by_key[rec["key"]]
        ok = rec.get("status") == "ok"
        out_results[case.label] = CaseResult(case, _decoded(rec["result"]) if ok else None,
                                             None if ok else rec.get("error"))  # fmt: skip
    return out_results


def _direct_case(study: Study[Any], overrides: dict[str, Any], seed: int) -> dict[str, Any]:
    del seed
    return _encoded(study.run_case(Case.from_point(overrides), CaseContext()))


def _registry_names() -> set[str]:
    return set(STUDIES)



def _open_cases(study: Study[PlanT], plan: PlanT, done: Mapping[str, CaseResult]
                ) -> tuple[list[str], list[Case]]:  # fmt: skip
    """The labels of every case the study names now, and those without a result yet."""
    cases = study.cases(plan, done)
    labels = [c.label for c in cases]
    if len(set(labels)) != len(labels):
        raise ValueError(f"study {study.name!r} names two cases alike")
    return labels, [c for c in cases if c.label not in done]


def resume_line(name: str, cases: Sequence[Case], cache: Path) -> str:
    """Whether a run of the study ``name`` resumes from its cache folder, in one line.

    ``reusing N of M cached points`` when some of the ``cases`` have a record in ``cache``
    (:func:`analysis.engine.sweep.count_cached`); else ``starting over`` when the cache holds
    only other code versions (``cache/<code tag>``, not reused), or ``starting`` when there is
    no cache yet.
    """
    m = len(cases)
    n = count_cached([c.point() for c in cases], cache)
    if n:
        return f"{name}: resuming: reusing {n} of {m} cached points ({cache})"
    others = sorted(p.name for p in cache.parent.glob("*") if p.is_dir() and p != cache)
    if others:
        return (f"{name}: starting over: none of the {m} points is cached for this code "
                f"version ({cache.name}); the cache of other versions ({', '.join(others)}) "
                "is not reused")
    return f"{name}: starting: no cached points yet ({m} to run)"


def run_study(
    study: Study[PlanT],
    out_dir: str | Path | OutputDir,
    plan: PlanT,
    *,
    executor: str = "process",
    scheduler: str | None = None,
    progress: bool = True,
    force: bool = False,
) -> dict[str, Any]:
    """Run (or resume) every case of ``plan``, then aggregate and render into ``out_dir``.

    Parameters
    ----------
    study : Study
    out_dir : str, Path or OutputDir
        Output folder; only :meth:`Study.outputs` and the cache folder are written there.
    plan
        The study's plan (:meth:`Study.plan`).
    executor, scheduler : str
        How cached cases run (:func:`analysis.engine.sweep.run_sweep`).
    progress : bool
        Progress on stderr.
    force : bool
        Overwrite files at the study's paths that the toolkit did not write.

    Returns
    -------
    dict
        The summary (:meth:`Study.aggregate`).

    Raises
    ------
    analysis.engine.io.OutputConflictError
        A path of the study holds something the toolkit did not write (and not ``force``);
        raised before any case runs.
    """
    cache = cache_dir()  # once: an edit of the source while the study runs changes nothing
    out = output_dir(out_dir, command=study.name, force=force, planned=study.outputs(plan),
                     planned_dirs=[cache])  # fmt: skip
    done: dict[str, CaseResult] = {}
    while True:
        labels, todo = _open_cases(study, plan, done)
        if not todo:
            break
        cached = [c for c in todo if c.cached]
        if cached and not done:  # the first batch: say whether the run resumes
            print(resume_line(study.name, cached, out.folder / cache), file=sys.stderr,
                  flush=True)
        if cached:
            done |= _run_cached(study, cached, out.claim_dir(cache), executor, scheduler,
                                progress)  # fmt: skip
        for case in (c for c in todo if not c.cached):
            if progress:
                print(f"{study.name}: {case.label}", file=sys.stderr, flush=True)
            done[case.label] = _uncached(study, case, out, progress)
    summary = study.aggregate(plan, [done[label] for label in labels])
    with out.staging() as stage:
        study.render(plan, summary, stage)
    return summary



def run_printed(study: Study[PlanT], plan: PlanT, *, progress: bool = True) -> dict[str, Any]:
    """Run every case of a study that writes no files in this process; its summary.

    The study's cases must all be uncached (there is no folder for a cache: a timing, say,
    must be measured each time) and ``study.outputs(plan)`` empty; each case gets a
    :class:`CaseContext` without a folder. Phases are followed as in :func:`run_study`.

    Raises
    ------
    ValueError
        The study writes files, names a cached case, or names two cases alike.

    Examples
    --------
    >>> from analysis.studies.demo import STUDY, DemoPlan
    >>> run_printed(STUDY, DemoPlan(seed=1), progress=False)["ready"]
    True
    """
    if study.outputs(plan):
        raise ValueError(f"study {study.name!r} writes files: run it with run_study")
    done: dict[str, CaseResult] = {}
    while True:
        labels, todo = _open_cases(study, plan, done)
        if not todo:
            break
        for case in todo:
            if case.cached:
                raise ValueError(f"study {study.name!r} writes no files, so it has no cache: "
                                 f"case {case.label!r} must be uncached")
            done[case.label] = CaseResult(
                case, dict(study.run_case(case, CaseContext(progress=progress))))
    return study.aggregate(plan, [done[label] for label in labels])
