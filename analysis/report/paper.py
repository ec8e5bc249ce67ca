"""``papers/reproduction.md``: rendered from the stage outputs in ``papers/figures``.

The stages that write those outputs are run by :mod:`analysis.studies.paper`
(``python -m analysis paper``); this module only reads them and writes the markdown, so a
stage that was not re-run keeps its last committed result (its date is in its provenance).
``run_paper`` and ``STAGES`` moved there and still resolve here, with a
:class:`DeprecationWarning`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from analysis.engine.io import OutputDir
from ephemeral._deprecated import moved

__all__ = ["write_reproduction"]

__getattr__ = moved(__name__, {name: f"analysis.studies.paper:{name}"
                               for name in ("STAGES", "run_paper")})  # fmt: skip


def _load(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8")) if path.exists() else None


def _f(value: Any, spec: str = ".2f") -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return format(value, spec)
    return str(value)


def _group(runs: list[dict[str, Any]]) -> dict[tuple[str, int], list[dict[str, Any]]]:
    out: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for r in runs:
        out.setdefault((r["scenario"], r["n_drones"]), []).append(r)
    return out


def _ci(pair: Any, spec: str = ".3f") -> str:
    return f"[{format(pair[0], spec)}, {format(pair[1], spec)}]"


def _claims_table(rep: dict[str, Any]) -> list[str]:
    """One row per case: means with bootstrap CIs over the seeds, worst seeds, verdicts.

    From the ``claims`` of ``summary.json`` (:func:`analysis.studies.reproduce.case_claims`);
    a crashed or contacted run counts as 0 in dist_ok (worst) and radius_ok. The longest
    violation comes from the per-run rows of the same runs.
    """
    longest: dict[tuple[str, int], float] = {}
    for r in rep["runs"]:
        key = (r["scenario"], r["n_drones"])
        longest[key] = max(longest.get(key, 0.0), r["longest_violation"])
    oracle = {c["n_drones"]: c for c in rep["claims"] if c["case"].endswith("-oracle")}
    lines = [
        "| case | drones | odometry | seeds | crashed / contact runs | dist_ok mean [95 % CI] "
        "| dist_ok worst (seed) | min distance worst [m] | longest violation worst [s] "
        "| radius_ok median | radius_ok mean [95 % CI] | radius_ok worst (seed) "
        "| radius_thr / median radius [m] | compact from F | compact? | collisions only brief? |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in rep["claims"]:
        key = (c["case"], c["n_drones"])
        f20 = c["radius_ok_by_F"]["20"]
        runs = c["runs"]
        worst_seed = f20["worst_seed"]
        mean20 = float(np.mean([0.0 if (x["crashed"] or x["contact"]) else x["radius_ok_by_F"]["20"]
                                for x in runs]))  # fmt: skip
        compact = "yes" if f20["median"] >= 0.95 else "no"
        brief = "yes" if longest.get(key, 0.0) <= 1.0 else "no"
        if c["dist_ok_worst"] >= 1.0:
            brief = "yes (none)"
        if c["n_contact"]:
            brief = f"no (contact in {c['n_contact']})"
        if c["n_crashed"]:
            compact = f"{compact} (crash in {c['n_crashed']})"
            brief = f"no (crash in {c['n_crashed']})"
        rad = f"{c['radius_thr']:.2f} / {c['median_radius_mean']:.2f}"
        twin = oracle.get(c["n_drones"]) if c["case"] == "aerial-a-white" else None
        if twin is not None:
            rad += f" (oracle {twin['median_radius_mean']:.2f})"
        lines.append(
            f"| {c['case']} | {c['n_drones']} | {c['odometry']} | {c['n_seeds']} | "
            f"{c['n_crashed']} / {c['n_contact']} | "
            f"{c['dist_ok_mean']:.3f} {_ci(c['dist_ok_ci'])} | "
            f"{c['dist_ok_worst']:.3f} ({c['dist_ok_worst_seed']}) | "
            f"{c['min_distance_worst']:.2f} | {longest.get(key, 0.0):.2f} | "
            f"{f20['median']:.3f} | {mean20:.3f} {_ci(c['radius_ok_ci_F20'])} | "
            f"{f20['worst']:.3f} ({worst_seed}) | {rad} | "
            f"{_f(c['compact_from_F'], '.0f')} | {compact} | {brief} |"
        )
    return lines


def _f_sensitivity(rep: dict[str, Any]) -> list[str]:
    """Median radius_ok (crashed or contacted runs as 0) of every claims row against F."""
    fs = sorted(float(f) for f in rep["claims"][0]["radius_ok_by_F"])
    lines = [
        "| case | drones | " + " | ".join(f"{f:g}" for f in fs) + " |",
        "|---|---|" + "---|" * len(fs),
    ]
    for c in rep["claims"]:
        cells = " | ".join(f"{c['radius_ok_by_F'][f'{f:g}']['median']:.2f}" for f in fs)
        lines.append(f"| {c['case']} | {c['n_drones']} | {cells} |")
    return lines


def _run_holds(r: dict[str, Any], what: str) -> bool:
    """Whether one run meets the claim; a run with a crash meets none."""
    if r.get("n_crashed", 0) > 0:
        return False
    if what == "compact":
        return bool((r["radius_ok_fraction"] or 0.0) >= 0.99)
    if what == "brief":  # drones that touched collided, however briefly
        return bool(r.get("n_contacts", 0) == 0 and r["longest_violation"] <= 1.0)
    return bool(r["centroid_target_error"] < r["radius_thr"])


def _verdict(
    groups: dict[tuple[str, int], list[dict[str, Any]]], scen: str, sizes: Sequence[int], what: str
) -> str:
    """``"5: holds (10/10)"``: the claim holds when it holds in every run; the count says in
    how many of the runs it does."""
    parts = []
    for n in sizes:
        rows = groups.get((scen, n))
        if rows:
            k = sum(_run_holds(r, what) for r in rows)
            parts.append(f"{n}: {'holds' if k == len(rows) else 'fails'} ({k}/{len(rows)})")
    return ", ".join(parts) if parts else "not run"


def _claims_vs_measured(rep: Any) -> list[str]:
    """The claims table; verdicts are computed from the reproduce runs (worst seed)."""
    g = _group(rep["runs"]) if rep is not None else {}
    lines = [
        "| seed | claim | measured by | default method | seed read literally | authors' code |",
        "|---|---|---|---|---|---|",
    ]
    for claim, where, what in (
        ("Sec. 5.2, Fig. 5: the flock forms and stays compact", "radius_ok >= 0.99", "compact"),
        (
            "Sec. 5.2: dist_thr violated only for very short moments",
            "longest violation <= 1 s",
            "brief",
        ),
        (
            "Sec. 7: the flock holds its position at the target",
            "centroid error < radius_thr",
            "target",
        ),
    ):
        lines.append(
            f"| {claim.split(':')[0]} | {claim.split(': ', 1)[1]} | {where} in every run | "
            f"noiseless {_verdict(g, 'aerial-a', (5, 9, 15), what)}; 0.1 m noise "
            f"{_verdict(g, 'aerial-a-white', (5, 9, 15), what)} | "
            f"{_verdict(g, 'literal', (5, 9), what)} | "
            f"{_verdict(g, 'authors-code', (5, 9), what)} |"
        )
    lines += [
        "| Sec. 2.1 | the double-integration error is limited since windows are short | "
        "`dynamics_notes.md` (pure inertial hover, strict-xfail test) | - | - | - |",
        "| Sec. 4.2 | two agents do not collide (steps 1-4) | z3 lemmas and falsifier: Section 5 "
        "below, `formal_notes.md`, `falsification_notes.md` | the decision rule alone: "
        "falsified (two noiseless drones spawned 0.40 m apart come to 0.247 m, six drones with "
        "dropouts touch, 0.083 m; 21 of 200 runs of `falsify --space wide --shield off` below "
        "dist_thr); proven: single-step lemmas with exact predictions only. The default, with "
        "its range-only shield (`formal_notes.md` 5.2-5.3): proven under the shield's stated "
        "bounds (range error, stop paths), 0 of 200 runs of `falsify --space wide` and 0 of 200 "
        "of `--space exact` below dist_thr, no contact in the reproduction; its cost on the "
        "moving target is 0.017 of radius_ok with exact ranges, 0.6 with 0.1 m noise | - | - |",
    ]
    return lines


def _read_csv(path: Path) -> list[dict[str, str]]:
    import csv

    if not path.exists():
        return []
    with path.open(encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def _curve_highlights(curves: Path) -> list[str]:
    """What the curves show, in numbers read from their CSV files."""
    out: list[str] = []
    c1 = {
        r["estimator"]: r
        for r in _read_csv(curves / "estimator_error_vs_range_noise.csv")
        if abs(float(r["s_thr"]) - 0.35) < 1e-9
        and abs(float(r["sigma_range"]) - 0.1) < 1e-6
        and r.get("scene") == "static"
    }
    if c1:
        parts = [
            f"{name} {float(r['rmse']):.3f} m (skill {float(r['skill']):+.2f})"
            for name, r in c1.items()
            if name in ("mp-difference", "mp-lsq", "wls-drift-unit-curved", "rls", "ekf")
        ]
        any_row = next(iter(c1.values()))
        out.append(
            "- Open loop, static neighbours, s_thr = 0.35 m, 0.1 m range noise, same samples "
            "for every predictor: RMS error of the predicted range change "
            + ", ".join(parts)
            + f"; predicting zero {float(any_row['rmse_zero']):.3f} m; Cramer-Rao bound from "
            f"the readings inside M/P's windows {float(any_row['crlb_window_readings']):.3f} m, "
            f"from the whole history {float(any_row['crlb_history']):.3f} m."
        )
    c4 = _read_csv(curves / "neighbour_motion_bias.csv")
    if c4:
        by = {float(r["speed_ratio"]): float(r["rmse"]) for r in c4}
        if 0.0 in by and 1.0 in by:
            out.append(
                f"- Neighbour motion: the error grows from {by[0.0]:.3f} m (static neighbours) to "
                f"{by[1.0]:.3f} m when the neighbours move as fast as the agent."
            )
    c5 = _read_csv(curves / "closed_loop_quality_vs_range_noise.csv")
    if c5:
        cells = [
            f"{r['n_drones']} drones {float(r['radius_ok_fraction_median']):.2f}"
            for r in c5
            if r["noise"] == "white" and abs(float(r["sigma"]) - 0.1) < 1e-6
        ]
        worst = min(float(r["dist_ok_fraction_median"]) for r in c5)
        out.append(
            "- Closed loop, 0.1 m white noise, median radius_ok over the seeds: "
            + ", ".join(cells)
            + f"; the median dist_ok is at least {worst:.2f} in every cell of the sweep."
        )
    sh = _read_csv(curves / "closed_loop_shield_paired.csv")
    if sh:
        cells = [
            f"{r['n_drones']} drones at {float(r['sigma']):g} m "
            f"{float(r['radius_ok_fraction_diff_mean']):+.3f} "
            f"[{float(r['radius_ok_fraction_diff_lo']):+.3f}, "
            f"{float(r['radius_ok_fraction_diff_hi']):+.3f}]"
            for r in sh
        ]
        closest = min(float(r["min_distance_on_worst"]) for r in sh)
        out.append(
            "- Closed loop with the default's shield (error bound 3 sigma), white noise, "
            f"{sh[0]['n_pairs']} seeds: radius_ok with the shield minus without, paired by seed "
            "(95 % t-interval): " + ", ".join(cells)
            + f"; the closest pair of any shielded run is {closest:.2f} m apart."
        )
    if out:
        out = [
            "What the curves show (numbers from their CSV files; details in `openloop_notes.md`):",
            "",
            *out,
            "",
        ]
    return out


def _section_claims(fig: Path) -> list[str]:
    """Title and Section 1: the seed's claims next to the reproduce stage's runs."""
    rep = _load(fig / "reproduce" / "summary.json")
    lines: list[str] = [
        "# Reproduction report",
        "",
        "Regenerate everything with `python -m analysis paper --out papers` (about 15 minutes on "
        "two cores; `--only reproduce` and the other stage names run one part). Every number "
        "below is read from the files the stages wrote; every run has a fixed seed.",
        "",
        "## 1. The seed's claims, one by one",
        "",
        *_claims_vs_measured(rep),
        "",
        "The authors' code column flies `authors-code` at an assumed 250 odometry callbacks per "
        "second (`ephemeral.presets.AUTHORS_CALLBACK_HZ`); how its verdicts move with that "
        "assumption (100-1000 Hz, 5, 9 and 15 drones, ten seeds each) is `authors_notes.md` "
        "Section 3 and finding F16.",
        "",
    ]
    if rep is not None and "claims" in rep:
        lines += [
            "Runs of `python -m analysis reproduce` (stage `reproduce`, "
            f"{'quick' if rep.get('quick') else 'full'}: "
            f"commit {rep['provenance'].get('git_commit') or 'unknown'}), each row over its "
            "seeds (independent runs, one batch each; percentile bootstrap CI of the mean over "
            "the seeds). A run with a crash or a contact counts as 0 in dist_ok (worst) and in "
            "radius_ok; radius_ok is at F = 20; compact = median radius_ok >= 0.95:",
            "",
            *_claims_table(rep),
            "",
            f"dist_thr = {rep['runs'][0]['dist_thr']:.2f} m (2 r_drone + r_safety, the authors' "
            "collision line); radius_thr = F r_drone |D|^(1/3) with F = 20 (the cube-root "
            "form), and the median settled radius beside it (for the noisy AERIAL-A rows also "
            "that of the oracle twin, whose exact predictions give the radius the controller "
            "itself reaches). 'compact from F' is the smallest F of 15..30 at which the median "
            "radius_ok reaches 0.95. The per-run table with the STL robustness values is "
            "`figures/reproduce/report.md`.",
            "",
            "Where each compactness verdict flips: median radius_ok against F (crashed or "
            "contacted runs count 0):",
            "",
            *_f_sensitivity(rep),
            "",
            "![compactness against F](figures/reproduce/figures/compactness_vs_F.png)",
            "",
        ]
        for (scen, n), _rows in _group(rep["runs"]).items():
            if scen in ("aerial-a", "aerial-a-white", "literal"):
                stem = f"{scen}_n{n}"
                lines.append(f"![{stem}](figures/reproduce/figures/{stem}_metrics.png)")
        lines += ["", "Trajectories (5 drones, default method):", ""]
        lines.append("![top](figures/reproduce/figures/aerial-a_n5_top.png)")
        lines.append("![3d](figures/reproduce/figures/aerial-a_n5_3d.png)")
        lines.append("")
    else:
        lines += ["(stage `reproduce` has not been run)", ""]

    return lines


def _section_defaults() -> list[str]:
    """Section 2: where the defaults differ from the seed (the presets of ephemeral.presets)."""
    lines: list[str] = []
    lines += [
        "## 2. Where the defaults differ from the seed, and why",
        "",
        "| setting | seed / authors | default here | why |",
        "|---|---|---|---|",
        "| row replacement (Sec. 2.1 step 4) | most similar row | `fresh`: the oldest row that "
        "leaves a usable basis | the literal rule livelocks (papers/README.md, finding 1) and "
        "keeps a row the moves never lean towards (finding 17) |",
        "| separation floor (Eq. 17) | flat below 2 r_drone + chi_sep | C1 ramp | the flat floor "
        "is a collapse zone (finding 6) |",
        "| t_thr | 0.5 s (seed); 512 odometry callbacks (authors' code) | 4.0 s | exploration "
        "from hover cannot travel s_thr in 0.5 s (finding 4); a slowly moving agent still "
        "writes rows (finding 19) |",
        "| P rows (Eqs. 4-5) | end minus start reading | least-squares slope over the window "
        "(the authors' code) | half the variance (`tuning.md`) |",
        "| row age | rows kept (seed), 2560 callbacks (authors' code) | 30 s | stale rows let "
        "the flock creep off the target (finding 19) |",
        "| w_tar (Eq. 18) | 6000 (authors) | 12000 | chosen on earlier runs; in the regenerated "
        "tuning study 6000 is as compact, with 2 crashed runs of 144 against none (`tuning.md`) |",
        "| exploration sign | random (seed); both signs' separation + target cost, every step "
        "(authors' code) | away from the nearest neighbour, decided once per move | "
        "findings 13 and 18 |",
        "| w_expl | 0.35 m (= s_thr) | 0.4 m | an exact step must exceed s_thr (finding 3) |",
        "| exploration move | applied once | held until the window ends | finding 5 |",
        "| radius_thr | F r_drone / cbrt(D) | F r_drone cbrt(D) | the printed form shrinks with D "
        "(finding 9) |",
        "| action | position set-point (seed), velocity x 1.5 (authors) | position set-point | the "
        "seed's reading; the authors' form is `search.action = \"velocity\"` |",
        "| safety shield | none | the range-only inferred-class shield "
        "(`presets.CLOSED_LOOP_SHIELD`) | no contact in the shielded reproduction runs and "
        "none of 200 runs of the wide falsification search below dist_thr; little compactness "
        "lost on fixed targets (findings 30-31, `formal_notes.md` 5.3) |",
        "",
    ]
    return lines


def _section_mitigations(fig: Path) -> list[str]:
    """Section 3: the mitigation study's table and figure."""
    lines: list[str] = []
    mit = fig / "mitigations" / "mitigations.md"
    lines += ["## 3. The literal method and each mitigation, side by side", ""]
    if mit.exists():
        lines.append(
            "Stage `mitigations` "
            "(`python -m analysis mitigations --out papers/figures/mitigations`):"
        )
        lines.append("")
        lines.append(mit.read_text(encoding="utf-8").strip())
        lines.append("")
        for png in sorted((fig / "mitigations").glob("*.png")):
            lines.append(f"![{png.stem}](figures/mitigations/{png.name})")
        lines.append("")
    else:
        lines += ["(stage `mitigations` has not been run)", ""]

    return lines


def _section_curves(papers: Path, fig: Path) -> list[str]:
    """Section 4: the error-vs-noise curves."""
    lines: list[str] = []
    lines += ["## 4. Error-vs-noise curves, baselines and consistency", ""]
    curves = fig / "curves"
    pngs = sorted(p for p in curves.glob("*.png")) if curves.exists() else []
    if not pngs:  # the open-loop curves written by analysis.studies.openloop directly
        pngs = sorted(fig.glob("openloop_*.png"))
    if pngs:
        lines.append(
            "Stage `curves` (`python -m analysis curves --out papers/figures/curves`); "
            "what each shows is in `openloop_notes.md`."
        )
        lines.append("")
        lines += _curve_highlights(curves)
        for png in pngs:
            lines.append(f"![{png.stem}]({png.relative_to(papers).as_posix()})")
        lines.append("")
    else:
        lines += ["(stage `curves` has not been run)", ""]

    return lines


def _section_formal(fig: Path) -> list[str]:
    """Section 5: the z3 proofs and the falsification search."""
    lines: list[str] = []
    lines += ["## 5. Formal checks", ""]
    proofs = _load(fig / "proofs.json")
    if proofs is not None:
        lines += [
            "z3 (stage `proofs`), two agents, exact range predictions, the cost of Eqs. 16-17 with "
            "the literal flat floor (the ramp default is covered by the Hypothesis property in "
            "`tests/ephemeral/decision/test_section42.py`, not by z3); parameter ranges "
            "`GENERAL` (they contain the authors' values); assumptions and the meaning of each "
            "counterexample in "
            "`formal_notes.md`:",
            "",
            "| claim | status | time [s] |",
            "|---|---|---|",
        ]
        for p in proofs["proofs"]:
            if p.get("group", "two-agent") != "two-agent":  # the shield's: formal_notes.md
                continue
            claim = p["claim"].replace("|", "\\|")
            lines.append(f"| {claim} | {p['status']} | {p['seconds']:.1f} |")
        lines.append("")
    fal = _load(fig / "falsify" / "summary.json")
    if fal is not None:
        lines += [
            f"Falsification of `{fal.get('spec')}` (stage `falsify`: "
            f"`python -m analysis falsify --spec {fal.get('spec')} --budget {fal.get('budget')}`; "
            "search space and the stored regression counterexamples in "
            "`falsification_notes.md`): "
            f"{fal.get('evaluated')} runs, {fal.get('violations', '-')} violating, best "
            f"robustness {_f(fal.get('best_robustness'), '.3f')} m.",
            "",
            "| counterexample | robustness [m] | drones | layout | range noise [m] | s_thr [m] |",
            "|---|---|---|---|---|---|",
        ]
        for c in fal.get("counterexamples", []):
            case = c.get("case", {})
            lines.append(
                f"| `figures/falsify/{c.get('file')}` | {_f(c.get('robustness'), '.3f')} | "
                f"{case.get('n_drones')} | {case.get('layout')} | {case.get('sigma')} "
                f"({case.get('noise')}) | {case.get('s_thr')} |"
            )
        lines.append("")
    lines += [
        "STL specifications (safety, compactness, target holding, bounded violation) are evaluated "
        "for every run; their robustness values are in each `summary.json` and in "
        "`figures/reproduce/report.md`. The default's range-only shield is proven to keep "
        "every pair at least dist_thr apart for any number of neighbours under its stated "
        "bounds (range error, stop paths; `formal_notes.md` Sections 5-5.3); the decision "
        "rule's own lemmas cover two agents with exact predictions. Open: any bound on "
        "Gaussian or outlier range noise (the shield's 3 sigma is none) and the rule's "
        "non-dispersion with estimated predictions; those are left to falsification.",
        "",
    ]

    return lines


def _section_speed(fig: Path) -> list[str]:
    """Section 6: the bench stage."""
    lines: list[str] = []
    bench = _load(fig / "bench.json")
    lines += ["## 6. Speed", ""]
    if bench is not None:
        lines += [
            "`python -m analysis bench` on this 2-core machine: each invocation times every "
            "case 5 times after a warm-up and takes the median; the table gives the median of "
            "three invocations and, in brackets, their range (the run-to-run spread here is "
            "about 20 %):",
            "",
            "| case | drones x runs | rtf | drone-seconds per second | target | met |",
            "|---|---|---|---|---|---|",
        ]
        for c in bench["cases"]:
            tgt = ", ".join(f"{k} >= {v:g}" for k, v in c["target"].items())
            rr = c.get("rtf_range", [c["rtf"], c["rtf"]])
            dr = c.get("drone_seconds_per_second_range", [c["drone_seconds_per_second"]] * 2)
            lines.append(
                f"| {c['case']} | {c['n_drones']} x {c['n_runs']} | {c['rtf']:.1f} "
                f"[{rr[0]:.1f}-{rr[1]:.1f}] | {c['drone_seconds_per_second']:.0f} "
                f"[{dr[0]:.0f}-{dr[1]:.0f}] | {tgt} | "
                f"{'yes' if c['meets_target'] else 'no'} |"
            )
        lines.append("")
    else:
        lines += ["(stage `bench` has not been run)", ""]

    return lines


def _section_predictors(fig: Path) -> list[str]:
    """Section 4b: which estimator a flock should fly (the predictor study)."""
    study = _load(fig / "predictors" / "study.json")
    lines = ["## 4b. Which estimator should a flock fly", ""]
    if study is None:
        return [*lines, "(the predictor study has not been run)", ""]
    cells = [c for c in study["cells"] if c["n_drones"] == 9 and c["noise"] == "white"]
    sigmas = sorted({c["sigma"] for c in cells})
    lines += [
        "`python -m analysis predictors --plan priority --out papers/figures/predictors`, then "
        "`--plan grid` (every cell of 5, 9, 15 drones x white, pink x 0-0.3 m; `field` and "
        "`wls-transported` in two cells) or `--plan full` (every predictor everywhere), each "
        "resuming the others' records: every predictor tuned with the same budget on other "
        "seeds, then flown on ten seeds per cell. Why: the range-only filters cannot hold a "
        "neighbour that moves as fast as the agent (F24), and the open-loop winners lose the "
        "flock while the unit-norm M/P variant keeps it (F25); the table of every cell, the "
        "diagnosis and the targets are in `predictors_notes.md`. 9 drones, white range noise, "
        "median radius_ok (10-90 % band), and the share of agent-ticks at which the predictor "
        "itself decided (ready; elsewhere the agents' own M/P basis did), at 0.1 m:",
        "",
        "| predictor | " + " | ".join(f"sigma {s:g} m" for s in sigmas) + " | ready at 0.1 m |",
        "|---|" + "---|" * (len(sigmas) + 1),
    ]
    for name in dict.fromkeys(c["predictor"] for c in cells):
        by = {c["sigma"]: c for c in cells if c["predictor"] == name}
        vals = " | ".join(
            f"{by[s]['radius_ok_fraction_median']:.3f} [{by[s]['radius_ok_fraction_p10']:.3f}, "
            f"{by[s]['radius_ok_fraction_p90']:.3f}]" if s in by else "-" for s in sigmas
        )
        ready = by.get(0.1, {}).get("ready_fraction_median")
        lines.append(f"| {name} | {vals} | {'-' if ready is None else f'{ready:.2f}'} |")
    lines += ["", "![predictors](figures/predictors/predictors.png)", ""]
    return lines


def _section_findings(papers: Path) -> list[str]:
    """Section 7: a link to the findings index (kept once, in ``papers/README.md``)."""
    return [
        "## 7. Findings",
        "",
        "The findings are indexed once, in `README.md` (section *Findings*): one line each, "
        "with the note that explains it and the test or command that measures it.",
        "",
    ]


def write_reproduction(papers: Path, *, out: OutputDir | None = None) -> Path:
    """Assemble ``papers/reproduction.md`` from the stage outputs in ``papers/figures``.

    Written through ``out`` (default: a new :class:`analysis.engine.io.OutputDir` of
    ``papers``), so a ``reproduction.md`` that the toolkit did not write is refused.
    """
    fig = papers / "figures"
    lines = [
        *_section_claims(fig),
        *_section_defaults(),
        *_section_mitigations(fig),
        *_section_curves(papers, fig),
        *_section_predictors(fig),
        *_section_formal(fig),
        *_section_speed(fig),
        *_section_findings(papers),
    ]
    if out is None:
        out = OutputDir(papers, command="paper")
    return out.write_text("reproduction.md", "\n".join(lines))
