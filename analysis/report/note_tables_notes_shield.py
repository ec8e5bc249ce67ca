"""The generated tables of ``papers/shield_design.md`` (``<!-- table: NAME -->`` blocks).

Each function takes the folder of the note and returns the table's markdown lines, read from
the shield's results files: ``figures/shield/`` (the studies of ``analysis.studies.shield_cost``
and ``python -m analysis shield-diagnostics`` with OpenBLAS's ``SkylakeX`` kernels),
``figures/shield_diagnostics/`` (the same commands with its ``Haswell`` kernels),
``figures/stop_paths/`` (``python -m analysis stop-paths``), ``figures/reproduce/summary.json``
(the reproduction with the shield in the default) and
``figures/reproduce_shield_off/summary.json`` (the reproduction before it, shield off).
"""

from __future__ import annotations

import json
import statistics
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from analysis.engine.claims import t_interval
from analysis.report.notes import TABLES

__all__ = [
    "shield_brake_bounds",
    "shield_cost_binary",
    "shield_cost_checks",
    "shield_cost_graded",
    "shield_default_reproduce",
    "shield_default_trials",
    "shield_fresh_kernels",
    "shield_inferred_bounds",
    "shield_kernels",
    "shield_reset_bounds",
    "shield_stop_brake",
]

TableFn = Callable[[Path], list[str]]


def _register(name: str) -> Callable[[TableFn], TableFn]:
    def register(fn: TableFn) -> TableFn:
        TABLES[name] = fn
        return fn

    return register


def _json(folder: Path, name: str) -> Any:
    return json.loads((folder / "figures" / name).read_text(encoding="utf-8"))


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _interval(ci: Sequence[float] | None, fmt: str = ".3f") -> str:
    return "" if ci is None else f"[{ci[0]:{fmt}}, {ci[1]:{fmt}}]"


def _mean_worst(metric: dict[str, Any], seed: bool = True) -> str:
    """``mean (worst, seed)``; the mean alone when mean and worst both round to 1.000."""
    mean, worst = f"{metric['mean']:.3f}", f"{metric['worst']:.3f}"
    if mean == worst == "1.000":
        return mean
    tail = f", {metric['worst_seed']:g}" if seed else ""
    return f"{mean} ({worst}{tail})"


# -- analysis.studies.shield_cost: figures/shield/shield_cost*.json --------------------------

_COST = "shield/shield_cost.json"
_COST_LATER = "shield/shield_cost_seeds10-29.json"
_A9 = "aerial-a, 9 drones, 60.0 s, range_error 0.0 m"
_A15 = "aerial-a, 15 drones, 60.0 s, range_error 0.0 m"
_W9 = "aerial-a-white, 9 drones, 60.0 s, range_error 0.3 m"
_MT = "moving-target, 9 drones, scenario s, range_error 0.0 m"
#: (scene key of the files, variants): the binary rule's table of Section 1.
_BINARY: tuple[tuple[str, tuple[str, ...]], ...] = (
    (_A9, ("off", "capped", "fast", "cap20", "cap25", "cap30")),
    (_A15, ("off", "capped", "fast", "cap20", "cap25", "cap30")),
    (_W9, ("off", "capped", "cap20", "cap25", "cap30")),
    (_MT, ("off", "capped", "fast", "cap20", "cap25", "cap30")),
)
#: The graded rule's table of Section 2 (graded12 in bold).
_GRADED: tuple[tuple[str, tuple[str, ...]], ...] = (
    (_A9, ("off", "capped", "graded12", "graded15", "graded17")),
    (_A15, ("off", "capped", "graded12", "graded15", "graded17")),
    (_W9, ("off", "capped", "graded12")),
    (_MT, ("off", "capped", "lin15", "lin12", "graded12", "graded15", "graded17", "graded20",
           "graded25")),
)  # fmt: skip


def _label(folder: Path, key: str) -> str:
    """A scene's label: its key in the file, the moving target's duration (``scenario s``)
    read from its shipped scenario, ``analysis/scenarios/moving-target.toml``."""
    if ", scenario s" not in key:
        return key
    toml = folder.parent / "analysis" / "scenarios" / "moving-target.toml"
    seconds = tomllib.loads(toml.read_text(encoding="utf-8"))["timing"]["duration"]
    return key.replace(", scenario s", f", {seconds:g} s")


def _contacts(s: dict[str, Any], n_seeds: int) -> int:
    """Runs with a contact: the mean of the per-run 0/1 count times the seeds."""
    return round(float(s["n_contacts"]["mean"]) * n_seeds)


@_register("shield-cost-binary")
def shield_cost_binary(folder: Path) -> list[str]:
    """The binary rule's variants against ``off``, seeds 0-9 (``shield/shield_cost.json``)."""
    doc = _json(folder, _COST)
    n = len(doc["seeds"])
    lines = [
        "| scene | variant | radius_ok mean (worst, seed) | diff vs off | min distance mean "
        "(worst, seed) [m] | contacts | final centroid error mean (worst) [m] | zero "
        "set-points |",
        "|---" * 8 + "|",
    ]
    for key, variants in _BINARY:
        for i, variant in enumerate(variants):
            s = doc[key][variant]
            r = s["radius_ok_fraction"]
            lines.append(_row([
                _label(folder, key) if i == 0 else "", variant, _mean_worst(r),
                _interval(r.get("paired_diff_ci95")), _mean_worst(s["min_distance"]),
                str(_contacts(s, n)), _mean_worst(s["centroid_target_error"], seed=False),
                f"{100 * s['zero_setpoint_fraction']['mean']:.1f} %",
            ]))  # fmt: skip
    return lines


def _radius_cell(s: dict[str, Any], variant: str) -> str:
    r = s["radius_ok_fraction"]
    if variant == "off":
        return _mean_worst(r)
    return f"{_mean_worst(r)}, {_interval(r['paired_diff_ci95'])}"


@_register("shield-cost-graded")
def shield_cost_graded(folder: Path) -> list[str]:
    """The graded variants, seeds 0-9 and 10-29 (``figures/shield/shield_cost*.json``)."""
    early, later = _json(folder, _COST), _json(folder, _COST_LATER)
    n_early, n_later = len(early["seeds"]), len(later["seeds"])
    lines = [
        "| scene | variant | radius_ok seeds 0-9: mean (worst, seed), diff vs off | seeds "
        "10-29: mean (worst, seed), diff vs off | min distance 0-9 / 10-29 mean (worst) [m] | "
        "contacts 0-9 / 10-29 | zero set-points 0-9 |",
        "|---" * 7 + "|",
    ]
    for key, variants in _GRADED:
        for i, variant in enumerate(variants):
            a, b = early[key][variant], later[key][variant]
            cells = [
                _radius_cell(a, variant), _radius_cell(b, variant),
                f"{_mean_worst(a['min_distance'], seed=False)} / "
                f"{_mean_worst(b['min_distance'], seed=False)}",
            ]  # fmt: skip
            if variant == "graded12":
                cells = [f"**{c}**" for c in cells]
                name = "**graded12**"
            else:
                name = variant
            lines.append(_row([
                _label(folder, key) if i == 0 else "", name, *cells,
                f"{_contacts(a, n_early)} / {_contacts(b, n_later)}",
                f"{100 * a['zero_setpoint_fraction']['mean']:.1f} %",
            ]))  # fmt: skip
    return lines


# -- the bounds in flight: the largest check over every run of a trial's files -------------

_COST_SETS = (("0-9", _COST), ("10-29", _COST_LATER),
              ("30-49", "shield/shield_cost_moving_seeds30-49.json"))  # fmt: skip
_COST_CHECKED = ("capped", "cap20", "cap25", "cap30", "lin12", "lin15", "graded12", "graded15",
                 "graded17", "graded20", "graded25")  # fmt: skip


def _worst(doc: dict[str, Any], variant: str, metric: str) -> float | None:
    """The largest per-run ``metric`` of ``variant`` over every scene of a shield_cost file."""
    values = [scene[variant][metric]["worst"] for key, scene in doc.items()
              if key not in ("command", "seeds") and variant in scene
              and metric in scene[variant]]  # fmt: skip
    return max(values) if values else None


def _sets(values: Sequence[float | None], fmt: str = ".3f") -> str:
    return " / ".join("-" if v is None else f"{v:{fmt}}" for v in values)


@_register("shield-cost-checks")
def shield_cost_checks(folder: Path) -> list[str]:
    """A2 and A2g in flight per variant of ``shield_cost.py``: the longest path after a move
    (per own class), the largest excess over the class's stop length and the fastest drone,
    each the largest over every scene of a seed set (0-9 / 10-29 / 30-49, the last the moving
    target only; "-" where the set does not fly the variant)."""
    docs = [_json(folder, name) for _, name in _COST_SETS]
    lines = [
        "| variant | longest path after a move, seeds 0-9 / 10-29 / 30-49 [m] | by own class "
        "c = 1, 2, 3, seeds 0-9 / 10-29 / 30-49 [m] | largest `a2g_excess`, all seeds [m] | "
        "fastest drone, seeds 0-9 / 10-29 / 30-49 [m/s] |",
        "|---" * 5 + "|",
    ]
    for variant in _COST_CHECKED:
        classes = []
        for d in docs:
            paths = [_worst(d, variant, f"stop_path_class{c}") for c in (1, 2, 3)]
            shown = [f"{p:.3f}" for p in paths if p is not None]
            classes.append(", ".join(shown) if shown else "-")
        excess = [w for d in docs if (w := _worst(d, variant, "a2g_excess")) is not None]
        lines.append(_row([
            variant, _sets([_worst(d, variant, "longest_stop_path") for d in docs]),
            " / ".join(classes) if any(c != "-" for c in classes) else "",
            f"{max(excess):.3f}" if excess else "",
            _sets([_worst(d, variant, "max_speed") for d in docs]),
        ]))  # fmt: skip
    return lines


def _checks(folder: Path, pattern: str, variants: Sequence[str], metrics: Sequence[str],
            ) -> list[str]:  # fmt: skip
    """Per variant, the largest of each metric over every run of the files ``pattern`` (under
    ``figures/shield``), the fastest drone and the runs with a contact."""
    files = sorted((folder / "figures" / "shield").glob(pattern))
    docs = [json.loads(f.read_text(encoding="utf-8")) for f in files]
    lines = [
        "| variant | runs | " + " | ".join(f"largest `{m}` [m]" for m in metrics)
        + " | fastest drone [m/s] | runs with a contact |",
        "|---" * (len(metrics) + 4) + "|",
    ]  # fmt: skip
    for variant in variants:
        runs = [r for d in docs for r in d["rows"].get(variant, [])]
        cells = [variant, str(len(runs))]
        for metric in (*metrics, "max_speed"):
            values = [r[metric] for r in runs if r.get(metric) is not None]
            cells.append(f"{max(values):.4f}" if values else "")
        cells.append(str(sum(1 for r in runs if r["n_contacts"] > 0)))
        lines.append(_row(cells))
    return lines


@_register("shield-inferred-bounds")
def shield_inferred_bounds(folder: Path) -> list[str]:
    """The inferred variants' checks over every run of ``shield_inferred_*.json`` (exact and
    noisy ranges)."""
    return _checks(folder, "shield_inferred_*.json",
                   ("inferred20", "inferred42r", "inferred42g", "inferred42"),
                   ("a2g_excess", "a2g0_excess", "rest_excess", "escape_excess"))  # fmt: skip


@_register("shield-reset-bounds")
def shield_reset_bounds(folder: Path) -> list[str]:
    """The reset trial's A2g check over every run of ``shield_reset_*.json``."""
    return _checks(folder, "shield_reset_*.json", ("graded12", "graded12r", "graded16r"),
                   ("longest_stop_path", "a2g_excess"))  # fmt: skip


@_register("shield-brake-bounds")
def shield_brake_bounds(folder: Path) -> list[str]:
    """The brake trial's A2 check over every run of ``shield_brake_*.json``."""
    return _checks(folder, "shield_brake_*.json", ("brake15", "brake20", "brake25"),
                   ("longest_stop_path", "a2_excess"))  # fmt: skip


# -- python -m analysis stop-paths --part brake: figures/stop_paths/stop_brake.json ---------

_BRAKE_COLUMNS = (("brake_steady", "brake, steady"), ("brake_level", "brake, level"),
                  ("hold_steady", "position hold, steady"),
                  ("hold_level", "position hold, level"),
                  ("go_brake_steady", "go tick (`0.2` m) + brake, steady"))  # fmt: skip


@_register("shield-stop-brake")
def shield_stop_brake(folder: Path) -> list[str]:
    """The longest stop path over 26 directions per speed (m), brake against position hold."""
    rows = _json(folder, "stop_paths/stop_brake.json")["rows"]
    lines = [_row(["speed [m/s]", *(title for _, title in _BRAKE_COLUMNS)]),
             "|---" * (1 + len(_BRAKE_COLUMNS)) + "|"]  # fmt: skip
    for r in rows:
        lines.append(_row([f"{r['speed']:.1f}", *(f"{r[k]:.4f}" for k, _ in _BRAKE_COLUMNS)]))
    return lines


# -- the reproduction with and without the shield: figures/reproduce*/summary.json -----------

_REPRODUCE = "reproduce/summary.json"
_REPRODUCE_OFF = "reproduce_shield_off/summary.json"
#: The reproduction's cases whose agents fly the default's shield (case, drones).
_SHIELDED: tuple[tuple[str, int], ...] = (
    ("aerial-a", 5), ("aerial-a", 9), ("aerial-a", 15),
    ("aerial-a-white", 5), ("aerial-a-white", 9), ("aerial-a-white", 15),
    ("aerial-g", 5), ("maritime", 5),
    ("aerial-a-flow", 5), ("aerial-a-flow", 9), ("aerial-a-flow", 15),
    ("aerial-a-imu", 9), ("flocking", 9), ("flocking-flow", 9),
)  # fmt: skip


def _claim(doc: dict[str, Any], case: str, n_drones: int) -> dict[str, Any]:
    found = [c for c in doc["claims"] if c["case"] == case and c["n_drones"] == n_drones]
    if len(found) != 1:
        raise KeyError(f"{len(found)} claims for {case} with {n_drones} drones, expected one")
    claim: dict[str, Any] = found[0]
    return claim


def _counted(run: dict[str, Any]) -> float:
    """radius_ok of a run, 0 for a run with a crash or a contact (as the reproduction counts)."""
    return 0.0 if run["crashed"] or run["contact"] else float(run["radius_ok"])


@_register("shield-default-reproduce")
def shield_default_reproduce(folder: Path) -> list[str]:
    """The reproduction's shielded cases, shield off (before) against on, paired by seed."""
    on_doc, off_doc = _json(folder, _REPRODUCE), _json(folder, _REPRODUCE_OFF)
    lines = [
        "| case | drones | radius_ok off -> on | paired difference [95 % CI] | worst seed, on "
        "(off) | crash / contact runs, off -> on | closest pair, worst run, off -> on [m] |",
        "|---" * 7 + "|",
    ]
    for case, n_drones in _SHIELDED:
        on, off = _claim(on_doc, case, n_drones), _claim(off_doc, case, n_drones)
        by_on = {r["seed"]: _counted(r) for r in on["runs"]}
        by_off = {r["seed"]: _counted(r) for r in off["runs"]}
        seeds = sorted(by_on)
        diff = [by_on[s] - by_off[s] for s in seeds]
        mean = statistics.fmean(diff)
        if all(d == 0.0 for d in diff):
            paired = "0"
        else:
            lo, hi = t_interval(diff)
            paired = f"{mean:+.3f} [{lo:+.3f}, {hi:+.3f}]"
        worst = min(seeds, key=lambda s: (by_on[s], s))
        if f"{by_on[worst]:.3f}" == "1.000":
            worst_cell = "1.000"
        elif f"{by_on[worst]:.3f}" == "0.000" and f"{max(by_on.values()):.3f}" == "0.000":
            worst_cell = "0.000"
        else:
            worst_cell = f"{by_on[worst]:.3f}, seed {worst} ({by_off[worst]:.3f})"
        lines.append(_row([
            case, str(n_drones),
            f"{statistics.fmean(by_off.values()):.3f} -> {statistics.fmean(by_on.values()):.3f}",
            paired, worst_cell,
            f"{off['n_crashed']}/{off['n_contact']} -> {on['n_crashed']}/{on['n_contact']}",
            f"{off['min_distance_worst']:.3f} -> {on['min_distance_worst']:.3f}",
        ]))  # fmt: skip
    return lines


# -- the default's trials: figures/shield{,_diagnostics}/shield_default_*.json ----------------

#: (label, file stem): the trials of ``shield-diagnostics --part default``.
_DEFAULT_SETS = (
    ("aerial-a-flow 15, 1-40", "flow15_seeds1-40"),
    ("aerial-a-white 15, 1-40", "white15_seeds1-40"),
    ("local-metric 15, 1-20", "local-metric15_seeds1-20"),
    ("local-topological 15, 1-20", "local-topological15_seeds1-20"),
    ("aerial-a-pink 15, 1-20", "aerial-a-pink15_seeds1-20"),
)
_KERNELS = (("SkylakeX", "shield"), ("Haswell", "shield_diagnostics"))


def _failed(r: dict[str, Any]) -> bool:
    return bool(r["n_crashed"] > 0 or r["n_contacts"] > 0)


def _by_variant(rows: list[dict[str, Any]]) -> dict[str, dict[int, dict[str, Any]]]:
    out: dict[str, dict[int, dict[str, Any]]] = {"shield": {}, "off": {}}
    for r in rows:
        out[r["variant"]][r["seed"]] = r
    return out


def _paired(by: dict[str, dict[int, dict[str, Any]]], f: Callable[[dict[str, Any]], float],
            ) -> str:  # fmt: skip
    """``+d [lo, hi]``: the mean paired difference shield - off and its 95 % t-interval."""
    seeds = sorted(by["shield"])
    d = [f(by["shield"][s]) - f(by["off"][s]) for s in seeds]
    if all(x == 0.0 for x in d):
        return "+0.000"
    lo, hi = t_interval(d)
    return f"{statistics.fmean(d):+.3f} [{lo:+.3f}, {hi:+.3f}]"


def _raw(r: dict[str, Any]) -> float:
    return float(r["radius_ok_fraction"])


@_register("shield-kernels")
def shield_kernels(folder: Path) -> list[str]:
    """The default's trials with the two BLAS kernel sets: crashes, closest pair, radius_ok."""
    lines = [
        "| scene, seeds | kernels | runs with a crash, on / off | closest pair with the "
        "shield, m | radius_ok on - off |",
        "|---" * 5 + "|",
    ]
    for label, stem in _DEFAULT_SETS[:3]:
        for kernels, sub in _KERNELS:
            by = _by_variant(_json(folder, f"{sub}/shield_default_{stem}.json")["rows"])
            crashed = {v: sum(1 for r in by[v].values() if r["n_crashed"] > 0) for v in by}
            closest = min(r["min_distance"] for r in by["shield"].values())
            lines.append(_row([label, kernels, f"{crashed['shield']} / {crashed['off']}",
                               f"{closest:.3f}", _paired(by, _raw)]))  # fmt: skip
    return lines


@_register("shield-default-trials")
def shield_default_trials(folder: Path) -> list[str]:
    """The default's trials (``SkylakeX`` set): crashes, contacts, radius_ok raw and with a
    failed run counted 0, runs under 99 % radius_ok, worst run, closest pair; shield on
    (off), and the paired differences on - off with their 95 % t-intervals."""
    lines = [
        "| scene, seeds | crash runs on (off) | contact runs on (off) | crash runs on - off | "
        "radius_ok raw on (off) | raw on - off | failed counted 0: on (off) | counted 0: on "
        "- off | runs under 99 % radius_ok on (off) | worst run on: seed, radius_ok (off) | "
        "closest pair on (off) [m] |",
        "|---" * 11 + "|",
    ]
    for label, stem in _DEFAULT_SETS:
        by = _by_variant(_json(folder, f"shield/shield_default_{stem}.json")["rows"])
        on, off = by["shield"], by["off"]

        def count(f: Callable[[dict[str, Any]], bool], on: dict[int, Any] = on,
                  off: dict[int, Any] = off) -> str:  # fmt: skip
            return f"{sum(map(f, on.values()))} ({sum(map(f, off.values()))})"

        def mean(f: Callable[[dict[str, Any]], float], on: dict[int, Any] = on,
                 off: dict[int, Any] = off) -> str:  # fmt: skip
            return (f"{statistics.fmean(map(f, on.values())):.3f} "
                    f"({statistics.fmean(map(f, off.values())):.3f})")  # fmt: skip

        def zeroed(r: dict[str, Any]) -> float:
            return 0.0 if _failed(r) else _raw(r)

        worst = min(on, key=lambda s: (_raw(on[s]), s))
        worst_off = min(off, key=lambda s: (_raw(off[s]), s))
        lines.append(_row([
            label, count(lambda r: r["n_crashed"] > 0), count(lambda r: r["n_contacts"] > 0),
            _paired(by, lambda r: float(r["n_crashed"] > 0)), mean(_raw), _paired(by, _raw),
            mean(zeroed), _paired(by, zeroed), count(lambda r: _raw(r) < 0.99),
            f"{worst}, {_raw(on[worst]):.3f} ({worst_off}, {_raw(off[worst_off]):.3f})",
            f"{min(r['min_distance'] for r in on.values()):.3f} "
            f"({min(r['min_distance'] for r in off.values()):.3f})",
        ]))  # fmt: skip
    return lines


@_register("shield-fresh-kernels")
def shield_fresh_kernels(folder: Path) -> list[str]:
    """The inferred rule and graded12 on the fresh moving-target seeds 80-109 with the two
    BLAS kernel sets: mean radius_ok, the cost against ``off`` (mean paired difference on -
    off, the same seeds) and its 95 % t-interval."""
    lines = [
        "| kernels | off, radius_ok mean | variant | radius_ok mean | on - off | 95 % CI |",
        "|---" * 6 + "|",
    ]
    for kernels, sub in _KERNELS:
        doc = _json(folder, f"{sub}/shield_inferred_moving_seeds80-109.json")
        by_seed = {v: {r["seed"]: _raw(r) for r in doc["rows"][v]} for v in doc["rows"]}
        off = by_seed["off"]
        for i, variant in enumerate(("inferred42", "graded12")):
            s = doc["summary"][variant]["radius_ok_fraction"]
            diff = statistics.fmean(by_seed[variant][k] - off[k] for k in off)
            lines.append(_row([
                kernels if i == 0 else "", f"{statistics.fmean(off.values()):.3f}" if i == 0
                else "", variant, f"{s['mean']:.3f}", f"{diff:+.3f}",
                _interval(s["paired_diff_ci95"], "+.3f"),
            ]))  # fmt: skip
    return lines
