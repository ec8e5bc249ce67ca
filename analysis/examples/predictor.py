"""A predictor of your own, checked by the conformance suite (:mod:`ephemeral.testing`).

``DampedMP`` wraps the shipped M/P predictor and shrinks every predicted range change by a
constant factor (a user's "cautious" variant). The suite's linear-exactness property
(Eqs. 4-11: exact moves on a linear range field give exact predictions) catches it; the
same wrapper with factor 1 passes every property. Each check is a short seeded Hypothesis
search, so the verdicts are the same on every run.

Run: ``python -m analysis.examples.predictor`` (needs the ``testing`` extra: Hypothesis).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import settings

from ephemeral.estimator import EstimatorParams
from ephemeral.predictors import MPPredictor
from ephemeral.testing import check_predictor

__all__ = ["CautiousMP", "DampedMP", "main"]


class DampedMP(MPPredictor):
    """The M/P predictor with every predicted range change multiplied by ``factor``."""

    factor = 1.0

    def predict(self, candidates: Any) -> np.ndarray:
        """Predicted range changes (B, C, K), m, scaled by :attr:`factor`."""
        return self.factor * np.asarray(super().predict(candidates))


class CautiousMP(DampedMP):
    """:class:`DampedMP` with factor 0.9: every predicted range change 10 % short."""

    factor = 0.9


def main(max_examples: int = 10, seed: int = 0) -> dict[str, Any]:
    """Check both variants, print the verdicts and return them.

    Returns
    -------
    dict
        ``{class name: {property: verdict}}`` for ``DampedMP`` (factor 1) and ``CautiousMP``
        (factor 0.9), and ``failures``: the failing reports of the damped one.
    """
    search = settings(max_examples=max_examples, deadline=None)
    verdicts: dict[str, Any] = {}
    failures: list[Any] = []
    for cls in (DampedMP, CautiousMP):
        def factory(n_agents: int, n_channels: int, cls: type[DampedMP] = cls) -> MPPredictor:
            return cls(n_agents, n_channels, EstimatorParams())

        suite = check_predictor(factory, name=f"{cls.__name__}(factor={cls.factor})",
                                settings=search, seed=seed)
        verdicts[cls.__name__] = {r.property: r.verdict for r in suite}
        print(f"{suite.subject}: " + ", ".join(f"{r.property} {r.verdict}" for r in suite))
        if cls is CautiousMP:
            failures = list(suite.failures)
    for report in failures:
        print(report)
    return {**verdicts, "failures": failures}


if __name__ == "__main__":
    main()
