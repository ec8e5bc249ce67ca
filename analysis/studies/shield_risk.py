"""The shield's guarantee as a probability, and what it costs in flight
(``python -m analysis shield-risk``).

The shield's proof holds on the event that every reading is within ``range_error`` of the
truth (A1); by the union bound of :mod:`ephemeral.shield.risk`, P(some pair closer than
dist_thr in a flight) <= N P(|error| > range_error) for the flight's N readings. This study
measures three things:

``margins``  (no flight) for the default flock (15 drones, 120 s) under white noise of
             sigma 0.1, 0.2 and 0.3 m, pink 0.1 m and the fitted ``"uwb"`` noise: N, the
             flight risk of the 3 sigma bound the scenarios use, the margin a risk budget
             delta = 1e-3 needs on a single reading, and the margin of the mean of a
             channel's last k readings (white and uwb noise: independent readings) at a bound
             on the range rate, for the best k: ``shield_risk_margins.json`` / ``.md``;
``noise``    aerial-a (15 drones, 60 s) and the moving target (15 drones, its 220 s) under
             those noises, with the shield off, on with 3 sigma (the default), and on with
             delta = 1e-3 on single readings and on the mean of the window of readings
             whose margin is the smallest (white and uwb noise), seeds 100-109
             (``--quick``: 9 drones, 40 s, seeds 100-101, white 0.1 m and uwb): the share of
             agent-ticks the shield stops, the risk it spends, radius_ok, the final distance
             of the centroid from the target, contacts and the closest approach, against the
             no-freeze targets (stops <= 10 %, no contact, the flock's figures):
             ``shield_risk.json`` / ``.md``;
``sweep``    aerial-a (15 drones, 60 s) with exact ranges and the shield's bound set by
             hand to 0, 0.05, 0.1, 0.2, 0.3, 0.45 and 0.6 m, seeds 100-109 (``--quick``: 9
             drones, 40 s, seeds 100-101): how the stop share grows with the margin alone,
             whatever the noise: ``shield_risk_sweep.json`` / ``.md``;
``mc``       the default flock (15 drones, 120 s, white 0.1 m) with delta = 1e-3 and with
             3 sigma, seeds 1000-1159 (``--quick``: 9 drones, 20 s, 4 seeds): the flights
             with a pair closer than dist_thr, with a Clopper-Pearson 95 % interval on the
             probability per flight, and the closest approaches: ``shield_risk_mc.json`` /
             ``.md``.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping
from typing import Any, Final

from scipy import stats

from analysis.engine.config import ConfigError, SimConfig, apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import run_summary
from analysis.engine.shield_risk import reading_tail
from analysis.studies.parts import PartPlan, PartStudy, json_text
from analysis.studies.study import Case, CaseContext
from ephemeral.shield.risk import margin_for_risk, per_reading_risk

__all__ = ["BOUNDS", "DELTA", "NOISES", "RELATIVE_SPEED", "STUDY", "SWEEP_ERRORS",
           "ShieldRiskStudy", "best_shield_window", "clopper_pearson", "margins_table",
           "mc_table", "noise_table", "sweep_table"]

#: The risk budget of a flight the study flies with.
DELTA: Final = 1e-3
#: Range noises: label -> ``range.*`` overrides.
NOISES: Final[Mapping[str, Mapping[str, Any]]] = {
    "white0.1": {"range.noise": "white", "range.sigma": 0.1},
    "white0.2": {"range.noise": "white", "range.sigma": 0.2},
    "white0.3": {"range.noise": "white", "range.sigma": 0.3},
    "pink0.1": {"range.noise": "pink", "range.sigma": 0.1},
    "uwb": {"range.noise": "uwb"},
}
#: The shield's bounds flown: label -> ``shield.*`` overrides.
BOUNDS: Final[Mapping[str, Mapping[str, Any]]] = {
    "off": {"shield.enabled": False},
    "3sigma": {},
    "delta": {"shield.delta": DELTA},
    # the window is chosen per noise: the k of the smallest margin (best_shield_window)
    "delta-window": {"shield.delta": DELTA},
}
#: Bound on the rate of change of a true distance for the window margin, m/s: twice the
#: largest drone speed measured in the default flock (0.85 m/s, 15 drones, 60 s, 4 seeds).
RELATIVE_SPEED: Final = 1.7
#: The bounds set by hand in the ``sweep`` part, m.
SWEEP_ERRORS: Final = (0.0, 0.05, 0.1, 0.2, 0.3, 0.45, 0.6)
_SCENES: Final = (("aerial-a", 15, 60.0), ("moving-target", 15, None))
_QUICK: Final = (9, 40.0, ("white0.1", "uwb"))
_BATCH: Final = 5
_MC_BATCH: Final = 32


class ShieldRiskStudy(PartStudy):
    """The shield's risk budget: margins, flights, Monte Carlo (module docstring)."""

    name = "shield-risk"
    help = "the shield's guarantee as a probability: margins, no-freeze flights, Monte Carlo"
    parts: Mapping[str, str] = {
        "noise": "aerial-a and the moving target: shield off, 3 sigma, delta = 1e-3",
        "margins": "the margins and flight risks of the bounds (no flight)",
        "sweep": "aerial-a with exact ranges: the stop share against the margin alone",
        "mc": "Monte Carlo of the violations per flight of the default flock",
    }

    def part_cases(self, plan: PartPlan) -> list[Case]:
        if plan.part == "margins":
            return [Case(f"margins/{label}", {"noise": label}) for label in NOISES]
        if plan.part == "sweep":
            seeds = plan.seeds or (tuple(range(100, 102)) if plan.quick
                                   else tuple(range(100, 110)))  # fmt: skip
            n, d = (9, 40.0) if plan.quick else (15, 60.0)
            return [
                Case(f"sweep/e{e:g}/seeds{b[0]}-{b[-1]}",
                     {"n_drones": n, "duration": plan.duration or d, "bound": "3sigma",
                      "noise": "exact", "range_error": e}, b)
                for e in SWEEP_ERRORS
                for b in _batches(seeds, _BATCH)
            ]  # fmt: skip
        if plan.part == "mc":
            seeds = plan.seeds or (tuple(range(1000, 1004)) if plan.quick
                                   else tuple(range(1000, 1160)))  # fmt: skip
            n, d = (9, 20.0) if plan.quick else (15, 120.0)
            return [
                Case(f"mc/{bound}/seeds{b[0]}-{b[-1]}",
                     {"n_drones": n, "duration": plan.duration or d, "bound": bound}, b)
                for bound in ("delta", "3sigma")
                for b in _batches(seeds, _MC_BATCH)
            ]  # fmt: skip
        seeds = plan.seeds or (tuple(range(100, 102)) if plan.quick else tuple(range(100, 110)))
        cases = []
        for scene, n, duration in _SCENES:
            noises: tuple[str, ...] = tuple(NOISES)
            length: float | None = duration
            if plan.quick:
                n, length, noises = _QUICK
            dur = plan.duration or length
            for noise in noises:
                for bound in BOUNDS:
                    for b in _batches(seeds, _BATCH):
                        params = {"scenario": scene, "n_drones": n, "duration": dur,
                                  "noise": noise, "bound": bound}  # fmt: skip
                        cases.append(Case(f"{scene}/{noise}/{bound}/seeds{b[0]}-{b[-1]}",
                                          params, b))  # fmt: skip
        return cases

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        p = case.params
        if "scenario" not in p and "bound" not in p:
            return _margins(str(p["noise"]))
        scene = str(p.get("scenario", "aerial-a"))
        label = str(p.get("noise", "white0.1"))
        noise = {"range.sigma": 0.0} if label == "exact" else NOISES[label]
        over: dict[str, Any] = {"flock.n_drones": p["n_drones"], **noise, **BOUNDS[p["bound"]]}
        if "range_error" in p:
            over["shield.range_error"] = p["range_error"]
        if p["duration"] is not None:
            over["timing.duration"] = p["duration"]
        cfg = apply_overrides(load_scenario(scene), over)
        if p["bound"] == "delta-window":
            cfg = apply_overrides(cfg, {"shield.window": best_shield_window(cfg)})
        run = simulate(cfg, seeds=list(case.seeds))
        m = cfg.metrics
        rows = []
        for r, seed in enumerate(case.seeds):
            s = run_summary(run, r, settle_window=m.settle_window, r_tar=m.r_tar,
                            t_hold=m.t_hold, tau=m.tau)  # fmt: skip
            rows.append({
                "seed": int(seed), "radius_ok": s["radius_ok_fraction"],
                "dist_ok": s["dist_ok_fraction"], "n_contacts": s["n_contacts"],
                "min_distance": s["min_distance"], "violated": s["dist_ok_fraction"] < 1.0,
                "target_error": s["centroid_target_error"],
                "stop_fraction": s["shield_stop_fraction"],
                "risk_spent": s["shield_risk_spent"],
            })  # fmt: skip
        error = None if run.shield is None else run.shield["range_error"]
        return {"rows": rows, "n_drones": cfg.flock.n_drones, "duration": cfg.timing.duration,
                "dist_thr": run.dist_thr, "window": cfg.shield.rules.window,
                "range_error": error}  # fmt: skip

    def outputs(self, plan: PartPlan) -> list[str]:
        stem = _stem(plan)
        return [f"{stem}.json", f"{stem}.md"]

    def files(self, plan: PartPlan, results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
        stem = _stem(plan)
        if plan.part == "margins":
            rows = list(results.values())
            doc: dict[str, Any] = {"command": plan.command, "delta": DELTA,
                                   "relative_speed": RELATIVE_SPEED, "rows": rows}  # fmt: skip
            return {f"{stem}.json": json_text(doc), f"{stem}.md": _margins_md(doc)}
        groups: dict[str, dict[str, Any]] = {}
        for label, res in results.items():
            key = label.rsplit("/", 1)[0]
            parts = key.split("/")
            g = groups.setdefault(key, {"label": key, "n_drones": res["n_drones"],
                                        "duration": res["duration"],
                                        "dist_thr": res["dist_thr"],
                                        "range_error": res["range_error"],
                                        "window": res.get("window", 1), "rows": []})  # fmt: skip
            if plan.part == "noise":
                g.update(scenario=parts[0], noise=parts[1], bound=parts[2])
            elif plan.part == "sweep":
                g.update(scenario="aerial-a", noise="exact", bound="range_error")
            else:
                g.update(bound=parts[1])
            g["rows"] += res["rows"]
        cells = [_cell(g) for g in groups.values()]
        doc = {"command": plan.command, "delta": DELTA, "cells": cells}
        md = {"mc": _mc_md, "sweep": _sweep_md}.get(plan.part, _noise_md)(doc)
        return {f"{stem}.json": json_text(doc), f"{stem}.md": md}


def best_shield_window(cfg: SimConfig, k_max: int = 16) -> int:
    """The window k (1 .. ``k_max`` readings) whose ``shield.delta`` margin is the smallest
    for ``cfg`` (:meth:`SimConfig.shield_risk`); 1 when the noise allows no window
    (correlated readings)."""
    best, best_error = 1, cfg.shield_risk().range_error
    for k in range(2, k_max + 1):
        try:
            error = apply_overrides(cfg, {"shield.window": k}).shield_risk().range_error
        except ConfigError:
            return best
        if error < best_error:
            best, best_error = k, error
    return best


def _batches(seeds: tuple[int, ...], size: int) -> list[tuple[int, ...]]:
    return [seeds[i : i + size] for i in range(0, len(seeds), size)]


def _stem(plan: PartPlan) -> str:
    return {"noise": "shield_risk", "margins": "shield_risk_margins", "mc": "shield_risk_mc",
            "sweep": "shield_risk_sweep"}[plan.part]  # fmt: skip


def _margins(label: str) -> dict[str, Any]:
    """The bounds' margins and flight risks for the default flock under noise ``label``."""
    cfg = apply_overrides(load_scenario("aerial-a"), {"flock.n_drones": 15,
                                                      "timing.duration": 120.0,
                                                      **NOISES[label]})  # fmt: skip
    base = cfg.shield_risk()  # 3 sigma
    tail = reading_tail(cfg.range_params())
    eps = per_reading_risk(DELTA, base.n_readings)
    single = margin_for_risk(tail, eps)
    row: dict[str, Any] = {
        "noise": label, "noise_std": cfg.range.noise_std, "n_readings": base.n_readings,
        "per_reading_risk": eps, "three_sigma": base.range_error,
        "three_sigma_per_reading": base.per_reading, "three_sigma_flight": base.flight,
        "delta_single": single, "delta_single_in_std": single / cfg.range.noise_std,
        "window_k": None, "window_margin": None,
    }  # fmt: skip
    if cfg.range.noise in ("white", "uwb"):  # independent readings: a window helps
        with_delta = apply_overrides(cfg, {"shield.delta": DELTA,
                                           "shield.relative_speed": RELATIVE_SPEED})  # fmt: skip
        k = best_shield_window(with_delta)
        e = apply_overrides(with_delta, {"shield.window": k}).shield_risk().range_error
        row.update(window_k=k, window_margin=e)
    return row


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval of a binomial probability with ``k`` events in ``n``
    trials.

    Examples
    --------
    >>> lo, hi = clopper_pearson(0, 100)
    >>> lo, round(hi, 4)  # the rule of three: about 3 / n
    (0.0, 0.0362)
    """
    a = (1.0 - level) / 2.0
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1.0 - a, k + 1, n - k))
    return lo, hi


def _cell(g: dict[str, Any]) -> dict[str, Any]:
    rows = g.pop("rows")
    ok = [r["radius_ok"] for r in rows if r["radius_ok"] is not None]
    stops = [r["stop_fraction"] for r in rows if r["stop_fraction"] is not None]
    risks = [r["risk_spent"] for r in rows if r["risk_spent"] is not None]
    n_viol = sum(bool(r["violated"]) for r in rows)
    lo, hi = clopper_pearson(n_viol, len(rows))
    te = [r["target_error"] for r in rows]
    return {
        **g,
        "seeds": [r["seed"] for r in rows],
        "n_flights": len(rows),
        "n_violated": n_viol,
        "violation_ci95": [lo, hi],
        "contacts": sum(r["n_contacts"] for r in rows),
        "min_distance_min": min(r["min_distance"] for r in rows),
        "min_distance_median": statistics.median(r["min_distance"] for r in rows),
        "stop_fraction_median": statistics.median(stops) if stops else None,
        "stop_fraction_max": max(stops) if stops else None,
        "risk_spent": max(risks) if risks else None,
        "radius_ok_median": statistics.median(ok) if ok else None,
        "radius_ok_min": min(ok) if ok else None,
        "target_error_median": statistics.median(te),
        "target_error_max": max(te),
        "rows": rows,
    }


def _f(x: float | None, fmt: str = ".3f") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def _g(x: float | None) -> str:
    return "-" if x is None else f"{x:.3g}"


def _page(title: str, intro: str, table: list[str]) -> str:
    """A part's markdown file: its title, what it measured, its table."""
    return "\n".join([f"# {title}", "", intro, "", *table]) + "\n"


def _margins_md(doc: dict[str, Any]) -> str:
    return _page(
        "The shield's error bound as a risk budget: margins",
        f"Command: `{doc['command']}`. The default flock: 15 drones, 120 s, every agent "
        "reads its 14 neighbours at every tick (N readings). 3 sigma: the scenarios' bound, "
        "with its risk per reading P(|error| > bound) and the union bound N times it on "
        f"P(violation per flight) (>= 1: no guarantee). delta = {doc['delta']:g}: the margin "
        "each single reading needs so that the flight's union bound is delta, in metres "
        "and in noise stds. Window: the mean of a channel's last k readings as a bound on "
        f"the distance now, for independent readings (white, uwb) and a range rate <= "
        f"{doc['relative_speed']:g} m/s (the best k).",
        margins_table(doc),
    )


def margins_table(doc: dict[str, Any]) -> list[str]:
    """The margins part's table (markdown lines) from its JSON ``doc``."""
    lines = [
        "| noise | std [m] | N | 3 sigma [m] | its risk per reading | its flight risk "
        "| delta margin [m] | in stds | window k | window margin [m] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in doc["rows"]:
        lines.append(
            f"| {r['noise']} | {r['noise_std']:.3f} | {r['n_readings']:,} "
            f"| {r['three_sigma']:.3f} | {_g(r['three_sigma_per_reading'])} "
            f"| {_g(r['three_sigma_flight'])} | {r['delta_single']:.3f} "
            f"| {r['delta_single_in_std']:.2f} | {r['window_k'] or '-'} "
            f"| {_f(r['window_margin'])} |"
        )
    return lines


def _targets(c: dict[str, Any]) -> str:
    """Which of the no-freeze targets the cell meets."""
    sigma3 = c["noise"] == "white0.3"
    out = []
    if c["bound"] != "off":
        out.append("stop" if (c["stop_fraction_median"] or 0.0) <= 0.10 else "STOP")
    out.append("contact" if c["contacts"] == 0 else "CONTACT")
    ok = c["radius_ok_median"] or 0.0
    if c["scenario"] == "aerial-a":
        out.append("radius" if ok >= 0.95 else "RADIUS")
    else:
        out.append("radius" if ok >= (0.6 if sigma3 else 0.7) else "RADIUS")
        out.append("target" if c["target_error_median"] <= 1.0 else "TARGET")
    return " ".join(out)


def _noise_md(doc: dict[str, Any]) -> str:
    return _page(
        "The shield's bound in flight: stops, risk and the flock",
        f"Command: `{doc['command']}`. Shield off, on with 3 sigma (the default), on with "
        f"the margin of delta = {doc['delta']:g}. Stopped: share of agent-ticks the shield "
        "stopped (median, worst seed); risk: the union bound the bound spends on the flight "
        "(>= 1: no guarantee); target error: centroid to target at the end (median, worst). "
        "Targets (no freeze): stop <= 10 % (median), no contact, aerial-a "
        "radius_ok median >= 0.95, moving target radius_ok median >= 0.7 (0.6 at 0.3 m) and "
        "target error <= 1 m; upper case: not met.",
        noise_table(doc),
    )


def noise_table(doc: dict[str, Any]) -> list[str]:
    """The noise part's table (markdown lines) from its JSON ``doc``."""
    lines = [
        "| scenario | noise | bound | window | range_error [m] | stopped median (worst) | risk "
        "| radius_ok median (worst) | target error median (worst) [m] | closest [m] "
        "| contacts | targets |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in doc["cells"]:
        lines.append(
            f"| {c['scenario']} | {c['noise']} | {c['bound']} | {c['window']} "
            f"| {_f(c['range_error'])} "
            f"| {_f(c['stop_fraction_median'], '.2f')} ({_f(c['stop_fraction_max'], '.2f')}) "
            f"| {_g(c['risk_spent'])} | {_f(c['radius_ok_median'])} ({_f(c['radius_ok_min'])}) "
            f"| {c['target_error_median']:.2f} ({c['target_error_max']:.2f}) "
            f"| {c['min_distance_min']:.3f} | {c['contacts']} | {_targets(c)} |"
        )
    return lines


def _mc_md(doc: dict[str, Any]) -> str:
    return _page(
        "Monte Carlo: violations per flight of the default flock",
        f"Command: `{doc['command']}`. White noise 0.1 m. A violation: some pair closer than "
        "dist_thr at some logged sample after the switch-on. Interval: Clopper-Pearson 95 % "
        "over independent flights (one seed each).",
        mc_table(doc),
    )


def mc_table(doc: dict[str, Any]) -> list[str]:
    """The Monte Carlo part's table (markdown lines) from its JSON ``doc``."""
    lines = [
        "| bound | range_error [m] | drones | s | flights | violated | 95 % interval "
        "| risk (union bound) | closest [m] | closest median [m] | stopped median |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in doc["cells"]:
        lo, hi = c["violation_ci95"]
        lines.append(
            f"| {c['bound']} | {_f(c['range_error'])} | {c['n_drones']} | {c['duration']:g} "
            f"| {c['n_flights']} | {c['n_violated']} | [{lo:.2g}, {hi:.2g}] "
            f"| {_g(c['risk_spent'])} | {c['min_distance_min']:.3f} "
            f"| {c['min_distance_median']:.3f} | {_f(c['stop_fraction_median'], '.2f')} |"
        )
    return lines


def _sweep_md(doc: dict[str, Any]) -> str:
    return _page(
        "The stop share against the shield's margin, with exact ranges",
        f"Command: `{doc['command']}`. aerial-a, exact ranges, the shield's bound "
        "(range_error) set by hand: what the margin alone costs, whatever noise it is meant "
        "for. Stopped: share of agent-ticks the shield stopped (median, worst seed).",
        sweep_table(doc),
    )


def sweep_table(doc: dict[str, Any]) -> list[str]:
    """The sweep part's table (markdown lines) from its JSON ``doc``."""
    lines = [
        "| range_error [m] | drones | s | flights | stopped median (worst) "
        "| radius_ok median (worst) | closest [m] | contacts |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in doc["cells"]:
        lines.append(
            f"| {_f(c['range_error'], '.2f')} | {c['n_drones']} | {c['duration']:g} "
            f"| {c['n_flights']} "
            f"| {_f(c['stop_fraction_median'], '.2f')} ({_f(c['stop_fraction_max'], '.2f')}) "
            f"| {_f(c['radius_ok_median'])} ({_f(c['radius_ok_min'])}) "
            f"| {c['min_distance_min']:.3f} | {c['contacts']} |"
        )
    return lines


STUDY: Final = ShieldRiskStudy()
