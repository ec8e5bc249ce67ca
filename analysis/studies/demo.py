"""``python -m analysis demo``: one agent learns a basis among static neighbours.

The agent starts with empty M and P, flies the estimator's exploration moves (seed Eqs. 6-9) in
small increments with exact odometry and noiseless ranges, and once M is a basis predicts the
range change of every candidate move (Eqs. 10-11, candidate set Eq. 26) and compares it with the
exact geometry.

A study of the common shape (:data:`STUDY`, :mod:`analysis.studies.study`) that writes no
files: one uncached case, its result printed as JSON (:func:`analysis.studies.study.run_printed`).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from analysis.engine.io import dumps_json
from analysis.studies import study
from ephemeral.decision.candidates import candidate_set
from ephemeral.estimator import BasisEstimator, EstimatorParams

__all__ = ["STUDY", "DemoPlan", "DemoStudy", "learn_basis", "run_demo"]


def _positive_int(name: str, value: int, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")


@dataclass(frozen=True)
class DemoPlan:
    """What the demo flies.

    Attributes
    ----------
    seed : int
        Seed of the scene and the exploration moves, >= 0.
    n_neighbours : int
        Static neighbours around the agent (plus one target), >= 1.
    increments : int
        Steps each exploration move is flown in, >= 1.
    """

    seed: int = 0
    n_neighbours: int = 4
    increments: int = 10

    def __post_init__(self) -> None:
        _positive_int("seed", self.seed, 0)
        _positive_int("n_neighbours", self.n_neighbours, 1)
        _positive_int("increments", self.increments, 1)


class DemoStudy:
    """The demo on the study protocol: one uncached case, no files (printed as JSON)."""

    name = "demo"
    help = "one agent learns a basis among static neighbours; prints JSON"
    workers: int | None = None

    def configure(self, parser: argparse.ArgumentParser) -> None:
        """``--seed``."""
        parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")

    def plan(self, args: argparse.Namespace) -> DemoPlan:
        """The plan of ``--seed``; :class:`ValueError` for a negative seed."""
        if args.seed < 0:
            raise ValueError(f"--seed must be an integer >= 0, got {args.seed}")
        return DemoPlan(seed=args.seed)

    def outputs(self, plan: DemoPlan) -> list[str]:
        """None: the result is printed."""
        del plan
        return []

    def cases(self, plan: DemoPlan, done: Mapping[str, study.CaseResult]) -> list[study.Case]:
        """The one case."""
        del done
        params = {"n_neighbours": plan.n_neighbours, "increments": plan.increments}
        return [study.Case("demo", params, (plan.seed,), cached=False)]

    def run_case(self, case: study.Case, ctx: study.CaseContext) -> dict[str, Any]:
        """:func:`learn_basis` for the case's seed."""
        del ctx
        return learn_basis(case.seeds[0], n_neighbours=int(case.params["n_neighbours"]),
                           increments=int(case.params["increments"]))  # fmt: skip

    def aggregate(self, plan: DemoPlan, results: Sequence[study.CaseResult]) -> dict[str, Any]:
        """The case's result."""
        del plan
        study.require_ok(results)
        assert results[0].result is not None  # require_ok
        return results[0].result

    def render(self, plan: DemoPlan, summary: dict[str, Any], stage: Path) -> None:
        """Nothing: the demo writes no files."""
        del plan, summary, stage

    def describe(self, plan: DemoPlan, summary: dict[str, Any], out: Path) -> list[str]:
        """The summary as JSON, the command's stdout."""
        del plan, out
        return [dumps_json(summary)]


#: The demo (:class:`DemoStudy`).
STUDY = DemoStudy()


def run_demo(seed: int = 0, *, n_neighbours: int = 4, increments: int = 10) -> dict[str, Any]:
    """Explore until ready, then report the prediction error over the candidate set
    (:data:`STUDY` through :func:`analysis.studies.study.run_printed`).

    Returns
    -------
    dict
        Exploration moves flown, |det M|, cond(M), and the RMS / max error of the predicted
        range changes (m) against the exact ones for the 157 candidates of the authors' grid.

    Raises
    ------
    ValueError
        A negative seed, or ``n_neighbours`` / ``increments`` not an integer >= 1.
    """
    plan = DemoPlan(seed=seed, n_neighbours=n_neighbours, increments=increments)
    return study.run_printed(STUDY, plan, progress=False)


def learn_basis(seed: int, *, n_neighbours: int, increments: int) -> dict[str, Any]:
    """The demo's one case: explore until ready, then score the predictions (:func:`run_demo`)."""
    rng = np.random.default_rng(seed)
    params = EstimatorParams(w_expl=0.4)  # longer than s_thr, so an exact move writes a row
    directions = rng.standard_normal((n_neighbours + 1, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    sources = directions * rng.uniform(2.0, 4.0, (n_neighbours + 1, 1))  # neighbours + target, m

    def ranges(p: np.ndarray) -> np.ndarray:
        return np.asarray(np.linalg.norm(sources - p, axis=1), dtype=np.float64)

    est = BasisEstimator(n_channels=n_neighbours + 1, params=params)
    p, t = np.zeros(3), 0.0
    est.observe(t, ranges(p), np.zeros(3))
    moves = 0
    while not est.ready and moves < 20:
        move = est.exploration_action(rng)
        assert move is not None
        moves += 1
        for _ in range(increments):
            t += 0.02
            p = p + move / increments
            est.observe(t, ranges(p), move / increments)
    cands = candidate_set(0.07, 6)
    predicted = est.predict(cands)
    exact = np.linalg.norm(sources[None] - (p + cands)[:, None], axis=-1) - ranges(p)[None]
    err = predicted - exact
    m = est.M
    return {
        "seed": seed,
        "exploration_moves": moves,
        "ready": bool(est.ready),
        "abs_det_M": float(abs(np.linalg.det(m))),
        "cond_M": float(np.linalg.cond(m)),
        "n_candidates": int(cands.shape[0]),
        "rms_error_m": float(np.sqrt(np.mean(err**2))),
        "max_error_m": float(np.max(np.abs(err))),
        "note": "error is the curvature of the range field over moves up to 0.42 m (no noise)",
    }
