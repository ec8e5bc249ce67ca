"""``python -m analysis paper``: run the stages, then regenerate ``papers/reproduction.md``.

Stages (each writes into ``papers/figures/<stage>`` and can be run alone with ``--only``):

``reproduce``    the seed's experiment (:func:`analysis.studies.reproduce.reproduce`), fixed seeds
``mitigations``  the literal method against each mitigation (:mod:`analysis.studies.mitigations`)
``curves``       error-vs-noise curves, baselines, consistency (:mod:`analysis.studies.curves`)
``falsify``      safety falsification search (:mod:`analysis.studies.falsify`)
``bench``        closed-loop speed (:mod:`analysis.studies.bench`)
``proofs``       every z3 claim (:mod:`analysis.formal.catalogue`, as ``python -m analysis proofs``)

This module runs them; the report itself is rendered by
:func:`analysis.report.paper.write_reproduction` from whatever the stages left in
``papers/figures``, so a stage that was not re-run keeps its last committed result (its date
is in its provenance).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from analysis.engine.io import OutputDir
from analysis.engine.results import provenance
from analysis.report.paper import write_reproduction

__all__ = ["STAGES", "run_paper"]

STAGES = ("reproduce", "mitigations", "curves", "falsify", "bench", "proofs")


def _stage_reproduce(fig: OutputDir, quick: bool, progress: bool) -> None:
    from analysis.studies.reproduce import reproduce

    reproduce(fig.sub("reproduce"), quick=quick, progress=progress)


def _stage_mitigations(fig: OutputDir, quick: bool, progress: bool) -> None:
    from analysis.studies.mitigations import run_mitigations

    run_mitigations(fig.sub("mitigations"), quick=quick, progress=progress)


def _stage_curves(fig: OutputDir, quick: bool, progress: bool) -> None:
    from analysis.studies.curves import run_curves

    run_curves(fig.sub("curves"), quick=quick, progress=progress)


def _falsify_budget(quick: bool) -> int:
    return 8 if quick else 40


def _stage_falsify(fig: OutputDir, quick: bool, progress: bool) -> None:
    from analysis.studies.falsify import run_falsify

    run_falsify(
        "safety", budget=_falsify_budget(quick), out_dir=fig.sub("falsify"), progress=progress
    )


def _stage_bench(fig: OutputDir, quick: bool, progress: bool) -> None:
    from analysis.studies.bench import run_bench

    # the machine's run-to-run spread is large: three invocations, each a median of five
    trials = [run_bench(quick=quick, repeats=5, progress=progress) for _ in range(3)]
    result = trials[1]
    for i, case in enumerate(result["cases"]):
        for key in ("rtf", "drone_seconds_per_second"):
            values = sorted(t["cases"][i][key] for t in trials)
            case[key] = values[1]
            case[f"{key}_range"] = [values[0], values[-1]]
        case["meets_target"] = all(case[k] >= v for k, v in case["target"].items())
    result["invocations"] = 3
    result["provenance"] = provenance()
    fig.write_json("bench.json", result)


def _stage_proofs(fig: OutputDir, quick: bool, progress: bool) -> None:
    from analysis.formal.catalogue import write_proofs

    del quick
    write_proofs(fig, progress=progress)


_RUNNERS = {
    "reproduce": _stage_reproduce,
    "mitigations": _stage_mitigations,
    "curves": _stage_curves,
    "falsify": _stage_falsify,
    "bench": _stage_bench,
    "proofs": _stage_proofs,
}


def _planned(stages: Sequence[str], quick: bool, papers: Path) -> tuple[list[str], list[str]]:
    """Files and folders (relative to ``papers``) that the selected stages write."""
    from analysis.studies.curves import planned_outputs
    from analysis.studies.mitigations.run import MITIGATION_FILES
    from analysis.studies.reproduce import planned_files
    from analysis.studies.study import cache_dir

    files, dirs = ["reproduction.md"], []
    for stage in stages:
        if stage == "reproduce":
            files += [f"figures/reproduce/{f}" for f in planned_files(quick)]
        elif stage == "mitigations":
            files += [f"figures/mitigations/{f}" for f in MITIGATION_FILES]
            dirs.append(f"figures/mitigations/{cache_dir()}")
        elif stage == "curves":
            c_files, c_dirs = planned_outputs(quick)
            files += [f"figures/curves/{f}" for f in c_files]
            dirs += [f"figures/curves/{d}" for d in c_dirs]
        elif stage == "falsify":
            folder = papers / "figures" / "falsify"
            files += [f"figures/falsify/{f}" for f in ("summary.json", "evaluations.jsonl")]
            files += [
                f"figures/falsify/{p.name}"
                for p in sorted(folder.glob("counterexample_[0-9][0-9].toml"))
            ]
        else:
            files.append(f"figures/{stage}.json")
    return files, dirs


def run_paper(
    papers: Path,
    *,
    quick: bool,
    only: Sequence[str] | None = None,
    progress: bool = True,
    force: bool = False,
) -> Path:
    """Run the selected stages (all by default), then write ``papers/reproduction.md``.

    Every file a selected stage writes is checked before the first stage runs: a file there
    that this toolkit did not write (see :mod:`analysis.engine.io`) stops the command with
    :class:`analysis.engine.io.OutputConflictError` unless ``force``.
    """
    stages = list(STAGES if not only else only)
    unknown = [s for s in stages if s not in STAGES]
    if unknown:
        raise ValueError(f"unknown stage(s) {unknown}; valid: {', '.join(STAGES)}")
    files, dirs = _planned(stages, quick, Path(papers))
    out = OutputDir(papers, command="paper", force=force, planned=files, planned_dirs=dirs)
    fig = out.sub("figures")
    for stage in stages:
        _RUNNERS[stage](fig, quick, progress)
    return write_reproduction(papers, out=out)
