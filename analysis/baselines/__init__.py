"""Open-loop baselines of range changes, compared with the seed's M/P estimator.

Every predictor answers the same question as :func:`ephemeral.estimator.predict`: for
candidate displacements ``U`` (C, 3) of each agent (odometry frame, metres), what change of
each of the K ranges (metres) follows? The answer has shape (B, C, K) and is NaN where the
predictor does not know yet.

Recursive least squares (:class:`RLSPredictor`, :mod:`ephemeral.predictors.rls`, re-exported
here) keeps every recent window of the M/P idea; the predictors a user may fly, RLS and the
constant-velocity filters, are in :mod:`ephemeral.predictors`.

Range-only relative localisation (:class:`RangeEKF`, :class:`FilterpyRangeBank`)
    One filter per (agent, channel) whose state is the relative position of the neighbour,
    ``x = p_neighbour - p_self`` (odometry frame of the agent, metres). Static-neighbour model
    with process noise: own displacement ``du`` moves the state by ``-du``; a range reading is
    ``|x| + noise``. The predicted change for a candidate ``q`` is ``|x - q| - |x|`` (the agent
    moves by ``q``, so the relative position becomes ``x - q``).

The filterpy versions (``filterpy.kalman.ExtendedKalmanFilter`` and
``UnscentedKalmanFilter``) are object-per-filter: :class:`FilterpyRangeBank` loops over the
B x K filters in Python. That is acceptable for a baseline used in small open-loop and
consistency experiments, and it is kept out of any simulation hot path; the vectorised
:class:`RangeEKF` implements the same equations (Joseph-form update, as filterpy) batched
over all filters and is tested to agree with filterpy.
"""

from analysis.baselines.range_filters import (
    FilterpyRangeBank,
    RangeEKF,
    RangeFilterParams,
    ekf_predict,
    ekf_update,
    range_only_predict,
    trilaterate,
)
from ephemeral.predictors.common import candidates_per_agent
from ephemeral.predictors.rls import (
    RLSParams,
    RLSPredictor,
    RLSState,
    rls_init,
    rls_is_ready,
    rls_observe,
    rls_predict,
    rls_update,
)

__all__ = [
    "FilterpyRangeBank",
    "RLSParams",
    "RLSPredictor",
    "RLSState",
    "RangeEKF",
    "RangeFilterParams",
    "candidates_per_agent",
    "ekf_predict",
    "ekf_update",
    "range_only_predict",
    "rls_init",
    "rls_is_ready",
    "rls_observe",
    "rls_predict",
    "rls_update",
    "trilaterate",
]
