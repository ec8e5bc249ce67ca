"""Experiments: closed-loop flock simulation, scenarios, sweeps, curves, reports and the
command line (``python -m analysis --help``).

Importing this package registers the predictors only the experiments use (``ekf-static``,
:mod:`analysis.engine.predictors`) in :data:`ephemeral.predictors.REGISTRY`, so that every
name the scenario files and the studies may use is there before any of them is read.
"""

from analysis.engine import predictors as _predictors  # noqa: F401 - registers ekf-static
from ephemeral import __version__

__all__: list[str] = ["__version__"]
