"""What the range-only shield costs in compactness, and whether its assumptions hold in flight.

Every variant flies the same seeds on the same scene (paired runs). Per run: the seed's
figures (``radius_ok_fraction``, ``dist_ok_fraction``, Eq. 22's minimum distance, contacts,
the centroid's final distance from the target) and the shield's own: the share of agent-ticks
with a zero set-point (the shield's stops, plus the zero candidate where it was chosen), the
fastest drone (assumption A2's speed) and the longest path a drone flew after a tick with a
non-zero set-point until its next one (a conservative check of A2: a free tick whose chosen
move was zero counts as a stop here; path from the logged positions, one sample per tick).

Run ``python -m analysis shield-cost --out DIR`` (10 seeds 0-9, the scenes of :data:`SCENES`;
``... shield-cost --out DIR FIRST LAST`` for the seeds FIRST..LAST); it writes one JSON
document, ``shield_cost.json``, and prints it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from analysis.engine.claims import t_interval
from analysis.engine.config import SimConfig, apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import FlockRun, atomic_write_text, run_summary
from analysis.studies.study import Case, CaseContext, CaseResult, require_ok
from ephemeral import ShieldParams

__all__ = [
    "BRAKE",
    "GRADED_RESET",
    "INFERRED",
    "LIBRARY_BASE",
    "SCENES",
    "STUDY",
    "TRIAL_RUNS",
    "VARIANTS",
    "ShieldCostStudy",
    "escape_excess",
    "longest_stop_path",
    "rest_path",
    "shield_cost",
    "stop_paths_by_class",
    "summarise",
    "write_trial",
]

#: Memory of the graded variants, ticks (0.58 s at 17 Hz): the per-step paths of
#: :func:`dynamics.control_design.stop_path_per_step` (x and z combined) fall from 0.166 m/m
#: at d = 0 to 0.0095 m/m at d = 9 (the fast modes have died out); what is left is the
#: velocity integrator's slow mode (0.557 m/m of the 1.250 m/m total lies beyond d = 10, 0.490
#: beyond d = 20), which no practical memory removes; it is charged at the top cap.
GRADED_MEMORY: Final = 10

#: Graded variants: (name, caps m, stop lengths m). The stop lengths are
#: :func:`dynamics.control_design.graded_stop_lengths` of the caps at ``GRADED_MEMORY``,
#: rounded up to 0.01 m; ``lin12`` and ``lin15`` are one class (memory 1 in effect: one class
#: has no record to keep), the binary rule with the linear bound, to tell the effect of the
#: bound from that of the grading. ``graded12`` is the recommended one
#: (``papers/formal_notes.md`` Section 5).
GRADED: Final = (
    ("lin12", (0.12,), (0.15,)),
    ("lin15", (0.15,), (0.19,)),
    ("graded12", (0.05, 0.12), (0.11, 0.15)),
    ("graded15", (0.05, 0.15), (0.12, 0.19)),
    ("graded17", (0.05, 0.1, 0.17), (0.13, 0.17, 0.22)),
    ("graded20", (0.05, 0.1, 0.2), (0.15, 0.19, 0.25)),
    ("graded25", (0.05, 0.15, 0.25), (0.18, 0.25, 0.32)),
)

#: Graded variants whose stop also zeroes the horizontal velocity integrators
#: (``shield.reset_on_stop``): (name, caps m, stop lengths m), the stop lengths
#: :func:`dynamics.control_design.graded_stop_lengths` with ``reset_on_stop`` at
#: ``GRADED_MEMORY``, rounded up to 0.01 m (0.0585, 0.1064 m for graded12's caps; 0.0666,
#: 0.1008, 0.1418 m). ``graded12r`` has graded12's caps; ``graded16r`` larger caps at
#: graded12's top free range (``dist_thr + 2 L_n``, L_n = 0.15 m).
GRADED_RESET: Final = (
    ("graded12r", (0.05, 0.12), (0.06, 0.11)),
    ("graded16r", (0.05, 0.1, 0.16), (0.07, 0.11, 0.15)),
)
#: Graded variants with each neighbour's class inferred from the shared range
#: (``shield.infer``): (name, caps m, stop lengths m, rest length L_0 m, reset_on_stop,
#: give_way, escape (wait ticks, rest m, gain m/m) or None). Stop and rest lengths are
#: :func:`dynamics.control_design.graded_stop_lengths` of ``(0, *caps)`` at ``GRADED_MEMORY``
#: (L_0 first), rounded up to 0.01 m; the escape's rest and gain are
#: :func:`dynamics.control_design.escape_bounds` rounded up to 0.001 (0.0279 m, 0.8865 m/m for
#: 0.42 m after 40 ticks, with the reset). ``inferred20`` has graded-like caps up to 0.2 m;
#: the others go up to 0.42 m, the largest candidate move (``n_q eps_q``), so that the cap
#: binds only near a neighbour; ``inferred42`` (give-way and escape) is the recommended one.
InferredSpec = tuple[
    str, tuple[float, ...], tuple[float, ...], float, bool, bool, tuple[int, float, float] | None
]
INFERRED: Final[tuple[InferredSpec, ...]] = (
    ("inferred20", (0.05, 0.12, 0.2), (0.15, 0.2, 0.25), 0.12, False, False, None),
    ("inferred42r", (0.05, 0.12, 0.2, 0.3, 0.42), (0.12, 0.17, 0.23, 0.3, 0.38), 0.09, True,
     False, None),
    ("inferred42g", (0.05, 0.12, 0.2, 0.3, 0.42), (0.12, 0.17, 0.23, 0.3, 0.38), 0.09, True,
     True, None),
    ("inferred42", (0.05, 0.12, 0.2, 0.3, 0.42), (0.12, 0.17, 0.23, 0.3, 0.38), 0.09, True,
     True, (40, 0.028, 0.887)),
)  # fmt: skip
#: Binary variants whose stop is a velocity set-point of zero (``shield.brake_on_stop``): (name,
#: max_step m, speed_limit m/s, braking_distance m). The speed limits are the capped variant's
#: derivation below (0.4 m/s for 0.15 m, 0.6 m/s for 0.2 m); the braking distances the longest
#: nonlinear braking path from steady flight at that speed over 26 directions
#: (:func:`dynamics.brake.brake_paths`, 120 s: 0.1247, 0.1954, 0.2329 m from 0.4, 0.6, 0.7
#: m/s; the 0.7 m/s speed is that derivation for 0.25 m), rounded up to 0.01 m. Stop lengths
#: 0.153, 0.235, 0.281 m against the position-loop stop's 0.203, 0.295, 0.351 m.
BRAKE: Final = (
    ("brake15", 0.15, 0.4, 0.13),
    ("brake20", 0.2, 0.6, 0.20),
    ("brake25", 0.25, 0.7, 0.24),
)
def _inferred_overrides(spec: InferredSpec) -> dict[str, Any]:
    """The ``shield.*`` overrides of one entry of :data:`INFERRED`."""
    _, caps, lengths, rest, reset, give_way, escape = spec
    out: dict[str, Any] = {
        "shield.enabled": True, "shield.caps": caps, "shield.stop_lengths": lengths,
        "shield.memory": GRADED_MEMORY, "shield.infer": True, "shield.rest_length": rest,
        "shield.reset_on_stop": reset, "shield.give_way": give_way,
    }  # fmt: skip
    if escape is not None:
        out.update(zip(("shield.escape_wait", "shield.escape_rest", "shield.escape_gain"),
                       escape, strict=True))  # fmt: skip
    return out


#: Shield variants (``shield.*`` overrides); ``range_error`` is set per scene. The braking
#: distances are the linear model's (:func:`dynamics.control_design.braking_per_speed`,
#: 0.431 m per m/s on x and y) times the speed limit, rounded up; the capped speed limit is
#: the linear per-axis bound ``velocity_peak_gain * kp_pos * (max_step + 0.4 m/s * tick)``
#: = 0.39 m/s rounded up (the largest gain, 1.130 on z; rounded up to 0.1 m/s, so that the
#: bound evaluated at the rounded speed stays below it); the fast one (1 m/s, the LLC's clip
#: per axis) is only checked in flight. ``cap20`` .. ``cap30`` apply the capped variant's
#: derivation to ``max_step`` 0.2, 0.25 and 0.3 m: 0.53, 0.66, 0.78 m/s, rounded up to 0.6,
#: 0.7, 0.8 m/s; braking 0.259, 0.302, 0.345 m, rounded up to 0.26, 0.31, 0.35 m.
_OWN: Final[dict[str, dict[str, Any]]] = {
    "off": {},
    "fast": {"shield.enabled": True, "shield.speed_limit": 1.0, "shield.braking_distance": 0.5},
    "capped": {
        "shield.enabled": True,
        "shield.speed_limit": 0.4,
        "shield.braking_distance": 0.18,
        "shield.max_step": 0.15,
    },
    **{
        name: {
            "shield.enabled": True,
            "shield.speed_limit": speed,
            "shield.braking_distance": braking,
            "shield.max_step": step,
        }
        for name, step, speed, braking in (
            ("cap20", 0.2, 0.6, 0.26),
            ("cap25", 0.25, 0.7, 0.31),
            ("cap30", 0.3, 0.8, 0.35),
        )
    },
    **{
        name: {
            "shield.enabled": True,
            "shield.caps": caps,
            "shield.stop_lengths": lengths,
            "shield.memory": GRADED_MEMORY,
        }
        for name, caps, lengths in GRADED
    },
    **{
        name: {
            "shield.enabled": True,
            "shield.caps": caps,
            "shield.stop_lengths": lengths,
            "shield.memory": GRADED_MEMORY,
            "shield.reset_on_stop": True,
        }
        for name, caps, lengths in GRADED_RESET
    },
    **{
        name: {
            "shield.enabled": True,
            "shield.speed_limit": speed,
            "shield.braking_distance": braking,
            "shield.max_step": step,
            "shield.brake_on_stop": True,
        }
        for name, step, speed, braking in BRAKE
    },
    **{spec[0]: _inferred_overrides(spec) for spec in INFERRED},
}
#: Every ``shield.*`` key but the error bound at the library's :class:`ShieldParams`
#: defaults (the binary rule), shield off: each variant starts from it, so that a variant
#: does not depend on the config's defaults (the closed-loop preset's shield).
LIBRARY_BASE: Final[dict[str, Any]] = {
    "shield.enabled": False,
    **{
        f"shield.{f.name}": getattr(ShieldParams(), f.name)
        for f in dataclasses.fields(ShieldParams)
        if f.name not in ("dist_thr", "tick", "range_error")
    },
}
VARIANTS: Final[dict[str, dict[str, Any]]] = {
    name: {**LIBRARY_BASE, **own} for name, own in _OWN.items()
}

_FIELDS: Final = (
    "radius_ok_fraction",
    "dist_ok_fraction",
    "min_distance",
    "n_contacts",
    "centroid_target_error",
)


def longest_stop_path(run: FlockRun, r: int) -> float:
    """Longest path (m) a drone of run ``r`` flew from a tick with a non-zero set-point until
    its next such tick (or the end), over the logged samples after the switch (one per tick).
    """
    norm, cum = _after_paths(run, r)
    return float(_to_next_move(norm, cum)[:-1][norm[:-1] > 0.0].max(initial=0.0))


def stop_paths_by_class(
    run: FlockRun, r: int, caps: Sequence[float], memory: int
) -> NDArray[np.float64]:
    """Longest path (m) a drone of run ``r`` flew from a tick with a non-zero set-point until
    its next such tick (or the end), per own class of the graded shield at that tick.

    The own class is recomputed from the logged set-points: each set-point's class is the
    lowest c with ``|q| <= s_c (1 + 1e-9)`` (0 for zero), the own class at tick k the highest
    of ticks ``k - memory + 1 .. k`` (ticks before the switch count as zero).

    Returns
    -------
    (n,) float
        Entry c - 1 for own class c; 0 where no tick had that class.
    """
    norm, cum = _after_paths(run, r)
    s = np.asarray(caps, dtype=np.float64)
    cls = np.where(norm > 0.0, np.searchsorted(s * (1.0 + 1e-9), norm, side="left") + 1, 0)
    pad = np.concatenate([np.zeros((memory - 1, cls.shape[1]), np.intp), cls])
    own = np.max(np.lib.stride_tricks.sliding_window_view(pad, memory, axis=0), axis=-1)
    go = norm[:-1] > 0.0
    worst = np.zeros(s.size)
    path = _to_next_move(norm, cum)[:-1]
    np.maximum.at(worst, np.minimum(own[:-1][go], s.size) - 1, path[go])
    return worst


def _after_paths(run: FlockRun, r: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Set-point lengths (T, N) after the switch and each drone's cumulative path (T, N), m."""
    after = run.times >= 0.0
    norm = np.linalg.norm(run.setpoints[r][after], axis=-1)
    step = np.linalg.norm(np.diff(run.positions[r][after], axis=0), axis=-1)
    return norm, np.concatenate([np.zeros((1, norm.shape[1])), np.cumsum(step, axis=0)])


def _to_next_move(norm: NDArray[np.float64], cum: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, N) path from each tick to the next tick after it with a non-zero set-point (or the
    last sample), m."""
    t_len, n = norm.shape
    nxt = np.full(n, t_len - 1)
    out = np.empty_like(cum)
    for t in range(t_len - 1, -1, -1):  # ticks, not agents: the next move seen from t
        out[t] = cum[nxt, np.arange(n)] - cum[t]
        nxt = np.where(norm[t] > 0.0, t, nxt)
    return out


def rest_path(run: FlockRun, r: int, window: int) -> float:
    """Longest path (m) a drone of run ``r`` flew from a tick whose set-points of that tick
    and the ``window - 1`` before were all zero (ticks before the switch count as zero) until
    its next non-zero set-point: in flight, the bound ``rest_length`` (window = memory) or
    ``escape_rest`` (window = escape_wait) must hold."""
    norm, cum = _after_paths(run, r)
    pad = np.concatenate([np.zeros((window - 1, norm.shape[1])), norm])
    still = ~np.any(np.lib.stride_tricks.sliding_window_view(pad, window, axis=0) > 0, axis=-1)
    path = _to_next_move(norm, cum)
    return float(path[still].max(initial=0.0))


def escape_excess(run: FlockRun, r: int, wait: int, gain: float, rest: float) -> tuple[float, int]:
    """Largest excess (m) of the path after a move that follows ``wait`` zero set-points (an
    escape) over its bound ``gain |s| + rest``, until the next non-zero set-point; and how
    many such moves there were (0: excess -inf)."""
    norm, cum = _after_paths(run, r)
    pad = np.concatenate([np.zeros((wait, norm.shape[1])), norm])
    before = np.lib.stride_tricks.sliding_window_view(pad[:-1], wait, axis=0)  # (T, N, wait)
    esc = (norm > 0.0) & ~np.any(before > 0, axis=-1)
    excess = _to_next_move(norm, cum) - (gain * norm + rest)
    return float(excess[esc].max(initial=-np.inf)), int(esc.sum())


def _run_row(run: FlockRun, r: int, cfg: SimConfig) -> dict[str, float]:
    s = run_summary(run, r, settle_window=cfg.metrics.settle_window)
    row = {k: float(s[k]) for k in _FIELDS}
    after = run.times >= 0.0
    sp = run.setpoints[r][after]
    row["zero_setpoint_fraction"] = float(np.mean(np.all(sp == 0.0, axis=-1)))
    row["max_speed"] = float(np.linalg.norm(run.velocities[r][after], axis=-1).max())
    row["longest_stop_path"] = longest_stop_path(run, r)
    sh = cfg.shield
    if sh.enabled and sh.caps is not None and sh.stop_lengths is not None:
        paths = stop_paths_by_class(run, r, sh.caps, sh.memory)
        for c, path in enumerate(paths, start=1):
            row[f"stop_path_class{c}"] = float(path)
        # A2g in flight: <= 0 when every class's longest path is within its stop length
        row["a2g_excess"] = float(np.max(paths - np.asarray(sh.stop_lengths)))
        if sh.rest_length is not None:  # class 0: the last ``memory`` set-points zero
            row["a2g0_excess"] = rest_path(run, r, sh.memory) - sh.rest_length
        if sh.escape_wait is not None and sh.escape_rest is not None:
            row["rest_excess"] = rest_path(run, r, sh.escape_wait) - sh.escape_rest
            assert sh.escape_gain is not None
            worst, count = escape_excess(run, r, sh.escape_wait, sh.escape_gain, sh.escape_rest)
            row["escape_excess"], row["escapes"] = worst, float(count)
    elif sh.enabled:
        # A2 in flight: <= 0 when the longest path after a move is within the stop length
        tick = cfg.timing.substeps / cfg.timing.physics_hz
        stop_length = sh.speed_limit * (tick + sh.delay) + sh.braking_distance
        row["a2_excess"] = row["longest_stop_path"] - stop_length
    return row


def shield_cost(
    scene: str | SimConfig,
    seeds: Sequence[int],
    *,
    n_drones: int = 9,
    duration: float | None = 60.0,
    range_error: float = 0.0,
    variants: Mapping[str, Mapping[str, Any]] = VARIANTS,
) -> dict[str, list[dict[str, float]]]:
    """Per-variant, per-seed figures (same seeds for every variant).

    Parameters
    ----------
    scene : str or SimConfig
        A shipped scenario name or a config.
    seeds : sequence of int
    n_drones : int
    duration : float or None
        s after the switch; None: the scenario's.
    range_error : float
        The shield's assumed range error bound, m (``shield.range_error``).
    variants : mapping
        Name -> ``section.key`` overrides.
    """
    base = load_scenario(scene) if isinstance(scene, str) else scene
    over: dict[str, Any] = {"flock.n_drones": n_drones, "shield.range_error": range_error}
    if duration is not None:
        over["timing.duration"] = duration
    base = apply_overrides(base, over)
    out: dict[str, list[dict[str, float]]] = {}
    for name, overrides in variants.items():
        cfg = apply_overrides(base, dict(overrides))
        run = simulate(cfg, seeds=list(seeds))
        out[name] = [{"seed": float(s), **_run_row(run, r, cfg)} for r, s in enumerate(seeds)]
    return out


def _ci(x: NDArray[np.float64]) -> list[float]:
    return list(t_interval(x))


def summarise(
    rows: dict[str, list[dict[str, float]]], also: Sequence[str] = ()
) -> dict[str, Any]:
    """Mean, 95 % t-interval over seeds and worst seed of each figure; paired differences
    against ``"off"`` where it is present (for the figures it has), and against each variant
    of ``also`` (key ``paired_diff_vs_<name>_ci95``, the same seeds in the same order)."""
    out: dict[str, Any] = {}
    for name, runs in rows.items():
        fig: dict[str, Any] = {}
        for key in runs[0]:
            if key == "seed":
                continue
            x = np.array([r[key] for r in runs])
            low = key in ("min_distance", "radius_ok_fraction", "dist_ok_fraction")
            k = int(np.argmin(x) if low else np.argmax(x))
            fig[key] = {"mean": float(x.mean()), "ci95": _ci(x),
                        "worst": float(x[k]), "worst_seed": int(runs[k]["seed"])}  # fmt: skip
            if name != "off" and "off" in rows and key in rows["off"][0]:
                d = x - np.array([r[key] for r in rows["off"]])
                fig[key]["paired_diff_ci95"] = _ci(d)
            for ref in also:
                if name != ref and ref in rows and key in rows[ref][0]:
                    d = x - np.array([r[key] for r in rows[ref]])
                    fig[key][f"paired_diff_vs_{ref}_ci95"] = _ci(d)
        out[name] = fig
    return out


#: (scene, drones, duration in s or None for the scenario's, the shield's range_error in m)
SCENES: Final = (
    ("aerial-a", 9, 60.0, 0.0),
    ("aerial-a", 15, 60.0, 0.0),
    ("aerial-a-white", 9, 60.0, 0.3),
    ("moving-target", 9, None, 0.0),
)


#: The paired study of the trial variants against ``off`` and ``graded12``: file stem,
#: scene, drones, duration s (None: the scenario's), seeds.
TrialRun = tuple[str, str, int, float | None, range]
TRIAL_RUNS: Final[tuple[TrialRun, ...]] = (
    ("moving_seeds0-9", "moving-target", 9, None, range(10)),
    ("moving_seeds30-49", "moving-target", 9, None, range(30, 50)),
    ("aerial9_seeds0-9", "aerial-a", 9, 60.0, range(10)),
    ("aerial15_seeds0-9", "aerial-a", 15, 60.0, range(10)),
)


def write_trial(out_dir: Path, prefix: str, variants: Mapping[str, Mapping[str, Any]],
                runs: Sequence[TrialRun],
                command: str, range_error: float = 0.0) -> None:  # fmt: skip
    """Fly ``variants`` on every scene and seed set of ``runs`` and write one JSON file per
    entry, ``OUT_DIR/{prefix}_{stem}.json``: the command, the scene, the per-seed rows and
    their summary with paired differences against ``off`` and ``graded12``.

    ``range_error`` is the shield's assumed error bound, m, for every run. A file that exists
    is kept (an earlier call wrote it: a stopped study resumes); a new one is written to a
    temporary name first, so an interrupted write leaves nothing half-done.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    for stem, scene, n, duration, seeds in runs:
        path = out_dir / f"{prefix}_{stem}.json"
        if path.exists():
            continue
        rows = shield_cost(scene, list(seeds), n_drones=n, duration=duration,
                           range_error=range_error, variants=variants)  # fmt: skip
        doc = {
            "command": command, "range_error": range_error,
            "scene": scene, "n_drones": n, "duration": duration, "seeds": list(seeds),
            "summary": summarise(rows, also=("graded12",)), "rows": rows,
        }  # fmt: skip
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc, indent=1))
        tmp.replace(path)
        print(path, flush=True)


def _scene_label(scene: str, n: int, duration: float | None, err: float) -> str:
    return f"{scene}, {n} drones, {duration or 'scenario'} s, range_error {err} m"


class ShieldCostStudy:
    """The shield's cost (:mod:`analysis.studies.study`): one case per scene of
    :data:`SCENES`, every variant on the same seeds; ``STUDY`` is its instance."""

    name = "shield-cost"
    help = "what the range-only shield costs in compactness, and whether A1/A2 hold in flight"
    quick_help = "seeds 0-1 instead of 0-9 (unless FIRST LAST)"
    workers: int | None = None

    def configure(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("first", type=int, nargs="?", default=None,
                            help="first seed (with LAST; default 0)")
        parser.add_argument("last", type=int, nargs="?", default=None,
                            help="last seed (default 9; quick 1)")

    def plan(self, args: argparse.Namespace) -> tuple[int, ...]:
        """The plan is the seeds."""
        if (args.first is None) != (args.last is None):
            raise ValueError("give both FIRST and LAST seeds, or neither")
        if args.first is None:
            return tuple(range(2 if args.quick else 10))
        if not 0 <= args.first <= args.last:
            raise ValueError(f"need 0 <= FIRST <= LAST, got {args.first} {args.last}")
        return tuple(range(args.first, args.last + 1))

    def outputs(self, plan: tuple[int, ...]) -> list[str]:
        return ["shield_cost.json"]

    def cases(self, plan: tuple[int, ...], done: Mapping[str, CaseResult]) -> list[Case]:
        del done
        return [Case(_scene_label(scene, n, duration, err),
                     {"scene": scene, "n_drones": n, "duration": duration, "range_error": err},
                     plan) for scene, n, duration, err in SCENES]  # fmt: skip

    def run_case(self, case: Case, ctx: CaseContext) -> dict[str, Any]:
        del ctx
        p = case.params
        rows = shield_cost(p["scene"], list(case.seeds), n_drones=p["n_drones"],
                           duration=p["duration"], range_error=p["range_error"])  # fmt: skip
        return summarise(rows)

    def aggregate(self, plan: tuple[int, ...], results: Sequence[CaseResult]
                  ) -> dict[str, Any]:  # fmt: skip
        require_ok(results, "scene")
        command = "python -m analysis shield-cost"
        if list(plan) != list(range(10)):
            command += f" {min(plan)} {max(plan)}"
        report: dict[str, Any] = {"command": command, "seeds": list(plan)}
        report.update({r.case.label: r.result for r in results})
        return report

    def render(self, plan: tuple[int, ...], summary: dict[str, Any], stage: Path) -> None:
        atomic_write_text(stage / "shield_cost.json", json.dumps(summary, indent=1) + "\n")

    def describe(self, plan: tuple[int, ...], summary: dict[str, Any], out: Path
                 ) -> list[str]:  # fmt: skip
        return json.dumps(summary, indent=1).splitlines()


#: The study, as registered (``python -m analysis shield-cost``).
STUDY = ShieldCostStudy()
