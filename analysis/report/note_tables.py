"""The generated tables of the notes (``<!-- table: NAME -->`` blocks of :mod:`.notes`).

Each function takes the folder of the note and returns the table's markdown lines, read from
the results files under ``figures/``; :func:`table` registers it under its name.
"""

from __future__ import annotations

import csv
import json
import statistics
from collections.abc import Callable
from pathlib import Path
from typing import Any

from analysis.report.notes import register_table

__all__ = ["table"]

TableFn = Callable[[Path], list[str]]


table = register_table  #: register ``fn`` as the generated table ``name``


# -- the predictor study (figures/predictors/study.json, python -m analysis predictors) ------

_STUDY = "figures/predictors/study.json"
_DIAGNOSTICS = "figures/predictors/diagnostics/diagnostics.csv"
_SIGMAS = (0.0, 0.05, 0.1, 0.2, 0.3)


def _cells(folder: Path) -> dict[tuple[str, int, str, float], dict[str, Any]]:
    data = json.loads((folder / _STUDY).read_text(encoding="utf-8"))
    return {(c["predictor"], c["n_drones"], c["noise"], c["sigma"]): c for c in data["cells"]}


def _band(cell: dict[str, Any] | None, metric: str) -> str:
    if cell is None:
        return "-"
    return (f"{cell[f'{metric}_median']:.3f} [{cell[f'{metric}_p10']:.3f}, "
            f"{cell[f'{metric}_p90']:.3f}]")  # fmt: skip


def _ready(cell: dict[str, Any] | None) -> str:
    value = None if cell is None else cell["ready_fraction_median"]
    return "-" if value is None else f"{value:.2f}"


def _radius_by_noise(folder: Path, n_drones: int, rows: dict[str, str],
                     ready_at: tuple[float, ...]) -> list[str]:  # fmt: skip
    """radius_ok median [10 %, 90 %] per white-noise sigma, one row per predictor."""
    cells = _cells(folder)
    ready_head = " / ".join(f"{s:g}" for s in ready_at)
    lines = [f"| predictor | {' | '.join(f'{s:g} m' for s in _SIGMAS)} | ready at {ready_head} m |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, label in rows.items():
        row = [_band(cells.get((name, n_drones, "white", s)), "radius_ok_fraction")
               for s in _SIGMAS]  # fmt: skip
        ready = " / ".join(_ready(cells.get((name, n_drones, "white", s))) for s in ready_at)
        if name == "estimator" and ready_at == (0.1, 0.3):
            ready = "(itself)"
        lines.append(f"| {label} | {' | '.join(row)} | {ready} |")
    return lines


@table("predictors-radius-9")
def predictors_radius_9(folder: Path) -> list[str]:
    """9 drones: radius_ok by white-noise sigma, and the ready share at 0.1 / 0.3 m."""
    rows = {"oracle": "oracle", "estimator": "estimator (M/P)", "mp-unit": "mp-unit",
            "rls": "rls", "ekf": "ekf", "ukf": "ukf", "ekf-static": "ekf-static",
            "wls-transported": "wls-transported", "field": "field",
            "ekf-shared": "ekf-shared (communicates)"}  # fmt: skip
    return _radius_by_noise(folder, 9, rows, (0.1, 0.3))


@table("predictors-radius-15")
def predictors_radius_15(folder: Path) -> list[str]:
    """15 drones: radius_ok by white-noise sigma, and the ready share at 0.1 m."""
    names = ("estimator", "oracle", "rls", "ekf", "ukf", "ekf-shared", "ekf-static", "mp-unit")
    return _radius_by_noise(folder, 15, {n: n for n in names}, (0.1,))


@table("predictors-at-01")  # a block's name holds no dot: the dotted one was never rendered
@table("predictors-at-0.1")
def predictors_at_01(folder: Path) -> list[str]:
    """9 drones, 0.1 m white noise: every metric of each predictor over its ten runs."""
    cells = _cells(folder)
    rows = {"oracle": "oracle", "estimator": "estimator (M/P)", "mp-unit": "mp-unit",
            "rls": "rls", "ukf": "ukf (never ready: M/P)", "ekf": "ekf",
            "ekf-static": "ekf-static", "wls-transported": "wls-transported",
            "field": "field", "ekf-shared": "ekf-shared (communicates)"}  # fmt: skip
    lines = ["| predictor | dist_ok | radius_ok | radius_ok mean (CI) | min distance [m] | "
             "centroid error [m] | explore fraction | contacts | crashes |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, label in rows.items():
        c = cells[(name, 9, "white", 0.1)]
        n = c["n_runs"]
        mean = (f"{c['radius_ok_fraction_mean']:.3f} ({c['radius_ok_fraction_ci_low']:.3f}-"
                f"{c['radius_ok_fraction_ci_high']:.3f})")  # fmt: skip
        lines.append(
            f"| {label} | {_band(c, 'dist_ok_fraction')} | {_band(c, 'radius_ok_fraction')} | "
            f"{mean} | {c['min_distance_median']:.2f} | {c['centroid_target_error_median']:.2f} | "
            f"{c['explore_fraction_median']:.2f} | {round(c['contact_mean'] * n)}/{n} | "
            f"{round(c['crash_mean'] * n)}/{n} |"
        )
    return lines


#: diagnostics.csv column -> its format in the table.
_DIAGNOSTIC_COLUMNS = {
    "ready": ".3f", "bearing_nb": ".0f", "bearing_tg": ".1f", "pos_err_nb": ".2f",
    "pos_std_nb": ".2f", "chg_rmse": ".3f", "chg_rmse_mp": ".3f", "chg_rms": ".3f",
    "mp_bearing_nb": ".0f", "rel_speed": ".2f", "restarts_per_min": ".2f",
    "radius_ok_median": ".3f", "dist_ok_median": ".3f", "min_distance_median": ".2f",
}  # fmt: skip


@table("predictor-diagnostics")
def predictor_diagnostics(folder: Path) -> list[str]:
    """The range-only filters' diagnosis, one row per variant (diagnostics.csv)."""
    with (folder / _DIAGNOSTICS).open(encoding="utf-8", newline="") as fh:
        rows = list(csv.DictReader(fh))
    heads = [c.replace("_median", " median") for c in _DIAGNOSTIC_COLUMNS]
    lines = [f"| variant | {' | '.join(heads)} |", "|---" * (len(heads) + 1) + "|"]
    for row in rows:
        cells = [format(float(row[c]), fmt) for c, fmt in _DIAGNOSTIC_COLUMNS.items()]
        lines.append(f"| {row['variant']} | {' | '.join(cells)} |")
    return lines


# -- the shield's trials (figures/shield/shield_*.json, analysis.studies.shield_cost.write_trial) --


def _mean_worst(metric: dict[str, Any]) -> str:
    """``mean (worst, seed)``, or the mean alone when the worst rounds to 1.000."""
    if f"{metric['worst']:.3f}" == "1.000":
        return f"{metric['mean']:.3f}"
    return f"{metric['mean']:.3f} ({metric['worst']:.3f}, {metric['worst_seed']:g})"


def _interval(ci: list[float] | None) -> str:
    return "" if ci is None else f"[{ci[0]:.3f}, {ci[1]:.3f}]"


#: One group of rows: its label and, per results file, the variants read from it.
ShieldGroup = tuple[str, tuple[tuple[str, tuple[str, ...]], ...]]


def _shield_trial(folder: Path, groups: list[ShieldGroup], off_vs_graded: bool,
                  escapes: bool) -> list[str]:  # fmt: skip
    """One row per group and variant: radius_ok, paired differences, min distance, zero
    set-points (and the escapes per run of the variant that escapes)."""
    head = ("| scene, seeds | variant | radius_ok mean (worst, seed) | diff vs off | "
            "diff vs graded12 | min distance mean (worst, seed) [m] | "
            "zero set-points |")  # fmt: skip
    lines = [head + (" escapes per run |" if escapes else ""),
             "|---" * (8 if escapes else 7) + "|"]  # fmt: skip
    for label, files in groups:
        first = True
        for name, variants in files:
            doc = json.loads((folder / "figures" / "shield" / name).read_text(encoding="utf-8"))
            for variant in variants:
                lines.append(_shield_row(doc, variant, label if first else "", off_vs_graded,
                                         escapes))  # fmt: skip
                first = False
    return lines


def _shield_row(doc: dict[str, Any], variant: str, label: str, off_vs_graded: bool,
                escapes: bool) -> str:  # fmt: skip
    s = doc["summary"][variant]
    r = s["radius_ok_fraction"]
    vs_off = r.get("paired_diff_ci95") if variant != "off" else None
    show_graded = variant != "graded12" and (variant != "off" or off_vs_graded)
    vs_graded = r.get("paired_diff_vs_graded12_ci95") if show_graded else None
    zero = 100 * s["zero_setpoint_fraction"]["mean"]
    cells = [label, variant, _mean_worst(r), _interval(vs_off), _interval(vs_graded),
             _mean_worst(s["min_distance"]), f"{zero:.1f} %"]  # fmt: skip
    if escapes:
        runs = doc["rows"][variant]
        has = variant == "inferred42"
        cells.append(f"{sum(x['escapes'] for x in runs) / len(runs):.1f}" if has else "")
    return "| " + " | ".join(cells) + " |"


_INFERRED = ("off", "graded12", "inferred20", "inferred42r", "inferred42g", "inferred42")


@table("shield-inferred")
def shield_inferred(folder: Path) -> list[str]:
    """The inferred-class variants against off and graded12, exact ranges (and one white)."""
    groups = [
        ("moving-target, 0-29", "moving_seeds0-29"),
        ("moving-target, 50-79", "moving_seeds50-79"),
        ("moving-target, 80-109 (fresh)", "moving_seeds80-109"),
        ("aerial-a 9, 0-9", "aerial9_seeds0-9"),
        ("aerial-a 15, 0-9", "aerial15_seeds0-9"),
        ("aerial-a-white 9, 0-9, range_error 0.3 m", "white9_seeds0-9"),
    ]
    rows: list[ShieldGroup] = [
        (label, ((f"shield_inferred_{stem}.json", _INFERRED),)) for label, stem in groups
    ]
    return _shield_trial(folder, rows, off_vs_graded=True, escapes=True)


@table("shield-inferred-noisy")
def shield_inferred_noisy(folder: Path) -> list[str]:
    """The moving target with 0.1 m white range noise, two error bounds."""
    variants = ("off", "graded12", "inferred42")
    groups: list[ShieldGroup] = [
        ("moving-target-white, 80-99, range_error 0.3 m",
         (("shield_inferred_movingwhite_e0.3_seeds80-99.json", variants),)),
        ("moving-target-white, 80-99, range_error 0.1 m (1 sigma, not a bound)",
         (("shield_inferred_movingwhite_e0.1_seeds80-99.json", variants),)),
    ]  # fmt: skip
    return _shield_trial(folder, groups, off_vs_graded=False, escapes=False)


_SCENES = (
    ("moving-target, 0-9", "moving_seeds0-9"), ("moving-target, 30-49", "moving_seeds30-49"),
    ("aerial-a 9, 0-9", "aerial9_seeds0-9"), ("aerial-a 15, 0-9", "aerial15_seeds0-9"),
)  # fmt: skip


@table("shield-reset")
def shield_reset(folder: Path) -> list[str]:
    """graded12 with the velocity reset on stop, a larger cap with it, and the caps alone."""
    groups: list[ShieldGroup] = []
    for label, stem in _SCENES:
        files: list[tuple[str, tuple[str, ...]]] = [
            (f"shield_reset_{stem}.json", ("off", "graded12", "graded12r", "graded16r"))
        ]
        if stem.startswith("moving"):
            files.append((f"shield_reset_caponly_{stem}.json", ("caponly12", "caponly16")))
        groups.append((label, tuple(files)))
    return _shield_trial(folder, groups, off_vs_graded=False, escapes=False)


@table("shield-brake")
def shield_brake(folder: Path) -> list[str]:
    """The braking stop (zero velocity set-point) against graded12 and off."""
    variants = ("off", "graded12", "brake15", "brake20", "brake25")
    groups: list[ShieldGroup] = [
        (label, ((f"shield_brake_{stem}.json", variants),)) for label, stem in _SCENES
    ]
    return _shield_trial(folder, groups, off_vs_graded=False, escapes=False)


# -- the tuning study (figures/tuning/mitigations.json, python -m analysis mitigations) ------

_CONDITIONS = ((5, "noiseless"), (9, "noiseless"), (15, "noiseless"),
               (5, "white-0.1"), (9, "white-0.1"), (15, "white-0.1"))  # fmt: skip


@table("tuning-variants")
def tuning_variants(folder: Path) -> list[str]:
    """Per variant of the tuning study: the worst seed's radius_ok per condition and over all,
    then over its runs the ones below 0.95, the worst dist_ok and min distance, the longest
    violation, the largest centroid error and the crashed / contact runs."""
    doc = json.loads((folder / "figures/tuning/mitigations.json").read_text(encoding="utf-8"))
    lines = ["| variant | 5 noiseless | 9 noiseless | 15 noiseless | 5 0.1 m | 9 0.1 m | 15 0.1 m "
             "| worst radius_ok | runs below 0.95 | worst dist_ok | min distance [m] | longest "
             "violation [s] | max centroid error [m] | crashed / contact runs |",
             "|---" * 14 + "|"]  # fmt: skip
    for variant in doc["plan"]["variants"]:
        runs = [r for r in doc["runs"] if r["variant"] == variant]
        worst = [min(r["radius_ok_fraction"] for r in runs if (r["n_drones"], r["noise"]) == c)
                 for c in _CONDITIONS]  # fmt: skip
        below = sum(r["radius_ok_fraction"] < 0.95 for r in runs)
        cells = [
            variant, *(f"{w:.3f}" for w in worst), f"{min(worst):.3f}", f"{below}/{len(runs)}",
            f"{min(r['dist_ok_fraction'] for r in runs):.3f}",
            f"{min(r['min_distance'] for r in runs):.2f}",
            f"{max(r['longest_violation'] for r in runs):.2f}",
            f"{max(r['centroid_target_error'] for r in runs):.2f}",
            f"{sum(bool(r['crashed']) for r in runs)} / {sum(bool(r['contact']) for r in runs)}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _span(values: list[float], fmt: str) -> str:
    return f"{format(min(values), fmt)}-{format(max(values), fmt)}" if values else "-"


@table("mitigation-variants")
def mitigation_variants(folder: Path) -> list[str]:
    """Per variant of the mitigation study, its worst condition and sums over its runs
    (``figures/mitigations/mitigations.json``; the columns as ``mitigations_notes.md`` reads
    them)."""
    doc = json.loads((folder / "figures/mitigations/mitigations.json").read_text(encoding="utf-8"))
    lines = ["| variant | worst dist_ok | violating samples (all runs) | longest violation [s] | "
             "worst min dist [m] | worst radius_ok | violations with the pair exploring in the "
             "last 1 s (chance) | zone time at violation, medians of the conditions [s] | "
             "crashed / contact runs | explore fraction (conditions) | max centroid error [m] |",
             "|---" * 11 + "|"]  # fmt: skip
    for variant in doc["plan"]["variants"]:
        runs = [r for r in doc["runs"] if r["variant"] == variant]
        groups = [g for g in doc["groups"] if g["variant"] == variant]
        violations = sum(r["attribution"]["n_violation"] for r in runs)
        recent = sum(r["attribution"]["n_explore_recent"] for r in runs)
        chance = sum(r["attribution"]["explore_recent_baseline"] for r in runs) / len(runs)
        share = f"{recent / violations:.2f}" if violations else "-"
        zones = [g["zone_time_median"] for g in groups if g["zone_time_median"] is not None]
        cells = [
            variant, f"{min(g['dist_ok']['mean'] for g in groups):.4f}", str(violations),
            f"{max(r['longest_violation'] for r in runs):.1f}",
            f"{min(r['min_distance'] for r in runs):.2f}",
            f"{min(g['radius_ok']['mean'] for g in groups):.3f}", f"{share} ({chance:.2f})",
            _span(zones, ".1f"),
            f"{sum(bool(r['crashed']) for r in runs)} / {sum(bool(r['contact']) for r in runs)}",
            _span([g["explore_fraction"] for g in groups], ".2f"),
            f"{max(r['centroid_target_error'] for r in runs):.2f}",
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return lines


# -- the open-loop curves (figures/curves/*.csv, python -m analysis curves) --------------


def _curve_rows(folder: Path, name: str) -> list[dict[str, str]]:
    with (folder / "figures" / "curves" / name).open(encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


@table("openloop-estimators")
def openloop_estimators(folder: Path) -> list[str]:
    """Curve 1, static neighbours, s_thr 0.35 m: each estimator's RMSE [95 % CI] and skill at
    three range-noise levels, predicting zero, and the three Cramer-Rao bounds."""
    sigmas = ("0.02", "0.1", "0.3")
    rows = {(r["estimator"], r["sigma_range"]): r
            for r in _curve_rows(folder, "estimator_error_vs_range_noise.csv")
            if r["scene"] == "static" and float(r["s_thr"]) == 0.35}  # fmt: skip
    labels = {"mp-difference": "mp-difference (seed)", "mp-lsq": "mp-lsq (closed-loop default)",
              "wls": "wls (16 windows, forgetting 0.9)", "wls-unit": "wls-unit",
              "wls-transported": "wls-transported", "field": "field", "rls": "rls",
              "ekf": "ekf"}  # fmt: skip
    lines = ["| estimator | " + " | ".join(f"sigma {s}" for s in sigmas) + " |",
             "|---|---|---|---|"]  # fmt: skip
    for name, label in labels.items():
        cells = []
        for s in sigmas:
            r = {k: float(v) for k, v in rows[(name, s)].items() if k in (
                "rmse", "rmse_ci_low", "rmse_ci_high", "skill")}  # fmt: skip
            cells.append(f"{r['rmse']:.3f} [{r['rmse_ci_low']:.3f}, {r['rmse_ci_high']:.3f}], "
                         f"{r['skill']:+.2f}")  # fmt: skip
        lines.append(f"| {label} | {' | '.join(cells)} |")
    for column, label, fmt in (("rmse_zero", "predict zero", ".3f"),
                               ("crlb_same_readings", "crlb_same_readings", ".4f"),
                               ("crlb_window_readings", "crlb_window_readings", ".4f"),
                               ("crlb_history", "crlb_history", ".4f")):  # fmt: skip
        cells = [format(float(rows[("mp-difference", s)][column]), fmt) for s in sigmas]
        lines.append(f"| {label} | {' | '.join(cells)} |")
    return lines


@table("openloop-neighbour-motion")
def openloop_neighbour_motion(folder: Path) -> list[str]:
    """Curve 4: the M/P error against the ratio of neighbour speed to own speed (0.02 m)."""
    path = folder / "figures" / "openloop_neighbour_motion_bias.csv"
    with path.open(encoding="utf-8", newline="") as fh:
        rows = {float(r["speed_ratio"]): float(r["rmse"]) for r in csv.DictReader(fh)}
    lines = ["| speed ratio | M/P error (m) |", "|---|---|"]
    lines += [f"| {ratio:g} | {rows[ratio]:.3f} |" for ratio in (0.0, 0.25, 0.5, 1.0, 1.5)]
    return lines


def _median_band(row: dict[str, str], metric: str) -> str:
    """``median`` with ``[10 %, 90 %]`` when the 10 % quantile is below 0.995."""
    median, p10, p90 = (float(row[f"{metric}_{q}"]) for q in ("median", "p10", "p90"))
    return f"{median:.2f}" + (f" [{p10:.2f}, {p90:.2f}]" if p10 < 0.995 else "")


@table("closed-loop-radius")
def closed_loop_radius(folder: Path) -> list[str]:
    """Curve 5: the M/P estimator's radius_ok against range noise, 5 / 9 / 15 drones."""
    rows = {(r["n_drones"], r["noise"], float(r["sigma"])): r
            for r in _curve_rows(folder, "closed_loop_quality_vs_range_noise.csv")
            if r["predictor"] == "estimator"}  # fmt: skip
    conditions = [(n, noise) for n in ("5", "9", "15") for noise in ("white", "pink")]
    lines = ["| sigma (m) | " + " | ".join(f"{n} {noise}" for n, noise in conditions) + " |",
             "|---" * 7 + "|"]  # fmt: skip
    for sigma in (0.0, 0.05, 0.1, 0.15, 0.2, 0.3):
        cells = [_median_band(rows[(n, noise, sigma)], "radius_ok_fraction")
                 for n, noise in conditions]  # fmt: skip
        lines.append(f"| {sigma:g} | {' | '.join(cells)} |")
    return lines


@table("closed-loop-predictors")
def closed_loop_predictors(folder: Path) -> list[str]:
    """Curve 5, 9 drones, white noise: radius_ok, centroid error and exploring share of each
    predictor against range noise."""
    rows = {(r["predictor"], float(r["sigma"])): r
            for r in _curve_rows(folder, "closed_loop_predictors.csv")
            if r["n_drones"] == "9" and r["noise"] == "white"}  # fmt: skip
    names = {"estimator": "estimator (M/P)", "oracle": "oracle", "rls": "RLS", "ekf": "CV EKF",
             "ukf": "CV UKF", "ekf-shared": "EKF, shared odometry",
             "ekf-static": "static-point EKF"}  # fmt: skip
    lines = ["| sigma (m) | " + " | ".join(names.values()) + " |", "|---" * 8 + "|"]
    for sigma in (0.0, 0.1, 0.2, 0.3):
        cells = [_median_band(rows[(p, sigma)], "radius_ok_fraction") for p in names]
        lines.append(f"| radius ok, {sigma:g} | {' | '.join(cells)} |")
    for sigma in (0.0, 0.1, 0.3):
        cells = [f"{float(rows[(p, sigma)]['centroid_error_mean_median']):.2f}" for p in names]
        lines.append(f"| centroid err (m), {sigma:g} | {' | '.join(cells)} |")
    cells = [f"{float(rows[(p, 0.1)]['explore_fraction_median']):.2f}" for p in names]
    lines.append(f"| exploring, 0.1 | {' | '.join(cells)} |")
    return lines


# -- the authors' callback rate (figures/authors_clock/*.json, analysis.studies.authors_clock) --


def _authors_cells(folder: Path, name: str) -> list[str]:
    """One row per cell of ``figures/authors_clock/NAME.json``: radius_ok, the claims-table
    reading (a crash or contact counts 0), min distance, longest violation, exploring share."""
    doc = json.loads((folder / "figures" / "authors_clock" / f"{name}.json").read_text("utf-8"))
    lines = ["| configuration | t_thr s | radius_ok median (worst, seed) | radius_ok median, "
             "crash/contact = 0 | min dist m median (worst, seed) | longest violation worst s "
             "| explore median | runs with crash / contact |", "|---" * 8 + "|"]  # fmt: skip
    for cell in doc["cells"]:
        runs = cell["runs"]
        radius = [r["radius_ok_fraction"] for r in runs]
        failed = [r["n_crashed"] > 0 or r["n_contacts"] > 0 for r in runs]
        worst_r = min(runs, key=lambda r: r["radius_ok_fraction"])
        worst_d = min(runs, key=lambda r: r["min_distance"])
        claims = [0.0 if f else v for v, f in zip(radius, failed, strict=True)]
        cells = [
            cell["label"], f"{cell['t_thr']:.2f}",
            f"{statistics.median(radius):.3f} ({worst_r['radius_ok_fraction']:.3f}, "
            f"{worst_r['seed']})", f"{statistics.median(claims):.3f}",
            f"{statistics.median(r['min_distance'] for r in runs):.2f} "
            f"({worst_d['min_distance']:.2f}, {worst_d['seed']})",
            f"{max(r['longest_violation'] for r in runs):.2f}",
            f"{statistics.median(r['explore_fraction'] for r in runs):.3f}",
            f"{sum(r['n_crashed'] > 0 for r in runs)} / {sum(r['n_contacts'] > 0 for r in runs)}",
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return lines


@table("authors-rates")
def authors_rates(folder: Path) -> list[str]:
    """The authors' code at each callback rate (rates.json)."""
    return _authors_cells(folder, "rates")


@table("authors-ablations")
def authors_ablations(folder: Path) -> list[str]:
    """The authors' code with one earlier reading put back at a time (ablations.json)."""
    return _authors_cells(folder, "ablations")


@table("authors-causes")
def authors_causes(folder: Path) -> list[str]:
    """What makes the authors' drones touch: their code with one cause removed (causes.json)."""
    return _authors_cells(folder, "causes")


# -- GPS-free flight (figures/gps_free/gps_free.json, analysis.studies.gps_free) ------------


@table("gps-free-cases")
def gps_free_cases(folder: Path) -> list[str]:
    """Every GPS-free case over its seeds, judged as the reproduction's claims table does."""
    doc = json.loads((folder / "figures/gps_free/gps_free.json").read_text(encoding="utf-8"))
    lines = ["| case | odometry | seeds | crashed | contact | dist_ok mean [CI] | dist_ok worst "
             "(seed) | min dist worst [m] | radius_ok F=20 median [CI of mean] | compact from F "
             "| radius_thr [m] | median radius [m] | max radius [m] | slope [mm/s] [CI] | "
             "bounded |", "|---" * 15 + "|"]  # fmt: skip
    for c in doc["cases"]:
        ci, rci, slope = c["dist_ok_ci"], c["radius_ok_ci_F20"], c["slope_ci"]
        compact = "-" if c["compact_from_F"] is None else f"{c['compact_from_F']:g}"
        cells = [
            c["case"], c["odometry"], str(c["n_seeds"]), str(c["n_crashed"]), str(c["n_contact"]),
            f"{c['dist_ok_mean']:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]",
            f"{c['dist_ok_worst']:.3f} ({c['dist_ok_worst_seed']})",
            f"{c['min_distance_worst']:.2f}",
            f"{c['radius_ok_by_F']['20']['median']:.3f} [{rci[0]:.3f}, {rci[1]:.3f}]", compact,
            f"{c['radius_thr']:.2f}", f"{c['median_radius_mean']:.2f}",
            f"{c['max_radius_worst']:.2f}",
            f"{1000 * c['slope_mean']:.1f} [{1000 * slope[0]:.1f}, {1000 * slope[1]:.1f}]",
            f"{c['n_bounded']}/{c['n_seeds']}",
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return lines


_GPS_FREE_VARIANTS = ("flow (default)", "flow t_thr=3", "flow t_thr=2", "flow px=0.1",
                      "flow px=2.0", "flow planar w_elev=30000",
                      "flow planar w_elev=30000 t_thr=2", "ideal aiding 0.05")  # fmt: skip


@table("gps-free-mitigations")
def gps_free_mitigations(folder: Path) -> list[str]:
    """The flow-deck mitigations at 5, 9 and 15 drones (both files of
    ``figures/gps_free/mitigations/``) and whether each meets all four targets."""
    cases = {}
    for name in ("mitigations.json", "mitigations_second.json"):
        doc = json.loads((folder / "figures/gps_free/mitigations" / name).read_text("utf-8"))
        cases.update({c["case"]: c for c in doc["cases"]})
    lines = ["| variant | drones | crashed / contact runs | dist_ok worst (seed) | min dist worst "
             "[m] | median radius_ok F=20 [CI of mean] | compact from F | median / max radius "
             "[m] | all four targets? |", "|---" * 9 + "|"]  # fmt: skip
    for n in (5, 9, 15):
        for variant in _GPS_FREE_VARIANTS:
            c = cases[f"n{n} {variant}"]
            radius, rci = c["radius_ok_by_F"]["20"]["median"], c["radius_ok_ci_F20"]
            compact = "-" if c["compact_from_F"] is None else f"{c['compact_from_F']:g}"
            met = (c["dist_ok_worst"] >= 0.99 and c["n_crashed"] == 0 and c["n_contact"] == 0
                   and radius >= 0.95)  # fmt: skip
            cells = [
                variant, str(n), f"{c['n_crashed']} / {c['n_contact']}",
                f"{c['dist_ok_worst']:.3f} ({c['dist_ok_worst_seed']})",
                f"{c['min_distance_worst']:.2f}", f"{radius:.3f} [{rci[0]:.3f}, {rci[1]:.3f}]",
                compact, f"{c['median_radius_mean']:.2f} / {c['max_radius_worst']:.2f}",
                "yes" if met else "no",
            ]  # fmt: skip
            lines.append("| " + " | ".join(cells) + " |")
    return lines


@table("gps-free-by-F")
def gps_free_by_f(folder: Path) -> list[str]:
    """Median radius_ok of every GPS-free case against F (radius_thr = F r_drone |D|^(1/3))."""
    doc = json.loads((folder / "figures/gps_free/gps_free.json").read_text(encoding="utf-8"))
    factors = sorted(doc["cases"][0]["radius_ok_by_F"], key=int)
    lines = ["| case | " + " | ".join(factors) + " |", "|---" * (len(factors) + 1) + "|"]
    for c in doc["cases"]:
        cells = [f"{c['radius_ok_by_F'][f]['median']:.2f}" for f in factors]
        lines.append(f"| {c['case']} | {' | '.join(cells)} |")
    return lines


# -- cost against flock size (figures/scaling/scaling.json, python -m analysis scaling) ----

_STAGES = ("sense", "odometry", "decide", "act", "physics", "log", "finish")


@table("scaling-stages")
def scaling_stages(folder: Path) -> list[str]:
    """CPU time per simulated second per flock size and layout, and each stage's share of the
    staged time."""
    doc = json.loads((folder / "figures/scaling/scaling.json").read_text(encoding="utf-8"))
    lines = ["| N | layout | CPU s per simulated s | rtf (CPU) | " + " | ".join(_STAGES) + " |",
             "|---" * (4 + len(_STAGES)) + "|"]  # fmt: skip
    for r in doc["rows"]:
        stages = r["stage_cpu_per_sim_second"]
        total = sum(stages[s] for s in _STAGES)
        shares = [f"{100 * stages[s] / total:.0f} %" for s in _STAGES]
        lines.append(f"| {r['n_drones']} | {r['layout']} | {r['cpu_per_sim_second']:.4f} | "
                     f"{r['rtf_cpu']:.1f} | {' | '.join(shares)} |")  # fmt: skip
    return lines


# -- real UWB ranges (figures/realdata/realdata.json, python -m analysis realdata) ----------

_REALDATA = "figures/realdata/realdata.json"
_REALDATA_FLOCK = "figures/realdata/flock/flock.json"


def _realdata(folder: Path, name: str = _REALDATA) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((folder / name).read_text(encoding="utf-8"))
    return doc


def _signed_interval(ci: list[float]) -> str:
    return f"[{ci[0]:+.3f}, {ci[1]:+.3f}]"


@table("realdata-errors")
def realdata_errors(folder: Path) -> list[str]:
    """The flight's range errors per link kind: count, mean, std, median and 95 % of |error|."""
    noise = _realdata(folder)["noise"]
    lines = ["| link | n | mean | std | median abs | p95 abs |", "|---|---|---|---|---|---|"]
    for link, e in noise.items():
        lines.append(f"| {link} | {e['n']} | {e['mean']:.3f} | {e['std']:.3f} | "
                     f"{e['median_abs']:.3f} | {e['p95_abs']:.3f} |")  # fmt: skip
    return lines


@table("realdata-models")
def realdata_models(folder: Path) -> list[str]:
    """Held-back log-likelihood per reading of every noise model, both splits; the best model
    of a link kind on the alternating split in bold."""
    doc = _realdata(folder)
    late = {(m["name"], m["link"]): m["loglik_per_reading"] for m in doc["models_late_split"]}
    best: dict[str, float] = {}
    for m in doc["models"]:
        if m["loglik_per_reading"] > best.get(m["link"], -float("inf")):
            best[m["link"]] = m["loglik_per_reading"]
    lines = ["| model | link | alternating 2 s blocks | last third |", "|---|---|---|---|"]
    for m in doc["models"]:
        ll = f"{m['loglik_per_reading']:.3f}"
        if m["loglik_per_reading"] == best[m["link"]]:
            ll = f"**{ll}**"
        lines.append(f"| {m['name']} | {m['link']} | {ll} | {late[(m['name'], m['link'])]:.3f} |")
    return lines


@table("realdata-static-predictors")
def realdata_static_predictors(folder: Path) -> list[str]:
    """Every predictor on the flight's anchor channels, best skill first; predictors with the
    same row (never ready) in one line."""
    rows = [p for p in _realdata(folder)["predictors"] if p["channels"] == "static"]
    rows.sort(key=lambda p: -p["skill"])
    lines = ["| predictor | rmse [m] | skill | 95 % interval | coverage | NEES |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    idle = [p["name"] for p in rows if p["coverage"] == 0.0]
    for p in rows:
        if p["coverage"] == 0.0:
            continue
        nees = "-" if p["nees"] is None else f"{p['nees']:.0f}"
        name = "oracle (told the geometry)" if p["name"] == "oracle" else p["name"]
        ci = _signed_interval(p["skill_ci"])
        lines.append(f"| {name} | {p['rmse']:.3f} | {p['skill']:+.3f} | {ci} | "
                     f"{p['coverage']:.2f} | {nees} |")  # fmt: skip
    if idle:
        p = next(q for q in rows if q["coverage"] == 0.0)
        lines.append(f"| the other {len(idle)}, never ready ({', '.join(idle)}) | "
                     f"{p['rmse']:.3f} | {p['skill']:+.3f} | - | 0.00 | - |")  # fmt: skip
    return lines


@table("realdata-robust-gains")
def realdata_robust_gains(folder: Path) -> list[str]:
    """The robust variants' skill gain over their bases on simulated readings, paired per seed:
    mean [95 % t-interval] and the worst seed, under uwb and white noise of the same std."""
    sim = _realdata(folder)["simulated"]
    lines = ["| pair | uwb noise | white, same std |", "|---|---|---|"]
    for pair, g in sim["uwb"]["gain"].items():
        w = sim["white"]["gain"][pair]
        cells = [f"{x['mean']:+.3f} {_signed_interval(x['ci95'])}, worst {x['worst']:+.3f}"
                 for x in (g, w)]
        lines.append(f"| {pair.replace('-vs-', ' vs ')} | {cells[0]} | {cells[1]} |")
    return lines


@table("realdata-flock")
def realdata_flock(folder: Path) -> list[str]:
    """The flock under the fitted uwb noise and its white twin, per size and arm (flock.json)."""
    doc = _realdata(folder, _REALDATA_FLOCK)
    lines = ["| drones | seeds | duration [s] | noise | median radius_ok | min radius_ok "
             "(worst seed) | median / min dist_ok | min distance [m] | contacts | crashes |",
             "|---" * 10 + "|"]  # fmt: skip
    for c in doc["cases"]:
        seeds = ", ".join(str(s) for s in c["seeds"])
        for arm in ("uwb", "white"):
            a = c[arm]
            lines.append(f"| {c['n_drones']} | {seeds} | {c['duration']:.0f} | {arm} | "
                         f"{a['median_radius_ok']:.3f} | {a['worst_radius_ok']:.3f} "
                         f"(seed {a['worst_seed']}) | {a['median_dist_ok']:.3f} / "
                         f"{a['min_dist_ok']:.3f} | {a['min_distance']:.3f} | {a['contacts']} | "
                         f"{a['crashed']} |")  # fmt: skip
    return lines
# the tables of other modules register themselves when imported
import analysis.report.note_tables_falsify_adv  # noqa: E402
import analysis.report.note_tables_gps_free_claims  # noqa: E402
import analysis.report.note_tables_large_flock  # noqa: E402
import analysis.report.note_tables_moving_bound  # noqa: E402
import analysis.report.note_tables_notes_estimators  # noqa: E402
import analysis.report.note_tables_notes_flocks  # noqa: E402
import analysis.report.note_tables_notes_misc  # noqa: E402
import analysis.report.note_tables_notes_shield  # noqa: E402
import analysis.report.note_tables_proofs  # noqa: E402
import analysis.report.note_tables_realdata_pointfit  # noqa: E402
import analysis.report.note_tables_robust_shield  # noqa: E402, F401
