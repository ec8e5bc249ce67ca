"""The GPS-free claims in plain words: for each case, holds or not, the worst seed, the cause.

A case (a scenario at a flock size, flown on ten seeds) carries two of the seed's claims:

* *safety*: ``dist_ok >= DIST_OK_TARGET`` (0.99) in the worst seed, and no run with a crash
  (a drone at or below the floor) or a contact (centres closer than 2 r_drone);
* *compactness*: median ``radius_ok >= RADIUS_OK_TARGET`` (0.95) at F = 20, a crashed or
  contacted run counting 0 (:func:`analysis.engine.claims.case_summary`).

Where a run misses either, its cause is read from its own row (:func:`run_cause`), first
match in this order: a crash, a contact, drones outside the flow deck's working band (share of
time inside ``flowdeck.d_min .. d_max`` below 0.99, flow-deck odometry), pure inertial
odometry (its drift, F10), a flock that settles wider than radius_thr (median radius above
it), and otherwise a flock that is compact most of the time but not 95 % of it. The case's
cause is the most frequent one among its missing runs.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from analysis.engine.claims import DIST_OK_TARGET, RADIUS_OK_TARGET

__all__ = ["CAUSES", "claim_verdicts", "claims_markdown", "run_cause"]

#: Share of time inside the deck's band below which a flow-deck run "left the band".
_BAND_SHARE = 0.99

#: The causes of :func:`run_cause`: key -> the words of the verdict.
CAUSES: dict[str, str] = {
    "crash": "a drone reached the floor",
    "contact": "two drones touched",
    "left-band": "drones left the flow deck's 0.1-4 m band, where the deck is blind and the "
    "odometry is the IMU's alone",
    "inertial": "pure inertial odometry drifts (F10): its window error exceeds s_thr",
    "too-wide": "the flock settles wider than radius_thr",
    "margin": "the flock is compact most of the time but not 95 % of it",
}


def run_cause(row: Mapping[str, Any]) -> str | None:
    """The cause of a run's miss (a key of :data:`CAUSES`), None when it meets both claims."""
    failed = bool(row["crashed"] or row["contact"])
    ok = (not failed and row["dist_ok"] >= DIST_OK_TARGET
          and row["radius_ok_by_F"]["20"] >= RADIUS_OK_TARGET)  # fmt: skip
    if ok:
        return None
    if row["crashed"]:
        return "crash"
    if row["contact"]:
        return "contact"
    if row["odometry"] == "flowdeck" and row["deck_valid_fraction"] < _BAND_SHARE:
        return "left-band"
    if row["odometry"] == "imu":
        return "inertial"
    if row["median_radius_settled"] > row["radius_thr"]:
        return "too-wide"
    return "margin"


def _median(rows: Sequence[Mapping[str, Any]], key: str) -> float | None:
    vals = [row[key] for row in rows if row.get(key) is not None]
    return float(np.median(vals)) if vals else None


def claim_verdicts(summary: Mapping[str, Any], rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One case's verdicts.

    Parameters
    ----------
    summary : mapping
        :func:`analysis.engine.claims.case_summary` of ``rows``.
    rows : sequence of mapping
        Its runs (:func:`analysis.studies.gps_free.flight_rows`).

    Returns
    -------
    dict
        ``case``, ``safety`` and ``compact`` (each ``holds``, ``worst``, ``worst_seed``),
        ``n_crashed``, ``n_contact``, ``median_radius_ok`` (F = 20), ``causes`` (cause key ->
        number of missing runs), ``cause`` (the most frequent, None when every run meets both
        claims), ``deck_valid_min`` (lowest share of time inside the deck's band of any run),
        ``drift_xy_rms_median`` (median over runs of the final drift, m; None with ground
        truth) and ``text``, the verdict in words.
    """
    f20 = summary["radius_ok_by_F"]["20"]
    safety = {
        "holds": bool(
            summary["dist_claim"] and not summary["n_crashed"] and not summary["n_contact"]
        ),
        "worst": summary["dist_ok_worst"],
        "worst_seed": summary["dist_ok_worst_seed"],
    }
    compact = {"holds": bool(summary["compact_claim_F20"]), "worst": f20["worst"],
               "worst_seed": f20["worst_seed"]}  # fmt: skip
    causes = Counter(c for c in (run_cause(row) for row in rows) if c is not None)
    cause = causes.most_common(1)[0][0] if causes else None
    out: dict[str, Any] = {
        "case": summary["case"],
        "scenario": summary["scenario"],
        "n_drones": summary["n_drones"],
        "odometry": summary["odometry"],
        "n_seeds": summary["n_seeds"],
        "safety": safety,
        "compact": compact,
        "n_crashed": summary["n_crashed"],
        "n_contact": summary["n_contact"],
        "median_radius_ok": f20["median"],
        "radius_thr": summary["radius_thr"],
        "median_radius": summary["median_radius_mean"],
        "causes": dict(causes),
        "cause": cause,
        "deck_valid_min": float(min(row["deck_valid_fraction"] for row in rows)),
        "drift_xy_rms_median": _median(rows, "drift_xy_rms_final"),
    }
    out["text"] = verdict_text(out)
    return out


def verdict_text(v: Mapping[str, Any]) -> str:
    """The verdict of :func:`claim_verdicts` in one paragraph."""
    s, c = v["safety"], v["compact"]
    n = v["n_seeds"]
    head = f"{v['case']} ({v['odometry']} odometry, {n} seeds):"
    safe = (f"safety {'holds' if s['holds'] else 'fails'} (worst dist_ok {s['worst']:.3f}, seed "
            f"{s['worst_seed']}; {v['n_crashed']} crashed and {v['n_contact']} contacted runs)")
    comp = (f"compactness {'holds' if c['holds'] else 'fails'} (median radius_ok "
            f"{v['median_radius_ok']:.3f} at F = 20, worst {c['worst']:.3f}, seed "
            f"{c['worst_seed']}; median radius {v['median_radius']:.2f} m against radius_thr "
            f"{v['radius_thr']:.2f} m)")  # fmt: skip
    words = f"{head} {safe}; {comp}."
    if v["cause"] is not None:
        k = v["causes"][v["cause"]]
        words += f" Cause of the misses: {CAUSES[v['cause']]} ({k} of {n} runs"
        others = [f"{CAUSES[key]}: {m}" for key, m in v["causes"].items() if key != v["cause"]]
        words += ("; also " + "; ".join(others)) if others else ""
        words += ")."
    if v["drift_xy_rms_median"] is not None:
        drift = v["drift_xy_rms_median"]
        words += f" Median final horizontal drift {drift:.2f} m (rms over drones)."
    return words


def claims_markdown(summary: Mapping[str, Any], *, command: str) -> str:
    """``claims.md`` (or ``band.md``): the verdicts in a table and in words, then per run."""
    lines = [
        "# GPS-free claims in plain words",
        "",
        f"Command: `{command}`",
        "",
        f"Safety: worst-seed dist_ok >= {DIST_OK_TARGET}, no crash, no contact. Compactness: "
        f"median radius_ok >= {RADIUS_OK_TARGET} at F = 20 (crashed or contacted runs count 0).",
        "",
        "| case | odometry | safety | worst dist_ok (seed) | crashed / contact | compactness | "
        "median radius_ok F=20 | worst (seed) | cause of misses | deck band min share | "
        "median drift [m] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for v in summary["verdicts"]:
        s, c = v["safety"], v["compact"]
        drift = v["drift_xy_rms_median"]
        lines.append(
            f"| {v['case']} | {v['odometry']} | {'holds' if s['holds'] else 'fails'} | "
            f"{s['worst']:.3f} ({s['worst_seed']}) | {v['n_crashed']} / {v['n_contact']} | "
            f"{'holds' if c['holds'] else 'fails'} | {v['median_radius_ok']:.3f} | "
            f"{c['worst']:.3f} ({c['worst_seed']}) | {v['cause'] or '-'} | "
            f"{v['deck_valid_min']:.3f} | {'-' if drift is None else format(drift, '.2f')} |"
        )
    lines += ["", "## In words", ""]
    lines += [f"* {v['text']}" for v in summary["verdicts"]]
    lines += ["", "## Runs", "",
              "| case | seed | dist_ok | radius_ok F=20 | crashed | contact | min / max altitude "
              "[m] | deck band share | final drift rms [m] | drift law [m] | cause |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for row in summary["runs"]:
        rms, law = row.get("drift_xy_rms_final"), row.get("drift_xy_law")
        lines.append(
            f"| {row['case']} | {row['seed']} | {row['dist_ok']:.4f} | "
            f"{row['radius_ok_by_F']['20']:.3f} | {row['crashed']} | {row['contact']} | "
            f"{row['min_altitude']:.2f} / {row['max_altitude']:.2f} | "
            f"{row['deck_valid_fraction']:.3f} | {'-' if rms is None else format(rms, '.2f')} | "
            f"{'-' if law is None else format(law, '.2f')} | {run_cause(row) or '-'} |"
        )
    return "\n".join(lines) + "\n"
