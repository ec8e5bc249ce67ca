"""Hypothesis profiles.

``dev`` (default locally): moderate example counts. ``thorough``: many more examples, for
long local runs (``HYPOTHESIS_PROFILE=thorough python -m pytest``). When ``CI`` is set,
Hypothesis's own ``ci`` profile is used (derandomized, no deadline), unless
``HYPOTHESIS_PROFILE`` says otherwise.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("dev", max_examples=60, deadline=None)
settings.register_profile(
    "thorough",
    max_examples=2000,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)

_profile = os.environ.get("HYPOTHESIS_PROFILE")
if _profile is None:
    _profile = "ci" if os.environ.get("CI") else "dev"
settings.load_profile(_profile)


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernels() -> None:
    """Compile the numba kernels once, before the first test, by a tiny closed-loop run.

    Without it the first test that reaches a kernel pays its compile time (tens of seconds
    on a cold cache) and looks slow for a reason that is not its own.
    """
    from configs import sim_config

    from analysis.engine.loop import simulate

    tiny = {
        "flock.n_drones": 2,
        "timing.duration": 0.3,
        "timing.hover_time": 0.1,
        "odometry.source": "imu",
    }
    simulate(sim_config(tiny), seeds=[0])
