"""The simulation engine: configuration and scenarios, the closed loop, predictors, results,
sweeps and output files.

Stages of one tick (:mod:`analysis.engine.loop`): sense -> odometry -> decide -> act ->
physics -> log. Everything here is imported by the studies; nothing here imports a study.
"""
