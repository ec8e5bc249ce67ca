"""A closed-loop ``curves`` sweep on a Dask cluster of two worker processes (loopback): a worker
killed mid-run and the sweep's own process killed mid-run; the resumed sweep loses and
duplicates nothing, and its results are those of a serial sweep of the same points."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from dask.distributed import Client, LocalCluster

from analysis.engine.sweep import expand_grid, run_sweep
from analysis.studies.curves import closed_loop_point

GRID = {
    "flock.n_drones": [3, 4],
    "timing.duration": [1.5],
    "timing.hover_time": [0.3],
    "range.sigma": [0.05],
    "metrics.settle_window": [1.0],
}
SEEDS = list(range(6))
DRIVER = """
import sys
from analysis.engine.sweep import run_sweep
from analysis.studies.curves import closed_loop_point
grid = {grid!r}
run_sweep(closed_loop_point, grid, {seeds!r}, sys.argv[1], executor="dask",
          scheduler=sys.argv[2], progress=False)
"""
DEADLINE = 300.0  # s: a guard against a hung cluster, not part of any assertion


def _files(out: Path) -> set[str]:
    points = out / "points"
    return {p.stem for p in points.glob("*.json")} if points.is_dir() else set()


def _wait_for(out: Path, count: int, proc: subprocess.Popen[bytes] | None = None) -> None:
    start = time.monotonic()
    while len(_files(out)) < count:
        assert proc is None or proc.poll() is None, "the sweep ended before it was interrupted"
        assert time.monotonic() - start < DEADLINE, "no progress on the cluster"
        time.sleep(0.02)


def _comparable(rows: list[dict]) -> list[tuple]:
    """Key, status and result without the run's wall time (the only non-deterministic field)."""
    out = []
    for row in rows:
        result = {k: v for k, v in row["result"].items() if k != "wall_seconds"}
        out.append((row["key"], row["status"], json.dumps(result, sort_keys=True)))
    return out


@pytest.mark.slow
def test_killed_worker_and_killed_sweep_resume_without_loss_or_duplicates(tmp_path):
    keys = {p.key for p in expand_grid(GRID, SEEDS)}
    total = len(keys)
    serial = run_sweep(closed_loop_point, GRID, SEEDS, tmp_path / "serial", executor="serial",
                       progress=False)  # fmt: skip
    out = tmp_path / "dask"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as client:  # fmt: skip
        workers = client.run(os.getpid)
        assert len(workers) == 2
        driver = subprocess.Popen(  # the sweep in its own process, to be killed mid-run
            [sys.executable, "-c", DRIVER.format(grid=GRID, seeds=SEEDS), str(out),
             cluster.scheduler_address], env=env,
        )  # fmt: skip
        try:
            _wait_for(out, 1, driver)
            os.kill(next(iter(workers.values())), signal.SIGKILL)  # a worker dies mid-run
            _wait_for(out, 3, driver)
            driver.send_signal(signal.SIGKILL)  # then the sweep's process
        finally:
            driver.wait()
        done_before = _files(out)
        assert 3 <= len(done_before) < total
        client.wait_for_workers(2, timeout=DEADLINE)  # the nanny restarted the killed worker
        workers = client.run(os.getpid)
        # run_sweep makes its own client. This one is closed, yet it stays the current client
        # of this `with` block: the resumed sweep must still track its futures on its own
        # client's loop (a worker killed after a point finished has it waited on again)
        client.close()

        def kill_again() -> None:  # a worker dies in the resumed sweep too
            _wait_for(out, len(done_before) + 1)
            os.kill(next(iter(workers.values())), signal.SIGKILL)

        killer = threading.Thread(target=kill_again, daemon=True)
        killer.start()
        resumed = run_sweep(closed_loop_point, GRID, SEEDS, out, executor="dask",
                            scheduler=cluster.scheduler_address, progress=False)  # fmt: skip
        killer.join(timeout=DEADLINE)
    assert resumed.n_computed == total - len(done_before)  # nothing done twice
    assert resumed.n_skipped == len(done_before)
    assert _files(out) == keys  # one file per point, none lost, none extra
    assert all(row["status"] == "ok" for row in resumed.rows)
    assert _comparable(resumed.rows) == _comparable(serial.rows)
