"""The conformance suites as pytest test classes, and the toolkit's Hypothesis profiles.

A user's test file of a few lines runs every property against their own class::

    # test_my_predictor.py
    from ephemeral.testing import PredictorConformance

    class TestMyPredictor(PredictorConformance):
        def make_predictor(self, n_agents, n_channels):
            return MyPredictor(n_agents, n_channels)

``pytest test_my_predictor.py`` then reports one test per property; a failing one prints the
full :class:`~ephemeral.testing.ConformanceReport` (counterexample, seed, replay blob). The
searches use the Hypothesis profile loaded at the time (call :func:`register_profiles` in a
``conftest.py`` to get the toolkit's ``dev``, ``ci`` and ``thorough`` profiles). The base
classes' names do not start with ``Test``, so pytest collects only their subclasses.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from hypothesis import HealthCheck, settings

from ephemeral.agent import AgentPolicy
from ephemeral.predictors import Predictor
from ephemeral.testing import policy_checks as pc
from ephemeral.testing import predictor_checks as prc
from ephemeral.testing.report import assert_conforms

__all__ = ["PolicyConformance", "PredictorConformance", "register_profiles"]


def register_profiles() -> str:
    """Register the toolkit's Hypothesis profiles and load one; returns its name.

    ``dev``: 60 examples, no deadline (default locally). ``thorough``: 2000 examples, no
    deadline, no too-slow health check (long local runs). ``ci``: Hypothesis's own
    (derandomized, no deadline), loaded when the ``CI`` environment variable is set. The
    ``HYPOTHESIS_PROFILE`` variable overrides the choice.
    """
    settings.register_profile("dev", max_examples=60, deadline=None)
    settings.register_profile(
        "thorough", max_examples=2000, deadline=None,
        suppress_health_check=[HealthCheck.too_slow],
    )
    name = os.environ.get("HYPOTHESIS_PROFILE") or ("ci" if os.environ.get("CI") else "dev")
    settings.load_profile(name)
    return name


class PredictorConformance:
    """Every predictor property as a pytest test; subclass it as ``Test...``.

    Define :meth:`make_predictor`. Class attributes tune the checks.

    Attributes
    ----------
    min_move : float
        Shortest teaching move, m; above your predictor's movement threshold.
    sigma_range : float
        Range noise std of the NEES check, m; :meth:`make_predictor` must build predictors
        whose ``predict_variance`` assumes it.
    nees_seed : int
        Seed of the NEES check's generator (the check is fixed-seed).
    seed : int or None
        Seed of the searches (None: a fresh one, reported on failure).
    """

    min_move: float = 0.36
    sigma_range: float = 0.01
    nees_seed: int = 0
    seed: int | None = None

    def make_predictor(self, n_agents: int, n_channels: int) -> Predictor:
        """A fresh predictor for ``n_agents`` agents and ``n_channels`` range channels."""
        raise NotImplementedError("define make_predictor(n_agents, n_channels) in the subclass")

    def _common(self) -> dict[str, Any]:
        return {"min_move": self.min_move, "name": type(self).__name__, "seed": self.seed}

    def test_linear_exactness(self) -> None:
        assert_conforms(prc.check_linear_exactness(self.make_predictor, **self._common()))

    def test_rotation_invariance(self) -> None:
        assert_conforms(prc.check_rotation_invariance(self.make_predictor, **self._common()))

    def test_channel_permutation(self) -> None:
        assert_conforms(prc.check_channel_permutation(self.make_predictor, **self._common()))

    def test_rejects_bad_input(self) -> None:
        assert_conforms(prc.check_rejects_bad_input(self.make_predictor, **self._common()))

    def test_accepts_missing_ranges(self) -> None:
        assert_conforms(prc.check_accepts_missing_ranges(self.make_predictor, **self._common()))

    def test_covariance_consistency(self) -> None:
        import pytest

        if not callable(getattr(self.make_predictor(1, 1), "predict_variance", None)):
            pytest.skip("the predictor has no predict_variance")
        assert_conforms(prc.check_covariance_consistency(
            self.make_predictor, np.random.default_rng(self.nees_seed),
            sigma_range=self.sigma_range, name=type(self).__name__,
        ))


class PolicyConformance:
    """Every Section 4.2 property of a decision rule as a pytest test; subclass as ``Test...``.

    Attributes
    ----------
    policy : AgentPolicy
        The rule to check (set it in the subclass).
    predictor : "oracle", "mp" or factory
        Where its predictions come from (:mod:`ephemeral.testing.policy_checks`); the
        approach properties are skipped with the oracle.
    seed : int or None
        Seed of the searches.
    """

    policy: AgentPolicy
    predictor: pc.PredictorSpec = "oracle"
    seed: int | None = None

    def _common(self) -> dict[str, Any]:
        return {"predictor": self.predictor, "name": type(self).__name__, "seed": self.seed}

    def _learned(self) -> None:
        import pytest

        if isinstance(self.predictor, str) and self.predictor == "oracle":
            pytest.skip("the approach properties need learned predictions")

    def test_separation_barrier(self) -> None:
        assert_conforms(pc.check_separation_barrier(self.policy, **self._common()))

    def test_closes_in_above_equilibrium(self) -> None:
        assert_conforms(pc.check_closes_in_above_equilibrium(self.policy, **self._common()))

    def test_opens_up_below_equilibrium(self) -> None:
        assert_conforms(pc.check_opens_up_below_equilibrium(self.policy, **self._common()))

    def test_non_dispersion(self) -> None:
        assert_conforms(pc.check_non_dispersion(self.policy, **self._common()))

    def test_approach_static_neighbour(self) -> None:
        self._learned()
        assert_conforms(pc.check_approach_static_neighbour(self.policy, **self._common()))

    def test_approach_moving_neighbour(self) -> None:
        self._learned()
        assert_conforms(pc.check_approach_moving_neighbour(self.policy, **self._common()))

    def test_neighbour_permutation(self) -> None:
        assert_conforms(pc.check_neighbour_permutation(self.policy, **self._common()))

    def test_cube_symmetry(self) -> None:
        assert_conforms(pc.check_cube_symmetry(self.policy, **self._common()))
