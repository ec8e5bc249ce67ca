"""The mitigation study's plan: variants, noise conditions, sizes and their configs."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from analysis.engine.config import (
    NO_SHIELD,
    SimConfig,
    apply_overrides,
    config_keys,
    load_scenario,
)

__all__ = [
    "NOISES",
    "VARIANTS",
    "VARIANT_SCENARIO",
    "StudyPlan",
    "full_plan",
    "quick_plan",
    "variant_config",
]

# every variant pins the settings it compares, so a change of the toolkit's defaults does not
# change the study. The first group starts from the earlier base (most-similar-pair rule,
# difference slopes, a 1.5 s window, rows kept for good, the authors' target weight) and adds
# one mitigation at a time; "default" is the toolkit's default, the best combination found,
# and the "-x" variants take one of its parts away again.
_EARLIER_BASE: dict[str, Any] = {
    "estimator.slope": "difference",
    "estimator.t_thr": 1.5,
    "estimator.max_age": None,
    "cost.w_tar": 6000.0,
    "search.explore_sign": "random",
}
_PAIR_RAMP: dict[str, Any] = {
    **_EARLIER_BASE,
    "estimator.replacement": "pair",
    "cost.separation_floor": "ramp",
}
_PAIR_FLAT: dict[str, Any] = {
    **_EARLIER_BASE,
    "estimator.replacement": "pair",
    "cost.separation_floor": "flat",
}

#: Variant name -> config overrides (on top of :data:`VARIANT_SCENARIO`'s scenario), in order.
VARIANTS: dict[str, dict[str, Any]] = {
    # the seed read literally: the "seed-literal" preset, through literal.toml
    "literal": {},
    "pair": dict(_PAIR_FLAT),
    "pair+ramp": dict(_PAIR_RAMP),
    "+age": {**_PAIR_RAMP, "estimator.max_age": 2.6},
    "+lsq": {**_PAIR_RAMP, "estimator.slope": "lsq"},
    "+sign": {**_PAIR_RAMP, "search.explore_sign": "cost"},
    "+sign-once": {**_PAIR_RAMP, "search.explore_sign": "cost-once"},
    "+fresh": {**_PAIR_RAMP, "estimator.replacement": "fresh"},
    "+veto": {**_PAIR_RAMP, "search.veto_distance": 0.6},
    # an extension, not from the seed: the ramp already makes every candidate predicted
    # inside 2 r_drone + chi_sep (1.49 m) very costly, so a 0.6 m veto on top of it acts only
    # when every candidate is inside; on the flat floor the veto is the alternative repair
    "pair+veto": {**_PAIR_FLAT, "search.veto_distance": 0.6},
    "+cyclic": {**_PAIR_RAMP, "search.schedule": "cyclic"},
    # a combination (extension): the two single mitigations that keep the flock compact and
    # those that keep it apart, together
    "+lsq+sign": {**_PAIR_RAMP, "estimator.slope": "lsq", "search.explore_sign": "cost"},
    "default": {},
    "-fresh": {"estimator.replacement": "pair"},
    "-lsq": {"estimator.slope": "difference"},
    "-sign-once": {"search.explore_sign": "cost"},
    "-window": {"estimator.t_thr": 1.5},
    "-age": {"estimator.max_age": None},
    "-w_tar": {"cost.w_tar": 6000.0},
    "oracle": {**_PAIR_RAMP, "search.predictor": "oracle"},
    "authors": {},
}

#: Base scenario of each variant (``aerial-a`` unless listed).
VARIANT_SCENARIO: dict[str, str] = {"literal": "literal", "authors": "authors"}

#: Range-noise condition -> overrides. They replace the authors' pink noise too, so that every
#: variant sees the same sensor.
NOISES: dict[str, dict[str, Any]] = {
    "noiseless": {"range.sigma": 0.0, "range.noise": "white"},
    "white-0.1": {"range.sigma": 0.1, "range.noise": "white"},
}

_DT_EPS = 1e-9


@dataclass(frozen=True)
class StudyPlan:
    """What the study runs.

    Attributes
    ----------
    variants
        Names from :data:`VARIANTS`, in table order.
    drones
        Flock sizes |D| (each >= 2).
    noises
        Names from :data:`NOISES`.
    n_seeds
        Seeds per (variant, drones, noise), simulated together (>= 1).
    first_seed
        The seeds are ``first_seed, ..., first_seed + n_seeds - 1`` (>= 0).
    duration
        Simulated time after the switch-on, s (> 0).
    """

    variants: tuple[str, ...]
    drones: tuple[int, ...]
    noises: tuple[str, ...]
    n_seeds: int
    first_seed: int
    duration: float

    def __post_init__(self) -> None:
        unknown = [v for v in self.variants if v not in VARIANTS]
        if not self.variants or unknown:
            raise ValueError(f"variants must be non-empty names from {list(VARIANTS)}, "
                             f"got {list(self.variants)}")
        bad_noise = [v for v in self.noises if v not in NOISES]
        if not self.noises or bad_noise:
            raise ValueError(f"noises must be non-empty names from {list(NOISES)}, "
                             f"got {list(self.noises)}")
        if not self.drones or any(n < 2 for n in self.drones):
            raise ValueError(f"drones must be non-empty, each >= 2, got {list(self.drones)}")
        if self.n_seeds < 1 or self.first_seed < 0:
            raise ValueError(f"n_seeds must be >= 1 and first_seed >= 0, "
                             f"got {self.n_seeds} and {self.first_seed}")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be a finite number > 0 s, got {self.duration}")

    @property
    def seeds(self) -> list[int]:
        """The seeds of every point."""
        return list(range(self.first_seed, self.first_seed + self.n_seeds))


def quick_plan() -> StudyPlan:
    """Every variant, 5/9/15 drones, both noise levels, 2 seeds x 30 s (under 2 min here).

    Examples
    --------
    >>> quick_plan().seeds, quick_plan().duration
    ([1, 2], 30.0)
    """
    return StudyPlan(tuple(VARIANTS), (5, 9, 15), tuple(NOISES), 2, 1, 30.0)


def full_plan() -> StudyPlan:
    """Every variant, 5/9/15 drones, both noise levels, 5 seeds x 90 s (2-6 min here).

    Examples
    --------
    >>> full_plan().seeds, full_plan().drones
    ([1, 2, 3, 4, 5], (5, 9, 15))
    """
    return StudyPlan(tuple(VARIANTS), (5, 9, 15), tuple(NOISES), 5, 1, 90.0)


def variant_config(
    variant: str, n_drones: int, noise: str, duration: float
) -> tuple[SimConfig, list[str]]:
    """The config of one study point, and the override keys this build does not know.

    Parameters
    ----------
    variant
        A name from :data:`VARIANTS`.
    n_drones
        Flock size |D|.
    noise
        A name from :data:`NOISES`.
    duration
        Simulated time after the switch-on, s.

    Returns
    -------
    cfg : SimConfig
        ``VARIANT_SCENARIO`` scenario with the shield off (``NO_SHIELD``: the study
        measures the estimator's and the decision rule's mitigations alone), the variant's,
        the noise's, the size and the duration overrides.
    dropped : list of str
        Variant keys missing from this build's config (e.g. ``cost.separation_floor`` before
        the ramp floor exists); they are left out and reported rather than failing the study.

    Raises
    ------
    KeyError
        Unknown variant or noise name.

    Examples
    --------
    >>> cfg, dropped = variant_config("+veto", 5, "noiseless", 10.0)
    >>> cfg.search.veto_distance, cfg.flock.n_drones, cfg.range.sigma, dropped
    (0.6, 5, 0.0, [])
    """
    if variant not in VARIANTS:
        raise KeyError(f"unknown variant {variant!r}; known: {list(VARIANTS)}")
    if noise not in NOISES:
        raise KeyError(f"unknown noise {noise!r}; known: {list(NOISES)}")
    base = load_scenario(VARIANT_SCENARIO.get(variant, "aerial-a"))
    valid = set(config_keys(base))
    wanted = VARIANTS[variant]
    dropped = sorted(k for k in wanted if k not in valid)
    overrides = {**NO_SHIELD, **{k: v for k, v in wanted.items() if k in valid}}
    overrides.update(NOISES[noise])
    overrides.update({"flock.n_drones": n_drones, "timing.duration": duration})
    return apply_overrides(base, overrides), dropped
