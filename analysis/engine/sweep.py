"""Resumable parameter sweeps: a grid of config overrides times seeds.

A sweep point is one ``(overrides, seed)`` pair. Points are enumerated in a deterministic
order (the Cartesian product of the grid in the order its keys were given, each value list
in its given order, seeds innermost). Every finished point is written at once, atomically,
to its own JSON file ``points/<key>.json`` where ``key`` is a stable hash of the point, so

* an interrupted sweep (Ctrl-C, kill, a crashed machine) loses nothing already written,
* re-running the same call skips every point that has a file and computes only the rest,
* a point whose function raises is recorded with status ``"failed"`` and its error, the
  other points go on; it is retried on a later run only with ``retry_failed=True``.

Three executors run the points: ``"serial"`` (in this process), ``"process"`` (a local
:class:`concurrent.futures.ProcessPoolExecutor`, the default) and ``"dask"`` (a Dask
distributed cluster, optional extra ``dist``). Results are written by the calling process,
so a remote Dask cluster needs no shared file system. The function must be a module-level
callable (so that it pickles) and deterministic in ``(overrides, seed)``; then the rows are
identical whatever the executor. Workers of the process pool exit on their own within a
fraction of a second when the sweep's process dies, even by SIGKILL (no orphans left waiting
on a pipe).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import itertools
import json
import os
import pickle
import platform
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from analysis.engine.io import file_mode, strict_json
from analysis.engine.progress import WARMUP_FORMAT, rate_from_here

__all__ = [
    "SweepPoint",
    "SweepResult",
    "code_tag",
    "count_cached",
    "expand_grid",
    "load_results",
    "point_key",
    "provenance",
    "run_points",
    "run_sweep",
    "source_files",
]

PointFn = Callable[[dict[str, Any], int], Mapping[str, Any]]
EXECUTORS = ("serial", "process", "dask")
_POINTS_DIR = "points"
_MANIFEST = "manifest.json"


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep.

    Attributes
    ----------
    overrides
        Config overrides of this point, key -> JSON-able value.
    seed
        Seed handed to the point function.
    key
        Stable hash of ``(overrides, seed)``, the file stem of the point's record.
    """

    overrides: dict[str, Any]
    seed: int
    key: str


@dataclass(frozen=True)
class SweepResult:
    """Outcome of :func:`run_sweep`.

    Attributes
    ----------
    out_dir
        Directory holding ``manifest.json`` and ``points/``.
    n_total
        Number of points of the sweep.
    n_computed
        Points computed by this call (successful or failed).
    n_skipped
        Points found already finished and not recomputed.
    n_failed
        Points whose record has status ``"failed"`` after this call.
    rows
        One record per point in sweep order (see :func:`load_results` for the fields).
    """

    out_dir: Path
    n_total: int
    n_computed: int
    n_skipped: int
    n_failed: int
    rows: list[dict[str, Any]] = field(repr=False)

    @property
    def ok(self) -> bool:
        """True when every point finished without error."""
        return self.n_failed == 0


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def point_key(overrides: Mapping[str, Any], seed: int) -> str:
    """Stable hash naming the point ``(overrides, seed)``.

    The hash is the first 20 hex digits of SHA-256 of the canonical JSON of the point (keys
    sorted), so it does not depend on the order of the overrides nor on the process.

    Examples
    --------
    >>> point_key({"a": 1, "b": 2}, 0) == point_key({"b": 2, "a": 1}, 0)
    True
    """
    text = _canonical({"overrides": dict(overrides), "seed": int(seed)})
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _check_grid(grid: Mapping[str, Sequence[Any]]) -> None:
    if not isinstance(grid, Mapping):
        raise TypeError(f"grid must be a mapping key -> list of values, got {type(grid).__name__}")
    for name, values in grid.items():
        if not isinstance(name, str):
            raise TypeError(f"grid keys must be str, got {name!r}")
        if not isinstance(values, list | tuple):
            raise TypeError(
                f"grid[{name!r}] must be a list or tuple of values, got {type(values).__name__}"
            )
        if len(values) == 0:
            raise ValueError(f"grid[{name!r}] must hold at least one value, got an empty list")
        try:
            canon = [_canonical(v) for v in values]
        except (TypeError, ValueError) as exc:
            raise ValueError(f"grid[{name!r}] values must be finite JSON values: {exc}") from exc
        if len(set(canon)) != len(canon):
            raise ValueError(f"grid[{name!r}] holds duplicate values: {list(values)!r}")


def _check_seeds(seeds: Sequence[int]) -> list[int]:
    if isinstance(seeds, str | bytes) or not isinstance(seeds, Sequence):
        raise TypeError(f"seeds must be a sequence of int, got {type(seeds).__name__}")
    if len(seeds) == 0:
        raise ValueError("seeds must hold at least one seed, got an empty sequence")
    out = []
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int | np.integer):
            raise TypeError(f"seeds must be int, got {s!r}")
        if s < 0:
            raise ValueError(f"seeds must be non-negative, got {s}")
        out.append(int(s))
    if len(set(out)) != len(out):
        raise ValueError(f"seeds must be distinct, got duplicates in {out}")
    return out


def expand_grid(grid: Mapping[str, Sequence[Any]], seeds: Sequence[int]) -> list[SweepPoint]:
    """All points of a sweep, in deterministic order.

    Parameters
    ----------
    grid
        Key -> list (or tuple) of values; the sweep is the Cartesian product. An empty
        mapping gives one point with no overrides per seed.
    seeds
        Distinct non-negative integer seeds; the innermost loop.

    Returns
    -------
    list of SweepPoint
        ``len = prod(len(v) for v in grid.values()) * len(seeds)``.

    Raises
    ------
    TypeError
        If ``grid`` is not a mapping of str to list/tuple, or a seed is not an int.
    ValueError
        If a value list is empty, holds duplicates or non-JSON values, or the seeds are
        empty, negative or repeated.

    Examples
    --------
    >>> [(p.overrides, p.seed) for p in expand_grid({"n": [5, 9]}, [0, 1])]
    [({'n': 5}, 0), ({'n': 5}, 1), ({'n': 9}, 0), ({'n': 9}, 1)]
    """
    _check_grid(grid)
    seed_list = _check_seeds(seeds)
    names = list(grid)
    points = []
    for combo in itertools.product(*(list(grid[n]) for n in names)):
        overrides = dict(zip(names, combo, strict=True))
        for s in seed_list:
            points.append(SweepPoint(overrides, s, point_key(overrides, s)))
    return points


def _git_commit() -> str | None:
    """The checkout's commit, or None. The bound only guards against a hung git: the mitigation
    study names its sweep folder after the commit, so a slow machine must not change it."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and commit else None


def provenance() -> dict[str, Any]:
    """Where a result came from: package version, git commit, libraries, lock, time.

    Returns
    -------
    dict
        ``package_version`` (from the installed ``ephemeral-flocking`` metadata, or None),
        ``git_commit`` (None outside a repository or before the first commit),
        ``python``, ``numpy``, ``scipy``, ``numba``, ``platform``, ``blas`` (the BLAS
        libraries and the kernels they chose, :func:`analysis.engine.lock.blas_info`), the
        lock (``lock_sha256``, ``lock_matches``, ``lock_mismatches``:
        :func:`analysis.engine.lock.lock_status`) and ``timestamp`` (UTC, ISO 8601).
    """
    from importlib import metadata

    import scipy

    from analysis.engine.lock import blas_info, lock_status

    try:
        version: str | None = metadata.version("ephemeral-flocking")
    except metadata.PackageNotFoundError:
        version = None
    try:
        numba_version: str | None = metadata.version("numba")
    except metadata.PackageNotFoundError:
        numba_version = None
    return {
        "package_version": version,
        "git_commit": _git_commit(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba_version,
        "platform": platform.platform(),
        "blas": blas_info(),
        **lock_status(),
        "timestamp": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


def _call_point(fn: PointFn, overrides: dict[str, Any], seed: int) -> dict[str, Any]:
    """Run one point and return its record body; exceptions become a failed record.

    Runs in the worker. Only :class:`Exception` is caught: ``KeyboardInterrupt`` and
    ``SystemExit`` stop the sweep.
    """
    start = time.perf_counter()
    try:
        result = fn(dict(overrides), seed)
        if not isinstance(result, Mapping):
            raise TypeError(f"the point function must return a dict, got {type(result).__name__}")
        result = strict_json(dict(result))  # non-finite numbers are stored as null
        _canonical(result)
    except Exception as exc:
        return {
            "status": "failed",
            "error": {
                "type": type(exc).__name__,
                "message": str(exc),
                "traceback": traceback.format_exc(),
            },
            "wall_time_s": time.perf_counter() - start,
        }
    return {"status": "ok", "result": result, "wall_time_s": time.perf_counter() - start}


def _write_json_atomic(path: Path, payload: Mapping[str, Any]) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(payload, fh, indent=1, sort_keys=True, allow_nan=False)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, file_mode())  # mkstemp makes 0600; follow the umask like open() does
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _read_record(path: Path) -> dict[str, Any] | None:
    try:
        with path.open() as fh:
            record: dict[str, Any] = json.load(fh)
    except (OSError, json.JSONDecodeError):
        return None
    return record


def _prepare_out_dir(out_dir: str | os.PathLike[str]) -> Path:
    path = Path(out_dir)
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(f"out_dir must be a directory, found a file: {path}")
    (path / _POINTS_DIR).mkdir(parents=True, exist_ok=True)
    return path


def _iter_dask(
    fn: PointFn, todo: list[SweepPoint], scheduler: Any, workers: int | None
) -> Iterator[tuple[SweepPoint, dict[str, Any]]]:
    import importlib

    try:
        # imported as a plain module object: Dask ships no type hints
        dd: Any = importlib.import_module("dask.distributed")
    except ImportError as exc:
        raise ImportError(
            "executor='dask' needs Dask distributed: pip install 'ephemeral-flocking[dist]'"
        ) from exc
    cluster = None
    if scheduler is None:
        cluster = dd.LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1)
        scheduler = cluster
    client = dd.Client(scheduler)
    try:
        futures = {
            client.submit(_call_point, fn, p.overrides, p.seed, pure=False, key=f"point-{p.key}"): p
            for p in todo
        }
        try:
            # on this client's loop: as_completed would otherwise take the context's current
            # client, which may be another one (even a closed one) inside a `with Client(...)`
            for fut in dd.as_completed(futures, loop=client.loop):
                yield futures[fut], fut.result()
        finally:
            client.cancel(list(futures))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _parent_gone(parent_pid: int, first_ppid: int) -> bool:
    """True once the sweep's process has exited (this worker was re-parented, or it is gone)."""
    if os.getppid() != first_ppid:
        return True
    try:
        os.kill(parent_pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # a process of another user now has that id
        return True
    return False


def _exit_with_parent(parent_pid: int, interval: float = 0.2) -> None:
    """Pool-worker initializer: end this worker soon after the sweep's process dies.

    A worker of :class:`~concurrent.futures.ProcessPoolExecutor` otherwise waits for work on
    a pipe that it holds open itself, for ever, when its parent is killed (SIGKILL, the
    out-of-memory killer) and cannot shut the pool down. A daemon thread checks every
    ``interval`` seconds whether the parent is still there and calls :func:`os._exit` when it
    is not, whatever the worker is doing (a point in progress is lost; it has not been
    written and the next run computes it again).
    """
    first_ppid = os.getppid()

    def watch() -> None:
        while not _parent_gone(parent_pid, first_ppid):
            time.sleep(interval)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _iter_process(
    fn: PointFn, todo: list[SweepPoint], workers: int | None
) -> Iterator[tuple[SweepPoint, dict[str, Any]]]:
    with ProcessPoolExecutor(
        max_workers=workers or os.cpu_count() or 1,
        initializer=_exit_with_parent,
        initargs=(os.getpid(),),
    ) as pool:
        pending: dict[Future[dict[str, Any]], SweepPoint] = {
            pool.submit(_call_point, fn, p.overrides, p.seed): p for p in todo
        }
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield pending.pop(fut), fut.result()
        finally:
            for fut in pending:
                fut.cancel()


def run_sweep(
    fn: PointFn,
    grid: Mapping[str, Sequence[Any]],
    seeds: Sequence[int],
    out_dir: str | os.PathLike[str],
    *,
    executor: str = "process",
    scheduler: Any = None,
    workers: int | None = None,
    progress: bool = True,
    retry_failed: bool = False,
) -> SweepResult:
    """Run ``fn`` on every point of ``grid x seeds``, resumably, writing one file per point.

    Parameters
    ----------
    fn
        Module-level function ``fn(overrides: dict, seed: int) -> dict`` of JSON-able results
        (NaN and infinities are stored as null: strict JSON has no such numbers). It must be
        deterministic in its arguments for results to match across executors.
    grid
        Key -> list of override values; the sweep is their Cartesian product (see
        :func:`expand_grid`).
    seeds
        Distinct non-negative integer seeds.
    out_dir
        Directory of the sweep (created if missing). Holds ``manifest.json`` and
        ``points/<key>.json``.
    executor
        ``"serial"``, ``"process"`` (default; :class:`~concurrent.futures.ProcessPoolExecutor`)
        or ``"dask"``.
    scheduler
        Dask only: a scheduler address (``"tcp://HOST:PORT"``) or a cluster object, passed to
        ``dask.distributed.Client``. None starts a local cluster with ``workers`` workers.
    workers
        Number of worker processes (process / local Dask); None means ``os.cpu_count()``.
    progress
        Show a tqdm bar (points done / total, ETA) on stderr.
    retry_failed
        Recompute points whose record says ``"failed"``; by default they are kept as they are.

    Returns
    -------
    SweepResult
        Counts and the rows in sweep order.

    Raises
    ------
    TypeError, ValueError
        Bad grid or seeds (see :func:`expand_grid`), unknown executor, ``workers < 1``, a
        ``scheduler`` given with a non-Dask executor, or (TypeError) an ``fn`` that does not
        pickle with a parallel executor.
    NotADirectoryError
        If ``out_dir`` exists and is a file.
    ImportError
        ``executor="dask"`` without Dask distributed installed (extra ``dist``).

    Notes
    -----
    A point whose function raises an :class:`Exception` is recorded as failed (error type,
    message, traceback) and the sweep continues. ``KeyboardInterrupt`` stops the sweep:
    the points finished so far are already on disk and the next call resumes from there.

    Examples
    --------
    >>> import tempfile
    >>> def square(overrides, seed):
    ...     return {"y": overrides["x"] ** 2 + seed}
    >>> with tempfile.TemporaryDirectory() as d:
    ...     res = run_sweep(square, {"x": [1, 2]}, [0], d, executor="serial", progress=False)
    ...     [row["result"]["y"] for row in res.rows]
    [1, 4]
    """
    points = expand_grid(grid, seeds)
    header = {"grid": {k: list(v) for k, v in grid.items()}, "seeds": [int(s) for s in seeds]}
    return _run_points(fn, points, out_dir, header, executor=executor, scheduler=scheduler,
                       workers=workers, progress=progress, retry_failed=retry_failed)


def run_points(
    fn: PointFn,
    points: Sequence[SweepPoint],
    out_dir: str | os.PathLike[str],
    *,
    executor: str = "process",
    scheduler: Any = None,
    workers: int | None = None,
    progress: bool = True,
    retry_failed: bool = False,
) -> SweepResult:
    """:func:`run_sweep` on a list of points instead of a grid (a study's cases).

    The points are ``SweepPoint(overrides, seed, point_key(overrides, seed))``, in the order
    the records are returned; their keys must be distinct. Everything else is as
    :func:`run_sweep`: resumable, one file per point, the same executors.

    Raises
    ------
    ValueError
        Two points share a key, or a key is not :func:`point_key` of its point.
    """
    keys = [p.key for p in points]
    if len(set(keys)) != len(keys):
        raise ValueError("the points of a sweep must be distinct (two share a key)")
    for p in points:
        if p.key != point_key(p.overrides, p.seed):
            raise ValueError(f"point key {p.key} is not point_key of its overrides and seed")
    return _run_points(fn, list(points), out_dir, {}, executor=executor, scheduler=scheduler,
                       workers=workers, progress=progress, retry_failed=retry_failed)


def count_cached(points: Sequence[SweepPoint], out_dir: str | os.PathLike[str]) -> int:
    """How many of ``points`` already have a record in the sweep folder ``out_dir``.

    A rerun of :func:`run_points` (or :func:`run_sweep`) on the same folder reuses exactly
    these (failed points included, unless ``retry_failed``). Reads only; a missing folder
    counts 0.
    """
    points_dir = Path(out_dir) / _POINTS_DIR
    return sum(_read_record(points_dir / f"{p.key}.json") is not None for p in points)


def _write_record(
    points_dir: Path, p: SweepPoint, body: dict[str, Any], prov: dict[str, Any]
) -> None:
    """One finished point's record, ``<key>.json``, written atomically."""
    record = {
        "key": p.key,
        "overrides": p.overrides,
        "seed": p.seed,
        **body,
        "provenance": {
            **prov,
            "timestamp": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        },
    }
    record["provenance"]["wall_time_s"] = record.pop("wall_time_s")
    _write_json_atomic(points_dir / f"{p.key}.json", record)


def _run_points(
    fn: PointFn,
    points: list[SweepPoint],
    out_dir: str | os.PathLike[str],
    header: dict[str, Any],
    *,
    executor: str,
    scheduler: Any,
    workers: int | None,
    progress: bool,
    retry_failed: bool,
) -> SweepResult:
    """The body of :func:`run_sweep` and :func:`run_points`: ``header`` opens the manifest."""
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    if scheduler is not None and executor != "dask":
        raise ValueError(f"scheduler is only used with executor='dask', got executor={executor!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)):
        raise TypeError(f"workers must be an int or None, got {workers!r}")
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if not callable(fn):
        raise TypeError(f"fn must be callable, got {type(fn).__name__}")
    if executor != "serial":
        try:
            pickle.dumps(fn)
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise TypeError(
                f"fn must be picklable (a module-level function) for executor={executor!r}: {exc}"
            ) from exc
    path = _prepare_out_dir(out_dir)
    points_dir = path / _POINTS_DIR

    prov = provenance()
    _write_json_atomic(
        path / _MANIFEST,
        {
            **header,
            "n_points": len(points),
            "keys": [p.key for p in points],
            "function": f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', '?')}",
            "executor": executor,
            "provenance": prov,
        },
    )

    todo: list[SweepPoint] = []
    for p in points:
        record = _read_record(points_dir / f"{p.key}.json")
        if record is None or (retry_failed and record.get("status") == "failed"):
            todo.append(p)
    n_skipped = len(points) - len(todo)

    if executor == "serial":
        stream: Iterator[tuple[SweepPoint, dict[str, Any]]] = (
            (p, _call_point(fn, p.overrides, p.seed)) for p in todo
        )
    elif executor == "process":
        stream = _iter_process(fn, todo, workers) if todo else iter(())
    else:
        stream = _iter_dask(fn, todo, scheduler, workers) if todo else iter(())

    n_computed = 0
    with tqdm(
        total=len(points),
        initial=n_skipped,
        desc="sweep",
        unit="pt",
        file=sys.stderr,
        disable=not progress,
        bar_format=WARMUP_FORMAT,
    ) as bar:
        # each worker's first point compiles the kernels on a first run: no ETA until then
        parallel = 1 if executor == "serial" else (workers or os.cpu_count() or 1)
        warm_at = min(len(todo), parallel)
        for p, body in stream:
            _write_record(points_dir, p, body, prov)
            n_computed += 1
            bar.update(1)
            if n_computed == warm_at:
                rate_from_here(bar)

    rows = [r for p in points if (r := _read_record(points_dir / f"{p.key}.json")) is not None]
    n_failed = sum(r.get("status") == "failed" for r in rows)
    return SweepResult(path, len(points), n_computed, n_skipped, n_failed, rows)


def load_results(
    out_dir: str | os.PathLike[str], *, status: str | None = None
) -> list[dict[str, Any]]:
    """Read the records of a sweep directory.

    Parameters
    ----------
    out_dir
        A directory written by :func:`run_sweep`.
    status
        Keep only records with this status (``"ok"`` or ``"failed"``); None keeps all.

    Returns
    -------
    list of dict
        One record per point: ``key``, ``overrides``, ``seed``, ``status``, ``result``
        (status ``"ok"``) or ``error`` (``type``, ``message``, ``traceback``), and
        ``provenance`` (versions, commit, timestamp, ``wall_time_s``). Points listed in the
        manifest come first in sweep order, then any other point files sorted by key.

    Raises
    ------
    FileNotFoundError
        If ``out_dir`` holds no sweep (no ``points/`` directory).

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = run_sweep(lambda o, s: {"s": s}, {}, [0, 1], d, executor="serial", progress=False)
    ...     [row["seed"] for row in load_results(d)]
    [0, 1]
    """
    path = Path(out_dir)
    points_dir = path / _POINTS_DIR
    if not points_dir.is_dir():
        raise FileNotFoundError(f"no sweep in {path}: missing {points_dir}")
    order: list[str] = []
    manifest = _read_record(path / _MANIFEST)
    if manifest is not None:
        order = list(manifest.get("keys", []))
    rank = {k: i for i, k in enumerate(order)}
    files = sorted(points_dir.glob("*.json"), key=lambda f: (rank.get(f.stem, len(rank)), f.stem))
    rows = [r for f in files if (r := _read_record(f)) is not None]
    if status is not None:
        rows = [r for r in rows if r.get("status") == status]
    return rows


#: The folder that holds the packages ``ephemeral``, ``dynamics`` and ``analysis`` (the
#: repository, or site-packages for an installed copy): this file is analysis/engine/sweep.py.
_SOURCE_ROOT = Path(__file__).resolve().parents[2]


def source_files() -> list[Path]:
    """The files :func:`code_tag` hashes, sorted: every ``*.py`` of ``ephemeral/``,
    ``dynamics/`` and ``analysis/`` and every scenario file ``analysis/scenarios/*.toml``."""
    root = _SOURCE_ROOT
    files = [p for pkg in ("ephemeral", "dynamics", "analysis") for p in (root / pkg).rglob("*.py")]
    files += list((root / "analysis" / "scenarios").glob("*.toml"))
    return sorted(files)


def code_tag() -> str:
    """Hash of the source that a study's result depends on: 10 hex digits.

    SHA-256 over the path and content of every file of :func:`source_files`, in sorted
    order, uncommitted edits included. It is the one cache key of the studies: a resumable
    sweep lives in a folder named after it, so a resumed study reuses only results computed
    by the same code (the point key covers the parameters and the seed, not the code).

    Examples
    --------
    >>> len(code_tag())
    10
    """
    digest = hashlib.sha256()
    for path in source_files():
        digest.update(str(path.relative_to(_SOURCE_ROOT)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:10]
