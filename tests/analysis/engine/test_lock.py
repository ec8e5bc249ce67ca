"""Tests of analysis.engine.lock: the version lock and the BLAS kernels a result records."""

from __future__ import annotations

import hashlib
import re
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

import analysis.engine.lock as lock
from analysis.engine.sweep import provenance

ROOT = Path(__file__).resolve().parents[3]


def _requirement_name(req: str) -> str:
    name = re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*", req)
    assert name is not None, req
    return re.sub(r"[-_.]+", "-", name.group(0)).lower()


def test_the_lock_pins_every_dependency_the_project_declares() -> None:
    """Every core and dev requirement of pyproject.toml has exactly one pin in the lock."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    declared = {_requirement_name(r) for r in project["dependencies"]}
    declared |= {_requirement_name(r) for r in project["optional-dependencies"]["dev"]}
    pins = lock.lock_pins(ROOT / lock.LOCK_FILE)
    assert declared <= set(pins), sorted(declared - set(pins))
    assert all(re.fullmatch(r"[0-9][0-9A-Za-z.+!-]*", v) for v in pins.values())


def test_lock_pins_rejects_a_line_that_is_not_a_pin(tmp_path: Path) -> None:
    path = tmp_path / "c.txt"
    path.write_text("numpy==2.4.6\nscipy>=1.11\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"c.txt:2: expected a 'name==version' pin"):
        lock.lock_pins(path)


def test_lock_status_names_each_package_off_the_lock(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    numpy_version = metadata.version("numpy")
    text = f"numpy=={numpy_version}\nPyTest==0.0.1\nno-such-package-xyz==1.0\n"
    path = tmp_path / "constraints.txt"
    path.write_text(text, encoding="utf-8")
    monkeypatch.setattr(lock, "lock_path", lambda: path)
    lock.lock_status.cache_clear()
    try:
        status = lock.lock_status()
    finally:
        lock.lock_status.cache_clear()
    assert status["lock_sha256"] == hashlib.sha256(text.encode()).hexdigest()
    assert status["lock_matches"] is False
    assert status["lock_mismatches"] == {
        "pytest": [metadata.version("pytest"), "0.0.1"],
        "no-such-package-xyz": [None, "1.0"],
    }


def test_provenance_records_the_libraries_the_lock_and_the_blas_kernels() -> None:
    prov = provenance()
    for key in ("numpy", "scipy", "numba", "blas", "lock_sha256", "lock_matches"):
        assert key in prov
    assert prov["scipy"] == metadata.version("scipy")
    assert prov["lock_sha256"] == hashlib.sha256((ROOT / lock.LOCK_FILE).read_bytes()).hexdigest()
    assert prov["blas"], "numpy's BLAS was not found"
    assert all(set(lib) >= {"internal_api", "architecture"} for lib in prov["blas"])


def test_blas_entries_do_not_depend_on_the_order_of_loading(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """numpy and scipy may each bring a BLAS; which loads first depends on the imports."""
    import threadpoolctl

    real = threadpoolctl.threadpool_info()
    monkeypatch.setattr(threadpoolctl, "threadpool_info", lambda: list(real))
    forward = lock.blas_info()
    monkeypatch.setattr(threadpoolctl, "threadpool_info", lambda: list(reversed(real)))
    backward = lock.blas_info()
    assert forward == backward
    assert len(forward) == sum(lib.get("user_api") == "blas" for lib in real)
