"""Studies built on the engine: the seed's experiment (reproduce), error-vs-noise curves,
open-loop estimator studies, the mitigation study, packing, falsification, speed, cost
against the flock size (scaling) and the demo.
"""
