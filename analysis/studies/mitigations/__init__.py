"""The seed's claim with the literal method and with each mitigation, side by side.

The seed (Sec. 5.2) claims that the flock forms, stays compact and violates the collision
threshold dist_thr (Eq. 23) "only for very short moments". This study runs every variant of
:data:`VARIANTS` for 5, 9 and 15 drones (global neighbourhood, AERIAL-A), noiseless and with
0.1 m white range noise, over several seeds, and reports side by side how often dist_thr holds,
how compact the flock is, and *why* the close encounters happen (:func:`attribute_violations`).

Three causes are told apart:

* **exploration** moves (seed Sec. 2.2) ignore the neighbours: measured as the share of
  violating samples in which one of the closest pair was exploring, against the same share over
  all samples (what chance alone gives);
* **the flat floor** of Eq. 17 (no gradient once a range falls below ``2 r_drone + chi_sep``,
  the collapse zone of ``papers/formal_notes.md``): the share of violating samples in which the
  closest pair has been inside that offset for longer than ``dwell`` (1 s), i.e. is sitting in
  the zone rather than passing through it;
* **estimator error**, in particular neighbour-motion bias (all agents move at once, so each
  attributes its neighbours' motion to its own): read from the variant comparison, since the
  run logs no estimates. ``oracle`` replaces the estimate by the true range change (no estimator
  error at all); ``+cyclic`` lets one agent at a time identify and act while the others hold
  still (no neighbour motion during identification); ``+age`` and ``+lsq`` shorten the memory
  and smooth the slopes.

Execution: a study (:mod:`analysis.studies.study`, ``python -m analysis mitigations``) of one
case per (variant, drones, noise), whose ``n_seeds`` consecutive seeds one
:func:`analysis.engine.loop.simulate` call runs together (the seeds share arrays, several times
faster than one call per seed). The cases are resumable: re-running with the same plan reuses
the finished case files in ``OUT/cache/<code tag>/``, one directory per version of the source
(:func:`analysis.engine.sweep.code_tag`, uncommitted edits included), so that a changed code
base never reuses stale points.
"""

from analysis.studies.mitigations.plan import (
    NOISES,
    VARIANT_SCENARIO,
    VARIANTS,
    StudyPlan,
    full_plan,
    quick_plan,
    variant_config,
)
from analysis.studies.mitigations.run import (
    STUDY,
    attribute_violations,
    run_mitigations,
    run_plan,
)

__all__ = [
    "NOISES",
    "STUDY",
    "VARIANTS",
    "VARIANT_SCENARIO",
    "StudyPlan",
    "attribute_violations",
    "full_plan",
    "quick_plan",
    "run_mitigations",
    "run_plan",
    "variant_config",
]
