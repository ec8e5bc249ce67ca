"""The seed's experiment (Section 5) end to end: runs, figures, ``summary.json``, ``report.md``.

``python -m analysis reproduce [--quick] --out DIR`` runs AERIAL-A with 5, 9 and 15 drones
(the seed's flock sizes, global neighbourhood) plus AERIAL-G and MARITIME with 5 drones (and, in
full, flocks of 200 and 1000 with local neighbourhoods), writes a Figure-5-style plot, a top
view and a 3D view per run, and a summary table (with the fragments of each flock).

It is a study of the common shape (:data:`STUDY`, :mod:`analysis.studies.study`): one
uncached case per experiment (:meth:`Case.as_case`), which writes its run file and its
figures as soon as it is done; the summary, the figure of compactness against F and the
report once every case is.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from analysis.engine.claims import case_summary, run_rows
from analysis.engine.config import SimConfig, apply_overrides, load_scenario
from analysis.engine.io import OutputDir, atomic_write_text, dumps_json
from analysis.engine.loop import simulate
from analysis.engine.results import FlockRun, provenance, run_summary
from analysis.report.claims_text import overview_lines
from analysis.report.plots import plot_compactness_vs_f, save_run_figures
from analysis.studies import study

__all__ = [
    "STUDY",
    "Case",
    "ReproduceStudy",
    "case_claims",
    "default_cases",
    "planned_files",
    "reproduce",
    "summarise",
    "summary_rows",
    "write_report",
]


@dataclass(frozen=True)
class Case:
    """One experiment of the reproduction: a scenario, a flock size, overrides, seeds."""

    scenario: str
    n_drones: int
    seeds: tuple[int, ...]
    duration: float
    overrides: tuple[tuple[str, Any], ...] = ()
    name: str | None = None

    @property
    def title(self) -> str:
        """The row name: ``name``, or the scenario's when there is none."""
        return self.name or self.scenario

    @property
    def label(self) -> str:
        """File-name stem, e.g. ``aerial-a_n5``."""
        return f"{self.title}_n{self.n_drones}"

    def config(self) -> SimConfig:
        """The scenario with the flock size, duration and overrides applied."""
        cfg = load_scenario(self.scenario)
        over: dict[str, Any] = {"flock.n_drones": self.n_drones, "timing.duration": self.duration}
        over.update(dict(self.overrides))
        return apply_overrides(cfg, over)

    def as_case(self) -> study.Case:
        """This experiment as a case of :data:`STUDY` (uncached: it writes files), labelled
        :attr:`label`; :meth:`from_case` is the inverse."""
        params = {"scenario": self.scenario, "n_drones": self.n_drones,
                  "duration": self.duration, "overrides": [list(kv) for kv in self.overrides],
                  "name": self.name}  # fmt: skip
        return study.Case(self.label, params, self.seeds, cached=False)

    @classmethod
    def from_case(cls, case: study.Case) -> Case:
        """The experiment a case of :data:`STUDY` runs."""
        p = case.params
        return cls(str(p["scenario"]), int(p["n_drones"]), tuple(case.seeds),
                   float(p["duration"]), tuple((str(k), v) for k, v in p["overrides"]),
                   p["name"])  # fmt: skip


def default_cases(quick: bool) -> list[Case]:
    """The seed's experiment and its noisy and literal counterparts.

    AERIAL-A for 5/9/15 drones noiseless (the seed's Section 5) and with 0.1 m white range noise
    (its future work), AERIAL-G and MARITIME for 5, the seed read literally (``literal``) and the
    authors' method as their code runs it (``authors-code``) and the earlier seconds reading of
    their set (``authors``) for 5 and 9; GPS-free: pure inertial odometry (``aerial-a-imu``,
    9), the IMU with the flow deck (``aerial-a-flow``, 5/9/15), and pure flocking without a
    target term (``flocking``, ``flocking-flow``, 9; full: also ``aerial-a-imu``,
    ``flocking`` and ``flocking-flow`` at 15). Full only: the oracle twin of the noisy
    AERIAL-A rows (``aerial-a-white-oracle``: exact range changes, so the radius the controller
    itself reaches, shown beside radius_thr), AERIAL-A under range noise fitted to a real UWB
    flight (``aerial-a-uwb``, 5/9/15), and large flocks with local neighbourhoods:
    ``large-200`` (200, topological k = 10) and ``large-1000`` / ``large-1000-metric`` (1000
    drones, each hearing its nearest within a sensing range: topological k = 10, metric
    r_H = 3 m). Quick: 40 s after the switch, one seed each. Full: 120 s, seeds 1-10 each (the
    claims table's ten independent runs per row), seeds 1-3 for the large flocks.
    """
    seeds = (1,) if quick else tuple(range(1, 11))
    duration = 40.0 if quick else 120.0
    cases = [Case("aerial-a", n, seeds, duration) for n in (5, 9, 15)]
    cases += [Case("aerial-a-white", n, seeds, duration) for n in (5, 9, 15)]
    if not quick:
        cases += [
            Case("aerial-a-white", n, seeds, duration, (("search.predictor", "oracle"),),
                 name="aerial-a-white-oracle")
            for n in (5, 9, 15)
        ]  # fmt: skip
        # range noise fitted to real UWB readings (papers/realdata_notes.md)
        cases += [Case("aerial-a-uwb", n, seeds, duration) for n in (5, 9, 15)]
    cases.append(Case("aerial-g", 5, seeds, duration))
    cases.append(Case("maritime", 5, seeds, duration))
    cases += [Case("literal", n, seeds, duration) for n in (5, 9)]
    cases += [Case("authors-code", n, seeds, duration) for n in (5, 9)]
    cases += [Case("authors", n, seeds, duration) for n in (5, 9)]
    cases.append(Case("aerial-a-imu", 9, seeds, duration))
    cases += [Case("aerial-a-flow", n, seeds, duration) for n in (5, 9, 15)]
    cases += [Case("flocking", 9, seeds, duration), Case("flocking-flow", 9, seeds, duration)]
    if not quick:  # every GPS-free case at 15 drones as well (gps_free_notes.md Section 8)
        cases += [Case(name, 15, seeds, duration)
                  for name in ("aerial-a-imu", "flocking", "flocking-flow")]  # fmt: skip
    if not quick:  # large flocks with local neighbourhoods: seeds 1-3 (minutes per case)
        few = (1, 2, 3)
        cases.append(Case("large-200", 200, few, duration))
        cases += [Case(name, 1000, few, duration) for name in ("large-1000", "large-1000-metric")]
    return cases


def summary_rows(scenario: str, run: FlockRun, cfg: SimConfig) -> list[dict[str, Any]]:
    """One ``summary.json`` row per seed of ``run``, with the config's metric thresholds.

    Besides the keys of :func:`analysis.engine.results.run_summary`, each row carries the
    thresholds it was judged with, ``settle_window``, ``r_tar``, ``t_hold`` and ``tau``
    (``metrics.*``; s, m, s, s), and ``duration``, the last logged time after the switch-on
    (s), so the row reads on its own (:mod:`analysis.report.claims_text`).
    """
    m = cfg.metrics
    thresholds = {"settle_window": m.settle_window, "r_tar": m.r_tar, "t_hold": m.t_hold,
                  "tau": m.tau, "duration": float(run.times[-1])}
    return [
        {
            "scenario": scenario,
            "odometry": cfg.odometry.source,
            **run_summary(
                run, r, settle_window=m.settle_window, r_tar=m.r_tar, t_hold=m.t_hold, tau=m.tau
            ),
            **thresholds,
        }
        for r in range(run.n_runs)
    ]


def summarise(case: Case, run: FlockRun, cfg: SimConfig) -> list[dict[str, Any]]:
    """One summary row per seed of a case (the ``summary.json`` keys, plus the config)."""
    rows = []
    for row in summary_rows(case.title, run, cfg):
        row["config"] = run.config
        rows.append(row)
    return rows


def case_claims(case: Case, run: FlockRun, cfg: SimConfig) -> dict[str, Any]:
    """The claims of one case over its seeds (:func:`analysis.engine.claims.case_summary`).

    Means with a percentile bootstrap CI over the seeds (independent runs; the bootstrap's
    own generator is seeded from the seeds, so the interval is the same on every call), the
    worst seed, crashed or contacted runs failing every claim, and ``radius_ok`` against F
    from 15 to 30. The per-run rows are kept under ``runs``.
    """
    per_run = run_rows(run, cfg, case.title)
    rng = np.random.default_rng([*case.seeds, case.n_drones])
    return {**case_summary(per_run, rng), "runs": per_run}


def _fmt(value: Any, spec: str = ".2f") -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return format(value, spec)
    return str(value)


def write_report(rows: list[dict[str, Any]], path: Path, *, figures: dict[str, list[str]]) -> None:
    """``report.md``: the summary table and the figure links."""
    lines = [
        "# Reproduction of the seed's experiment (Section 5)",
        "",
        "Claim (seed Sec. 5.2, Fig. 5): the flock forms and stays compact, and the collision "
        "threshold dist_thr is violated only for very short moments.",
        "",
        "| scenario | odometry | drones | seed | dist_ok | min dist [m] | longest violation [s] | "
        "radius_ok | max radius settled [m] | radius_thr [m] | settle [s] | centroid err [m] | "
        "explore | crashed | contacts | fragments | STL safety [m] | STL bounded violation [s] | "
        "STL compact [m] | STL target [m] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['scenario']} | {row.get('odometry', '-')} | {row['n_drones']} | "
            f"{row['seed']} | "
            f"{_fmt(row['dist_ok_fraction'], '.3f')} | {_fmt(row['min_distance'])} | "
            f"{_fmt(row['longest_violation'])} | {_fmt(row['radius_ok_fraction'], '.3f')} | "
            f"{_fmt(row['max_radius_settled'])} | {_fmt(row['radius_thr'])} | "
            f"{_fmt(row['settle_time'], '.1f')} | {_fmt(row['centroid_target_error'])} | "
            f"{_fmt(row['explore_fraction'], '.3f')} | "
            f"{_fmt(row.get('n_crashed'))} | {_fmt(row.get('n_contacts'))} | "
            f"{_fmt(row.get('n_fragments'))} | {_fmt(row['robustness']['safety'])} | "
            f"{_fmt(row['robustness']['bounded_violation_time'])} | "
            f"{_fmt(row['robustness']['compactness'])} | "
            f"{_fmt(row['robustness']['target_holding'])} |"
        )
    lines += [
        "",
        f"dist_thr = {rows[0]['dist_thr']:.2f} m for every run. "
        "STL robustness (analysis.formal.stl): "
        "positive means the specification holds, by that margin; safety = min over the run of "
        "(min distance - dist_thr); bounded violation = tau - longest violation; compact = "
        "radius_thr - radius after the settling window; target = r_tar - centroid error over "
        "the final hold. Crashed: drones that reached the ground (z <= 0); contacts: drone "
        "pairs closer than 2 r_drone; a run with either fails the seed's claims. Fragments: "
        "connected components of the neighbourhood graph at the end of the run "
        "(analysis.engine.results.fragment_summary).",
        "",
        "## The seed's claims in plain words",
        "",
        "Each claim on every run above (analysis.report.claims_text); the seed states them "
        "for its own experiment (AERIAL-A, 5 drones, noiseless); the other rows test them "
        "further.",
        "",
        "```",
        *overview_lines(rows, max_listed=len(rows)),
        "```",
        "",
    ]
    lines += ["## Compactness against the radius factor F", "",
              "The median share of time each case was compact, for every F of the claims "
              "(the shaded region is compact; F = 20 is the threshold the claims use).", "",
              "![compactness against F](figures/compactness_vs_F.png)", ""]
    for label, files in figures.items():
        lines.append(f"## {label}")
        lines.append("")
        lines.extend(f"![{Path(f).stem}]({f})" for f in files)
        lines.append("")
    atomic_write_text(path, "\n".join(lines))


def planned_files(quick: bool) -> list[str]:
    """Relative paths of every file :func:`reproduce` writes (checked before any run)."""
    files = ["summary.json", "report.md", "figures/compactness_vs_F.png"]
    for case in default_cases(quick):
        files += [f"runs/{case.label}.npz", f"runs/{case.label}.json"]
        files += [f"figures/{case.label}_{kind}.png" for kind in ("metrics", "top", "3d")]
    return files


def reproduce(
    out_dir: Path | OutputDir, *, quick: bool, progress: bool = True, force: bool = False
) -> dict[str, Any]:
    """Run every case, write figures, ``summary.json`` and ``report.md`` into ``out_dir``.

    :func:`analysis.studies.study.run_study` of :data:`STUDY`.

    Parameters
    ----------
    out_dir : Path or OutputDir
        Output folder. Only the files of :func:`planned_files` are written there, each moved
        into place when finished (a case's run and figures as soon as the case is done; the
        summary and the report at the end), so an interrupted call keeps the finished cases
        and leaves no half-written file. Nothing else in the folder is touched.
    quick : bool
        One seed, 40 s per case instead of ten seeds, 120 s (and no oracle twins).
    progress : bool
        Progress bars on stderr.
    force : bool
        Overwrite files at those paths that this toolkit did not write.

    Returns
    -------
    dict
        The content of ``summary.json``: ``runs`` (one row per seed and case), ``claims``
        (one per case), ``provenance``, ``quick``.

    Raises
    ------
    NotADirectoryError
        ``out_dir`` exists and is a file.
    analysis.engine.io.OutputConflictError
        A file this call would write is already there and was not written by the toolkit
        (and ``force`` is False); raised before any simulation.
    """
    summary = study.run_study(STUDY, out_dir, quick, progress=progress, force=force)
    return _written(summary)


def _written(summary: Mapping[str, Any]) -> dict[str, Any]:
    """What ``summary.json`` holds, in its order (the summary less the figure list)."""
    return {key: summary[key] for key in ("runs", "claims", "provenance", "quick")}


class ReproduceStudy(study.QuickFlagStudy):
    """The seed's experiment on the study protocol (:mod:`analysis.studies.study`): plan =
    the ``--quick`` flag, one uncached case per :func:`default_cases` entry."""

    name = "reproduce"
    help = "the seed's experiment: figures, summary.json, report.md, claims"
    quick_help = "20 runs of 40 s, one seed each (about a minute on 2 cores)"

    def outputs(self, plan: bool) -> list[str]:
        """:func:`planned_files`."""
        return planned_files(plan)

    def cases(self, plan: bool, done: Mapping[str, study.CaseResult]) -> list[study.Case]:
        """Every experiment of :func:`default_cases`, in its order."""
        del done
        return [case.as_case() for case in default_cases(plan)]

    def run_case(self, case: study.Case, ctx: study.CaseContext) -> dict[str, Any]:
        """Fly one experiment, write its run and figures into ``ctx.files``; its summary rows
        (:func:`summarise`), claims (:func:`case_claims`) and figure paths."""
        if ctx.files is None:
            raise ValueError(f"case {case.label!r} writes files: it runs uncached")
        experiment = Case.from_case(case)
        cfg = experiment.config()
        run = simulate(cfg, seeds=experiment.seeds, progress=ctx.progress)
        rows = summarise(experiment, run, cfg)
        claims = case_claims(experiment, run, cfg)
        run.save(ctx.files / "runs" / experiment.label)
        files = save_run_figures(run, 0, ctx.files / "figures", experiment.label)
        return {"rows": rows, "claims": claims,
                "figures": [f.relative_to(ctx.files).as_posix() for f in files]}  # fmt: skip

    def aggregate(self, plan: bool, results: Sequence[study.CaseResult]) -> dict[str, Any]:
        """``summary.json``'s content, plus the figures of each case (for the report)."""
        study.require_ok(results)
        rows: list[dict[str, Any]] = []
        claims: list[dict[str, Any]] = []
        figures: dict[str, list[str]] = {}
        for res in results:
            assert res.result is not None  # require_ok
            rows.extend(res.result["rows"])
            claims.append(res.result["claims"])
            figures[f"{res.case.label} (seed {res.case.seeds[0]})"] = res.result["figures"]
        return {"runs": rows, "claims": claims, "provenance": provenance(), "quick": plan,
                "figures": figures}  # fmt: skip

    def render(self, plan: bool, summary: dict[str, Any], stage: Path) -> None:
        """``summary.json``, ``figures/compactness_vs_F.png`` and ``report.md``."""
        del plan
        atomic_write_text(stage / "summary.json", dumps_json(_written(summary)))
        plot_compactness_vs_f(summary["claims"], stage / "figures" / "compactness_vs_F.png")
        write_report(summary["runs"], stage / "report.md", figures=summary["figures"])

    def describe(self, plan: bool, summary: dict[str, Any], out: Path) -> list[str]:
        """One line per run, the claims in plain words, where the files are."""
        del plan
        lines = [
            f"{row['scenario']:>10} n={row['n_drones']:<3d} seed={row['seed']}: "
            f"dist_ok={row['dist_ok_fraction']:.3f} min_dist={row['min_distance']:.2f} m "
            f"radius_ok={_fmt(row['radius_ok_fraction'], '.3f')} "
            f"max_radius={_fmt(row['max_radius_settled'])} m"
            for row in summary["runs"]
        ]
        lines.append(f"\nThe seed's claims over {len(summary['runs'])} runs, in plain words "
                     "(every failing run is in report.md):")  # fmt: skip
        lines.append("\n".join(overview_lines(summary["runs"])))
        lines.append(f"wrote {out / 'report.md'}, {out / 'summary.json'} and {out / 'figures'}")
        return lines


#: The reproduction as a registered study (``python -m analysis reproduce``).
STUDY = ReproduceStudy()
