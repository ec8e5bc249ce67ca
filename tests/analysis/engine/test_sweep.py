"""Tests of analysis.engine.sweep: grid expansion, atomic resumable writes, failures, executors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ephemeral
from analysis.engine.sweep import expand_grid, load_results, point_key, run_sweep

ROOT = Path(__file__).resolve().parents[3]


def noisy_mean(overrides: dict, seed: int) -> dict:
    """A deterministic stochastic point: mean of Gaussian draws from the seed."""
    rng = np.random.default_rng(seed)
    x = rng.normal(overrides["mu"], overrides["sigma"], size=64)
    return {"mean": float(x.mean()), "first": float(x[0])}


def fails_on_negative(overrides: dict, seed: int) -> dict:
    if overrides["x"] < 0:
        raise ValueError(f"negative x {overrides['x']}")
    return {"y": overrides["x"] * 10 + seed}


def counting(overrides: dict, seed: int) -> dict:
    """Append the point to a log file (one line per call) and return a value."""
    with open(overrides["log"], "a") as fh:
        fh.write(f"{overrides['x']},{seed}\n")
    return {"y": overrides["x"] + seed}


def interrupting(overrides: dict, seed: int) -> dict:
    if overrides["x"] == 2 and seed == 1:
        raise KeyboardInterrupt
    return counting(overrides, seed)


def _calls(log: Path) -> list[tuple[int, int]]:
    if not log.exists():
        return []
    return [tuple(map(int, line.split(","))) for line in log.read_text().split()]


def test_expand_grid_order_and_count():
    pts = expand_grid({"a": [1, 2, 3], "b": ["x", "y"]}, [7, 8])
    assert len(pts) == 12
    assert [(p.overrides["a"], p.overrides["b"], p.seed) for p in pts[:4]] == [
        (1, "x", 7),
        (1, "x", 8),
        (1, "y", 7),
        (1, "y", 8),
    ]
    assert len({p.key for p in pts}) == 12


def test_point_key_stable_and_distinct():
    assert point_key({"a": 1, "b": [1, 2]}, 3) == point_key({"b": [1, 2], "a": 1}, 3)
    assert point_key({"a": 1}, 3) != point_key({"a": 1}, 4)
    assert point_key({"a": 1}, 3) != point_key({"a": 1.5}, 3)
    # the hash does not depend on the process (no PYTHONHASHSEED influence)
    code = "from analysis.engine.sweep import point_key; print(point_key({'a': 1, 'b': [1, 2]}, 3))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    )
    assert out.stdout.strip() == point_key({"a": 1, "b": [1, 2]}, 3)


@pytest.mark.parametrize(
    ("grid", "seeds", "exc", "match"),
    [
        ({"a": []}, [0], ValueError, "at least one value"),
        ({"a": 3}, [0], TypeError, "list or tuple"),
        ({"a": "abc"}, [0], TypeError, "list or tuple"),
        ({"a": [1, 1]}, [0], ValueError, "duplicate"),
        ({"a": [float("nan")]}, [0], ValueError, "JSON"),
        ({1: [1]}, [0], TypeError, "keys must be str"),
        ({"a": [1]}, [0, 0], ValueError, "distinct"),
        ({"a": [1]}, [], ValueError, "at least one seed"),
        ({"a": [1]}, [1.5], TypeError, "int"),
        ({"a": [1]}, [-1], ValueError, "non-negative"),
        ([("a", [1])], [0], TypeError, "mapping"),
    ],
)
def test_bad_input_rejected_before_any_write(tmp_path, grid, seeds, exc, match):
    out = tmp_path / "sweep"
    with pytest.raises(exc, match=match):
        run_sweep(noisy_mean, grid, seeds, out, executor="serial", progress=False)
    assert not out.exists()


def test_out_dir_is_a_file(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("not a directory")
    with pytest.raises(NotADirectoryError, match="directory"):
        run_sweep(noisy_mean, {"mu": [0.0], "sigma": [1.0]}, [0], f, executor="serial")
    assert f.read_text() == "not a directory"


@pytest.mark.parametrize(
    ("kwargs", "exc"),
    [
        ({"executor": "threads"}, ValueError),
        ({"executor": "serial", "scheduler": "tcp://127.0.0.1:1"}, ValueError),
        ({"workers": 0}, ValueError),
    ],
)
def test_bad_options(tmp_path, kwargs, exc):
    with pytest.raises(exc):
        run_sweep(noisy_mean, {"mu": [0.0], "sigma": [1.0]}, [0], tmp_path / "s", **kwargs)


def test_unpicklable_fn_rejected_for_parallel_executors(tmp_path):
    with pytest.raises(TypeError, match="picklable"):
        run_sweep(lambda o, s: {}, {}, [0], tmp_path / "s", executor="process", progress=False)
    assert not (tmp_path / "s").exists()


def test_records_provenance_and_manifest(tmp_path):
    res = run_sweep(
        noisy_mean, {"mu": [0.0, 1.0], "sigma": [0.5]}, [0, 1], tmp_path, executor="serial",
        progress=False,
    )
    assert (res.n_total, res.n_computed, res.n_skipped, res.n_failed) == (4, 4, 0, 0)
    files = sorted((tmp_path / "points").glob("*.json"))
    assert len(files) == 4
    assert not list((tmp_path / "points").glob("*.tmp"))
    for row in res.rows:
        assert (tmp_path / "points" / f"{point_key(row['overrides'], row['seed'])}.json").exists()
        prov = row["provenance"]
        assert prov["package_version"] == ephemeral.__version__
        assert prov["numpy"] == np.__version__
        assert prov["wall_time_s"] >= 0.0
        assert {"git_commit", "python", "timestamp"} <= set(prov)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["n_points"] == 4
    assert manifest["keys"] == [r["key"] for r in res.rows]
    # the value is the independent recomputation of the same draws
    rng = np.random.default_rng(1)
    expect = float(rng.normal(1.0, 0.5, size=64).mean())
    assert res.rows[3]["result"]["mean"] == expect
    assert load_results(tmp_path) == res.rows


def test_failure_recorded_and_rest_continues(tmp_path):
    res = run_sweep(
        fails_on_negative, {"x": [1, -2, 3]}, [0], tmp_path, executor="serial", progress=False
    )
    assert res.n_failed == 1 and not res.ok
    bad = [r for r in res.rows if r["status"] == "failed"]
    assert bad[0]["overrides"] == {"x": -2}
    assert bad[0]["error"]["type"] == "ValueError"
    assert "negative x -2" in bad[0]["error"]["message"]
    assert "fails_on_negative" in bad[0]["error"]["traceback"]
    assert [r["result"]["y"] for r in load_results(tmp_path, status="ok")] == [10, 30]


def test_failed_points_retried_only_on_request(tmp_path):
    log = tmp_path / "calls.log"
    grid = {"x": [1, 2], "log": [str(log)]}

    def count_then_fail(overrides: dict, seed: int) -> dict:
        counting(overrides, seed)
        if overrides["x"] == 2:
            raise RuntimeError("boom")
        return {"ok": True}

    run_sweep(count_then_fail, grid, [0], tmp_path / "s", executor="serial", progress=False)
    res = run_sweep(count_then_fail, grid, [0], tmp_path / "s", executor="serial", progress=False)
    assert res.n_computed == 0 and res.n_failed == 1
    assert _calls(log) == [(1, 0), (2, 0)]
    res = run_sweep(
        counting, grid, [0], tmp_path / "s", executor="serial", progress=False, retry_failed=True
    )
    assert res.n_computed == 1 and res.n_failed == 0
    assert _calls(log) == [(1, 0), (2, 0), (2, 0)]


def test_non_json_result_is_a_failure(tmp_path):
    res = run_sweep(
        lambda o, s: {"a": object()}, {}, [0], tmp_path, executor="serial", progress=False
    )
    assert res.rows[0]["status"] == "failed"
    assert res.rows[0]["error"]["type"] == "TypeError"


def test_keyboard_interrupt_keeps_finished_points(tmp_path):
    log = tmp_path / "calls.log"
    grid = {"x": [1, 2, 3], "log": [str(log)]}
    with pytest.raises(KeyboardInterrupt):
        run_sweep(interrupting, grid, [0, 1], tmp_path / "s", executor="serial", progress=False)
    assert _calls(log) == [(1, 0), (1, 1), (2, 0)]
    assert len(load_results(tmp_path / "s")) == 3
    res = run_sweep(counting, grid, [0, 1], tmp_path / "s", executor="serial", progress=False)
    assert (res.n_skipped, res.n_computed) == (3, 3)
    assert sorted(_calls(log)) == sorted((x, s) for x in (1, 2, 3) for s in (0, 1))


@pytest.mark.slow
def test_hard_kill_mid_sweep_then_resume(tmp_path):
    """A process killed by os._exit in the middle of a sweep loses no finished point."""
    log = tmp_path / "calls.log"
    out = tmp_path / "s"
    script = textwrap.dedent(
        f"""
        import os
        from analysis.engine.sweep import run_sweep

        def fn(overrides, seed):
            with open({str(log)!r}, "a") as fh:
                fh.write(f"{{overrides['x']}},{{seed}}\\n")
            if overrides["x"] == 3:
                os._exit(17)
            return {{"y": overrides["x"] + seed}}

        run_sweep(fn, {{"x": [1, 2, 3, 4], "log": [{str(log)!r}]}}, [0], {str(out)!r},
                  executor="serial", progress=False)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True)
    assert proc.returncode == 17
    assert _calls(log) == [(1, 0), (2, 0), (3, 0)]
    assert not list((out / "points").glob("*.tmp"))
    assert [r["overrides"]["x"] for r in load_results(out)] == [1, 2]
    res = run_sweep(counting, {"x": [1, 2, 3, 4], "log": [str(log)]}, [0], out,
                    executor="serial", progress=False)
    assert (res.n_skipped, res.n_computed) == (2, 2)
    assert _calls(log) == [(1, 0), (2, 0), (3, 0), (3, 0), (4, 0)]
    assert [r["result"]["y"] for r in res.rows] == [1, 2, 3, 4]


def test_torn_record_is_recomputed(tmp_path):
    """A truncated file (written by something else) is not taken as a finished point."""
    grid = {"mu": [0.0], "sigma": [1.0]}
    res = run_sweep(noisy_mean, grid, [0], tmp_path, executor="serial", progress=False)
    f = tmp_path / "points" / f"{res.rows[0]['key']}.json"
    good = json.loads(f.read_text())
    f.write_text(f.read_text()[:20])
    res2 = run_sweep(noisy_mean, grid, [0], tmp_path, executor="serial", progress=False)
    assert res2.n_computed == 1
    assert res2.rows[0]["result"] == good["result"]


def _results(rows: list[dict]) -> list[tuple]:
    return [(r["key"], r["status"], json.dumps(r.get("result"), sort_keys=True)) for r in rows]


def test_executors_agree(tmp_path):
    """Serial, process pool and Dask give identical rows for the same seeds."""
    from dask.distributed import LocalCluster

    grid = {"mu": [0.0, 2.0], "sigma": [0.1, 1.0]}
    seeds = [0, 5, 11]
    serial = run_sweep(noisy_mean, grid, seeds, tmp_path / "serial", executor="serial",
                       progress=False)
    process = run_sweep(noisy_mean, grid, seeds, tmp_path / "process", executor="process",
                        workers=2, progress=False)
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        dask = run_sweep(noisy_mean, grid, seeds, tmp_path / "dask", executor="dask",
                         scheduler=cluster.scheduler_address, progress=False)
    assert serial.n_computed == process.n_computed == dask.n_computed == 12
    assert _results(serial.rows) == _results(process.rows) == _results(dask.rows)


def test_dask_sweep_tracks_its_futures_on_its_own_clients_loop(tmp_path, monkeypatch):
    """Inside another client's ``with`` block (here closed, as it stays the context's current
    client), the sweep's futures are tracked on the loop of the client that owns them. On any
    other loop, a future that is lost after it finished (a killed worker) is waited on from two
    loops, which raises "bound to a different event loop"."""
    import dask.distributed as dd
    from dask.distributed import LocalCluster

    tracked: list[tuple[Any, Any]] = []
    real = dd.as_completed

    def spy(futures: Any, *args: Any, **kwargs: Any) -> Any:
        ac = real(futures, *args, **kwargs)
        tracked.append((ac.loop, next(iter(futures)).client.loop))
        return ac

    monkeypatch.setattr(dd, "as_completed", spy)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                      host="127.0.0.1", dashboard_address=None) as cluster, \
            dd.Client(cluster) as other:  # fmt: skip
        other.close()
        address = cluster.scheduler_address
        res = run_sweep(noisy_mean, {"mu": [0.0], "sigma": [1.0]}, [0, 1], tmp_path,
                        executor="dask", scheduler=address, progress=False)  # fmt: skip
    assert res.n_computed == 2
    assert len(tracked) == 1
    tracker_loop, owner_loop = tracked[0]
    assert tracker_loop is owner_loop
    assert tracker_loop is not other.loop


def test_process_executor_records_failures(tmp_path):
    res = run_sweep(fails_on_negative, {"x": [-1, 2]}, [0, 1], tmp_path, executor="process",
                    workers=2, progress=False)
    assert [r["status"] for r in res.rows] == ["failed", "failed", "ok", "ok"]
    assert [r["result"]["y"] for r in res.rows[2:]] == [20, 21]


def test_progress_bar_on_stderr(tmp_path, capsys):
    run_sweep(noisy_mean, {"mu": [0.0], "sigma": [1.0]}, [0, 1], tmp_path, executor="serial")
    captured = capsys.readouterr()
    assert "2/2" in captured.err
    assert captured.out == ""


def test_load_results_missing_dir(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_results(tmp_path / "nothing")


def test_dask_missing_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(ImportError, match=r"\[dist\]"):
        run_sweep(noisy_mean, {"mu": [0.0], "sigma": [1.0]}, [0], tmp_path, executor="dask",
                  progress=False)
    assert os.listdir(tmp_path / "points") == []


def test_keyboard_interrupt_in_a_worker_process_then_resume(tmp_path):
    """An interrupt raised in a pool worker stops the sweep; finished points survive."""
    log = tmp_path / "calls.log"
    grid = {"x": [1, 2, 3], "log": [str(log)]}
    with pytest.raises(KeyboardInterrupt):
        run_sweep(interrupting, grid, [0, 1], tmp_path / "s", executor="process", workers=1,
                  progress=False)
    finished = {(r["overrides"]["x"], r["seed"]) for r in load_results(tmp_path / "s")}
    assert (2, 1) not in finished
    assert finished <= set(_calls(log))
    before = len(_calls(log))
    res = run_sweep(counting, grid, [0, 1], tmp_path / "s", executor="serial", progress=False)
    assert res.n_skipped == len(finished) and res.n_computed == 6 - len(finished)
    assert len(_calls(log)) == before + res.n_computed
    assert res.ok


# --- orphans --------------------------------------------------------------------------------

_SLOW_POINT = '''
import os, pathlib, time

def slow(overrides, seed):
    pathlib.Path(os.environ["SWEEP_MARKS"], f"started-{os.getpid()}").touch()
    time.sleep(600)
    return {"seed": seed}
'''

_SWEEP_SCRIPT = '''
import os
from analysis.engine.sweep import run_sweep
from slowpoint import slow
run_sweep(slow, {}, [0, 1, 2, 3], os.environ["SWEEP_OUT"], executor="process", workers=2,
          progress=False)
'''


def _group_alive(pgid: int) -> list[int]:
    """Pids of the processes of group ``pgid`` that are not zombies (Linux /proc)."""
    alive = []
    for stat_file in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat_file.read_text()
        except OSError:
            continue
        # fields after the parenthesised command: state, ppid, pgrp, ...
        fields = text[text.rindex(")") + 2 :].split()
        if int(fields[2]) == pgid and fields[0] != "Z":
            alive.append(int(stat_file.parent.name))
    return alive


def _poll(condition: Callable[[], bool], bound: float) -> bool:
    """Wait for ``condition`` up to ``bound`` seconds (generous; not a timing assertion)."""
    end = time.monotonic() + bound
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.1)
    return condition()


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_sigkill_of_the_parent_leaves_no_pool_worker(tmp_path: Path) -> None:
    (tmp_path / "slowpoint.py").write_text(_SLOW_POINT)
    marks = tmp_path / "marks"
    marks.mkdir()
    root = Path(__file__).resolve().parents[3]
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(tmp_path), str(root)]),
        "SWEEP_MARKS": str(marks),
        "SWEEP_OUT": str(tmp_path / "sweep"),
    }
    proc = subprocess.Popen([sys.executable, "-c", _SWEEP_SCRIPT], env=env,
                            start_new_session=True)
    pgid = proc.pid
    try:
        assert _poll(lambda: len(list(marks.iterdir())) == 2, 120.0), "workers never started"
        workers = [int(p.name.split("-")[1]) for p in marks.iterdir()]
        assert set(workers) <= set(_group_alive(pgid))  # the test can see them
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert _poll(lambda: not _group_alive(pgid), 30.0), _group_alive(pgid)
    finally:
        for pid in _group_alive(pgid):
            os.kill(pid, signal.SIGKILL)


def _reject(name: str) -> float:
    raise ValueError(f"non-standard JSON constant {name}")


def _non_finite(overrides, seed):
    return {"inf": float("inf"), "nan": float("nan"), "x": 1.5}


def test_point_files_are_strict_json_and_follow_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        res = run_sweep(_non_finite, {}, [0], tmp_path / "s", executor="serial", progress=False)
    finally:
        os.umask(old)
    assert res.ok and res.rows[0]["result"] == {"inf": None, "nan": None, "x": 1.5}
    files = [tmp_path / "s" / "manifest.json", *(tmp_path / "s" / "points").iterdir()]
    for f in files:
        json.loads(f.read_text(), parse_constant=_reject)
        assert f.stat().st_mode & 0o777 == 0o644, f
    assert (tmp_path / "s" / "points").stat().st_mode & 0o777 == 0o755
