"""Tests of the real-flight loader (dynamics.uwb_data) on the shipped MILUV segment.

The geometry is checked against a quaternion rotation written out here (not scipy's), the
error figures against the data README's, and every rejected input on a copy of the shipped
CSV with one row spoilt.
"""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest

from dynamics.uwb_data import SHIPPED_DATA, FlightDataError, load_flight, shipped_file


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v rotated by the unit quaternion q = (x, y, z, w): v + 2 w (u x v) + 2 u x (u x v)."""
    q = q / np.linalg.norm(q)
    u, w = q[:3], q[3]
    return np.asarray(v + 2.0 * w * np.cross(u, v) + 2.0 * np.cross(u, np.cross(u, v)))


def _rows() -> tuple[list[str], list[dict[str, str]]]:
    with shipped_file("flight_ranges.csv").open(newline="") as fh:
        reader = csv.DictReader(fh)
        return list(reader.fieldnames or []), list(reader)


def _write(path: Path, header: list[str], rows: list[dict[str, str]]) -> Path:
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=header)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row[k] for k in header})
    return path


def test_shipped_files_travel_with_the_licence() -> None:
    for name in SHIPPED_DATA:
        assert shipped_file(name).is_file()
    assert "MIT" in shipped_file("LICENSE").read_text()
    with pytest.raises(ValueError, match="shipped data files"):
        shipped_file("other.csv")


def test_tag_positions_are_pose_plus_rotated_lever_arm() -> None:
    flight = load_flight()
    _, rows = _rows()
    arm_10 = np.array([0.13189, -0.17245, -0.05249])  # tags.yaml, robot ifo001
    arm_31 = np.array([-0.13485, 0.15468, -0.05164])  # robot ifo003
    for i in (0, 700, 1717):
        row = rows[i]
        r1 = np.array(row["r_iw_a_ifo001"].split(), dtype=float)
        q1 = np.array(row["q_ai_ifo001"].split(), dtype=float)
        r3 = np.array(row["r_iw_a_ifo003"].split(), dtype=float)
        q3 = np.array(row["q_ai_ifo003"].split(), dtype=float)
        np.testing.assert_allclose(flight.tag_positions[i, 0], r1 + _rotate(q1, arm_10), atol=1e-9)
        np.testing.assert_allclose(flight.tag_positions[i, 5], r3 + _rotate(q3, arm_31), atol=1e-9)
    assert float(flight.times[0]) == 0.0 and flight.n_readings == len(rows) == 1718


def test_error_figures_match_the_data_readme() -> None:
    """README: robot-robot mean 0.013, std 0.175, median |e| 0.061, p95 0.288 m (689
    readings); robot-anchor mean 0.079, std 0.222, median 0.056, p95 0.615 m (1029)."""
    f = load_flight()
    expected = {
        True: (689, 0.013, 0.175, 0.061, 0.288),
        False: (1029, 0.079, 0.222, 0.056, 0.615),
    }
    for rr, (n, mean, std, med, p95) in expected.items():
        e = f.error[f.robot_robot == rr]
        assert e.size == n
        assert abs(np.mean(e) - mean) <= 0.0005
        assert abs(np.std(e) - std) <= 0.0005
        assert abs(np.median(np.abs(e)) - med) <= 0.0005
        assert abs(np.percentile(np.abs(e), 95) - p95) <= 0.0005


def test_true_range_is_the_distance_between_the_ends() -> None:
    f = load_flight()
    i = int(np.flatnonzero(~f.robot_robot)[0])
    tag, anchor = (f.from_id[i], f.to_id[i]) if f.from_id[i] >= 10 else (f.to_id[i], f.from_id[i])
    a = f.anchor_positions[f.anchor_ids.index(int(anchor))]
    t = f.tag_positions[i, f.tag_ids.index(int(tag))]
    assert f.true_range[i] == pytest.approx(float(np.linalg.norm(a - t)), abs=1e-12)
    assert set(np.unique(f.kind)) == {"robot_robot", "robot_anchor"}


def test_any_csv_in_the_format_loads(tmp_path: Path) -> None:
    header, rows = _rows()
    path = _write(tmp_path / "part.csv", header, rows[100:400])
    part = load_flight(path)
    full = load_flight()
    assert part.n_readings == 300
    np.testing.assert_allclose(part.error, full.error[100:400], atol=1e-12)
    # tags.yaml / anchors.yaml beside the CSV are used before the shipped ones
    for name in ("tags.yaml", "anchors.yaml"):
        shutil.copy(shipped_file(name), tmp_path / name)
    text = (tmp_path / "anchors.yaml").read_text().replace(
        '"0": "[3.273827392578125', '"0": "[4.273827392578125'
    )
    (tmp_path / "anchors.yaml").write_text(text)
    moved = load_flight(path)
    assert moved.anchor_positions[0, 0] == pytest.approx(part.anchor_positions[0, 0] + 1.0)


def _spoil(row: dict[str, str], column: str, value: str) -> dict[str, str]:
    return {**row, column: value}


@pytest.mark.parametrize(
    ("case", "match"),
    [
        ("missing-column", r"missing column\(s\) range"),
        ("missing-pose-column", r"missing column\(s\) q_ai_ifo002"),
        ("unknown-id", r"row 3: unknown to_id 99"),
        ("time-backwards", r"row 3: timestamp .* before the previous row's"),
        ("nan-pose", r"row 3: column r_iw_a_ifo002 has NaN or inf"),
        ("short-pose", r"row 3: column q_ai_ifo001: expected 4 numbers"),
        ("zero-quaternion", r"row 3: column q_ai_ifo003 is a zero quaternion"),
        ("range-not-a-number", r"row 3: column range is not a number"),
        ("range-infinite", r"row 3: column range is not finite"),
        ("same-ends", r"row 3: from_id and to_id are both 10"),
        ("two-anchors", r"row 3: a reading between two anchors"),
        ("no-rows", r"no readings"),
    ],
)
def test_bad_input_names_the_row(tmp_path: Path, case: str, match: str) -> None:
    header, rows = _rows()
    rows = rows[:5]
    if case == "missing-column":
        header = [c for c in header if c != "range"]
    elif case == "missing-pose-column":
        header = [c for c in header if c != "q_ai_ifo002"]
    elif case == "no-rows":
        rows = []
    else:
        bad = {
            "unknown-id": ("to_id", "99"),
            "time-backwards": ("timestamp", "-1.0"),
            "nan-pose": ("r_iw_a_ifo002", "0.1 nan 0.2"),
            "short-pose": ("q_ai_ifo001", "0 0 1"),
            "zero-quaternion": ("q_ai_ifo003", "0 0 0 0"),
            "range-not-a-number": ("range", "abc"),
            "range-infinite": ("range", "inf"),
            "same-ends": ("to_id", "10"),
        }
        if case == "two-anchors":
            rows[2] = _spoil(_spoil(rows[2], "from_id", "0"), "to_id", "1")
        else:
            column, value = bad[case]
            if case == "same-ends":
                rows[2] = _spoil(rows[2], "from_id", "10")
            rows[2] = _spoil(rows[2], column, value)
    path = _write(tmp_path / "bad.csv", header, rows)
    with pytest.raises(FlightDataError, match=match) as info:
        load_flight(path)
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_bad_side_files(tmp_path: Path) -> None:
    header, rows = _rows()
    path = _write(tmp_path / "f.csv", header, rows[:5])
    (tmp_path / "tags.yaml").write_text("ifo001: [1, 2]\n")
    with pytest.raises(FlightDataError, match="robot 'ifo001' must map tag ids"):
        load_flight(path)
    with pytest.raises(FlightDataError, match="no anchor constellation 'zz'"):
        load_flight(shipped_file("flight_ranges.csv"), constellation="zz")
    (tmp_path / "tags.yaml").write_text('ifo001:\n  "0": "[0, 0, 0]"\n')
    with pytest.raises(FlightDataError, match=r"ids \[0\] are both tags and anchors"):
        load_flight(path)
