"""Whether the predictors say what they know: their stated variances in open loop, and
``field`` tuned on its own knobs and flown (``python -m analysis predictor-honesty --part P``).

Part ``nees``: the predictors' stated variances against their errors, and the calibrated
inflation of :data:`ephemeral.predictors.registry.VARIANCE_SCALE`. The open-loop scenes of
the error-vs-noise curve (:func:`analysis.studies.openloop_eval.run_fair`, ``s_thr`` 0.35 m,
range noise 0.1 m) with static neighbours (``static``) and neighbours moving at the own speed
(``moving-1x``), every estimator that states a variance fed the same readings. Each (split,
scene) is one case of :data:`N_AGENTS` independent agents (each its own path, neighbours and
noise) drawn from the split's seed: the ``fit`` split (seed 1 by default) sets each
estimator's inflation with :func:`fit_scale` from the mean NEES of its *model* variance
(``variance="model"``), the ``score`` split (seed 2) is scored with that inflation. NEES is
the mean of ``err^2 / var`` over the samples (n = 1; consistent means 1) with a percentile
bootstrap 95 % interval over agents. An inflation multiplies the variance, so the calibrated
NEES is the model NEES divided by it (the same samples: no second run). Files: ``nees.csv``
(one row per estimator and scene), ``nees.md``, ``nees.json``.

Part ``field-tuning``: the predictor study's tuning of ``field``
(:data:`analysis.studies.predictor_study.TUNING`: ``predictor.field_tau``) on its tuning seeds
and condition, one case per (value, seed), the rule of
:func:`analysis.studies.predictor_study.best_candidate`: ``field_tuning.json``, ``.md``.

Part ``field-flights``: ``simulate --scenario aerial-a-white --drones 9 --set
search.predictor=field`` with the registry's defaults, with the shield and with
``shield.enabled=false``, seeds 1-10 (``--seeds``), each seed one case (the rows of
``summary.json``, the predictor's ready share after the first third and the wall time):
``field_flights.json``, ``.md``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from typing import Any, Final

import numpy as np

from analysis.engine.openloop_sim import make_scene
from analysis.studies.field_flights import (
    field_flight_cases,
    field_tuning_cases,
    flight_files,
    run_flight_case,
)
from analysis.studies.openloop import SCENES as CURVE_SCENES
from analysis.studies.openloop import _scene, _t_thr
from analysis.studies.openloop_eval import ESTIMATORS, bootstrap_ratio, run_fair
from analysis.studies.parts import PartPlan, PartStudy, json_text
from analysis.studies.study import Case, CaseContext
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors import PredictorParams

__all__ = [
    "BAND",
    "N_AGENTS",
    "SCENES",
    "SIGMA",
    "STUDY",
    "VARIANCE_ESTIMATORS",
    "PredictorHonesty",
    "fit_scale",
    "kept_scales",
    "nees_rows",
]

#: The scenes: neighbour speed over own speed.
SCENES: Final = {name: CURVE_SCENES[name] for name in ("static", "moving-1x")}
#: Range noise std of the calibration, m.
SIGMA: Final = 0.1
#: Window threshold of the M/P family, m (the curve's middle one).
S_THR: Final = 0.35
#: Agents per (split, scene); ``--quick``: 6.
N_AGENTS: Final = 16
#: The band a mean NEES must lie in to call the variance honest.
BAND: Final = (0.5, 2.0)
#: Estimators of :data:`analysis.studies.openloop_eval.ESTIMATORS` that state a variance.
VARIANCE_ESTIMATORS: Final = tuple(e for e in ESTIMATORS if e != "rls")


def fit_scale(nees_by_scene: Mapping[str, float], band: tuple[float, float] = BAND) -> float:
    """The calibrated inflation from the model variance's mean NEES in each scene.

    The geometric mean of the scenes' NEES (so that the calibrated NEES of the two scenes
    are ``sqrt(a / b)`` and ``sqrt(b / a)``, as close to 1 as one factor allows), provided that
    the scenes differ by no more than the band's ratio (otherwise no single factor puts both
    in the band and the predictor has no honest variance: NaN).

    Examples
    --------
    >>> fit_scale({"static": 2.0, "moving-1x": 8.0})
    4.0
    >>> fit_scale({"static": 1.0, "moving-1x": 100.0})
    nan
    """
    vals = np.asarray(list(nees_by_scene.values()), dtype=float)
    if vals.size == 0 or not np.all(np.isfinite(vals) & (vals > 0)):
        return math.nan
    if vals.max() / vals.min() > band[1] / band[0]:
        return math.nan
    return float(np.exp(np.mean(np.log(vals))))


def kept_scales(rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """The registry's inflations from the rows of ``nees.csv``: the fitted one where the
    calibrated NEES of every scored scene lies in :data:`BAND`, else NaN (a factor that fails
    on the scenes it was not fitted on is withdrawn, and the predictor states no variance).

    Examples
    --------
    >>> kept_scales([{"estimator": "a", "scale": 2.0, "nees": 1.0},
    ...              {"estimator": "a", "scale": 2.0, "nees": 2.5}])
    {'a': nan}
    """
    out: dict[str, float] = {}
    for r in rows:
        name, scale, nees = str(r["estimator"]), float(r["scale"]), float(r["nees"])
        ok = math.isfinite(scale) and BAND[0] <= nees <= BAND[1]
        out[name] = scale if ok and math.isfinite(out.get(name, scale)) else math.nan
    return out


def _nees(sums: Any, counts: Any, seed: int, scale: float = 1.0) -> tuple[float, float, float]:
    """Mean NEES over agents with its bootstrap 95 % interval, the variance times ``scale``."""
    s = np.asarray(sums, dtype=float)
    n = np.asarray(counts, dtype=float)
    if not (np.sum(n) > 0 and math.isfinite(scale)):
        return (math.nan,) * 3
    v, lo, hi = bootstrap_ratio(np.random.default_rng(seed), s, n, stat=lambda x, y: x / y)
    return v / scale, lo / scale, hi / scale


def nees_rows(results: Mapping[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (estimator, scene): the model variance's NEES on the fit and the score
    agents, the fitted inflation, the calibrated NEES on the score agents, whether it lies
    in :data:`BAND` (the registry's :data:`VARIANCE_SCALE` holds the fitted inflations)."""
    rows = []
    for name in VARIANCE_ESTIMATORS:
        fit = {sc: _nees(results[f"fit/{sc}"]["nees_sum"][name],
                         results[f"fit/{sc}"]["nees_n"][name], 1)[0] for sc in SCENES}
        scale = fit_scale(fit)
        for i, sc in enumerate(SCENES):
            score = results[f"score/{sc}"]
            raw = _nees(score["nees_sum"][name], score["nees_n"][name], 2 + i)
            cal = _nees(score["nees_sum"][name], score["nees_n"][name], 2 + i, scale)
            rows.append({
                "estimator": name, "scene": sc, "sigma_range": SIGMA,
                "nees_model_fit": fit[sc], "nees_model": raw[0], "nees_model_ci_low": raw[1],
                "nees_model_ci_high": raw[2], "scale": scale, "nees": cal[0],
                "nees_ci_low": cal[1], "nees_ci_high": cal[2],
                "in_band": bool(BAND[0] <= cal[0] <= BAND[1]),
                "coverage": float(np.sum(score["ready"][name]) / np.sum(score["count"])),
                "n_agents": len(score["count"]),
            })  # fmt: skip
    return rows


def _csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def _markdown(rows: list[dict[str, Any]], command: str) -> str:
    def f(x: float) -> str:
        return "-" if not math.isfinite(x) else f"{x:.3g}"

    lines = [
        "# NEES of the stated variances (open loop, sigma 0.1 m)", "", f"`{command}`", "",
        "| estimator | scene | model NEES (95 % CI) | inflation | calibrated NEES (95 % CI) |"
        " in [0.5, 2] |", "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for r in rows:
        verdict = "yes" if r["in_band"] else "no" if math.isfinite(r["scale"]) else "no variance"
        lines.append(
            f"| {r['estimator']} | {r['scene']} | {f(r['nees_model'])} "
            f"({f(r['nees_model_ci_low'])}-{f(r['nees_model_ci_high'])}) | {f(r['scale'])} | "
            f"{f(r['nees'])} ({f(r['nees_ci_low'])}-{f(r['nees_ci_high'])}) | {verdict} |"
        )
    return "\n".join(lines) + "\n"


class PredictorHonesty(PartStudy):
    """The NEES study (module docstring); ``STUDY`` is its instance."""

    name = "predictor-honesty"
    workers: int | None = 1  # one process: the machine is shared
    help = ("whether the predictors say what they know: open-loop NEES and its calibration, "
            "field tuned on its own memory and flown")  # fmt: skip
    parts: Mapping[str, str] = {
        "nees": "model NEES on fit scenes, the inflation, calibrated NEES on others",
        "field-tuning": "field's memory tuned by the predictor study's rule on its seeds",
        "field-flights": "field at 9 drones, aerial-a-white, with and without the shield",
    }

    def part_cases(self, plan: PartPlan) -> list[Case]:
        if plan.part == "field-tuning":
            return field_tuning_cases(plan)
        if plan.part == "field-flights":
            return field_flight_cases(plan)
        seeds = plan.seeds or (1, 2)
        if len(seeds) != 2:
            raise ValueError(f"--seeds names the fit and the score seed (A-B, B = A + 1), "
                             f"got {seeds}")  # fmt: skip
        n = 6 if plan.quick else N_AGENTS
        return [Case(f"{split}/{sc}", {"scene": sc, "agents": n, "quick": plan.quick}, (seed,))
                for split, seed in zip(("fit", "score"), seeds, strict=True)
                for sc in SCENES]  # fmt: skip

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        if case.label.startswith(("tune/", "fly/")):
            return run_flight_case(case)
        p = case.params
        ratio = SCENES[p["scene"]]
        scene = _scene(bool(p["quick"]))
        est = EstimatorParams(s_thr=S_THR, t_thr=_t_thr(S_THR, scene), replacement="fresh",
                              max_age=30.0)  # fmt: skip
        rng = np.random.default_rng([case.seeds[0], list(SCENES).index(p["scene"])])
        traj = make_scene(rng, int(p["agents"]), scene, speed_ratio=ratio)
        res = run_fair(rng, traj, scene, est, SIGMA, estimators=VARIANCE_ESTIMATORS,
                       speed_ratio=ratio, predictor_params=PredictorParams(variance="model"))
        return {
            "nees_sum": {k: v.tolist() for k, v in res.nees_sum.items()},
            "nees_n": {k: v.tolist() for k, v in res.nees_n.items()},
            "ready": {k: v.tolist() for k, v in res.ready.items()},
            "count": res.count["all"].tolist(),
        }  # fmt: skip

    def outputs(self, plan: PartPlan) -> list[str]:
        if plan.part == "nees":
            return ["nees.csv", "nees.md", "nees.json"]
        stem = plan.part.replace("-", "_")
        return [f"{stem}.json", f"{stem}.md"]

    def files(self, plan: PartPlan, results: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
        if plan.part != "nees":
            return flight_files(plan, results)
        rows = nees_rows(results)
        return {"nees.csv": _csv(rows), "nees.md": _markdown(rows, plan.command),
                "nees.json": json_text({"command": plan.command, "rows": rows})}  # fmt: skip


#: The study, as registered (``python -m analysis predictor-honesty``).
STUDY = PredictorHonesty()
