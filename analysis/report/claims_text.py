"""The seed's claims judged on summary rows, in plain words: one line per claim, holds or fails
and why.

The claims (seed Secs. 3.5 and 5.2, Fig. 5), each judged on the samples after the switch-on:

``no collision``
    The minimum pairwise distance (Eq. 22) never falls below dist_thr (Eq. 23).
``violations brief``
    The seed's own, weaker statement: dist_thr "is only violated for very short moments";
    read as every violation lasting less than tau (``metrics.tau``).
``flock forms``
    The radius (Eq. 24) comes below radius_thr (Eq. 25) at some time.
``compact``
    After the settling window (``metrics.settle_window``) the radius stays below radius_thr.
``holds target``
    The flock centroid stays within r_tar of the target for the last t_hold seconds
    (``metrics.r_tar``, ``metrics.t_hold``, at most the run's ``duration``; the STL
    specification ``target_holding``).

Everything here is a pure function of the rows of ``summary.json``
(:func:`analysis.studies.reproduce.summary_rows`); the thresholds are read from the row
(``settle_window``, ``tau``, ``r_tar``, ``t_hold``) or, for rows written before those keys
existed, from the row's ``config``; a threshold found in neither is left out of the reason.

Examples
--------
>>> row = {"scenario": "aerial-a", "n_drones": 5, "seed": 1, "dist_thr": 0.28,
...        "radius_thr": 2.0, "min_distance": 0.41, "dist_ok_fraction": 1.0,
...        "longest_violation": 0.0, "settle_time": 3.5, "radius_ok_fraction": 1.0,
...        "max_radius_settled": 1.6, "centroid_target_error": 0.3, "settle_window": 20.0,
...        "tau": 1.0, "r_tar": 1.0, "t_hold": 10.0,
...        "robustness": {"target_holding": 0.6, "bounded_violation_time": 1.0}}
>>> print("\\n".join(run_lines(row)))
aerial-a, 5 drones, seed 1:
  no collision: holds (min distance 0.41 m >= dist_thr 0.28 m)
  violations brief: holds (never below dist_thr 0.28 m)
  flock forms: holds (radius below radius_thr 2.00 m from t = 3.50 s)
  compact: holds (max radius 1.60 m <= radius_thr 2.00 m after the 20 s settling window)
  holds target: holds (centroid within r_tar 1.00 m over the last 10 s; 0.30 m off at the end)
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "CLAIMS",
    "STATUSES",
    "Verdict",
    "format_verdict",
    "judge_run",
    "overview_lines",
    "run_label",
    "run_lines",
]

CLAIMS = ("no collision", "violations brief", "flock forms", "compact", "holds target")
"""The claims, in the order they are printed."""

STATUSES = ("holds", "fails", "not judged")
"""The possible outcomes of a claim on one run."""

Row = Mapping[str, Any]


@dataclass(frozen=True)
class Verdict:
    """The outcome of one claim on one run.

    Attributes
    ----------
    claim : str
        One of :data:`CLAIMS`.
    status : str
        One of :data:`STATUSES`.
    reason : str
        The numbers behind the status, in words.
    """

    claim: str
    status: str
    reason: str

    def __post_init__(self) -> None:
        if self.claim not in CLAIMS:
            raise ValueError(f"claim must be one of {CLAIMS}, got {self.claim!r}")
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")


def format_verdict(verdict: Verdict) -> str:
    """``"claim: status (reason)"``.

    Examples
    --------
    >>> format_verdict(Verdict("compact", "fails", "max radius 3.10 m > radius_thr 2.00 m"))
    'compact: fails (max radius 3.10 m > radius_thr 2.00 m)'
    """
    return f"{verdict.claim}: {verdict.status} ({verdict.reason})"


def _threshold(row: Row, key: str) -> float | None:
    """A metrics threshold from the row, else from its config, else None."""
    value = row.get(key)
    if value is None:
        value = (row.get("config") or {}).get("metrics", {}).get(key)
    return None if value is None else float(value)


def _m(value: float) -> str:
    return f"{value:.2f} m"


def _s(value: float) -> str:
    """Seconds: whole numbers as such, else two decimals (one from 10 s on)."""
    if float(value).is_integer():
        return f"{value:g} s"
    return f"{value:.1f} s" if abs(value) >= 10.0 else f"{value:.2f} s"


def _no_collision(row: Row) -> Verdict:
    dmin, thr = float(row["min_distance"]), float(row["dist_thr"])
    if dmin >= thr:
        return Verdict("no collision", "holds", f"min distance {_m(dmin)} >= dist_thr {_m(thr)}")
    below = 100.0 * (1.0 - float(row["dist_ok_fraction"]))
    return Verdict(
        "no collision",
        "fails",
        f"min distance {_m(dmin)} < dist_thr {_m(thr)}; below it {below:.1f} % of the time",
    )


def _violations_brief(row: Row) -> Verdict:
    longest, thr = float(row["longest_violation"]), float(row["dist_thr"])
    tau = _threshold(row, "tau")
    if longest == 0.0 and float(row["min_distance"]) >= thr:
        return Verdict("violations brief", "holds", f"never below dist_thr {_m(thr)}")
    if tau is None:
        margin = (row.get("robustness") or {}).get("bounded_violation_time")
        if margin is None:
            return Verdict("violations brief", "not judged", "no tau in the row or its config")
        status = "holds" if float(margin) > 0 else "fails"
        return Verdict("violations brief", status, f"longest violation {_s(longest)}")
    if longest < tau:
        reason = f"longest violation {_s(longest)} < tau {_s(tau)}"
        return Verdict("violations brief", "holds", reason)
    return Verdict("violations brief", "fails", f"longest violation {_s(longest)} >= tau {_s(tau)}")


def _flock_forms(row: Row) -> Verdict:
    thr = float(row["radius_thr"])
    settle = row.get("settle_time")
    if settle is None:
        return Verdict("flock forms", "fails", f"radius never below radius_thr {_m(thr)}")
    return Verdict(
        "flock forms", "holds", f"radius below radius_thr {_m(thr)} from t = {_s(float(settle))}"
    )


def _compact(row: Row) -> Verdict:
    thr = float(row["radius_thr"])
    window = _threshold(row, "settle_window")
    after = "after the settling window" if window is None else (
        f"after the {_s(window)} settling window"
    )
    rmax, ok = row.get("max_radius_settled"), row.get("radius_ok_fraction")
    if rmax is None or ok is None:
        return Verdict("compact", "not judged", f"the run ends before the end of the settling "
                       f"window{'' if window is None else f' ({_s(window)})'}")
    if float(rmax) <= thr:
        return Verdict("compact", "holds", f"max radius {_m(float(rmax))} <= radius_thr "
                       f"{_m(thr)} {after}")
    return Verdict(
        "compact",
        "fails",
        f"max radius {_m(float(rmax))} > radius_thr {_m(thr)} {after}; within it "
        f"{100.0 * float(ok):.1f} % of the time",
    )


def _holds_target(row: Row) -> Verdict:
    margin = (row.get("robustness") or {}).get("target_holding")
    end = float(row["centroid_target_error"])
    r_tar, t_hold = _threshold(row, "r_tar"), _threshold(row, "t_hold")
    duration = row.get("duration")
    if t_hold is not None and duration is not None:
        t_hold = min(t_hold, float(duration))  # as the robustness is evaluated
    within = "within r_tar" if r_tar is None else f"within r_tar {_m(r_tar)}"
    last = "at the end" if t_hold is None else f"over the last {_s(t_hold)}"
    if margin is None:
        return Verdict("holds target", "not judged", f"no target-holding robustness; "
                       f"centroid {_m(end)} from the target at the end")
    if float(margin) > 0.0:
        return Verdict("holds target", "holds", f"centroid {within} {last}; {_m(end)} off at "
                       "the end")
    return Verdict("holds target", "fails", f"centroid not {within} {last}; {_m(end)} off at "
                   "the end")


_JUDGES: tuple[Callable[[Row], Verdict], ...] = (
    _no_collision,
    _violations_brief,
    _flock_forms,
    _compact,
    _holds_target,
)


def judge_run(row: Row) -> list[Verdict]:
    """Every claim of :data:`CLAIMS` judged on one summary row, in that order.

    Parameters
    ----------
    row : mapping
        One row of ``summary.json``'s ``runs``.

    Returns
    -------
    list of Verdict
        A run with a crash (``n_crashed`` > 0) fails every claim; one with a contact
        (``n_contacts`` > 0) fails "no collision" and "violations brief".

    Raises
    ------
    KeyError
        If the row lacks a key every judgement needs (``min_distance``, ``dist_thr``,
        ``dist_ok_fraction``, ``longest_violation``, ``radius_thr``,
        ``centroid_target_error``).
    """
    verdicts = [judge(row) for judge in _JUDGES]
    crashed = int(row.get("n_crashed") or 0)
    contacts = int(row.get("n_contacts") or 0)
    if crashed:  # a drone on the ground fails every claim of the seed
        when = ", ".join(_s(float(t)) for _, t in (row.get("crash_times") or [])[:3])
        why = f"{crashed} drone(s) crashed into the ground" + (f" (at {when})" if when else "")
        return [Verdict(v.claim, "fails", why) for v in verdicts]
    if contacts:  # drones that touched collided, however briefly
        first = row.get("first_contact_time")
        why = f"{contacts} contact(s) closer than 2 r_drone" + (
            f", first at {_s(float(first))}" if first is not None else ""
        )
        return [
            Verdict(v.claim, "fails", why) if v.claim in ("no collision", "violations brief")
            else v
            for v in verdicts
        ]
    return verdicts


def run_label(row: Row) -> str:
    """``"aerial-a, 5 drones, seed 1"``.

    Examples
    --------
    >>> run_label({"scenario": "maritime", "n_drones": 5, "seed": 2})
    'maritime, 5 drones, seed 2'
    """
    scenario = row.get("scenario", "run")
    return f"{scenario}, {row['n_drones']} drones, seed {row['seed']}"


def run_lines(row: Row) -> list[str]:
    """A heading naming the run, then one indented line per claim (:func:`format_verdict`)."""
    return [f"{run_label(row)}:", *(f"  {format_verdict(v)}" for v in judge_run(row))]


def _short(row: Row) -> str:
    return f"{row.get('scenario', 'run')} n{row['n_drones']} seed {row['seed']}"


def overview_lines(rows: Sequence[Row], *, max_listed: int = 3) -> list[str]:
    """The claims over many runs: per claim a headline, then the runs where it fails and why.

    Each claim gets one headline, ``"claim: holds in H of N runs[, fails in F][, U not
    judged]"``, followed by one indented line per failing run (at most ``max_listed``; the
    rest are counted in a last line).

    Parameters
    ----------
    rows : sequence of mapping
        Rows of ``summary.json``'s ``runs`` (at least one).
    max_listed : int
        At most this many failing runs are named per claim.

    Returns
    -------
    list of str

    Raises
    ------
    ValueError
        If ``rows`` is empty or ``max_listed`` < 1.

    Examples
    --------
    >>> base = {"scenario": "a", "n_drones": 5, "dist_thr": 0.28, "radius_thr": 2.0,
    ...         "dist_ok_fraction": 1.0, "longest_violation": 0.0, "settle_time": 1.0,
    ...         "radius_ok_fraction": 1.0, "max_radius_settled": 1.0,
    ...         "centroid_target_error": 0.2, "robustness": {"target_holding": 0.5}}
    >>> rows = [{**base, "seed": 1, "min_distance": 0.5},
    ...         {**base, "seed": 2, "min_distance": 0.2, "dist_ok_fraction": 0.99}]
    >>> print("\\n".join(overview_lines(rows)[:3]))
    no collision: holds in 1 of 2 runs, fails in 1
      a n5 seed 2: min distance 0.20 m < dist_thr 0.28 m; below it 1.0 % of the time
    violations brief: holds in 1 of 2 runs, 1 not judged
    """
    if not rows:
        raise ValueError("overview_lines needs at least one row")
    if max_listed < 1:
        raise ValueError(f"max_listed must be >= 1, got {max_listed}")
    verdicts = [judge_run(row) for row in rows]
    lines = []
    for k, claim in enumerate(CLAIMS):
        outcomes = [(row, v[k]) for row, v in zip(rows, verdicts, strict=True)]
        held = sum(v.status == "holds" for _, v in outcomes)
        failed = [(row, v) for row, v in outcomes if v.status == "fails"]
        unjudged = len(outcomes) - held - len(failed)
        head = f"{claim}: holds in {held} of {len(rows)} runs"
        if failed:
            head += f", fails in {len(failed)}"
        if unjudged:
            head += f", {unjudged} not judged"
        lines.append(head)
        lines.extend(f"  {_short(row)}: {v.reason}" for row, v in failed[:max_listed])
        if len(failed) > max_listed:
            lines.append(f"  and {len(failed) - max_listed} more")
    return lines
