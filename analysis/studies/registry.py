"""Every study, by its command name: ``python -m analysis <name>``.

One entry per study (:class:`analysis.studies.study.Study`), in the order ``--help`` lists
them, as ``"module:attribute"`` so that a command imports only its own study. A new study is
one module and one line here.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from analysis.studies.study import Study

__all__ = ["STUDIES", "get_study", "load_study"]

STUDIES: dict[str, str] = {
    "reproduce": "analysis.studies.reproduce:STUDY",
    "scaling": "analysis.studies.scaling:STUDY",
    "curves": "analysis.studies.curves:STUDY",
    "predictors": "analysis.studies.predictor_study:STUDY",
    "mitigations": "analysis.studies.mitigations.run:STUDY",
    "gps-free": "analysis.studies.gps_free:STUDY",
    "authors-clock": "analysis.studies.authors_clock:STUDY",
    "realdata-flock": "analysis.studies.realdata_flock:STUDY",
    "predictor-diagnostics": "analysis.studies.predictor_diagnostics:STUDY",
    "shield-cost": "analysis.studies.shield_cost:STUDY",
    "large-flock": "analysis.studies.large_flock:STUDY",
    "shield-diagnostics": "analysis.studies.shield_diagnostics:STUDY",
    "speed-diagnostics": "analysis.studies.speed_diagnostics:STUDY",
    "stop-paths": "analysis.studies.stop_paths:STUDY",
    "vehicle-sets": "analysis.studies.vehicle_sets:STUDY",
    "shield-assumptions": "analysis.studies.shield_assumptions:STUDY",
    "shield-risk": "analysis.studies.shield_risk:STUDY",
    "packing": "analysis.studies.packing:STUDY",
    "predictor-honesty": "analysis.studies.predictor_honesty:STUDY",
    "shield-local": "analysis.studies.shield_local:STUDY",
}


def get_study(name: str) -> Study[Any]:
    """The study registered as ``name``.

    Raises
    ------
    KeyError
        For a name that is not registered (the message lists the names).
    """
    if name not in STUDIES:
        raise KeyError(f"unknown study {name!r}; known: {', '.join(STUDIES)}")
    study: Study[Any] = load_study(STUDIES[name])
    return study


def load_study(path: str) -> Any:
    """The object at ``"module:attribute"`` (the registry's lazy entries)."""
    module, _, attr = path.partition(":")
    return getattr(importlib.import_module(module), attr)
