"""Moved: the open-loop simulation engine is :mod:`analysis.engine.openloop_sim`; the old
names still resolve here, with a :class:`DeprecationWarning`."""

from __future__ import annotations

from ephemeral._deprecated import moved

__getattr__ = moved(
    __name__,
    {name: f"analysis.engine.openloop_sim:{name}"
     for name in ("OPENLOOP_BASELINES", "PREDICTORS", "BaselineParams", "OpenLoopResult",
                  "SceneParams", "Trajectories", "candidate_grid", "dr_error_mean",
                  "dr_error_std", "imu_row_errors", "make_scene", "run_openloop")},
)  # fmt: skip
