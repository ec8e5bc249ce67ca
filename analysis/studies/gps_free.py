"""GPS-free claims over many seeds: IMU and flow-deck odometry, pure flocking.

Each case (a scenario, a flock size, overrides) is simulated for every seed in one batch;
the per-run figures and the per-case claims (bootstrap CIs over the seeds, worst seeds,
crashed or contacted runs failing every claim, and the sensitivity of each compactness
verdict to F from 15 to 30) are :mod:`analysis.engine.claims`'s. A study
(:mod:`analysis.studies.study`) in seven parts:

``claims``       every GPS-free case (:data:`CLAIM_SCENARIOS`) at 9 and 15 drones as shipped,
                 each claim's verdict, worst seed and cause in words
                 (:mod:`analysis.studies.gps_free_claims`), with each run's dead-reckoning
                 drift: ``claims.json``, ``claims.md``;
``twins``        the GPS-free rows with their ground-truth and oracle twins: ``gps_free.json``,
                 ``gps_free.md``;
``band``         ``aerial-a-flow`` at 15 drones with and without its height band and with other
                 bias factors of its fusion, on the seeds both were chosen on
                 (:data:`BAND_SEEDS`): ``band.json``, ``band.md``;
``mitigations``  ``aerial-a-flow`` with each change tried against its misses, at 5, 9 and 15
                 drones: ``mitigations.json``, ``mitigations.md``;
``odometry``     the flow deck's error laws against the height, a hover Monte Carlo beside
                 them and the closed loop's own window errors in flight: ``odometry.json``,
                 ``odometry.md``;
``cohesion``     ``flocking`` (no target term) at 9 drones with each change of the method
                 tried against its spread (cohesion weight, separation slack and weight,
                 neighbourhood, elevation weight, exploration step), at 15 drones with the
                 most promising, and ``flocking-flow`` beside them: ``cohesion.json``,
                 ``cohesion.md``;
``equilibrium``  the planar fixed point of the cohesion and separation terms alone (no flight:
                 :func:`planar_equilibrium`) at 2, 3, 9 and 15 drones for the same weights,
                 its radius beside radius_thr: ``cohesion_equilibrium.json``,
                 ``cohesion_equilibrium.md``.

Command::

    python -m analysis gps-free --out DIR [--part claims|twins|band|mitigations|odometry|
        cohesion|equilibrium] [--seeds 10]
        [--duration 120] [--only LABEL ...]
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from analysis.engine.claims import F_GRID, case_summary, run_rows
from analysis.engine.config import NO_SHIELD, SimConfig, apply_overrides, load_scenario
from analysis.engine.drift import DriftRecorder, drift_law, drift_summary
from analysis.engine.io import dumps_json
from analysis.engine.loop import simulate
from analysis.engine.results import atomic_write_text, provenance
from analysis.studies.gps_free_claims import claim_verdicts, claims_markdown
from analysis.studies.study import Case, CaseContext, CaseResult, require_ok
from dynamics.flow_fusion import deck_fusion_noise
from ephemeral.decision.costs import CostWeights
from ephemeral.metrics import radius_threshold

__all__ = [
    "PARTS",
    "STUDY",
    "GpsFreePlan",
    "GpsFreeStudy",
    "band_cases",
    "case_config",
    "claim_cases",
    "cohesion_cases",
    "default_gps_free_cases",
    "equilibrium_cases",
    "flight_rows",
    "flight_window_errors",
    "hover_monte_carlo",
    "mitigation_cases",
    "odometry_cases",
    "odometry_law_table",
    "odometry_laws",
    "planar_equilibrium",
    "write_markdown",
]

FloatArray = NDArray[np.float64]

#: The parts of the study and the files each writes.
PARTS: dict[str, tuple[str, str]] = {
    "claims": ("claims.json", "claims.md"),
    "twins": ("gps_free.json", "gps_free.md"),
    "band": ("band.json", "band.md"),
    "mitigations": ("mitigations.json", "mitigations.md"),
    "odometry": ("odometry.json", "odometry.md"),
    "cohesion": ("cohesion.json", "cohesion.md"),
    "equilibrium": ("cohesion_equilibrium.json", "cohesion_equilibrium.md"),
}
#: The changes of the ``cohesion`` part: (label, overrides of ``flocking``). Each changes one
#: thing of the method (two for the combined row): the cohesion weight ``cost.w_coh`` (cost
#: per m^2, shipped 30), the separation weight ``cost.w_sep`` (cost m^2, 100) and slack
#: ``cost.chi_sep`` (m, 1.35), the neighbourhood (the 4 nearest instead of every drone), the
#: elevation weight ``cost.w_elev`` (cost per m^2, 800) and the exploration step
#: ``search.eps_q`` (m).
COHESION_VARIANTS: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = (
    ("shipped", ()),
    ("w_coh=120", (("cost.w_coh", 120.0),)),
    ("w_coh=480", (("cost.w_coh", 480.0),)),
    ("w_coh=960", (("cost.w_coh", 960.0),)),
    ("w_coh=1920", (("cost.w_coh", 1920.0),)),
    ("w_sep=25", (("cost.w_sep", 25.0),)),
    ("chi_sep=1.0", (("cost.chi_sep", 1.0),)),
    ("chi_sep=0.8", (("cost.chi_sep", 0.8),)),
    ("chi_sep=1.0 w_coh=240", (("cost.chi_sep", 1.0), ("cost.w_coh", 240.0))),
    ("topological k=4", (("flock.neighbourhood", "topological"), ("flock.k", 4))),
    ("w_elev=100", (("cost.w_elev", 100.0),)),
    ("eps_q=0.05", (("search.eps_q", 0.05),)),
)
#: The changes of :data:`COHESION_VARIANTS` flown at 15 drones as well (a 15-drone flight
#: costs about four times a 9-drone one): the shipped weights, the best cohesion weight and
#: the separation slack alone and with a stronger cohesion.
COHESION_AT_15: tuple[str, ...] = ("shipped", "w_coh=960", "chi_sep=1.0", "chi_sep=1.0 w_coh=240")
#: (flock size, change of :data:`COHESION_VARIANTS`) also flown on ``flocking-flow``.
COHESION_FLOW: tuple[tuple[int, str], ...] = ((9, "shipped"), (9, "w_coh=960"), (15, "shipped"))
_SEEDS = tuple(range(1, 11))


def _flock_case(label: str, scenario: str, n_drones: int, seeds: Sequence[int],
                duration: float, overrides: Sequence[tuple[str, Any]] = ()) -> Case:  # fmt: skip
    """A claims row: ``scenario`` with ``n_drones`` and ``overrides``, flown on ``seeds`` for
    ``duration`` s after the switch-on."""
    if n_drones < 2:
        raise ValueError(f"n_drones must be >= 2, got {n_drones}")
    params = {"kind": "flock", "scenario": scenario, "n_drones": n_drones,
              "duration": float(duration), "overrides": dict(overrides)}  # fmt: skip
    return Case(label, params, tuple(seeds))


def case_config(case: Case, duration: float) -> SimConfig:
    """A flock case's config for a run of ``duration`` seconds after the switch, without the
    shield (``NO_SHIELD``: the figures are the odometry's and the rule's)."""
    p = case.params
    over: dict[str, Any] = {**NO_SHIELD, "flock.n_drones": p["n_drones"],
                            "timing.duration": duration}  # fmt: skip
    over.update(p["overrides"])
    return apply_overrides(load_scenario(p["scenario"]), over)


def flight_rows(case: Case) -> list[dict[str, Any]]:
    """A flock case flown on its seeds: one row per seed (:func:`analysis.engine.claims.
    run_rows`) with the dead-reckoning drift keys (:func:`analysis.engine.drift.drift_summary`;
    with the flow deck also ``drift_xy_law``, the fusion's hover law at the run's median
    height) and each drone's share of time inside the deck's band (``deck_valid_by_drone``)."""
    cfg = case_config(case, float(case.params["duration"]))
    rec = DriftRecorder()
    run = simulate(cfg, seeds=list(case.seeds), observer=rec)
    rows = run_rows(run, cfg, case.label)
    after = run.times >= 0.0
    noise = deck_fusion_noise(cfg.imu, cfg.flowdeck, cfg.vehicle.gravity)
    deck = cfg.flowdeck
    for r, row in enumerate(rows):
        z = run.positions[r][after][..., 2]
        law = None
        if cfg.odometry.source == "flowdeck":
            h = float(np.clip(np.median(z), deck.d_min, deck.d_max))
            law = drift_law(h, float(run.times[-1]), deck, noise)
        row.update(drift_summary(rec, r, law=law))
        inside = (z >= deck.d_min) & (z <= deck.d_max)
        row["deck_valid_by_drone"] = [float(v) for v in inside.mean(axis=0)]
    return rows


def default_gps_free_cases(
    seeds: Sequence[int] = _SEEDS, duration: float = 120.0
) -> list[Case]:
    """The claims rows: pure inertial, flow deck (5/9/15), flocking with and without flow.

    Each GPS-free AERIAL-A row has its ground-truth-odometry twin (same scenario, same noise)
    and each size its oracle flock (exact range predictions: the controller's own radius),
    so the radius threshold can be read beside what the controller achieves at best.
    """
    truth = (("odometry.source", "truth"), ("odometry.calibrate_bias", False))
    oracle = (*truth, ("search.predictor", "oracle"))
    t = duration
    cases = [_flock_case("aerial-a-imu n9", "aerial-a-imu", 9, seeds, t)]
    for n in (5, 9, 15):
        cases.append(_flock_case(f"aerial-a-flow n{n}", "aerial-a-flow", n, seeds, t))
        cases.append(_flock_case(f"aerial-a-flow n{n} truth", "aerial-a-flow", n, seeds, t,
                                 truth))  # fmt: skip
        cases.append(_flock_case(f"aerial-a-flow n{n} oracle", "aerial-a-flow", n, seeds, t,
                                 oracle))  # fmt: skip
    cases.append(_flock_case("flocking n9", "flocking", 9, seeds, t))
    cases.append(_flock_case("flocking n9 oracle", "flocking", 9, seeds, t, oracle))
    cases.append(_flock_case("flocking-flow n9", "flocking-flow", 9, seeds, t))
    return cases


#: The GPS-free cases of the ``claims`` part: (scenario, flock sizes).
CLAIM_SCENARIOS: tuple[tuple[str, tuple[int, ...]], ...] = (
    ("aerial-a-flow", (9, 15)),
    ("aerial-a-imu", (9, 15)),
    ("flocking", (9, 15)),
    ("flocking-flow", (9, 15)),
)
#: Seeds of the ``band`` part: the seeds the height band was chosen on, disjoint from the
#: claims' seeds 1-10.
BAND_SEEDS: tuple[int, ...] = (101, 102, 103)
#: The band of the flow-deck scenarios, m (``odometry.height_band`` in their TOML files).
FLOW_BAND: tuple[float, float] = (0.5, 3.5)


def claim_cases(seeds: Sequence[int] = _SEEDS, duration: float = 120.0) -> list[Case]:
    """The ``claims`` part: every GPS-free scenario of :data:`CLAIM_SCENARIOS` as shipped, at
    9 and 15 drones (labels ``"aerial-a-flow n15"``), and ``aerial-a-flow`` at 15 drones with
    the range-only shield on (``"aerial-a-flow n15 shield on"``, the project's default; every
    other case flies without it, as the whole study)."""
    cases = [_flock_case(f"{name} n{n}", name, n, seeds, duration)
             for name, sizes in CLAIM_SCENARIOS for n in sizes]  # fmt: skip
    cases.append(_flock_case("aerial-a-flow n15 shield on", "aerial-a-flow", 15, seeds,
                             duration, (("shield.enabled", True),)))  # fmt: skip
    return cases


def band_cases(seeds: Sequence[int] = BAND_SEEDS, duration: float = 120.0) -> list[Case]:
    """The ``band`` part: ``aerial-a-flow`` at 15 drones with the shipped height band and
    without it (``odometry.height_band = none``), and with the band and the fusion's bias walk
    at the hover's (``flowdeck.fusion_bias_factor = 1``) and at three times the shipped 10
    (30), on the seeds the band and the factor were chosen on."""
    off = (("odometry.height_band", None),)
    variants: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = (
        ("band off", off), ("band 0.5-3.5 m", ()),
        ("band 0.5-3.5 m bias x1", (("flowdeck.fusion_bias_factor", 1.0),)),
        ("band 0.5-3.5 m bias x30", (("flowdeck.fusion_bias_factor", 30.0),)),
    )  # fmt: skip
    return [
        _flock_case(f"aerial-a-flow n15 {name}", "aerial-a-flow", 15, seeds, duration, over)
        for name, over in variants
    ]


def mitigation_cases(
    sizes: Sequence[int] = (5, 9, 15), seeds: Sequence[int] = _SEEDS, duration: float = 120.0
) -> list[Case]:
    """``aerial-a-flow`` and what was tried against its misses, at each flock size.

    Per size: the scenario as shipped; shorter windows (``estimator.t_thr`` = 2 and 3 s,
    against the default 4 s); a better and a worse deck (0.1 and 2.0 px of pixel noise); a
    planar flock held at 2.5 m by a strong elevation term (AERIAL-G, ground target below the
    flock, ``cost.w_elev = 30000``, ToF altimeter), also with the 2 s window; and an idealised
    velocity sensor in place of the deck (0.05 m/s white).
    """
    planar = (("flock.case", "AERIAL-G"), ("flock.target", [0.0, 0.0, 0.0]),
              ("cost.zeta_elev", 2.5), ("flock.spawn_height", 2.5),
              ("altimeter.model", "tof"), ("cost.w_elev", 30000.0))  # fmt: skip
    ideal = (("odometry.source", "imu"), ("odometry.velocity_aiding_sigma", 0.05))
    variants: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = (
        ("flow (default)", ()),
        ("flow t_thr=2", (("estimator.t_thr", 2.0),)),
        ("flow t_thr=3", (("estimator.t_thr", 3.0),)),
        ("flow px=0.1", (("flowdeck.pixel_sigma", 0.1),)),
        ("flow px=2.0", (("flowdeck.pixel_sigma", 2.0),)),
        ("flow planar w_elev=30000", planar),
        ("flow planar w_elev=30000 t_thr=2", (*planar, ("estimator.t_thr", 2.0))),
        ("ideal aiding 0.05", ideal),
    )
    return [
        _flock_case(f"n{n} {name}", "aerial-a-flow", n, seeds, duration, over)
        for n in sizes
        for name, over in variants
    ]


def cohesion_cases(
    sizes: Sequence[int] = (9, 15), seeds: Sequence[int] = _SEEDS, duration: float = 120.0
) -> list[Case]:
    """``flocking`` with each change of :data:`COHESION_VARIANTS` at 9 drones (at other sizes
    those of :data:`COHESION_AT_15`), and ``flocking-flow`` with those of
    :data:`COHESION_FLOW` at the sizes asked for; labels ``"flocking n9 w_coh=960"``."""
    variants = dict(COHESION_VARIANTS)
    cases = [
        _flock_case(f"flocking n{n} {name}", "flocking", n, seeds, duration, variants[name])
        for n in sizes
        for name in (variants if n == 9 else COHESION_AT_15)
    ]
    cases += [
        _flock_case(f"flocking-flow n{n} {name}", "flocking-flow", n, seeds, duration, over)
        for n, name, over in ((m, v, variants[v]) for m, v in COHESION_FLOW)
        if n in sizes
    ]
    return cases


#: Weights of the ``equilibrium`` part: the cost changes of :data:`COHESION_VARIANTS`.
_EQUILIBRIUM_VARIANTS: tuple[str, ...] = (
    "shipped", "w_coh=120", "w_coh=480", "w_coh=960", "w_coh=1920", "w_sep=25", "chi_sep=1.0",
    "chi_sep=0.8", "chi_sep=1.0 w_coh=240",
)  # fmt: skip
_EQUILIBRIUM_STARTS = 5
#: Largest own-gradient component (cost/m) for which a start counts as a fixed point.
_CONVERGED = 1e-6


def equilibrium_cases(sizes: Sequence[int] = (2, 3, 9, 15)) -> list[Case]:
    """The ``equilibrium`` part: one case per flock size and cost change, 5 random starts."""
    variants = dict(COHESION_VARIANTS)
    return [
        Case(f"equilibrium n{n} {name}",
             {"kind": "equilibrium", "n_drones": n,
              "cost": {k.removeprefix("cost."): v for k, v in variants[name]}},
             tuple(range(_EQUILIBRIUM_STARTS)))
        for n in sizes
        for name in _EQUILIBRIUM_VARIANTS
    ]  # fmt: skip


def _own_gradients(x: FloatArray, w: CostWeights) -> FloatArray:
    """Each agent's gradient of its own cohesion + separation cost (Eqs. 16, 17, every other
    agent a neighbour) with respect to its own position: ``x (N, k)`` m -> ``(N, k)`` cost/m."""
    n = x.shape[0]
    diff = x[:, None, :] - x[None, :, :]
    off = ~np.eye(n, dtype=bool)
    d = np.where(off, np.linalg.norm(diff, axis=-1), 1.0)
    gap = np.maximum(d - w.sep_offset, w.zero_hat)
    mag = np.where(off, 2.0 * w.w_coh * d - 2.0 * w.w_sep / gap**3, 0.0)
    return np.asarray(np.einsum("ij,ijk->ik", mag / d, diff) / (n - 1), dtype=np.float64)


def planar_equilibrium(
    n: int, w: CostWeights, rng: np.random.Generator, *, descent_steps: int = 4000
) -> dict[str, Any]:
    """A fixed point of the flock in the plane where every agent sits at the minimum of its
    own cohesion + separation cost (Eqs. 16, 17; global neighbourhood, no target, no noise).

    This is where the closed loop heads when every agent descends its own cost exactly: the
    flock's size owed to the cost alone, without range noise, exploration or prediction error.
    From a random start (disc of radius about ``0.6 sqrt(n) (a + 0.5)``, ``a`` the separation
    offset) each agent takes ``descent_steps`` steps down its own gradient (at most 2 cm each),
    then a Levenberg-Marquardt solve drives every own gradient to zero. Different starts may
    end in different fixed points (for n >= 9 they do).

    Parameters
    ----------
    n : int
        Flock size (>= 2).
    w : CostWeights
        Weights (``w_coh`` > 0 and ``w_sep`` > 0).
    rng : numpy.random.Generator
        The random start.
    descent_steps : int
        Steps of the descent before the solve.

    Returns
    -------
    dict
        ``radius`` (Eq. 24, m), ``min_distance`` (closest pair, m), ``residual`` (largest own
        gradient component left, cost/m), ``positions`` (N, 2) m.

    Raises
    ------
    ValueError
        For ``n < 2`` or a zero ``w_coh`` or ``w_sep`` (no bounded fixed point).
    """
    from scipy.optimize import least_squares

    if n < 2:
        raise ValueError(f"n must be >= 2, got {n}")
    if not (w.w_coh > 0.0 and w.w_sep > 0.0):
        raise ValueError(f"w_coh and w_sep must be > 0, got {w.w_coh} and {w.w_sep}")
    a = w.sep_offset
    ang = rng.uniform(0.0, 2.0 * np.pi, n)
    rad = 0.6 * (a + 0.5) * np.sqrt(n) * np.sqrt(rng.uniform(0.2, 1.0, n))
    x: FloatArray = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=-1)
    for _ in range(int(descent_steps)):
        step = -0.1 * _own_gradients(x, w) / w.w_coh
        norm = np.linalg.norm(step, axis=1, keepdims=True)
        x = x + step * np.minimum(1.0, 0.02 / np.maximum(norm, 1e-15))
    sol = least_squares(lambda v: _own_gradients(v.reshape(n, 2), w).ravel(), x.ravel(),
                        method="lm", xtol=1e-14, ftol=1e-14)  # fmt: skip
    x = np.asarray(sol.x, dtype=np.float64).reshape(n, 2)
    dist = np.linalg.norm(x[:, None] - x[None], axis=-1) + np.diag(np.full(n, np.inf))
    return {"radius": float(np.linalg.norm(x - x.mean(axis=0), axis=1).max()),
            "min_distance": float(dist.min()),
            "residual": float(np.abs(_own_gradients(x, w)).max()), "positions": x.tolist()}


def _equilibrium_result(case: Case) -> dict[str, Any]:
    p = case.params
    w = CostWeights(**p["cost"])
    runs = [planar_equilibrium(int(p["n_drones"]), w, np.random.default_rng(s))
            for s in case.seeds]  # fmt: skip
    ok = [r for r in runs if r["residual"] < _CONVERGED] or runs
    radii = [r["radius"] for r in ok]
    return {"n_drones": p["n_drones"], "cost": p["cost"], "w_coh": w.w_coh, "w_sep": w.w_sep,
            "chi_sep": w.chi_sep, "starts": list(case.seeds),
            "n_converged": sum(r["residual"] < _CONVERGED for r in runs),
            "radius_min": min(radii), "radius_median": float(np.median(radii)),
            "radius_max": max(radii), "min_distance_min": min(r["min_distance"] for r in ok),
            "residual_max": max(r["residual"] for r in ok),
            "radius_thr": radius_threshold(w.r_drone, int(p["n_drones"]), 20.0, form="cube-root"),
            "runs": runs}  # fmt: skip


def equilibrium_markdown(summary: Mapping[str, Any]) -> str:
    """``cohesion_equilibrium.md``: the planar fixed points' radii against radius_thr."""
    lines = ["# Planar fixed points of cohesion and separation (no flight)", "",
             f"Command: `{summary['command']}`", "",
             "Over the starts that reached a fixed point (largest own gradient below 1e-6 "
             "cost/m; all of them when none did).", "",
             "| flock | weights | fixed points / starts | radius min / median / max [m] | "
             "radius_thr F=20 [m] | closest pair [m] | largest residual [cost/m] |",
             "|---|---|---|---|---|---|---|"]
    for label, r in summary["cases"].items():
        lines.append(
            f"| n{r['n_drones']} | {label.split(' ', 2)[2]} | "
            f"{r['n_converged']}/{len(r['starts'])} | {r['radius_min']:.3f} / "
            f"{r['radius_median']:.3f} / {r['radius_max']:.3f} | {r['radius_thr']:.3f} | "
            f"{r['min_distance_min']:.3f} | {r['residual_max']:.1e} |"
        )
    return "\n".join(lines) + "\n"


def odometry_cases() -> list[Case]:
    """The odometry part: the error laws, the hover Monte Carlo at 1 and 2.5 m, and the
    closed loop's window errors in flight (9 drones, 60 s, seeds 1-2, flow deck and IMU,
    without the shield as every case of the study)."""
    cases = [Case("laws", {"kind": "laws"})]
    cases += [Case(f"hover {h:g} m", {"kind": "hover", "height": h}) for h in (1.0, 2.5)]
    cases += [
        Case(f"flight {s}", {"kind": "flight", "scenario": s, "n_drones": 9, "duration": 60.0},
             (1, 2))
        for s in ("aerial-a-flow", "aerial-a-imu")
    ]  # fmt: skip
    return cases


@dataclass(frozen=True)
class GpsFreePlan:
    """What the study runs.

    Attributes
    ----------
    part : str
        A key of :data:`PARTS`.
    seeds : tuple of int
        Seeds of every flock case (claims and mitigations).
    duration : float
        s after the switch-on of every flock case (> 0).
    only : tuple of str
        Labels to run (empty: every case of the part).
    command : str
        The command line, recorded in the files.
    """

    part: str = "claims"
    seeds: tuple[int, ...] = _SEEDS
    duration: float = 120.0
    only: tuple[str, ...] = ()
    command: str = "python -m analysis gps-free"

    def __post_init__(self) -> None:
        if self.part not in PARTS:
            raise ValueError(f"part must be one of {', '.join(PARTS)}, got {self.part!r}")
        if not self.duration > 0:
            raise ValueError(f"--duration must be > 0 s, got {self.duration}")
        if not self.seeds:
            raise ValueError("--seeds must be >= 1")


class GpsFreeStudy:
    """The GPS-free study (:mod:`analysis.studies.study`); ``STUDY`` is its instance."""

    name = "gps-free"
    help = "GPS-free claims over seeds: IMU and flow-deck odometry, pure flocking"
    workers: int | None = None

    def configure(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--part", choices=tuple(PARTS), default="claims",
                            help="claims (default: every GPS-free case at 9 and 15 drones, "
                            "the verdicts in plain words), twins (the rows with their ground-"
                            "truth and oracle twins), band (aerial-a-flow with and without the "
                            "height band, seeds 101-103), mitigations (aerial-a-flow with each "
                            "change tried), odometry (error laws, hover, flight windows), cohesion "
                            "(flocking with each change of the method tried) or equilibrium (the "
                            "planar fixed points of cohesion and separation, no flight)")
        parser.add_argument("--seeds", type=int, default=None,
                            help="seeds 1..N of every flock case (default 10; quick 2)")
        parser.add_argument("--duration", type=float, default=None,
                            help="s after the switch-on (default 120; quick 45)")
        parser.add_argument("--only", nargs="*", default=None, metavar="LABEL",
                            help="run only the cases with these labels")

    def plan(self, args: argparse.Namespace) -> GpsFreePlan:
        n = args.seeds if args.seeds is not None else (2 if args.quick else 10)
        if n < 1:
            raise ValueError(f"--seeds must be an integer >= 1, got {n}")
        duration = args.duration if args.duration is not None else (45.0 if args.quick else 120.0)
        words = ["python -m analysis gps-free", f"--part {args.part}"]
        words += ["--quick"] if args.quick else []
        if args.part not in ("odometry", "equilibrium"):
            words += [] if args.part == "band" else [f"--seeds {n}"]
            words += [f"--duration {duration:g}"]
        only = tuple(args.only or ())
        words += ["--only", *(f"'{o}'" for o in only)] if only else []
        plan = GpsFreePlan(args.part, tuple(range(1, n + 1)), float(duration), only,
                           " ".join(words))  # fmt: skip
        if only and not self.cases(plan, {}):
            raise ValueError(f"no case of part {args.part} is labelled {list(only)}")
        return plan

    def outputs(self, plan: GpsFreePlan) -> list[str]:
        return list(PARTS[plan.part])

    def cases(self, plan: GpsFreePlan, done: Mapping[str, CaseResult]) -> list[Case]:
        del done
        if plan.part == "odometry":
            cases = odometry_cases()
        elif plan.part == "twins":
            cases = default_gps_free_cases(plan.seeds, plan.duration)
        elif plan.part == "claims":
            cases = claim_cases(plan.seeds, plan.duration)
        elif plan.part == "band":
            cases = band_cases(duration=plan.duration)
        elif plan.part == "cohesion":
            cases = cohesion_cases(seeds=plan.seeds, duration=plan.duration)
        elif plan.part == "equilibrium":
            cases = equilibrium_cases()
        else:
            cases = mitigation_cases(seeds=plan.seeds, duration=plan.duration)
        return [c for c in cases if not plan.only or c.label in plan.only]

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        p = case.params
        if p["kind"] == "laws":
            return {"laws": odometry_laws()}
        if p["kind"] == "equilibrium":
            return _equilibrium_result(case)
        if p["kind"] == "hover":
            return hover_monte_carlo(float(p["height"]))
        if p["kind"] == "flight":
            cfg = apply_overrides(load_scenario(p["scenario"]), {
                **NO_SHIELD, "flock.n_drones": p["n_drones"],
                "timing.duration": p["duration"]})  # fmt: skip
            return flight_window_errors(cfg, list(case.seeds))
        del ctx
        return {"rows": flight_rows(case)}

    def aggregate(self, plan: GpsFreePlan, results: Sequence[CaseResult]) -> dict[str, Any]:
        require_ok(results, "case")
        if plan.part == "odometry":
            return {"cases": {r.case.label: r.result for r in results},
                    "command": plan.command, "provenance": provenance([1, 2])}  # fmt: skip
        if plan.part == "equilibrium":
            return {"cases": {r.case.label: r.result for r in results},
                    "command": plan.command,
                    "provenance": provenance(list(range(_EQUILIBRIUM_STARTS)))}  # fmt: skip
        rng = np.random.default_rng(20261215)  # bootstrap resampling only
        all_rows = [row for r in results for row in (r.result or {})["rows"]]
        summaries = [case_summary((r.result or {})["rows"], rng) for r in results]
        seeds = list(BAND_SEEDS) if plan.part == "band" else list(plan.seeds)
        out = {"runs": all_rows, "cases": summaries, "duration": plan.duration,
               "seeds": seeds, "provenance": provenance(seeds)}  # fmt: skip
        if plan.part in ("claims", "band"):
            out["command"] = plan.command
            out["verdicts"] = [
                claim_verdicts(s, (r.result or {})["rows"]) for s, r in zip(summaries, results,
                                                                           strict=True)
            ]  # fmt: skip
        return out

    def render(self, plan: GpsFreePlan, summary: dict[str, Any], stage: Path) -> None:
        json_name, md_name = PARTS[plan.part]
        atomic_write_text(stage / json_name, dumps_json(summary))
        if plan.part == "odometry":
            atomic_write_text(stage / md_name, odometry_markdown(summary))
        elif plan.part == "equilibrium":
            atomic_write_text(stage / md_name, equilibrium_markdown(summary))
        elif plan.part in ("claims", "band"):
            atomic_write_text(stage / md_name, claims_markdown(summary, command=plan.command))
        else:
            write_markdown(summary["cases"], stage / md_name, command=plan.command)

    def describe(self, plan: GpsFreePlan, summary: dict[str, Any], out: Path) -> list[str]:
        names = " and ".join(str(out / f) for f in PARTS[plan.part])
        return [f"wrote {names}"]


def _fmt(x: Any, spec: str = ".3f") -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return "nan" if math.isnan(x) else format(x, spec)
    return str(x)


def write_markdown(summaries: list[dict[str, Any]], path: Path, *, command: str) -> None:
    """``gps_free.md``: the claims table and the F-sensitivity table."""
    lines = [
        "# GPS-free claims over seeds",
        "",
        f"Command: `{command}`",
        "",
        "A crashed or contacted run fails every claim. CI: 95 % percentile bootstrap of the "
        "mean over seeds.",
        "",
        "| case | odometry | seeds | crashed | contact | dist_ok mean [CI] | dist_ok worst (seed) "
        "| min dist worst [m] | radius_ok F=20 median [CI of mean] | compact from F | "
        "radius_thr [m] | median radius [m] | max radius [m] | slope [mm/s] [CI] | bounded |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        f20 = s["radius_ok_by_F"]["20"]
        lines.append(
            f"| {s['case']} | {s['odometry']} | {s['n_seeds']} | {s['n_crashed']} | "
            f"{s['n_contact']} | {_fmt(s['dist_ok_mean'])} [{_fmt(s['dist_ok_ci'][0])}, "
            f"{_fmt(s['dist_ok_ci'][1])}] | {_fmt(s['dist_ok_worst'])} ({s['dist_ok_worst_seed']}) "
            f"| {_fmt(s['min_distance_worst'], '.2f')} | {_fmt(f20['median'])} "
            f"[{_fmt(s['radius_ok_ci_F20'][0])}, {_fmt(s['radius_ok_ci_F20'][1])}] | "
            f"{_fmt(s['compact_from_F'], 'g')} | {_fmt(s['radius_thr'], '.2f')} | "
            f"{_fmt(s['median_radius_mean'], '.2f')} | {_fmt(s['max_radius_worst'], '.2f')} | "
            f"{1e3 * s['slope_mean']:.1f} [{1e3 * s['slope_ci'][0]:.1f}, "
            f"{1e3 * s['slope_ci'][1]:.1f}] | {s['n_bounded']}/{s['n_seeds']} |"
        )
    lines += ["", "## Median radius_ok against F (radius_thr = F r_drone |D|^(1/3))", ""]
    lines.append("| case | " + " | ".join(f"{f:g}" for f in F_GRID) + " |")
    lines.append("|---|" + "---|" * len(F_GRID))
    for s in summaries:
        cells = " | ".join(_fmt(s["radius_ok_by_F"][f"{f:g}"]["median"], ".2f") for f in F_GRID)
        lines.append(f"| {s['case']} | {cells} |")
    atomic_write_text(path, "\n".join(lines) + "\n")


def odometry_laws(
    heights: Sequence[float] = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0),
    pixel_sigmas: Sequence[float] = (0.2, 2.0),
) -> list[dict[str, float]]:
    """The flow-deck odometry's error laws against the height, one row per pixel noise and
    height.

    Per row: ``pixel_sigma`` (px), ``height`` (m), the ranger's noise ``tof_std`` (m), one
    flow reading's velocity noise ``flow_std`` (:func:`dynamics.flowdeck.flow_velocity_std`,
    m/s), the fused filter's steady-state velocity and bias errors ``velocity_std`` (m/s) and
    ``bias_std`` (m/s^2, :func:`dynamics.flow_fusion.horizontal_steady_state`) and the
    displacement error of a 0.5 s and a 4 s window ``window_0.5_std``, ``window_4_std``
    (m, :func:`dynamics.flow_fusion.window_error_std`), for the default IMU.
    """
    from dynamics.flow_fusion import FusionNoise, horizontal_steady_state, window_error_std
    from dynamics.flowdeck import FlowDeckParams, flow_velocity_std, tof_sigma
    from dynamics.imu import ImuParams

    noise = FusionNoise.from_imu(ImuParams())
    rows = []
    for px in pixel_sigmas:
        deck = FlowDeckParams(pixel_sigma=px)
        for d in heights:
            P, _ = horizontal_steady_state(d, deck, noise)
            rows.append({
                "pixel_sigma": float(px), "height": float(d),
                "tof_std": float(tof_sigma(d, deck)),
                "flow_std": float(flow_velocity_std(
                    d, deck, gyro_noise_density=noise.gyro_noise_density)),
                "velocity_std": math.sqrt(P[0, 0]), "bias_std": math.sqrt(P[1, 1]),
                "window_0.5_std": window_error_std(d, deck, noise, 0.5),
                "window_4_std": window_error_std(d, deck, noise, 4.0),
            })  # fmt: skip
    return rows


def odometry_law_table(rows: Sequence[Mapping[str, float]] | None = None) -> str:
    """Markdown tables of :func:`odometry_laws` (computed when ``rows`` is None), one per
    pixel noise."""
    rows = odometry_laws() if rows is None else rows
    out: list[str] = []
    for px in dict.fromkeys(r["pixel_sigma"] for r in rows):
        out += [
            f"pixel_sigma = {px:g} px",
            "",
            "| d [m] | ToF std [m] | flow reading std [m/s] | fused velocity std [m/s] | "
            "bias std [m/s^2] | window 0.5 s [m] | window 4 s [m] |",
            "|---|---|---|---|---|---|---|",
        ]
        out += [
            f"| {r['height']:g} | {r['tof_std']:.4f} | {r['flow_std']:.3f} | "
            f"{r['velocity_std']:.4f} | {r['bias_std']:.4f} | {r['window_0.5_std']:.4f} | "
            f"{r['window_4_std']:.3f} |"
            for r in rows if r["pixel_sigma"] == px
        ]
        out.append("")
    return "\n".join(out)


def hover_table(hover: Mapping[str, Mapping[str, float]]) -> list[str]:
    """Markdown table of the hover Monte Carlo (label -> :func:`hover_monte_carlo`)."""
    lines = [
        "| height | velocity error: measured / filter / steady state [m/s] | height error: "
        "measured / filter [m] | 4 s window: measured / law [m] |",
        "|---|---|---|---|",
    ]
    for label, h in hover.items():
        lines.append(
            f"| {label.removeprefix('hover ')} | {h['velocity_error_std']:.4f} / "
            f"{h['velocity_filter_std']:.4f} / {h['velocity_steady_state_std']:.4f} | "
            f"{h['height_error_std']:.5f} / {h['height_filter_std']:.5f} | "
            f"{h['window_error_std']:.3f} / {h['window_law_std']:.3f} |"
        )
    return lines


def flight_table(flight: Mapping[str, Mapping[str, Mapping[str, float]]]) -> list[str]:
    """Markdown table of the flight window errors (label -> :func:`flight_window_errors`)."""
    lines = [
        "| odometry | window [s] | error std x / y [m] (all windows) | windows inside 0.3-3 m | "
        "error std xy inside [m] | median height inside [m] |",
        "|---|---|---|---|---|---|",
    ]
    for label, by_window in flight.items():
        for w, e in by_window.items():
            lines.append(
                f"| {label.removeprefix('flight ')} | {w} | {e['std_x']:.3f} / {e['std_y']:.3f} | "
                f"{e['band_fraction']:.2f} | {e['band_std_xy']:.3f} | "
                f"{e['band_median_height']:.2f} |"
            )
    return lines


def odometry_markdown(summary: Mapping[str, Any]) -> str:
    """``odometry.md``: the laws, the hover Monte Carlo and the flight window errors."""
    cases = summary["cases"]
    hover = {k: v for k, v in cases.items() if k.startswith("hover ")}
    flight = {k: v for k, v in cases.items() if k.startswith("flight ")}
    lines = ["# Flow-deck odometry: error laws, hover and flight", "",
             f"Command: `{summary['command']}`", ""]  # fmt: skip
    if "laws" in cases:
        lines += ["## Error laws against the height", "",
                  odometry_law_table(cases["laws"]["laws"])]  # fmt: skip
    if hover:
        lines += ["## Hover Monte Carlo against the laws", "", *hover_table(hover), ""]
    if flight:
        lines += ["## Window errors in flight (9 drones, seeds 1-2, 60 s)", "",
                  *flight_table(flight), ""]  # fmt: skip
    return "\n".join(lines)


def hover_monte_carlo(
    height: float, *, n_agents: int = 300, settle: float = 30.0, window: float = 4.0,
    seed: int = 2024,
) -> dict[str, float]:  # fmt: skip
    """Hovering drones with the IMU and flow deck: measured errors beside the laws.

    ``n_agents`` level drones hover at ``height`` (true velocity and rates zero); after
    ``settle`` seconds the velocity and height errors are compared with the filter's own
    covariance and the steady state, then the displacement over a further ``window`` seconds
    with :func:`dynamics.flow_fusion.window_error_std`.
    """
    from dynamics.dead_reckoning import init_dead_reckoning, read_displacement
    from dynamics.flow_fusion import (
        FusionNoise,
        flow_schedule,
        fuse_flow,
        horizontal_steady_state,
        init_flow_fusion,
        samples_per_update,
        window_error_std,
    )
    from dynamics.flowdeck import FlowDeckParams, flow_velocity, flowdeck_measure
    from dynamics.imu import ImuParams, imu_init, imu_measure

    dt, blk = 0.002, 50
    imu, deck = ImuParams(gyro_bias_std=0.0), FlowDeckParams()
    base = FusionNoise.from_imu(imu)
    noise = FusionNoise(base.accel_noise_density, base.gyro_noise_density, base.bias_density,
                        base.vertical_bias_density, p0_velocity=1e-6, p0_bias=1e-6)  # fmt: skip
    rng = np.random.default_rng(seed)
    a = int(n_agents)
    ist = imu_init((a,), imu, rng)
    dr = init_dead_reckoning(np.zeros((a, 3)), np.zeros((a, 3)))
    fs = init_flow_fusion((a,), noise)
    per = samples_per_update(dt, deck)

    def run(seconds: float) -> None:
        nonlocal dr, fs
        for _ in range(round(seconds / (blk * dt))):
            f = np.broadcast_to([0.0, 0.0, 9.81], (blk, a, 3))
            acc, gyr = imu_measure(f, np.zeros((blk, a, 3)), ist, imu, rng)
            ks = flow_schedule(fs.clock, blk, per)
            m = len(ks)
            px, d = flowdeck_measure(np.zeros((m, a, 3)), np.zeros((m, a, 3)),
                                     np.full((m, a), height), np.ones((m, a)), deck, rng)
            dr, fs = fuse_flow(dr, fs, (acc, gyr), dt, flow_velocity(px, d, gyr[ks], deck), d,
                               deck, noise)  # fmt: skip

    run(settle)
    P_ss, _ = horizontal_steady_state(height, deck, noise)
    out = {
        "velocity_error_std": float(np.std(dr.v_O[:, :2])),
        "velocity_filter_std": float(np.sqrt(fs.P_h[0, 0, 0])),
        "velocity_steady_state_std": float(np.sqrt(P_ss[0, 0])),
        "height_error_std": float(np.std(fs.h_ref + dr.p_O[:, 2] - height)),
        "height_filter_std": float(np.sqrt(fs.P_z[0, 0, 0])),
    }
    _, dr = read_displacement(dr)
    run(window)
    out["window_error_std"] = float(np.std(dr.disp[:, :2]))
    out["window_law_std"] = window_error_std(height, deck, noise, window)
    return out


def flight_window_errors(
    cfg: SimConfig,
    seeds: Sequence[int],
    windows: Sequence[float] = (0.5, 1.0, 4.0),
    band: tuple[float, float] = (0.3, 3.0),
) -> dict[str, dict[str, float]]:
    """Odometry error of the closed loop's own displacements over sliding windows.

    Runs the loop of :func:`analysis.engine.loop.simulate` stage by stage and keeps, per
    tick, each agent's displacement (its odometry) beside the true one. Per window length:
    the std of the accumulated error per axis over all windows, and over the windows in
    which the drone stayed inside the height ``band`` (m) the whole time (the deck valid,
    away from the floor), with the median height there.
    """
    from analysis.engine.loop import initial_state, loop_context
    from analysis.engine.stages import (
        act,
        decide,
        hover_command,
        odometry,
        physics,
        sense,
        switch_on,
    )

    n, r = cfg.flock.n_drones, len(seeds)
    ctx = loop_context(cfg, list(seeds))
    n_hover = round(cfg.timing.hover_time / ctx.dt_tick)
    n_ticks = round(cfg.timing.duration / ctx.dt_tick)
    ls = initial_state(ctx)
    hover_pos = ls.quad.pos.copy()
    err, zs = [], []
    for i in range(n_hover + n_ticks):
        hovering = i < n_hover
        if hovering:
            cmd = hover_command(ctx, hover_pos)
        else:
            if i == n_hover:
                ls = switch_on(ctx, ls)
            p0 = ls.last_pos.copy()
            reading, ls = sense(ctx, ls, (i - n_hover) * ctx.dt_tick)
            du, ls = odometry(ctx, ls)
            err.append(du.reshape(r, n, 3) - (ls.quad.pos - p0))
            zs.append(ls.quad.pos[..., 2].copy())
            decision, ls = decide(ctx, ls, reading, du)
            cmd = act(ctx, ls, decision)
        ls = physics(ctx, ls, cmd, hovering, (i - n_hover) * ctx.dt_tick)
    e: FloatArray = np.cumsum(np.asarray(err), axis=0)
    z: FloatArray = np.asarray(zs)
    inside = (z > band[0]) & (z < band[1])
    out = {}
    for w in windows:
        k = max(1, round(w / ctx.dt_tick))
        we = e[k:] - e[:-k]
        m = int(we.shape[0])
        ok = np.ones(we.shape[:-1], dtype=bool)
        for j in range(k + 1):
            ok &= inside[j : j + m]
        out[f"{w:g}"] = {
            "std_x": float(we[..., 0].std()), "std_y": float(we[..., 1].std()),
            "std_z": float(we[..., 2].std()),
            "band_fraction": float(ok.mean()),
            "band_std_xy": float(we[ok][:, :2].std()) if ok.any() else float("nan"),
            "band_median_height": float(np.median(z[:m][ok])) if ok.any()
            else float("nan"),
        }  # fmt: skip
    return out


#: The study, as registered (``python -m analysis gps-free``).
STUDY = GpsFreeStudy()

