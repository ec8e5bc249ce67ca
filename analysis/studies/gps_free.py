"""GPS-free claims over many seeds: IMU and flow-deck odometry, pure flocking.

Each case (a scenario, a flock size, overrides) is simulated for every seed in one batch;
the per-run figures and the per-case claims (bootstrap CIs over the seeds, worst seeds,
crashed or contacted runs failing every claim, and the sensitivity of each compactness
verdict to F from 15 to 30) are :mod:`analysis.engine.claims`'s.

Command (writes ``gps_free.json`` and ``gps_free.md``)::

    python -m analysis.studies.gps_free --out runs/gps_free [--seeds 10] [--duration 120]
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from analysis.engine.claims import F_GRID, case_summary, run_rows
from analysis.engine.config import NO_SHIELD, SimConfig, apply_overrides, load_scenario
from analysis.engine.loop import simulate
from analysis.engine.results import atomic_write_text, provenance

__all__ = [
    "GpsFreeCase",
    "default_gps_free_cases",
    "flight_window_errors",
    "gps_free_study",
    "hover_monte_carlo",
    "mitigation_cases",
    "odometry_law_table",
    "write_markdown",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GpsFreeCase:
    """One row of the claims table: a scenario, a flock size and overrides.

    Attributes
    ----------
    label : str
        Row name.
    scenario : str
        Shipped scenario name.
    n_drones : int
        Flock size (>= 2).
    overrides : tuple of (str, object)
        ``section.key`` overrides applied after the size.
    """

    label: str
    scenario: str
    n_drones: int
    overrides: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.n_drones < 2:
            raise ValueError(f"n_drones must be >= 2, got {self.n_drones}")

    def config(self, duration: float) -> SimConfig:
        """The case's config for a run of ``duration`` seconds after the switch, without the
        shield (``NO_SHIELD``: the figures are the odometry's and the rule's)."""
        over: dict[str, Any] = {**NO_SHIELD, "flock.n_drones": self.n_drones,
                                "timing.duration": duration}  # fmt: skip
        over.update(dict(self.overrides))
        return apply_overrides(load_scenario(self.scenario), over)


def default_gps_free_cases() -> list[GpsFreeCase]:
    """The claims rows: pure inertial, flow deck (5/9/15), flocking with and without flow.

    Each GPS-free AERIAL-A row has its ground-truth-odometry twin (same scenario, same noise)
    and each size its oracle flock (exact range predictions: the controller's own radius),
    so the radius threshold can be read beside what the controller achieves at best.
    """
    truth = (("odometry.source", "truth"), ("odometry.calibrate_bias", False))
    oracle = (*truth, ("search.predictor", "oracle"))
    cases = [GpsFreeCase("aerial-a-imu n9", "aerial-a-imu", 9)]
    for n in (5, 9, 15):
        cases.append(GpsFreeCase(f"aerial-a-flow n{n}", "aerial-a-flow", n))
        cases.append(GpsFreeCase(f"aerial-a-flow n{n} truth", "aerial-a-flow", n, truth))
        cases.append(GpsFreeCase(f"aerial-a-flow n{n} oracle", "aerial-a-flow", n, oracle))
    cases.append(GpsFreeCase("flocking n9", "flocking", 9))
    cases.append(GpsFreeCase("flocking n9 oracle", "flocking", 9, oracle))
    cases.append(GpsFreeCase("flocking-flow n9", "flocking-flow", 9))
    return cases


def mitigation_cases(sizes: Sequence[int] = (5, 9, 15)) -> list[GpsFreeCase]:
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
        GpsFreeCase(f"n{n} {name}", "aerial-a-flow", n, over)
        for n in sizes
        for name, over in variants
    ]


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


def gps_free_study(
    out_dir: Path,
    *,
    seeds: Sequence[int] = tuple(range(1, 11)),
    duration: float = 120.0,
    cases: Sequence[GpsFreeCase] | None = None,
    command: str = "analysis.studies.gps_free.gps_free_study",
) -> dict[str, Any]:
    """Run every case for every seed; write ``gps_free.json`` and ``gps_free.md``.

    Returns
    -------
    dict
        ``{"runs": [...], "cases": [...], "provenance": {...}}`` as written to the JSON file.
    """
    out_dir = Path(out_dir)
    rng = np.random.default_rng(20261215)  # bootstrap resampling only
    all_rows: list[dict[str, Any]] = []
    summaries = []
    for case in default_gps_free_cases() if cases is None else cases:
        cfg = case.config(duration)
        run = simulate(cfg, seeds=list(seeds))
        rows = run_rows(run, cfg, case.label)
        all_rows.extend(rows)
        summaries.append(case_summary(rows, rng))
    result = {
        "runs": all_rows,
        "cases": summaries,
        "duration": duration,
        "seeds": [int(s) for s in seeds],
        "provenance": provenance(list(seeds)),
    }
    atomic_write_text(out_dir / "gps_free.json", json.dumps(result, indent=2))
    write_markdown(summaries, out_dir / "gps_free.md", command=command)
    return result


def odometry_law_table(
    heights: Sequence[float] = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0),
    pixel_sigmas: Sequence[float] = (0.2, 2.0),
) -> str:
    """Markdown tables of the flow-deck odometry's error laws against the height.

    Per height: the ranger's noise, one flow reading's velocity noise
    (:func:`dynamics.flowdeck.flow_velocity_std`), the fused filter's steady-state velocity
    and bias errors (:func:`dynamics.flow_fusion.horizontal_steady_state`) and the
    displacement error of a 0.5 s and a 4 s window
    (:func:`dynamics.flow_fusion.window_error_std`), for the default IMU.
    """
    from dynamics.flow_fusion import FusionNoise, horizontal_steady_state, window_error_std
    from dynamics.flowdeck import FlowDeckParams, flow_velocity_std, tof_sigma
    from dynamics.imu import ImuParams

    noise = FusionNoise.from_imu(ImuParams())
    out = []
    for px in pixel_sigmas:
        deck = FlowDeckParams(pixel_sigma=px)
        out += [
            f"pixel_sigma = {px:g} px",
            "",
            "| d [m] | ToF std [m] | flow reading std [m/s] | fused velocity std [m/s] | "
            "bias std [m/s^2] | window 0.5 s [m] | window 4 s [m] |",
            "|---|---|---|---|---|---|---|",
        ]
        for d in heights:
            P, _ = horizontal_steady_state(d, deck, noise)
            one = float(flow_velocity_std(d, deck, gyro_noise_density=noise.gyro_noise_density))
            out.append(
                f"| {d:g} | {float(tof_sigma(d, deck)):.4f} | {one:.3f} | "
                f"{math.sqrt(P[0, 0]):.4f} | {math.sqrt(P[1, 1]):.4f} | "
                f"{window_error_std(d, deck, noise, 0.5):.4f} | "
                f"{window_error_std(d, deck, noise, 4.0):.3f} |"
            )
        out.append("")
    return "\n".join(out)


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


def main(argv: Sequence[str] | None = None) -> None:
    """Command line: ``python -m analysis.studies.gps_free --out DIR``."""
    ap = argparse.ArgumentParser(prog="python -m analysis.studies.gps_free")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seeds", type=int, default=10, help="seeds 1..N (default 10)")
    ap.add_argument("--duration", type=float, default=120.0, help="s after the switch")
    ap.add_argument("--only", nargs="*", default=None, help="case labels to run")
    ap.add_argument("--part", choices=("claims", "mitigations"), default="claims",
                    help="the claims rows, or aerial-a-flow with each mitigation (5/9/15)")
    args = ap.parse_args(argv)
    cases = default_gps_free_cases() if args.part == "claims" else mitigation_cases()
    if args.only:
        cases = [c for c in cases if c.label in set(args.only)]
        if not cases:
            raise SystemExit(f"no case matches {args.only}")
    cmd = "python -m analysis.studies.gps_free " + " ".join(
        argv if argv is not None else __import__("sys").argv[1:]
    )
    gps_free_study(args.out, seeds=range(1, args.seeds + 1), duration=args.duration,
                   cases=cases, command=cmd)  # fmt: skip


if __name__ == "__main__":
    main()
