"""Command line: ``python -m analysis <command> --help``.

Commands
--------
In the order a newcomer tries them; ``--help`` lists them so.

demo        the estimator learning a basis among static neighbours, and its prediction error
simulate    one scenario (``--scenario NAME|FILE``), any config key overridable with ``--set``
reproduce   the seed's experiment: figures, ``summary.json`` and ``report.md``
curves      error-vs-noise curves (CSV + PNG)
predictors  the closed-loop predictors (M/P, oracle, RLS, EKF, UKF, ...) tuned alike and compared
mitigations the seed-literal method against each mitigation, side by side
falsify     search for runs that violate a flock specification
bench       speed of the closed loop, as JSON
scaling     cost per simulated second against the flock size, stage by stage (JSON + PNG)
paper       regenerate papers/reproduction.md and its figures
realdata    noise models and every predictor on real UWB ranges (MILUV flight or --data FILE)
notes       check (or with ``--write`` render) the numbers the notes quote from results files
proofs      every z3 claim (two-agent lemmas, the shield, the shield at the deployed numbers)
api         an API reference in Markdown: one page per public module, from the docstrings

``simulate`` and ``reproduce`` end with the seed's claims in plain words (one line per claim:
holds / fails and why, :mod:`analysis.report.claims_text`); ``simulate`` writes them to stderr,
so that its stdout stays JSON lines.

Bad input (unknown scenario or key, malformed TOML, non-positive duration, an output path
that is a file) gives a one-line error on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from analysis.engine.io import dumps_json
from ephemeral.predictors import REGISTRY

__all__ = ["build_parser", "main"]


class CliError(Exception):
    """A user error reported in one line."""


def _out_dir(text: str) -> Path:
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise CliError(f"output path {path} exists and is not a directory")
    return path


def _cmd_simulate(args: argparse.Namespace) -> int:
    from analysis.engine.config import apply_overrides, load_scenario, parse_override
    from analysis.engine.drift import DriftRecorder, drift_summary, observe_all
    from analysis.engine.io import OutputDir, atomic_write_text, dumps_json
    from analysis.engine.loop import simulate
    from analysis.engine.monitors import TraceRecorder, assumptions_held, monitor_summary
    from analysis.engine.results import check_log_memory, provenance
    from analysis.report.claims_text import run_lines
    from analysis.report.plots import save_run_figures
    from analysis.studies.reproduce import summary_rows

    out_path = _out_dir(args.out)
    cfg = load_scenario(args.scenario)
    overrides: dict[str, Any] = dict(parse_override(s) for s in args.set)
    if args.drones is not None:
        overrides["flock.n_drones"] = args.drones
    if args.predictor is not None:
        overrides["search.predictor"] = args.predictor
    if args.duration is not None:
        if not args.duration > 0:
            raise CliError(f"--duration must be > 0 s, got {args.duration}")
        overrides["timing.duration"] = args.duration
    if args.seed < 0:
        raise CliError(f"--seed must be an integer >= 0, got {args.seed}")
    if args.runs < 1:
        raise CliError(f"--runs must be an integer >= 1, got {args.runs}")
    if args.log_every is not None:
        if args.log_every < 1:
            raise CliError(f"--log-every must be an integer >= 1, got {args.log_every}")
        overrides["timing.log_every"] = args.log_every
    cfg = apply_overrides(cfg, overrides)
    check_log_memory(cfg, args.runs)  # before anything is allocated or written
    figures = [f"{cfg.name}_{kind}.png" for kind in ("metrics", "top", "3d")]
    figures += _big_flock_files(cfg.name, cfg.flock.n_drones, args.animate)
    out = OutputDir(
        out_path,
        command="simulate",
        force=args.force,
        planned=["run.npz", "run.json", "summary.json", *figures],
    )
    seeds = list(range(args.seed, args.seed + args.runs))
    recorder = TraceRecorder() if args.monitors else None
    drift = DriftRecorder() if cfg.odometry.source != "truth" else None  # dead reckoning
    run = simulate(cfg, seeds=seeds, progress=not args.no_progress,
                   observer=observe_all(recorder, drift))  # fmt: skip
    rows = summary_rows(cfg.name, run, cfg)
    if drift is not None:  # each drone's dead-reckoning drift (analysis.engine.drift)
        for r, row in enumerate(rows):
            row.update(drift_summary(drift, r))
    if recorder is not None:  # each assumption's share of ticks held, and the monitors
        trace = recorder.trace()
        for r, row in enumerate(rows):
            row["monitors"] = monitor_summary(trace, r)
            row["assumptions_held"] = assumptions_held(row["monitors"])
    summary = {"runs": rows, "config": run.config, "provenance": provenance(seeds)}
    with out.staging() as stage:
        run.save(stage / "run")
        save_run_figures(run, 0, stage, cfg.name)
        _save_big_flock_views(run, stage, cfg.name, args.animate)
        atomic_write_text(stage / "summary.json", dumps_json(summary))
    for row in rows:
        print(dumps_json({k: v for k, v in row.items() if k != "config"}, indent=None))
    # stdout stays JSON lines for scripts; the words for the reader go to stderr
    print("The seed's claims, in plain words:", file=sys.stderr)
    for row in rows:
        print("\n".join(run_lines(row)), file=sys.stderr)
    print(f"wrote {out_path / 'summary.json'}, {out_path / 'run.npz'} and the figures "
          f"{cfg.name}_*.png", file=sys.stderr)
    return 0


def _big_flock_files(stem: str, n_drones: int, animate: bool) -> list[str]:
    """The fragment views ``simulate`` adds for a big flock, and the animation on request."""
    from analysis.report.flock_views import BIG_FLOCK

    files = [f"{stem}_fragments.png"] if n_drones >= BIG_FLOCK else []
    return files + ([f"{stem}_fragments.gif"] if animate else [])


def _save_big_flock_views(run: Any, stage: Path, stem: str, animate: bool) -> None:
    from analysis.report.flock_views import BIG_FLOCK, animate_fragments, plot_fragment_views

    if run.n_drones >= BIG_FLOCK:
        plot_fragment_views(run, 0, stage / f"{stem}_fragments.png")
    if animate:
        animate_fragments(run, 0, stage / f"{stem}_fragments.gif")


def _cmd_paper(args: argparse.Namespace) -> int:
    from analysis.studies.paper import run_paper

    out = _out_dir(args.out)
    only = [s.strip() for s in args.only.split(",")] if args.only else None
    print(
        run_paper(
            out, quick=args.quick, only=only, progress=not args.no_progress, force=args.force
        )
    )
    return 0


def _cmd_realdata(args: argparse.Namespace) -> int:
    from analysis.studies.realdata import RealdataParams, run_realdata

    params = RealdataParams(s_thr=args.s_thr, n_sim_seeds=args.sim_seeds, seed=args.seed,
                            held_variant=args.held_variant)
    out = _out_dir(args.out)
    data = Path(args.data) if args.data is not None else None
    if data is not None and not data.is_file():
        raise CliError(f"--data {data}: no such file")
    run_realdata(out, data=data, params=params, force=args.force)
    print(f"wrote {out / 'realdata.json'}, {out / 'realdata.md'} and the figures")
    return 0


def _cmd_notes(args: argparse.Namespace) -> int:
    from analysis.engine.io import atomic_write_text
    from analysis.report.notes import check_notes, note_files

    root = Path(args.root)
    if not (root / "papers").is_dir():
        raise CliError(f"{root} holds no papers/ folder (give the repository with --root)")
    stale = check_notes(note_files(root))
    errors = {p: t for p, t in stale.items() if t.startswith("error: ")}
    for path, text in stale.items():
        rel = path.relative_to(root)
        if path in errors:
            print(f"{rel}: {text}", file=sys.stderr)
        elif args.write:
            atomic_write_text(path, text)
            print(f"rendered {rel}")
        else:
            print(f"{rel}: out of date (python -m analysis notes --write renders it)")
    if errors or (stale and not args.write):
        return 1
    if not stale:
        print(f"every note is up to date ({len(note_files(root))} checked)")
    return 0


def _cmd_proofs(args: argparse.Namespace) -> int:
    from analysis.formal.catalogue import write_proofs

    out = _out_dir(args.out)
    path = write_proofs(out, force=args.force, progress=not args.no_progress)
    print(f"wrote {path}")
    return 0


def _cmd_api(args: argparse.Namespace) -> int:
    from analysis.report.api_docs import write_api

    out = _out_dir(args.out)
    pages = write_api(out, force=args.force)
    print(f"wrote {pages[0]} and {len(pages) - 1} module pages")
    if args.html:
        from analysis.report.sphinx_docs import write_site

        print("building the site with Sphinx (warnings are errors) ...", file=sys.stderr)
        print(f"wrote {write_site(out, force=args.force)}")
    return 0


def _cmd_study(args: argparse.Namespace) -> int:
    """Any registered study (:mod:`analysis.studies.registry`): plan, run, write, describe."""
    from analysis.studies.registry import get_study
    from analysis.studies.study import run_study

    study = get_study(args.study)
    try:
        plan = study.plan(args)  # validated before anything is written
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    out = _out_dir(args.out)
    executor = "dask" if args.scheduler else args.executor
    summary = run_study(study, out, plan, executor=executor, scheduler=args.scheduler,
                        progress=not args.no_progress, force=args.force)  # fmt: skip
    for line in study.describe(plan, summary, out):
        print(line)
    return 0


def _add_study_parser(sub: Any, name: str) -> None:
    """The command of a registered study: the common run and executor options, then its own."""
    from analysis.studies.registry import get_study

    study = get_study(name)
    p = sub.add_parser(name, help=_HELP.get(name, study.help), description=study.help)
    _add_run_options(p, getattr(study, "quick_help", "small version (a few minutes at most)"))
    _add_executor_options(p)
    study.configure(p)
    p.set_defaults(func=_cmd_study, study=name)


def _cmd_printed(args: argparse.Namespace) -> int:
    """A study that writes no files (``demo``, ``bench``): plan, run, print its summary."""
    from analysis.studies.registry import load_study
    from analysis.studies.study import run_printed

    study = load_study(args.study)
    try:
        plan = study.plan(args)
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    summary = run_printed(study, plan, progress=not getattr(args, "no_progress", False))
    for line in study.describe(plan, summary, Path()):
        print(line)
    return 0


def _add_printed_parser(sub: Any, name: str, where: str) -> None:
    """The command of a study that writes no files, at ``where`` (``"module:attribute"``):
    its own options only."""
    from analysis.studies.registry import load_study

    p = sub.add_parser(name, help=_HELP[name])
    load_study(where).configure(p)
    p.set_defaults(func=_cmd_printed, study=where)


def _cmd_falsify(args: argparse.Namespace) -> int:
    from analysis.engine.config import parse_override
    from analysis.studies.adversarial import AdversarialSpace
    from analysis.studies.falsify import (
        ADVERSARIAL,
        ADVERSARIAL_TAIL,
        EXACT,
        WIDE,
        SearchSpace,
        run_falsify,
    )
    from analysis.studies.shield_cost import VARIANTS

    if args.shield is not None and args.shield not in VARIANTS:
        raise CliError(f"--shield must be one of {', '.join(VARIANTS)}, got {args.shield!r}")
    shield = {} if args.shield is None else VARIANTS[args.shield]
    out = _out_dir(args.out)
    if not args.duration > 0:
        raise CliError(f"--duration must be > 0 s, got {args.duration}")
    if args.seed < 0:
        raise CliError(f"--seed must be an integer >= 0, got {args.seed}")
    if args.budget < 1:
        raise CliError(f"--budget must be an integer >= 1 (simulations), got {args.budget}")
    if args.ensemble < 0:
        raise CliError(f"--ensemble must be an integer >= 0, got {args.ensemble}")
    spaces: dict[str, SearchSpace | AdversarialSpace] = {
        "wide": WIDE, "exact": EXACT, "adversarial": ADVERSARIAL,
        "adversarial-tail": ADVERSARIAL_TAIL,
    }
    space = dataclasses.replace(spaces.get(args.space, SearchSpace()), ensemble=args.ensemble)
    if args.optimiser != "hypothesis":
        if not isinstance(space, AdversarialSpace):
            raise CliError(f"--optimiser {args.optimiser} searches an adversarial space's "
                           "vector; use --space adversarial or adversarial-tail")
        space = dataclasses.replace(space, optimiser=args.optimiser)
    result = run_falsify(
        args.spec,
        budget=args.budget,
        out_dir=out,
        progress=not args.no_progress,
        scenario=args.scenario,
        duration=args.duration,
        seed=args.seed,
        space=space,
        overrides={**shield, **dict(parse_override(s) for s in args.set)},
        force=args.force,
    )
    print(dumps_json(result))
    return 0


def _add_run_options(p: argparse.ArgumentParser, quick_help: str) -> None:
    """The options every long-running command shares: --quick, --out, --no-progress."""
    p.add_argument("--quick", action="store_true", help=quick_help)
    p.add_argument("--out", required=True, help="output directory")
    _add_force_option(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _add_force_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--force",
        action="store_true",
        help="overwrite files in the output directory that this toolkit did not write "
        "(only at the paths of this command's own files; nothing else is touched)",
    )


def _add_executor_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--executor",
        choices=("process", "serial", "dask"),
        default="process",
        help="how sweep points run: a local process pool (default, one worker per core), "
        "serially, or on a Dask cluster",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="Dask scheduler address (implies --executor dask; needs the 'dist' extra)",
    )


_DESCRIPTION = (
    "Range-only drone flocking (ephemeral environment learning): experiments. "
    "The commands are listed in the order to try them; each has its own --help."
)
_EPILOG = (
    "First steps: 'python -m analysis demo', then "
    "'python -m analysis reproduce --quick --out out/reproduce' and open out/reproduce/report.md."
)
_TITLE = "commands (try them in this order)"
_HELP = {  # one line per command, in the order build_parser adds them
    "demo": "one agent learns a basis among static neighbours; prints JSON",
    "simulate": "one scenario: run.npz, summary.json, 3 figures, claims in plain words",
    "reproduce": "the seed's experiment: figures, summary.json, report.md, claims",
    "curves": "error-vs-noise curves, baselines, consistency (CSV + PNG)",
    "predictors": "closed-loop predictors tuned alike, then compared",
    "mitigations": "literal method vs each mitigation, side by side (CSV, MD, PNG)",
    "falsify": "search for runs violating a specification (counterexample TOML)",
    "bench": "closed-loop speed, printed as JSON (writes nothing)",
    "scaling": "cost per simulated second against flock size, by stage (JSON + PNG)",
    "paper": "all stages, then papers/reproduction.md and its figures (the longest)",
    "realdata": "real UWB ranges: noise models fitted, every predictor scored (JSON, MD, PNG)",
    "notes": "check the numbers the notes quote against their results files",
    "proofs": "every z3 claim, the shield's at the deployed numbers too, into proofs.json",
    "api": "an API reference: one Markdown page per public module, and an index",
}


def _add_simulate_parser(sub: Any) -> None:
    """The ``simulate`` command and its options (apart, to keep :func:`build_parser` short)."""
    p = sub.add_parser("simulate", help=_HELP["simulate"])
    p.add_argument("--scenario", required=True, help="shipped scenario name or a TOML file")
    p.add_argument("--drones", type=int, default=None, help="number of drones (flock.n_drones)")
    p.add_argument("--predictor", choices=tuple(REGISTRY), default=None, metavar="NAME",
                   help="search.predictor, a name of ephemeral.predictors.REGISTRY: "
                        + ", ".join(REGISTRY))
    p.add_argument("--seed", type=int, default=1, help="first seed (default 1)")
    p.add_argument("--runs", type=int, default=1, help="Monte Carlo runs, seeds seed.. (default 1)")
    p.add_argument("--duration", type=float, default=None, help="seconds after switch-on")
    p.add_argument(
        "--log-every",
        type=int,
        default=None,
        metavar="K",
        help="log every K-th control tick (timing.log_every; default 1): a long run in "
        "bounded memory",
    )
    p.add_argument(
        "--monitors",
        action="store_true",
        help="record the shield's assumption monitors and add to each run's summary the "
        "share of ticks at which each assumption held (assumptions_held; memory grows with "
        "drones^2 x ticks)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key, e.g. --set cost.w_sep=120 (repeatable)",
    )
    p.add_argument("--animate", action="store_true",
                   help="also write an animated GIF of the top and side views, drones "
                   "coloured by fragment (SCENARIO_fragments.gif; off by default)")
    p.add_argument("--out", required=True, help="output directory")
    _add_force_option(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_simulate)


def _add_falsify_parser(sub: Any) -> None:
    """The ``falsify`` command's options."""
    p = sub.add_parser("falsify", help=_HELP["falsify"])
    p.add_argument("--spec", required=True, help="specification name (safety, compactness, ...)")
    p.add_argument("--budget", type=int, default=20, help="number of simulated runs (default 20)")
    p.add_argument("--scenario", default="aerial-a", help="base scenario (default aerial-a)")
    p.add_argument("--duration", type=float, default=30.0, help="seconds per run (default 30)")
    p.add_argument("--seed", type=int, default=0, help="search seed (default 0)")
    p.add_argument("--space", choices=("default", "wide", "exact", "adversarial",
                                        "adversarial-tail"), default="default",
                   help="search ranges: default; wide (2-15 drones, noise up to 0.1 m, outliers, "
                   "dropouts); exact (wide without range errors); adversarial (spawns in motion, "
                   "neighbours flying at their nearest, bounded adversarial range errors; "
                   "analysis/studies/adversarial.py); adversarial-tail (and the weighted tail)")
    p.add_argument("--optimiser", choices=("hypothesis", "de", "anneal"), default="hypothesis",
                   help="search: hypothesis (default); de or anneal (scipy's differential "
                   "evolution or dual annealing over the adversarial vector, seeded by --seed)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key before the search (repeatable)")
    p.add_argument("--shield", default=None, metavar="VARIANT",
                   help="fly a shield variant of analysis/studies/shield_cost.py (off, capped, "
                   "graded12, inferred42, ...: every shield key) instead of the scenario's "
                   "shield; --set goes on top")
    p.add_argument("--ensemble", type=int, default=0, metavar="K",
                   help="also replay each case K times with its spawn moved by 1 um and keep "
                   "only violations that hold in every replay (default 0; a case costs 1 + K "
                   "runs)")
    p.add_argument("--out", required=True, help="output directory")
    _add_force_option(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_falsify)


def _add_realdata_parser(sub: Any) -> None:
    """The ``realdata`` command's options."""
    p = sub.add_parser("realdata", help=_HELP["realdata"])
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--data", default=None, metavar="FILE",
                   help="a flight CSV in the MILUV format (default: the shipped segment); "
                   "tags.yaml and anchors.yaml beside it, else the shipped ones")
    p.add_argument("--s-thr", type=float, default=None, metavar="M",
                   help="smallest own move of a scored sample, m (default: the scenario's s_thr)")
    p.add_argument("--sim-seeds", type=int, default=10,
                   help="seeds of the simulated heavy-tail comparison (default 10; 0 skips it)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap and simulation seed (default 0)")
    p.add_argument("--held-variant", action="store_true",
                   help="also score point-fit-held (held readings taken as new; about 18 s "
                        "of CPU more)")
    _add_force_option(p)
    p.set_defaults(func=_cmd_realdata)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m analysis``."""
    parser = argparse.ArgumentParser(
        prog="python -m analysis", description=_DESCRIPTION, epilog=_EPILOG
    )
    from ephemeral import __version__

    parser.add_argument("--version", action="version", version=__version__,
                        help="print the toolkit's version (ephemeral.__version__) and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", title=_TITLE)

    _add_printed_parser(sub, "demo", "analysis.studies.demo:STUDY")

    _add_simulate_parser(sub)

    _add_study_parser(sub, "reproduce")

    _add_study_parser(sub, "curves")

    _add_study_parser(sub, "predictors")

    _add_study_parser(sub, "mitigations")

    _add_falsify_parser(sub)

    _add_printed_parser(sub, "bench", "analysis.studies.bench:STUDY")

    _add_study_parser(sub, "scaling")

    p = sub.add_parser("paper", help=_HELP["paper"])
    p.add_argument("--out", default="papers", help="the papers directory (default papers)")
    _add_force_option(p)
    p.add_argument("--quick", action="store_true", help="quick versions of every stage")
    p.add_argument(
        "--only",
        default=None,
        help="comma-separated stages: reproduce,mitigations,curves,"
        "falsify,bench,proofs (default: all)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_paper)

    _add_realdata_parser(sub)
    p = sub.add_parser("notes", help=_HELP["notes"])
    p.add_argument("--root", default=".", help="the repository (default: the current folder)")
    p.add_argument("--write", action="store_true",
                   help="render the out-of-date notes in place (only their quoted numbers and "
                   "generated tables change)")
    p.set_defaults(func=_cmd_notes)

    p = sub.add_parser("proofs", help=_HELP["proofs"])
    p.add_argument("--out", required=True, help="output directory (writes proofs.json)")
    _add_force_option(p)
    p.add_argument("--no-progress", action="store_true", help="no line per claim on stderr")
    p.set_defaults(func=_cmd_proofs)

    p = sub.add_parser("api", help=_HELP["api"])
    p.add_argument("--out", required=True, help="output directory (index.md, <module>.md)")
    p.add_argument("--html", action="store_true",
                   help="also build the website with Sphinx into OUT/html (sources in "
                        "OUT/sphinx; needs the docs extra)")
    _add_force_option(p)
    p.set_defaults(func=_cmd_api)

    from analysis.studies.registry import STUDIES

    for name in STUDIES:
        if name not in sub.choices:  # the studies not placed above, in the registry's order
            _add_study_parser(sub, name)
    return parser


def _one_line_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    """Warnings of a command as ``warning: <message>`` on stderr, one line each."""
    del category, filename, lineno, line
    print(f"warning: {message}", file=file if file is not None else sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    from analysis.engine.config import ConfigError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            return int(args.func(args))
    except (CliError, ConfigError, ValueError, OSError, RuntimeError, MemoryError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; finished output was kept, nothing half-written", file=sys.stderr)
        return 130
