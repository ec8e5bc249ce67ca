"""Real ultra-wideband ranges between flying robots, with motion-capture ground truth.

The loader lives in ``dynamics`` because what it returns is the physical world as a sensor
saw it: tag positions in the world frame (a rigid body's pose plus its lever arm) and the
range readings with their errors against that geometry. It runs no experiment; the studies
of :mod:`analysis.studies.realdata` use it, and so can any user who wants real readings
for a sensor model.

The shipped data (``dynamics/data/miluv/``) is a 20 s segment of the MILUV dataset (Shalaby,
Ahmed, Dahdah, Cossette, Le Ny, Forbes, "MILUV: A Multi-UAV Indoor Localization dataset with
UWB and Vision", 2024; MIT licence, ``LICENSE`` beside the data, which travels with every
copy): three quadrotors with two tags each, six fixed anchors, 1718 two-way ranges.

Format (any CSV of this layout loads, so more of the dataset can be read the same way):

``timestamp``
    s, non-decreasing.
``from_id``, ``to_id``
    The two ends: tag ids of ``tags.yaml`` or anchor ids of ``anchors.yaml``.
``range``
    The calibrated two-way range, m (``range_raw`` and ``std``, when present, are kept).
``r_iw_a_<robot>``, ``q_ai_<robot>``
    For every robot of ``tags.yaml``: position in the world frame (three numbers, m) and
    attitude quaternion body to world in the order x y z w (scalar last, as
    :meth:`scipy.spatial.transform.Rotation.from_quat` takes it).

A tag's world position is ``r + R(q) @ arm`` with ``arm`` its lever arm in the body frame.
World frame: the motion-capture frame, z up.

Examples
--------
>>> flight = load_flight()
>>> flight.n_readings, flight.tag_ids, flight.anchor_ids
(1718, (10, 11, 20, 21, 30, 31), (0, 1, 2, 3, 4, 5))
>>> int(flight.robot_robot.sum()), int((~flight.robot_robot).sum())
(689, 1029)
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "LINK_KINDS",
    "SHIPPED_DATA",
    "FlightData",
    "FlightDataError",
    "load_flight",
    "shipped_file",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The two kinds of link, in the order of every per-kind table.
LINK_KINDS = ("robot_robot", "robot_anchor")
#: The shipped files, relative to ``dynamics/data/miluv``.
SHIPPED_DATA = ("flight_ranges.csv", "tags.yaml", "anchors.yaml", "LICENSE", "README.md")
_REQUIRED = ("timestamp", "from_id", "to_id", "range")
_OPTIONAL = ("range_raw", "std")


class FlightDataError(ValueError):
    """A flight file is not in the expected format; the message names the file and the row.

    Rows are counted as data rows from 1 (the header is line 1 of the file, data row n is
    line n + 1).
    """


def shipped_file(name: str) -> Path:
    """Path of a shipped data file (one of :data:`SHIPPED_DATA`).

    Examples
    --------
    >>> shipped_file("LICENSE").name
    'LICENSE'
    """
    if name not in SHIPPED_DATA:
        raise ValueError(f"shipped data files are {SHIPPED_DATA}, got {name!r}")
    return Path(str(resources.files("dynamics") / "data" / "miluv" / name))


@dataclass(frozen=True)
class FlightData:
    """A flight's range readings and the geometry behind them (N readings, T tags, A anchors).

    Attributes
    ----------
    source : str
        The CSV it came from.
    times : ndarray, shape (N,)
        Reading times, s, non-decreasing.
    from_id, to_id : ndarray of int, shape (N,)
        The two ends of each reading (tag or anchor ids).
    measured : ndarray, shape (N,)
        The reading, m.
    range_raw, reported_std : ndarray, shape (N,)
        The uncalibrated reading and the dataset's own std estimate, m (NaN when the file
        has no such column).
    tag_ids : tuple of int
        T tag ids, sorted.
    tag_robot : tuple of str
        The robot each tag is mounted on.
    tag_positions : ndarray, shape (N, T, 3)
        World position of every tag at every reading time, m (pose plus ``R(q) @ arm``).
    anchor_ids : tuple of int
        A anchor ids, sorted.
    anchor_positions : ndarray, shape (A, 3)
        World positions of the anchors, m.
    constellation : str
        The anchor constellation of ``anchors.yaml`` that was used.
    """

    source: str
    times: FloatArray
    from_id: IntArray
    to_id: IntArray
    measured: FloatArray
    range_raw: FloatArray
    reported_std: FloatArray
    tag_ids: tuple[int, ...]
    tag_robot: tuple[str, ...]
    tag_positions: FloatArray
    anchor_ids: tuple[int, ...]
    anchor_positions: FloatArray
    constellation: str

    @property
    def n_readings(self) -> int:
        """N."""
        return int(self.times.shape[0])

    def end_positions(self, ids: IntArray) -> FloatArray:
        """(N, 3) world positions of the ends ``ids`` (one per reading), m."""
        out = np.empty((self.n_readings, 3))
        tag_index = {t: i for i, t in enumerate(self.tag_ids)}
        anchor_index = {a: i for i, a in enumerate(self.anchor_ids)}
        rows = np.arange(self.n_readings)
        for tid, i in tag_index.items():
            sel = ids == tid
            out[sel] = self.tag_positions[rows[sel], i]
        for aid, i in anchor_index.items():
            out[ids == aid] = self.anchor_positions[i]
        return out

    @property
    def true_range(self) -> FloatArray:
        """(N,) range from motion capture between the two ends, m."""
        diff = self.end_positions(self.from_id) - self.end_positions(self.to_id)
        return np.asarray(np.linalg.norm(diff, axis=1), dtype=np.float64)

    @property
    def error(self) -> FloatArray:
        """(N,) measured minus motion-capture range, m."""
        return self.measured - self.true_range

    @property
    def robot_robot(self) -> NDArray[np.bool_]:
        """(N,) True for a reading between two tags, False for a tag and an anchor."""
        tags = np.array(self.tag_ids)
        return np.isin(self.from_id, tags) & np.isin(self.to_id, tags)

    @property
    def kind(self) -> NDArray[np.str_]:
        """(N,) link kind of each reading, ``"robot_robot"`` or ``"robot_anchor"``."""
        return np.where(self.robot_robot, LINK_KINDS[0], LINK_KINDS[1])

    @property
    def link(self) -> IntArray:
        """(N,) an integer per unordered pair of ends (``100 min + max`` of the two ids)."""
        lo, hi = np.minimum(self.from_id, self.to_id), np.maximum(self.from_id, self.to_id)
        return np.asarray(100 * lo + hi, dtype=np.int64)


def _parse_vector(text: str, where: str, n: int) -> FloatArray:
    try:
        values = np.array(
            [float(v) for v in str(text).strip().strip("[]").replace(",", " ").split()]
        )
    except ValueError:
        raise FlightDataError(f"{where}: expected {n} numbers, got {text!r}") from None
    if values.shape != (n,):
        raise FlightDataError(f"{where}: expected {n} numbers, got {text!r}")
    return values


def _read_yaml(path: Path) -> dict[str, object]:
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise FlightDataError(f"{path}: not valid YAML ({exc.__class__.__name__})") from None
    if not isinstance(data, dict):
        raise FlightDataError(f"{path}: expected a mapping at the top level")
    return data


def _read_tags(path: Path) -> tuple[dict[int, str], dict[int, FloatArray]]:
    robots: dict[int, str] = {}
    arms: dict[int, FloatArray] = {}
    for robot, tags in _read_yaml(path).items():
        if not isinstance(tags, dict):
            raise FlightDataError(f"{path}: robot {robot!r} must map tag ids to lever arms")
        for tag, arm in tags.items():
            try:
                tid = int(tag)
            except ValueError:
                raise FlightDataError(f"{path}: tag id {tag!r} is not an integer") from None
            robots[tid] = str(robot)
            arms[tid] = _parse_vector(str(arm), f"{path}: lever arm of tag {tid}", 3)
    if not robots:
        raise FlightDataError(f"{path}: no tags")
    return robots, arms


def _read_anchors(path: Path, constellation: str) -> dict[int, FloatArray]:
    data = _read_yaml(path)
    if constellation not in data:
        raise FlightDataError(
            f"{path}: no anchor constellation {constellation!r}; it has {sorted(map(str, data))}"
        )
    group = data[constellation]
    if not isinstance(group, dict):
        raise FlightDataError(f"{path}: constellation {constellation!r} must map ids to positions")
    out = {}
    for aid, pos in group.items():
        out[int(aid)] = _parse_vector(str(pos), f"{path}: anchor {aid}", 3)
    return out


def _beside(csv_path: Path, name: str) -> Path:
    here = csv_path.parent / name
    return here if here.exists() else shipped_file(name)


def _number(row: dict[str, str], col: str, where: str) -> float:
    """A finite number from one cell."""
    try:
        value = float(row[col])
    except (TypeError, ValueError):
        raise FlightDataError(f"{where}: column {col} is not a number: {row[col]!r}") from None
    if not math.isfinite(value):
        raise FlightDataError(f"{where}: column {col} is not finite: {row[col]!r}")
    return value


def _ends(
    row: dict[str, str],
    where: str,
    tag_robot: dict[int, str],
    anchor_pos: dict[int, FloatArray],
) -> tuple[int, int]:
    """The two known, distinct ends of one reading, not both anchors."""
    out = []
    for col in ("from_id", "to_id"):
        try:
            end = int(float(row[col]))
        except (TypeError, ValueError):
            raise FlightDataError(f"{where}: {col} is not an id: {row[col]!r}") from None
        if end not in tag_robot and end not in anchor_pos:
            raise FlightDataError(
                f"{where}: unknown {col} {end} (tags {sorted(tag_robot)}, anchors "
                f"{sorted(anchor_pos)})"
            )
        out.append(end)
    if out[0] == out[1]:
        raise FlightDataError(f"{where}: from_id and to_id are both {out[0]}")
    if out[0] in anchor_pos and out[1] in anchor_pos:
        raise FlightDataError(f"{where}: a reading between two anchors ({out})")
    return out[0], out[1]


def _pose(row: dict[str, str], robot: str, where: str) -> tuple[FloatArray, FloatArray]:
    """A robot's position (3,) and non-zero quaternion (4,) from one row."""
    values = []
    for col, size in ((f"r_iw_a_{robot}", 3), (f"q_ai_{robot}", 4)):
        value = _parse_vector(row[col] or "", f"{where}: column {col}", size)
        if not np.all(np.isfinite(value)):
            raise FlightDataError(f"{where}: column {col} has NaN or inf: {row[col]!r}")
        values.append(value)
    if not np.linalg.norm(values[1]) > 1e-9:
        raise FlightDataError(f"{where}: column q_ai_{robot} is a zero quaternion")
    return values[0], values[1]


def load_flight(
    path: str | Path | None = None,
    *,
    tags: str | Path | None = None,
    anchors: str | Path | None = None,
    constellation: str = "0",
) -> FlightData:
    """Read a flight's range readings and compute the geometry behind each.

    Parameters
    ----------
    path : str or Path, optional
        The CSV (format in the module docstring). Default: the shipped MILUV segment.
    tags, anchors : str or Path, optional
        ``tags.yaml`` (each robot's tags and lever arms, m, body frame) and ``anchors.yaml``
        (anchor positions per constellation, m, world frame). Default: the files beside the
        CSV, else the shipped ones.
    constellation : str
        The anchor constellation the flight used (the shipped segment: ``"0"``).

    Returns
    -------
    FlightData

    Raises
    ------
    FlightDataError
        A missing column, an unknown tag or anchor id, a time before the previous row's, a
        missing or non-finite number in a pose or a range, a quaternion of zero norm, or a
        file with no readings; the message names the file, the row and the column.
    OSError
        A file cannot be read.

    Examples
    --------
    >>> f = load_flight()
    >>> round(float(np.median(np.abs(f.error[f.robot_robot]))), 3)
    0.061
    """
    csv_path = Path(path) if path is not None else shipped_file("flight_ranges.csv")
    tag_path = Path(tags) if tags is not None else _beside(csv_path, "tags.yaml")
    anchor_path = Path(anchors) if anchors is not None else _beside(csv_path, "anchors.yaml")
    tag_robot, arms = _read_tags(tag_path)
    anchor_pos = _read_anchors(anchor_path, str(constellation))
    clash = set(tag_robot) & set(anchor_pos)
    if clash:
        raise FlightDataError(f"ids {sorted(clash)} are both tags and anchors")
    robots = sorted(set(tag_robot.values()))
    with csv_path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        header = reader.fieldnames or []
        pose_cols = [c for r in robots for c in (f"r_iw_a_{r}", f"q_ai_{r}")]
        missing = [c for c in (*_REQUIRED, *pose_cols) if c not in header]
        if missing:
            raise FlightDataError(f"{csv_path}: missing column(s) {', '.join(missing)}")
        rows = list(reader)
    if not rows:
        raise FlightDataError(f"{csv_path}: no readings")
    n = len(rows)
    times, measured = np.empty(n), np.empty(n)
    extra = {c: np.full(n, np.nan) for c in _OPTIONAL}
    ends = np.empty((n, 2), dtype=np.int64)
    pos = np.empty((n, len(robots), 3))
    quat = np.empty((n, len(robots), 4))
    last = -math.inf
    for i, row in enumerate(rows):
        where = f"{csv_path}: row {i + 1}"
        t = _number(row, "timestamp", where)
        if t < last:
            raise FlightDataError(f"{where}: timestamp {t} s is before the previous row's {last} s")
        last = times[i] = t
        ends[i] = _ends(row, where, tag_robot, anchor_pos)
        measured[i] = _number(row, "range", where)
        for col in _OPTIONAL:
            if col in row and row[col] not in (None, ""):
                extra[col][i] = _number(row, col, where)
        for k, robot in enumerate(robots):
            pos[i, k], quat[i, k] = _pose(row, robot, where)
    tag_ids = tuple(sorted(tag_robot))
    tag_positions = np.empty((n, len(tag_ids), 3))
    for j, tid in enumerate(tag_ids):
        k = robots.index(tag_robot[tid])
        rot = Rotation.from_quat(quat[:, k])
        tag_positions[:, j] = pos[:, k] + rot.apply(arms[tid])
    anchor_ids = tuple(sorted(anchor_pos))
    return FlightData(
        source=str(csv_path),
        times=times,
        from_id=ends[:, 0].copy(),
        to_id=ends[:, 1].copy(),
        measured=measured,
        range_raw=extra["range_raw"],
        reported_std=extra["std"],
        tag_ids=tag_ids,
        tag_robot=tuple(tag_robot[t] for t in tag_ids),
        tag_positions=tag_positions,
        anchor_ids=anchor_ids,
        anchor_positions=np.array([anchor_pos[a] for a in anchor_ids]).reshape(-1, 3),
        constellation=str(constellation),
    )
