"""Property suites of the toolkit as a library: strategies, conformance checks and reports.

Point the checks at your own predictor (anything implementing
:class:`ephemeral.predictors.Predictor`) or decision rule (an
:class:`ephemeral.agent.AgentPolicy`) and get the verdicts and counterexamples the toolkit's
own code gets::

    from ephemeral.testing import assert_conforms, check_predictor
    assert_conforms(check_predictor(lambda n_agents, n_channels: MyPredictor(...)))

Modules
-------
:mod:`ephemeral.testing.strategies`
    Hypothesis strategies for scenes, moves, M/P states, noise and parameter records.
:mod:`ephemeral.testing.predictor_checks`
    ``check_linear_exactness``, ``check_rotation_invariance``, ``check_channel_permutation``,
    ``check_rejects_bad_input``, ``check_accepts_missing_ranges``,
    ``check_covariance_consistency`` (fixed seed) and ``check_predictor`` (all).
:mod:`ephemeral.testing.policy_checks`
    The seed's Section 4.2 steps and the symmetries of the decision; ``check_policy`` (all).
:mod:`ephemeral.testing.report`
    :class:`ConformanceReport`, :class:`SuiteReport`, :func:`assert_conforms`.
:mod:`ephemeral.testing.pytest_suites`
    :class:`PredictorConformance` and :class:`PolicyConformance`, test classes to subclass in
    a user's test file, and :func:`register_profiles`.

Hypothesis is an optional dependency: ``pip install "ephemeral-flocking[testing]"``.
"""

from __future__ import annotations

try:
    import hypothesis  # noqa: F401
except ImportError as exc:  # pragma: no cover - exercised with a monkeypatched import
    raise ImportError(
        "ephemeral.testing needs Hypothesis, an optional dependency of the toolkit: "
        'pip install "ephemeral-flocking[testing]"'
    ) from exc

from ephemeral.testing import strategies
from ephemeral.testing._runner import PropertyViolation, format_arguments, run_search
from ephemeral.testing.policy_checks import (
    CUBE_GROUP,
    PolicyGeometry,
    approach_outcome,
    check_approach_moving_neighbour,
    check_approach_static_neighbour,
    check_closes_in_above_equilibrium,
    check_cube_symmetry,
    check_neighbour_permutation,
    check_non_dispersion,
    check_opens_up_below_equilibrium,
    check_policy,
    check_separation_barrier,
)
from ephemeral.testing.predictor_checks import (
    BAD_INPUTS,
    PredictorFactory,
    check_accepts_missing_ranges,
    check_channel_permutation,
    check_covariance_consistency,
    check_linear_exactness,
    check_predictor,
    check_rejects_bad_input,
    check_rotation_invariance,
    feed_moves,
)
from ephemeral.testing.pytest_suites import (
    PolicyConformance,
    PredictorConformance,
    register_profiles,
)
from ephemeral.testing.report import (
    VERDICTS,
    ConformanceError,
    ConformanceReport,
    SuiteReport,
    assert_conforms,
)

__all__ = [
    "BAD_INPUTS",
    "CUBE_GROUP",
    "VERDICTS",
    "ConformanceError",
    "ConformanceReport",
    "PolicyConformance",
    "PolicyGeometry",
    "PredictorConformance",
    "PredictorFactory",
    "PropertyViolation",
    "SuiteReport",
    "approach_outcome",
    "assert_conforms",
    "check_accepts_missing_ranges",
    "check_approach_moving_neighbour",
    "check_approach_static_neighbour",
    "check_channel_permutation",
    "check_closes_in_above_equilibrium",
    "check_covariance_consistency",
    "check_cube_symmetry",
    "check_linear_exactness",
    "check_neighbour_permutation",
    "check_non_dispersion",
    "check_opens_up_below_equilibrium",
    "check_policy",
    "check_predictor",
    "check_rejects_bad_input",
    "check_rotation_invariance",
    "check_separation_barrier",
    "feed_moves",
    "format_arguments",
    "register_profiles",
    "run_search",
    "strategies",
]
