"""Runnable examples of the toolkit's library API, one module each.

Each runs in seconds and prints a short result; ``python -m analysis.examples.<name>``:

estimator   the M/P basis estimator alone, fed readings of your own (:mod:`ephemeral.estimator`)
crazyflie   the Crazyflie 2.1 model and its low-level controller alone: a 1 m step response
flock       a small closed-loop flight through :func:`analysis.engine.loop.simulate`
predictor   a predictor of your own checked by the conformance suite (:mod:`ephemeral.testing`)

Every module has a ``main()`` that prints its result and returns it as a dict.
"""

__all__ = ["EXAMPLES"]

#: The example modules, in the order the README lists them.
EXAMPLES = ("estimator", "crazyflie", "flock", "predictor")
