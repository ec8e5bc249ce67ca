"""Why the range-only filters do or do not fly: their open-loop error inside the closed loop.

``python -m analysis predictor-diagnostics --out DIR [--seeds N]``

Each variant of :data:`VARIANTS` flies the closed loop (9 drones, 0.1 m white range noise,
60 s) with a probe around its external predictor. The probe is told the true geometry at every
tick (as the oracle is) but passes nothing of it on, unless the variant asks for the filters to
be *started* from the true relative positions (``truth_start``: this separates a bad start from
a filter that cannot hold a good one). After the first third of each run it measures, per tick:

* ``ready``: share of agents whose predictor was ready (so it decided, not the M/P basis);
* ``bearing_nb``, ``bearing_tg``: median angle between the estimated and the true direction
  to the neighbours and to the target, degrees (over started channels);
* ``pos_err_nb``: median position error of the neighbours, m; ``pos_std_nb``: median of the
  filters' own position std (square root of the largest eigenvalue), m;
* ``chg_rmse``: RMS error of the predicted range changes of the decision's candidates against
  the exact changes (neighbours held where they are), m, where the predictor gives one;
  ``chg_rmse_mp`` the same for the filter's own M/P basis; ``chg_rms`` the RMS of the exact
  changes, which is the error of predicting no change at all;
* ``mp_bearing_nb``: median angle between the M/P basis's range gradient and the true
  direction to the neighbours, degrees (the start the filters get);
* ``speed``, ``rel_speed``: median own speed and speed relative to each neighbour, m/s;

and over the whole run ``restarts_per_min``: NIS restarts per channel and minute of flight.

and the closed-loop outcome over seeds: median ``radius_ok``, ``dist_ok``, ``min_distance`` and
the worst seed. Writes ``diagnostics.csv`` and ``diagnostics.md``.
"""

from __future__ import annotations

import argparse
import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from analysis.engine.config import NO_SHIELD, apply_overrides, load_scenario
from analysis.engine.io import atomic_write_text
from analysis.engine.loop import simulate
from analysis.engine.results import run_summary
from analysis.studies.study import Case, CaseContext, CaseResult, require_ok
from ephemeral.decision.candidates import oracle_change
from ephemeral.predictors import REGISTRY

__all__ = ["BASE", "DIAGNOSTICS_FILES", "STUDY", "VARIANTS", "DiagnosticsStudy", "Probe",
           "diagnose"]

FloatArray = NDArray[np.float64]

#: The closed-loop scene of the diagnosis (the study's tuning condition, 60 s), with the
#: filters' acceleration density as the study tuned it for the EKF (``figures/predictors``).
BASE: Final[dict[str, Any]] = {
    "flock.n_drones": 9, "range.noise": "white", "range.sigma": 0.1, "timing.duration": 60.0,
    "predictor.q_acc": 0.05,
}

_FORCED: Final = {"predictor.filter_ready_std": 1e9}
_MOVING_TARGET: Final = {"predictor.static_target": False}

#: name -> (config overrides, start the filters from the truth?)
VARIANTS: Final[dict[str, tuple[dict[str, Any], bool]]] = {
    "ekf, target as a moving point (earlier design)": ({"search.predictor": "ekf",
                                                        **_MOVING_TARGET}, False),
    "ekf, target as a moving point, forced ready": ({"search.predictor": "ekf",
                                                     **_MOVING_TARGET, **_FORCED}, False),
    "ekf, target as a moving point, forced, true start": ({"search.predictor": "ekf",
                                                           **_MOVING_TARGET, **_FORCED}, True),
    "ekf": ({"search.predictor": "ekf"}, False),
    "ukf": ({"search.predictor": "ukf"}, False),
    "ekf, forced ready": ({"search.predictor": "ekf", **_FORCED}, False),
    "ukf, forced ready": ({"search.predictor": "ukf", **_FORCED}, False),
    "ekf, forced ready, true start": ({"search.predictor": "ekf", **_FORCED}, True),
    "ekf, forced ready, velocity tau 1 s": ({"search.predictor": "ekf", **_FORCED,
                                             "predictor.vel_tau": 1.0}, False),
    "ekf-shared (communicates)": ({"search.predictor": "ekf-shared"}, False),
}


def _angle(a: FloatArray, b: FloatArray) -> FloatArray:
    """Angle between vectors along the last axis, degrees (NaN where either is zero/NaN)."""
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.sum(a * b, axis=-1) / (na * nb)
    return np.asarray(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _med(x: FloatArray) -> float:
    return float(np.nanmedian(x)) if np.isfinite(x).any() else float("nan")


def _rms(x: FloatArray) -> float:
    return float(np.sqrt(np.nanmean(x**2))) if np.isfinite(x).any() else float("nan")


class Probe:
    """Wraps a :class:`ephemeral.predictors.relative_cv.RelativeCVPredictor` (or any predictor)
    and measures it against the true geometry each tick (see the module docstring)."""

    def __init__(self, inner: Any, truth_start: bool) -> None:
        self.inner, self.truth_start = inner, truth_start
        self.rows: list[dict[str, float]] = []
        self._truth: tuple[FloatArray, FloatArray] | None = None
        self._prev: tuple[float, FloatArray, FloatArray] | None = None
        self._t = 0.0

    def __getattr__(self, name: str) -> Any:  # n_agents, n_channels, shared, share_odometry
        return getattr(self.inner, name)

    def set_geometry(self, p_self: FloatArray, p_channels: FloatArray) -> None:
        """The true geometry, kept by the probe (never passed to the predictor)."""
        self._truth = (np.array(p_self, dtype=float), np.array(p_channels, dtype=float))

    def observe(self, t: float, ranges: Any, du: Any) -> None:
        """Feed the predictor; with ``truth_start`` a channel started now is put at the truth."""
        inn = self.inner
        was = inn.active.copy() if hasattr(inn, "active") else None
        inn.observe(t, ranges, du)
        self._t = float(t)
        if self.truth_start and was is not None and self._truth is not None:
            ps, pc = self._truth
            new = inn.active & ~was
            inn.s[..., :3] = np.where(new[..., None], pc - ps[:, None, :], inn.s[..., :3])

    @property
    def ready(self) -> Any:
        """The predictor's readiness."""
        return self.inner.ready

    def predict(self, candidates: Any) -> FloatArray:
        """The predictor's changes; the probe logs their errors first."""
        out = np.asarray(self.inner.predict(candidates), dtype=float)
        if self._truth is not None:
            self.rows.append(self._measure(out, np.asarray(candidates, dtype=float)))
        return out

    def _measure(self, out: FloatArray, cand: FloatArray) -> dict[str, float]:
        assert self._truth is not None
        ps, pc = self._truth
        exact = oracle_change(ps, pc, cand)
        rel = pc - ps[:, None, :]
        inn = self.inner
        row = {"t": self._t, "ready": float(np.mean(inn.ready)),
               "chg_rmse": _rms(out - exact), "chg_rms": _rms(exact)}
        if hasattr(inn, "positions"):
            x = inn.positions()
            ang = _angle(x, rel)
            eig = np.linalg.eigvalsh(np.where(inn.active[..., None, None], inn.P[..., :3, :3],
                                              np.eye(3)))
            std = np.where(inn.active, np.sqrt(np.maximum(eig[..., -1], 0.0)), np.nan)
            row.update(bearing_nb=_med(ang[:, :-1]), bearing_tg=_med(ang[:, -1]),
                       pos_err_nb=_med(np.linalg.norm(x - rel, axis=-1)[:, :-1]),
                       pos_std_nb=_med(std[:, :-1]))
        mp = getattr(inn, "_mp", None)
        if mp is not None:
            g = np.swapaxes(mp.predict(np.eye(3)), 1, 2)  # (B, K, 3): the range gradients
            row.update(chg_rmse_mp=_rms(mp.predict(cand) - exact),
                       mp_bearing_nb=_med(_angle(-g, rel)[:, :-1]))
        row.update(self._speeds(ps, pc))
        return row

    def _speeds(self, ps: FloatArray, pc: FloatArray) -> dict[str, float]:
        prev, self._prev = self._prev, (self._t, ps.copy(), pc[:, :-1].copy())
        if prev is None or not self._t > prev[0]:
            return {}
        dt = self._t - prev[0]
        v = (ps - prev[1]) / dt
        vn = (pc[:, :-1] - prev[2]) / dt
        return {"speed": _med(np.linalg.norm(v, axis=-1)),
                "rel_speed": _med(np.linalg.norm(vn - v[:, None, :], axis=-1))}


_COLUMNS: Final = ("ready", "bearing_nb", "bearing_tg", "pos_err_nb", "pos_std_nb", "chg_rmse",
                   "chg_rmse_mp", "chg_rms", "mp_bearing_nb", "speed", "rel_speed")


def diagnose(overrides: dict[str, Any], truth_start: bool, seeds: Sequence[int]
             ) -> dict[str, Any]:
    """One variant over ``seeds`` (one batch): the tick means of :data:`_COLUMNS` after the
    first third of the run, and the closed-loop medians over seeds."""
    cfg = apply_overrides(load_scenario("aerial-a"), {**NO_SHIELD, **BASE, **overrides})
    made: list[Probe] = []

    def probed(inner: Any) -> Any:
        made.append(Probe(inner, truth_start))
        return made[-1]

    with REGISTRY.wrapped(cfg.search.predictor, probed):
        run = simulate(cfg, seeds=list(seeds))
    rows = made[0].rows
    tail = rows[len(rows) // 3:]
    out: dict[str, Any] = {c: float(np.nanmean([r.get(c, np.nan) for r in tail]))
                           if any(c in r for r in tail) else None for c in _COLUMNS}
    drops = getattr(made[0].inner, "n_restarts", None)
    out["restarts_per_min"] = (None if drops is None else
                               float(np.mean(drops)) / (cfg.timing.duration / 60.0))
    summ = [run_summary(run, r, settle_window=cfg.metrics.settle_window)
            for r in range(run.n_runs)]
    radius = [s["radius_ok_fraction"] or 0.0 for s in summ]
    out.update(radius_ok_median=float(np.median(radius)),
               dist_ok_median=float(np.median([s["dist_ok_fraction"] for s in summ])),
               min_distance_median=float(np.median([s["min_distance"] for s in summ])),
               worst_seed=int(list(seeds)[int(np.argmin(radius))]),
               worst_radius_ok=float(np.min(radius)), n_runs=run.n_runs)
    return out


def _table(rows: list[dict[str, Any]]) -> str:
    def f(x: Any) -> str:
        return "-" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.3g}"

    keys = ["ready", "bearing_nb", "bearing_tg", "pos_err_nb", "pos_std_nb", "chg_rmse",
            "chg_rmse_mp", "chg_rms", "mp_bearing_nb", "rel_speed", "restarts_per_min",
            "radius_ok_median",
            "dist_ok_median", "min_distance_median", "worst_seed"]
    lines = ["| variant | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    for r in rows:
        lines.append(f"| {r['variant']} | " + " | ".join(f(r[k]) for k in keys) + " |")
    return "\n".join(lines) + "\n"


#: The files the study writes.
DIAGNOSTICS_FILES: Final = ("diagnostics.csv", "diagnostics.md")


class DiagnosticsStudy:
    """The filters' diagnosis (:mod:`analysis.studies.study`): one case per variant of
    :data:`VARIANTS`; ``STUDY`` is its instance."""

    name = "predictor-diagnostics"
    help = "why the range-only filters do or do not fly: their open-loop error in the closed loop"
    quick_help = "2 seeds instead of 10 (unless --seeds)"
    workers: int | None = None

    def configure(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--seeds", type=int, default=None,
                            help="seeds 1..N of every variant (default 10; quick 2)")

    def plan(self, args: argparse.Namespace) -> int:
        """The plan is the number of seeds."""
        n = args.seeds if args.seeds is not None else (2 if args.quick else 10)
        if n < 1:
            raise ValueError(f"--seeds must be an integer >= 1, got {n}")
        return int(n)

    def outputs(self, plan: int) -> list[str]:
        return list(DIAGNOSTICS_FILES)

    def cases(self, plan: int, done: Mapping[str, CaseResult]) -> list[Case]:
        del done
        return [Case(variant, {"overrides": over, "truth_start": truth},
                     tuple(range(1, plan + 1)))
                for variant, (over, truth) in VARIANTS.items()]  # fmt: skip

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        p = case.params
        return {"variant": case.label,
                **diagnose(dict(p["overrides"]), bool(p["truth_start"]), case.seeds)}

    def aggregate(self, plan: int, results: Sequence[CaseResult]) -> dict[str, Any]:
        require_ok(results, "variant")
        return {"rows": [dict(r.result or {}) for r in results]}

    def render(self, plan: int, summary: dict[str, Any], stage: Path) -> None:
        rows = summary["rows"]
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        atomic_write_text(stage / "diagnostics.csv", buf.getvalue())
        head = (f"# Range-only filters inside the closed loop\n\n{BASE}, seeds 1-{plan}; "
                "tick means after the first third of each run (see the module docstring of "
                "analysis.studies.predictor_diagnostics).\n\n")
        atomic_write_text(stage / "diagnostics.md", head + _table(rows))

    def describe(self, plan: int, summary: dict[str, Any], out: Path) -> list[str]:
        return [f"{r['variant']} " + str({k: r[k] for k in ("ready", "bearing_nb",
                                                            "radius_ok_median")})
                for r in summary["rows"]] + [f"wrote {out / 'diagnostics.csv'} and "
                                             f"{out / 'diagnostics.md'}"]  # fmt: skip


#: The study, as registered (``python -m analysis predictor-diagnostics``).
STUDY = DiagnosticsStudy()
