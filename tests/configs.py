"""Configurations for tests: a scenario (or the defaults) with some keys overridden.

Importable from every test module, fixture and helper (pytest puts this folder on
``sys.path`` for ``tests/conftest.py``). Scenario files are read once per test run.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache
from typing import Any

from analysis.engine.config import SimConfig, apply_overrides, load_scenario

__all__ = ["scenario", "sim_config"]


@cache
def scenario(name: str) -> SimConfig:
    """The shipped scenario ``name`` (frozen, so one copy serves every test)."""
    return load_scenario(name)


def sim_config(overrides: Mapping[str, Any] | None = None, name: str | None = None) -> SimConfig:
    """``overrides`` (``section.key`` -> value) applied to scenario ``name``, or to the
    defaults (:class:`SimConfig`) when ``name`` is None."""
    base = SimConfig() if name is None else scenario(name)
    return apply_overrides(base, dict(overrides or {}))
