"""Hypothesis profiles.

``dev`` (default locally): moderate example counts. ``thorough``: many more examples, for
long local runs (``HYPOTHESIS_PROFILE=thorough python -m pytest``). When ``CI`` is set,
Hypothesis's own ``ci`` profile is used (derandomized, no deadline), unless
``HYPOTHESIS_PROFILE`` says otherwise.
"""

from __future__ import annotations

import os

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
