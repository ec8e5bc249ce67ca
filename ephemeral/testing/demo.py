"""A deliberately broken predictor and what the conformance suite prints for it.

``python -m ephemeral.testing.demo`` runs the predictor suite on :class:`IgnoresLastChannel`
(the M/P predictor with one defect: it never predicts a change for its last channel) with a
fixed search seed, and prints the report of every property it fails.
"""

from __future__ import annotations

import hypothesis
from numpy.typing import ArrayLike

from ephemeral.estimator import EstimatorParams
from ephemeral.predictors import MPPredictor
from ephemeral.testing.predictor_checks import FloatArray, check_predictor
from ephemeral.testing.report import SuiteReport

__all__ = ["IgnoresLastChannel", "main", "run"]


class IgnoresLastChannel(MPPredictor):
    """The M/P predictor (seed Sec. 2) with a defect: its last channel is predicted not to
    change, whatever the candidate."""

    def predict(self, candidates: ArrayLike) -> FloatArray:
        """(B, C, K) predictions of the M/P basis, m, with the last channel set to zero."""
        out = super().predict(candidates).copy()
        out[..., -1] = 0.0
        return out


def _factory(n_agents: int, n_channels: int) -> IgnoresLastChannel:
    return IgnoresLastChannel(n_agents, n_channels, EstimatorParams())


def run(seed: int = 0, max_examples: int = 100) -> SuiteReport:
    """The predictor suite on :class:`IgnoresLastChannel`, search seed ``seed``."""
    search = hypothesis.settings(max_examples=max_examples, derandomize=False)
    return check_predictor(_factory, settings=search, seed=seed)


def main() -> None:
    """Print the failing properties' reports."""
    suite = run()
    print(f"{suite.subject}: {len(suite.failures)} of {len(suite)} properties fail")
    for report in suite.failures:
        print(report)


if __name__ == "__main__":
    main()
