"""The shield's claims at the numbers a configuration deploys, as exact rationals.

:mod:`analysis.formal.shield_proofs` proves the inferred shield (give-way and escape
included) for every value of its parameters. A proof for every value says nothing about one
value at which its hypotheses can never hold: there the claim is vacuous. This module reads
the numbers a configuration flies (:func:`deployed_shield_params`: the shield the config's
agent policy gets, with the stop bounds of its vehicle set, ``cf21`` by default, and the
error bound ``range_error`` the config derives from its range noise) and checks, at exactly
those numbers:

* the induction (``init``, ``step``, ``safe``) for K = the flock's neighbour channels, and its
  non-vacuity there (all hypotheses together with agent 0 going on a class below the top, each
  bound a class's stop length; and a counterexample without each assumption);
* the lemmas that tie the induction to the code (inference, cap, give-way, the escape's
  parts with all their side conditions, the escape bound within ``L_1``);
* non-vacuity of the anti-deadlock rules: the give-way window and the escape windows of
  cases (a) and (b) non-empty (:func:`analysis.formal.shield_proofs.give_way_window`,
  :func:`analysis.formal.shield_proofs.escape_window`).

A window that is empty at the numbers is reported as ``"vacuous"``: the lemma about it is
still "proved", but nothing satisfies its hypotheses, so the rule it is about never acts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from typing import Final

from analysis.engine.config import SimConfig, apply_overrides, load_scenario
from analysis.formal.shield_proofs import (
    RLIMIT,
    ShieldProof,
    ShieldValues,
    cap_lemma,
    escape_lemma,
    escape_window,
    give_way_lemma,
    give_way_window,
    inference_lemma,
    inferred_separation,
    inferred_vacuity,
)

__all__ = [
    "DEPLOYMENT_SIGMAS",
    "Deployment",
    "deployed_claims",
    "deployed_shield_params",
    "deployments",
]

#: White range-noise levels (m) at which the default is also checked (``range.sigma``; the
#: config's error bound is 3 sigma), besides the shipped noiseless ``aerial-a`` and the
#: default configuration itself.
DEPLOYMENT_SIGMAS: Final = (0.2, 0.3)


def _exact(x: float) -> Fraction:
    """The float as the exact rational of its shortest decimal form (0.12 is 12/100)."""
    return Fraction(repr(float(x)))


def deployed_shield_params(config: SimConfig) -> ShieldValues:
    """The shield numbers ``config`` flies, as exact rationals.

    Read from the config's agent policy (:meth:`analysis.engine.config.SimConfig.agent_policy`):
    ``dist_thr`` (``2 r_drone + r_safety``), ``range_error`` (the section's value, else 3 times
    the range noise's scale), the stop lengths ``L_0`` (``rest_length``) to ``L_n``, the caps,
    the escape's ``R`` and ``g``, and K = ``flock.n_drones - 1`` neighbours. Each float becomes
    the rational of its shortest decimal form, so ``0.12`` is exactly 12/100 (and a sum such as
    3 x 0.1 keeps the float's value, 0.30000000000000004).

    Parameters
    ----------
    config
        A closed-loop configuration with the inferred shield (``infer``, ``give_way`` and
        an escape).

    Returns
    -------
    ShieldValues

    Raises
    ------
    ValueError
        The config's shield is off, or not the inferred rule with give-way and escape.

    Examples
    --------
    >>> v = deployed_shield_params(load_scenario("aerial-a"))
    >>> str(v.dist_thr), str(v.range_error), [str(x) for x in v.lengths[:2]], v.n_neighbours
    ('7/25', '0', ['9/100', '3/25'], 4)
    """
    shield = config.agent_policy().shield
    if shield is None:
        raise ValueError(f"config {config.name!r} has the shield off (shield.enabled = false)")
    if not (shield.infer and shield.give_way and shield.escape_wait is not None):
        raise ValueError(f"config {config.name!r}: the deployed claims are those of the inferred "
                         "shield with give_way and an escape (shield.infer, shield.give_way, "
                         "shield.escape_wait)")  # fmt: skip
    assert shield.stop_lengths is not None and shield.caps is not None
    assert shield.rest_length is not None
    assert shield.escape_rest is not None and shield.escape_gain is not None
    return ShieldValues(
        dist_thr=_exact(shield.dist_thr),
        range_error=_exact(shield.range_error),
        lengths=tuple(_exact(x) for x in (shield.rest_length, *shield.stop_lengths)),
        caps=tuple(_exact(x) for x in shield.caps),
        escape_rest=_exact(shield.escape_rest),
        escape_gain=_exact(shield.escape_gain),
        n_neighbours=config.flock.n_drones - 1,
    )


@dataclass(frozen=True)
class Deployment:
    """One configuration whose numbers the claims are checked at.

    Attributes
    ----------
    label : str
        Short name for tables (``"aerial-a"``, ``"default"``, ``"sigma=0.2"``).
    source : str
        How the configuration is made, in words (scenario and overrides).
    values : ShieldValues
    """

    label: str
    source: str
    values: ShieldValues


def deployments(
    params: Callable[[SimConfig], ShieldValues] = deployed_shield_params,
) -> list[Deployment]:
    """The configurations of the proof table: the shipped noiseless ``aerial-a``, the default
    configuration (:class:`SimConfig`, 0.1 m white range noise), and the default at each
    sigma of :data:`DEPLOYMENT_SIGMAS`; ``params`` turns each into its numbers (another
    shield's source, e.g. one that lowers ``range_error``, changes every row)."""
    base = SimConfig()
    out = [
        Deployment("aerial-a", "analysis/scenarios/aerial-a.toml (range.sigma = 0)",
                   params(load_scenario("aerial-a"))),
        Deployment("default", f"SimConfig() (range.sigma = {base.range.sigma:g})", params(base)),
    ]  # fmt: skip
    for sigma in DEPLOYMENT_SIGMAS:
        cfg = apply_overrides(base, {"range.sigma": sigma})
        out.append(Deployment(f"sigma={sigma:g}", f"SimConfig() with range.sigma = {sigma:g}",
                              params(cfg)))  # fmt: skip
    return out


#: Names of the lemma results kept at fixed numbers: the claims with all their side
#: conditions (the "without ..." variants show that a condition is needed for some value of
#: the parameters; at fixed numbers they may contradict the values, e.g. ``e = 0``).
_KEPT_LEMMAS: Final = ("inference", "cap", "give way", "held when it gives way",
                       "escape bound within L_1")  # fmt: skip

#: Status of a non-vacuity question at fixed numbers, by z3's answer.
NON_VACUITY: Final = {"sat": "non-vacuous", "unsat": "vacuous", "unknown": "unknown"}


def _kept(res: ShieldProof) -> bool:
    if res.name in _KEPT_LEMMAS:
        return True
    return res.name.startswith("(") and "without" not in res.name and "shift" not in res.name


def deployed_claims(
    values: ShieldValues, *, rlimit: int = RLIMIT
) -> list[tuple[str, ShieldProof]]:
    """Every deployed claim at ``values``: (group, result) pairs, in a fixed order.

    Groups: ``"induction"`` (init, step, safe for K = ``values.n_neighbours``),
    ``"non-vacuity"`` (the induction's witness and each assumption needed; the give-way
    and escape windows), ``"lemmas"`` (inference, cap, give-way, escape at the numbers). The
    windows' and the witness's status is z3's ``"sat"`` / ``"unsat"``; the caller names them
    (:data:`NON_VACUITY`).
    """
    n, k = values.n, values.n_neighbours
    out: list[tuple[str, ShieldProof]] = []
    out += [("induction", r) for r in inferred_separation(k, rlimit=rlimit, values=values)]
    out += [("non-vacuity", r) for r in inferred_vacuity(k, rlimit=rlimit, values=values)]
    out.append(("non-vacuity", give_way_window(n, rlimit=rlimit, values=values)))
    for case in ("a", "b"):
        out.append(("non-vacuity", escape_window(case, n, rlimit=rlimit, values=values)))
    for lemma in (inference_lemma, cap_lemma, give_way_lemma, escape_lemma):
        out += [("lemmas", r) for r in lemma(n, rlimit=rlimit, values=values) if _kept(r)]
    return out


def with_range_error(values: ShieldValues, range_error: Fraction) -> ShieldValues:
    """``values`` with another error bound (m): a helper for tables and tests."""
    return dataclasses.replace(values, range_error=range_error)
