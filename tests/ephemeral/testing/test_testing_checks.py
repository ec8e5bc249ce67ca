"""ephemeral.testing: the checks catch broken predictors and policies, and report what to replay.

The subjects here are deliberately broken variants of the toolkit's own classes; each test
states which property a given defect must violate.
"""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import Phase, settings

from ephemeral.agent import AgentPolicy
from ephemeral.decision.costs import CostModel
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors import MPPredictor
from ephemeral.testing import (
    ConformanceError,
    assert_conforms,
    check_accepts_missing_ranges,
    check_approach_static_neighbour,
    check_channel_permutation,
    check_closes_in_above_equilibrium,
    check_covariance_consistency,
    check_linear_exactness,
    check_non_dispersion,
    check_opens_up_below_equilibrium,
    check_policy,
    check_predictor,
    check_rejects_bad_input,
    check_rotation_invariance,
)
from ephemeral.testing.strategies import Scene

PARAMS = EstimatorParams(replacement="paper", det_min=0.0)
#: The seed's rules the checks are stated for: its estimator, the authors' weights with the
#: ramp floor, the random exploration sign (the other rules at AgentPolicy's defaults).
SEED_RULES = AgentPolicy(estimator=EstimatorParams(), cost=CostModel(), explore_sign="random")
SEARCH = settings(max_examples=100, derandomize=False)  # seeds below make it reproducible


class IgnoresLastChannel:
    """The M/P estimator with a defect: it predicts no change for its last channel."""

    def __init__(self, n_agents: int, n_channels: int) -> None:
        self._mp = MPPredictor(n_agents, n_channels, PARAMS)

    n_agents = property(lambda self: self._mp.n_agents)
    n_channels = property(lambda self: self._mp.n_channels)
    ready = property(lambda self: self._mp.ready)

    def observe(self, t, ranges, du) -> None:
        self._mp.observe(t, ranges, du)

    def predict(self, candidates):
        out = self._mp.predict(candidates).copy()
        out[..., -1] = 0.0
        return out


class TakesAbsoluteRanges(IgnoresLastChannel):
    """Defect: silently takes |range|, so a negative range is accepted, not rejected."""

    def observe(self, t, ranges, du) -> None:
        self._mp.observe(t, np.abs(np.asarray(ranges, dtype=float)), du)

    def predict(self, candidates):
        return self._mp.predict(candidates)


class CountsRejectedCalls(TakesAbsoluteRanges):
    """Defect: a rejected call still advances an internal clock that shifts the predictions."""

    def __init__(self, n_agents: int, n_channels: int) -> None:
        super().__init__(n_agents, n_channels)
        self._calls = 0

    def observe(self, t, ranges, du) -> None:
        self._calls += 1
        self._mp.observe(t, ranges, du)

    def predict(self, candidates):
        return self._mp.predict(candidates) + 1e-3 * self._calls


class DropsNaN(TakesAbsoluteRanges):
    """Defect: treats a missing (NaN) range as an error."""

    def observe(self, t, ranges, du) -> None:
        if np.isnan(np.asarray(ranges, dtype=float)).any():
            raise ValueError("ranges must be finite")
        self._mp.observe(t, ranges, du)


class ScaledVariance(MPPredictor):
    """The M/P predictor whose stated variance is off by a constant factor."""

    factor = 1.0

    def predict_variance(self, candidates):
        return self.factor * super().predict_variance(candidates)


def _one_channel(counterexample: str) -> bool:
    found = re.search(r"c=\[([^\]]*)\]", counterexample)
    return found is not None and "," not in found.group(1)


def test_a_predictor_that_ignores_a_channel_fails_linear_exactness_on_one_channel() -> None:
    report = check_linear_exactness(IgnoresLastChannel, settings=SEARCH, seed=0)
    assert report.verdict == "fail"
    assert report.property == "linear_exactness" and report.subject == "IgnoresLastChannel"
    assert report.counterexample is not None
    assert _one_channel(report.counterexample)  # shrunk to the smallest flock: one channel
    assert "channel 0" in report.message
    assert report.seed == 0
    assert report.reproduce is not None and report.reproduce.startswith("@reproduce_failure(")


@pytest.mark.slow
def test_a_predictor_that_ignores_a_channel_fails_permutation_and_the_suite() -> None:
    report = check_channel_permutation(IgnoresLastChannel, settings=SEARCH, seed=1)
    assert report.verdict == "fail"
    suite = check_predictor(IgnoresLastChannel, settings=settings(SEARCH, max_examples=30),
                            seed=2)
    assert not suite.passed
    failed = {r.property for r in suite.failures}
    assert {"linear_exactness", "channel_permutation"} <= failed
    # the defect is channel-wise: frame and input handling are untouched
    assert suite["rotation_invariance"].passed and suite["rejects_bad_input"].passed
    with pytest.raises(ConformanceError, match="linear_exactness") as info:
        assert_conforms(suite)
    assert info.value.report is suite
    assert "counterexample:" in str(info.value)


def test_the_same_seed_gives_the_same_counterexample() -> None:
    first = check_linear_exactness(IgnoresLastChannel, settings=SEARCH, seed=11)
    second = check_linear_exactness(IgnoresLastChannel, settings=SEARCH, seed=11)
    assert first.verdict == second.verdict == "fail"
    assert first.counterexample == second.counterexample
    assert first.reproduce == second.reproduce


def test_accepting_a_negative_range_is_caught() -> None:
    report = check_rejects_bad_input(TakesAbsoluteRanges, settings=SEARCH, seed=3)
    assert report.verdict == "fail"
    assert "range_negative" in report.message and "accepted" in report.message


class IgnoresTime(MPPredictor):
    """Defect: never looks at ``t`` (it feeds its own tick clock), so a NaN time and a time
    that goes backwards are accepted; every other bad input is the M/P predictor's to reject."""

    def __init__(self, n_agents: int, n_channels: int) -> None:
        super().__init__(n_agents, n_channels, PARAMS)
        self._tick = 0

    def observe(self, t, ranges, du) -> None:
        super().observe(0.1 * self._tick, ranges, du)
        self._tick += 1  # only after an accepted call


def _rules_named(message: str) -> set[str]:
    from ephemeral.testing.predictor_checks import BAD_INPUTS

    return {line.split(":", 1)[0] for line in message.splitlines()} & set(BAD_INPUTS)


def test_every_broken_bad_input_rule_is_named_in_one_run() -> None:
    """A predictor that ignores the time breaks two rules: one run names both, and only
    them (the suite used to stop at the first, t_nan, then t_backwards on the next run)."""
    report = check_rejects_bad_input(IgnoresTime, settings=SEARCH, seed=8)
    assert report.verdict == "fail"
    assert report.message.startswith("2 of 8 bad inputs mishandled:")
    assert _rules_named(report.message) == {"t_nan", "t_backwards"}
    assert "t_nan: observe accepted it (t=nan" in report.message
    with pytest.raises(ConformanceError) as info:
        assert_conforms(report)
    assert info.value.failures == (report,)
    assert "t_nan:" in str(info.value) and "t_backwards:" in str(info.value)


def test_a_predictor_breaking_several_rules_gets_all_of_them() -> None:
    class Careless(IgnoresTime):
        """Also takes |range| (range_negative accepted)."""

        def observe(self, t, ranges, du) -> None:
            super().observe(t, np.abs(np.asarray(ranges, dtype=float)), du)

    report = check_rejects_bad_input(Careless, settings=SEARCH, seed=9)
    assert _rules_named(report.message) == {"t_nan", "t_backwards", "range_negative"}


def test_the_protocol_documents_every_rule_the_suite_checks() -> None:
    """Every bad input the suite feeds and every property it reports (names taken from a
    run of the suite, not from the docstring) is written in the Predictor protocol."""
    from ephemeral.predictors import Predictor
    from ephemeral.testing.predictor_checks import BAD_INPUTS

    class WithVariance(MPPredictor):
        pass

    suite = check_predictor(lambda b, k: WithVariance(b, k, EstimatorParams(), sigma_range=0.01),
                            rng=np.random.default_rng(0), settings=settings(max_examples=2),
                            seed=0)  # fmt: skip
    doc = Predictor.__doc__ or ""
    assert len(BAD_INPUTS) == 8 and len(suite) == 6
    for name in (*BAD_INPUTS, *(r.property for r in suite)):
        assert f"``{name}``" in doc, name
    assert "ValueError" in doc and "ShapeError" in doc


def test_a_rejected_call_that_changes_the_predictor_is_caught() -> None:
    report = check_rejects_bad_input(CountsRejectedCalls, settings=SEARCH, seed=4)
    assert report.verdict == "fail"
    assert "twin" in report.message


def test_rejecting_a_missing_range_is_caught() -> None:
    report = check_accepts_missing_ranges(DropsNaN, settings=SEARCH, seed=5)
    assert report.verdict == "fail"
    assert "NaN range" in report.message


def test_the_toolkit_predictor_passes_where_the_broken_ones_fail() -> None:
    good = lambda b, k: MPPredictor(b, k, PARAMS)  # noqa: E731
    for check in (check_linear_exactness, check_rotation_invariance, check_channel_permutation,
                  check_rejects_bad_input, check_accepts_missing_ranges):
        assert_conforms(check(good, settings=SEARCH, seed=6))


@pytest.mark.parametrize(("factor", "verdict", "word"),
                         [(1.0, "pass", ""), (0.5, "fail", "optimistic"),
                          (2.0, "fail", "pessimistic")])
def test_covariance_consistency_detects_a_wrong_variance(factor, verdict, word) -> None:
    # the same fixed seed for all three: only the stated variance differs; a factor of 2
    # moves the mean NEES from about 1 to about 2 or 0.5, far outside a band of +-0.1
    cls = type("Scaled", (ScaledVariance,), {"factor": factor})
    factory = lambda b, k: cls(b, k, EstimatorParams(), sigma_range=0.01)  # noqa: E731
    report = check_covariance_consistency(factory, np.random.default_rng(31), sigma_range=0.01)
    assert report.verdict == verdict, str(report)
    assert word in report.message
    assert report.seed == 31 and report.n_examples == 400


def test_covariance_consistency_needs_predict_variance() -> None:
    report = check_covariance_consistency(IgnoresLastChannel, np.random.default_rng(0))
    assert report.verdict == "error" and "predict_variance" in report.message
    with pytest.raises(ValueError, match="sigma_range"):
        check_covariance_consistency(IgnoresLastChannel, np.random.default_rng(0), sigma_range=0)
    with pytest.raises(ValueError, match="n_runs"):
        check_covariance_consistency(IgnoresLastChannel, np.random.default_rng(0), n_runs=3)


def test_an_agent_that_sees_only_close_neighbours_fails_non_dispersion() -> None:
    # metric neighbourhood of 1 m: a far agent has no neighbour, so nothing pulls it back
    near_sighted = replace(SEED_RULES, neighbourhood="metric", r_h=1.0)
    report = check_non_dispersion(near_sighted, settings=SEARCH, seed=7)
    assert report.verdict == "fail"
    assert report.counterexample is not None
    # the smallest flock: a single neighbour
    assert re.search(r"neighbours=\[\[[^\]]*\]\]\)", report.counterexample)


def test_a_policy_without_cohesion_has_no_equilibrium_to_check() -> None:
    from ephemeral.decision.costs import CostModel, CostWeights

    no_cohesion = replace(SEED_RULES, cost=CostModel(weights=CostWeights(w_coh=0.0)))
    report = check_closes_in_above_equilibrium(no_cohesion, settings=SEARCH, seed=8)
    assert report.verdict == "error" and "empty" in report.message


def test_explicit_examples_run_first_and_alone() -> None:
    # the flat floor's counterexample (finding F6) as an explicit example, without a search
    from ephemeral.decision.costs import CostModel, CostWeights

    flat = replace(SEED_RULES, cost=CostModel(weights=CostWeights(separation_floor="flat")))
    only = settings(phases=[Phase.explicit])
    scene = Scene(np.array([[0.97, 0.0, 0.0]]))
    report = check_opens_up_below_equilibrium(flat, examples=[{"scene": scene}], settings=only)
    assert report.verdict == "fail" and report.n_examples == 1
    assert report.counterexample == f"scene = {scene!r}"
    assert report.reproduce is None  # an explicit example replays as itself
    ramp = check_opens_up_below_equilibrium(SEED_RULES, examples=[{"scene": scene}],
                                            settings=only)
    assert ramp.passed


def test_policy_suite_runs_the_approach_properties_only_with_learned_predictions() -> None:
    quick = settings(max_examples=5, derandomize=False)
    oracle = check_policy(SEED_RULES, settings=quick, seed=9)
    learned = check_policy(SEED_RULES, predictor="mp", settings=quick, seed=9)
    assert "approach_static_neighbour" not in {r.property for r in oracle}
    assert {"approach_static_neighbour", "approach_moving_neighbour"} <= {
        r.property for r in learned}
    with pytest.raises(ValueError, match="predictor"):
        check_policy(SEED_RULES, predictor="kalman")


def test_policy_checks_take_any_predictor_factory() -> None:
    # the M/P predictor behind the protocol decides like the policy's own estimator ...
    quick = settings(max_examples=20, derandomize=False)
    mp = lambda b, k: MPPredictor(b, k, EstimatorParams())  # noqa: E731
    for check in (check_closes_in_above_equilibrium, check_approach_static_neighbour):
        assert_conforms(check(SEED_RULES, predictor=mp, settings=quick, seed=10))
    # ... and one that predicts no change for its only channel leaves the agent where it is
    report = check_closes_in_above_equilibrium(SEED_RULES, predictor=IgnoresLastChannel,
                                               settings=quick, seed=10)
    assert report.verdict == "fail" and "IgnoresLastChannel" in report.subject
    assert "[0.0, 0.0, 0.0]" in report.message  # the zero move (last among equal costs)
