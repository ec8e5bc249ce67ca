"""Generated tables of ``findings.md``, ``mitigations_notes.md``, ``authors_notes.md`` and
``realdata_notes.md`` (``<!-- table: NAME -->`` blocks of :mod:`.notes`).

Each function takes the folder of the note and returns the table's markdown lines, read from
the results files under ``figures/``. A table here holds figures that are derived from a
results file (a difference, a minimum over rows), so that the note quotes them rather than
writing them by hand.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path
from typing import Any

from analysis.report.notes import register_table as table

__all__ = ["authors_claims_by_size", "authors_window", "realdata_model_gains"]

_REALDATA = "figures/realdata/realdata.json"
_AUTHORS_RATES = "figures/authors_clock/rates.json"
_SUMMARY = "figures/reproduce/summary.json"
#: The nominal odometry rate of the authors' simulator (one callback per 1 ms physics step), Hz.
_NOMINAL_HZ = 1000.0
#: The Gaussian of the model fits (``white``: the toolkit's white noise with a bias).
_GAUSSIAN = "white"


def _load(folder: Path, name: str) -> Any:
    return json.loads((folder / name).read_text(encoding="utf-8"))


@table("realdata-model-gains")
def realdata_model_gains(folder: Path) -> list[str]:
    """Per link kind: the held-back log-likelihood per reading (nats) of the Gaussian, the best
    model and its gain over the Gaussian, and the smallest gain of any other family (the
    alternating split of ``realdata.json``'s ``models``)."""
    models = _load(folder, _REALDATA)["models"]
    lines = ["| link | Gaussian | best model | its gain | smallest gain of the other families |",
             "|---|---|---|---|---|"]  # fmt: skip
    for link in dict.fromkeys(m["link"] for m in models):
        rows = [m for m in models if m["link"] == link]
        gauss = next(m["loglik_per_reading"] for m in rows if m["name"] == _GAUSSIAN)
        others = [m for m in rows if m["name"] != _GAUSSIAN]
        best = max(others, key=lambda m: m["loglik_per_reading"])
        least = min(m["loglik_per_reading"] for m in others) - gauss
        lines.append(f"| {link} | {gauss:.3f} | {best['name']} | "
                     f"{best['loglik_per_reading'] - gauss:+.2f} | {least:+.2f} |")  # fmt: skip
    return lines


def _claims_median(runs: list[dict[str, Any]]) -> float:
    """Median radius_ok of a cell's runs, a run with a crash or a contact counted as 0 (the
    reproduction's claims table, the fourth column of ``authors-rates``)."""
    return statistics.median(0.0 if r["n_crashed"] > 0 or r["n_contacts"] > 0
                             else r["radius_ok_fraction"] for r in runs)  # fmt: skip


def _span(values: list[float]) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:.3f}" if lo == hi else f"{lo:.3f}-{hi:.3f}"


@table("authors-claims-by-size")
def authors_claims_by_size(folder: Path) -> list[str]:
    """Per flock size of ``rates.json``: the median radius_ok with a crashed or contacted run
    counted as 0, over the rates 100-400 Hz, at 500 Hz and at 700-1000 Hz; the best rate; the
    runs (of each cell's seeds) with a crash or a contact."""
    cells = _load(folder, _AUTHORS_RATES)["cells"]
    lines = ["| drones | 100-400 Hz | 500 Hz | 700-1000 Hz | best rate | runs with crash or "
             "contact |", "|---|---|---|---|---|---|"]  # fmt: skip
    for n in dict.fromkeys(c["n_drones"] for c in cells):
        own = [c for c in cells if c["n_drones"] == n]
        bands = [[_claims_median(c["runs"]) for c in own if lo <= c["callback_hz"] <= hi]
                 for lo, hi in ((100, 400), (500, 500), (700, 1000))]  # fmt: skip
        best = max(own, key=lambda c: _claims_median(c["runs"]))
        best_text = (f"{best['callback_hz']:.0f} Hz ({_claims_median(best['runs']):.3f})"
                     if _claims_median(best["runs"]) > 0 else "none")  # fmt: skip
        failed = [sum(r["n_crashed"] > 0 or r["n_contacts"] > 0 for r in c["runs"]) for c in own]
        lines.append(f"| {n} | {' | '.join(_span(b) for b in bands)} | {best_text} | "
                     f"{min(failed)}-{max(failed)} of {len(own[0]['runs'])} |")  # fmt: skip
    return lines


@table("authors-window")
def authors_window(folder: Path) -> list[str]:
    """The window arithmetic of the authors' set, from the configs of the reproduction's
    ``authors-code`` and ``authors`` runs (``summary.json``): the exploration move's commanded
    speed (``velocity_gain x w_expl``, m/s), the window (``window_callbacks`` at the nominal
    1 kHz, or ``t_thr`` of the seconds reading, s), the distance that speed covers in it (m,
    no acceleration from hover), ``s_thr`` (m), and the callback rate below which the window
    can close at that speed (``window_callbacks x speed / s_thr``, Hz; counts only)."""
    runs = _load(folder, _SUMMARY)["runs"]
    lines = ["| reading | move speed [m/s] | window [s] | covered in it [m] | s_thr [m] | "
             "closes below [Hz] |", "|---|---|---|---|---|---|"]  # fmt: skip
    for scenario, label in (("authors-code", "`authors-code` at the nominal 1 kHz"),
                            ("authors", "`authors` (seconds)")):  # fmt: skip
        cfg = next(r["config"] for r in runs if r["scenario"] == scenario)
        est, counts = cfg["estimator"], cfg["authors"]
        speed = cfg["search"]["velocity_gain"] * est["w_expl"]
        window = (counts["window_callbacks"] / _NOMINAL_HZ if scenario == "authors-code"
                  else est["t_thr"])  # fmt: skip
        limit = (f"{counts['window_callbacks'] * speed / est['s_thr']:.0f}"
                 if scenario == "authors-code" else "-")  # fmt: skip
        lines.append(f"| {label} | {speed:.3f} | {window:.3f} | {speed * window:.3f} | "
                     f"{est['s_thr']:.2f} | {limit} |")  # fmt: skip
    return lines
