"""The estimator notes' generated tables against their results files, read independently."""

from __future__ import annotations

import csv
import json
import re
import statistics
from pathlib import Path

import pytest

from analysis.report.notes import TABLES, render_text

PAPERS = Path(__file__).resolve().parents[3] / "papers"


def _table(name: str) -> list[str]:
    import analysis.report.note_tables  # noqa: F401  (registers the tables)

    return TABLES[name](PAPERS)


def _csv(name: str) -> list[dict[str, str]]:
    with (PAPERS / "figures" / name).open(encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def test_consistency_bold_is_exactly_inside_the_band() -> None:
    """A mean is bold iff it lies in [band_lo, band_hi], whatever the file's verdict column says."""
    rows = _csv("curves/consistency.csv")
    lines = _table("openloop-consistency")[2:]
    assert len(lines) == len({r["condition"] for r in rows})
    cells = " ".join(lines)
    for r in rows:
        mean, lo, hi = float(r["mean"]), float(r["band_lo"]), float(r["band_hi"])
        shown = f"{mean:.2f}" if mean < 10 else f"{mean:.0f}"
        bold = f"**{shown}**" in cells
        assert bold == (lo <= mean <= hi), (r["condition"], r["predictor"], r["test"])


def test_freeze_means_are_the_means_over_the_seeds() -> None:
    """Each stopped / exploring / radius_ok cell is the mean of the per-seed rows of its arm."""
    doc = json.loads((PAPERS / "figures/shield_diagnostics/shield_freeze.json").read_text())
    lines = _table("shield-freeze")[2:]
    assert len(lines) == len(doc["cells"])
    for line, cell in zip(lines, doc["cells"], strict=True):
        shown = [c.strip() for c in line.strip("|").split("|")]
        assert shown[:2] == [str(cell["n_drones"]), f"{cell['sigma']:g}"]
        for col, key, fmt in ((3, "stopped", ".2f"), (4, "exploring", ".2f"),
                              (5, "radius_ok", ".3f")):  # fmt: skip
            on = statistics.fmean(r[key] for r in cell["on"]["rows"])
            off = statistics.fmean(r[key] for r in cell["off"]["rows"])
            assert shown[col] == f"{on:{fmt}} ({off:{fmt}})", (cell["n_drones"], cell["sigma"], key)


def test_paired_cells_difference_is_on_minus_off() -> None:
    """The paired difference shown is on - off (to the shown rounding), inside its interval."""
    pattern = re.compile(r"([\d.]+) -> ([\d.]+), ([+-][\d.]+) \[([+-][\d.]+), ([+-][\d.]+)\]")
    cells = [c for line in _table("shield-paired")[2:] for c in line.strip("|").split("|")[1:]]
    assert len(cells) == len(_csv("curves/closed_loop_shield_paired.csv"))
    for cell in cells:
        m = pattern.search(cell)
        assert m is not None, cell
        off, on, diff, lo, hi = (float(g) for g in m.groups())
        assert diff == pytest.approx(on - off, abs=1.5e-3)
        assert lo - 1e-3 <= diff <= hi + 1e-3


def test_a_block_name_with_a_dot_is_not_rendered_but_its_alias_is() -> None:
    """Why the 9-drone table at 0.1 m is registered again as ``predictors-at-01``."""
    stale = "<!-- table: {} -->\n| stale |\n<!-- end table -->\n"
    assert render_text(stale.format("predictors-at-0.1"), PAPERS) == stale.format(
        "predictors-at-0.1")  # fmt: skip
    rendered = render_text(stale.format("predictors-at-01"), PAPERS)
    assert "| stale |" not in rendered and "| oracle |" in rendered
