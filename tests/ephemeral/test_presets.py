"""The shipped parameter sets: each is one AgentPolicy plus the flyer's action, and
``AgentPolicy()`` is the closed-loop default."""

from __future__ import annotations

import dataclasses
import typing

import numpy as np
import pytest

from ephemeral import AgentObservation, AgentPolicy, agent_step, init_agent_state, presets
from ephemeral.agent.policy import Hold, Schedule
from ephemeral.agent.sign import EXPLORE_SIGNS, ExploreSign
from ephemeral.choices import Backend, check_choice
from ephemeral.decision import ChannelLayout, CostModel
from ephemeral.decision.costs import CostWeights
from ephemeral.errors import ShapeError
from ephemeral.estimator import EstimatorParams


def test_the_default_policy_is_the_closed_loop_default() -> None:
    """The values papers/tuning.md chose, stated here by hand: a 4 s window, a 0.4 m step,
    the fresh row rule, least-squares slopes, rows re-explored after 30 s, w_tar 12000,
    w_elev 3000 and the cost-once sign; the rest the seed's. The closed-loop preset is that
    policy with its shield."""
    policy = AgentPolicy()
    want = EstimatorParams(t_thr=4.0, w_expl=0.4, replacement="fresh", slope="lsq", max_age=30.0)
    assert policy.estimator == want
    assert policy.cost == CostModel("AERIAL-A", CostWeights(w_tar=12000.0, w_elev=3000.0))
    assert policy.explore_sign == "cost-once" and policy.hold == "window"
    assert (policy.eps_q, policy.n_q, policy.shield) == (0.07, 6, None)
    closed = presets.closed_loop()
    assert closed.rules == AgentPolicy(shield=presets.CLOSED_LOOP_SHIELD)
    assert closed.policy(4, shield=False) == AgentPolicy(layout=ChannelLayout(4))


@pytest.mark.parametrize(
    ("name", "t_thr", "replacement", "slope", "sign", "action"),
    [
        ("seed-literal", 1.5, "paper", "difference", "random", "position"),
        ("authors", 0.5, "weighted", "lsq", "random", "velocity"),
        ("authors-code", 2.048, "weighted", "lsq-index", "compare", "velocity"),
    ],
)
def test_the_other_presets_state_their_rules(
    name: str, t_thr: float, replacement: str, slope: str, sign: str, action: str
) -> None:
    """The seed's and the authors' sets keep their own rules whatever AgentPolicy's
    defaults are: the authors' weights with the flat floor, no shield."""
    p = presets.get(name)
    policy = p.policy(3, case="AERIAL-G")
    assert policy.estimator.t_thr == pytest.approx(t_thr)
    assert (policy.estimator.replacement, policy.estimator.slope) == (replacement, slope)
    assert policy.explore_sign == sign and p.action == action
    assert policy.cost == CostModel(
        "AERIAL-G", CostWeights(separation_floor="flat", w_tar=6000.0, w_elev=800.0)
    )
    assert policy.layout == ChannelLayout(3) and policy.shield is None
    # the other rules are the policy's (the authors' code adds its range filter)
    assert (policy.eps_q, policy.n_q, policy.hold) == (0.07, 6, "window")
    assert (policy.range_filter is None) == (name != "authors-code")


def test_choices_are_read_from_the_literal_annotations() -> None:
    """The names a policy accepts are its annotation's, and a bad one lists them."""
    hints = typing.get_type_hints(AgentPolicy)
    assert hints["explore_sign"] is ExploreSign and hints["hold"] is Hold
    assert hints["schedule"] is Schedule and hints["backend"] is Backend
    assert EXPLORE_SIGNS == ("random", "cost", "cost-once", "compare")
    with pytest.raises(ValueError, match=r"explore_sign must be one of \('random', 'cost', "):
        AgentPolicy(explore_sign="up")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"action must be one of \('position', 'velocity'\)"):
        presets.Actuation(action="teleport")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"backend must be one of \('auto', 'numba', 'numpy'\)"):
        check_choice("backend", "gpu", Backend)
    with pytest.raises(TypeError, match="rules must be an AgentPolicy"):
        presets.Preset("x", rules=EstimatorParams())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"velocity_gain must be > 0 1/s, got 0.0"):
        presets.Actuation("velocity", velocity_gain=0.0)
    with pytest.raises(TypeError, match="actuation must be an Actuation"):
        presets.Preset("x", actuation="velocity")  # type: ignore[arg-type]


def test_the_set_point_action_is_declared_once() -> None:
    """action and velocity_gain are fields of Actuation only: a preset holds one, and reads
    its fields through it (the authors' sets fly the velocity action with gain 1.5)."""
    names = {f.name for f in dataclasses.fields(presets.Preset)}
    assert {"action", "velocity_gain"}.isdisjoint(names) and "actuation" in names
    assert [f.name for f in dataclasses.fields(presets.Actuation)] == ["action", "velocity_gain"]
    for name in ("authors", "authors-code"):
        p = presets.get(name)
        assert p.actuation == presets.Actuation("velocity", 1.5)
        assert (p.action, p.velocity_gain) == ("velocity", 1.5)
    assert presets.closed_loop().actuation == presets.Actuation("position", 1.5)


#: The fields in which ``AgentPolicy()`` is not the closed-loop flock's policy, as its
#: docstring states them (the channel layout is the flock's; the shield is opt-in).
_NOT_THE_FLOCKS = ("layout", "shield")


@pytest.mark.parametrize("n_neighbours", [1, 4, 14])
def test_the_default_policy_differs_from_the_flocks_only_where_documented(
    n_neighbours: int,
) -> None:
    """Field by field, AgentPolicy() is the closed-loop preset's policy for a flock of
    n_neighbours + 1 but for the layout and the shield, and those two do differ as stated:
    the flock's layout has a channel per other drone, its shield is CLOSED_LOOP_SHIELD, the
    default has none. The docstring names both fields and the reasons."""
    default = AgentPolicy()
    flock = presets.closed_loop().policy(n_neighbours)
    differ = [f.name for f in dataclasses.fields(AgentPolicy)
              if getattr(default, f.name) != getattr(flock, f.name)]  # fmt: skip
    expected = ["shield"] if n_neighbours == 1 else list(_NOT_THE_FLOCKS)
    assert differ == expected
    assert default.shield is None and flock.shield == presets.CLOSED_LOOP_SHIELD
    assert flock.layout == ChannelLayout(n_neighbours) and default.layout == ChannelLayout(1)
    doc = " ".join((AgentPolicy.__doc__ or "").split())
    assert "in two fields only, by design: ``layout``" in doc
    assert "its give-way rule needs a channel for every other drone" in doc


def test_the_flocks_shield_as_the_default_would_refuse_the_static_beacon_scene() -> None:
    """Why AgentPolicy().shield stays None although the flown default has a shield: with the
    flock's shield in it, the presets module's scene (one agent, two static neighbours and a
    target) cannot start, since give-way tells the other agents of a flock apart by channel
    and a state built without the policy has no records for the shield's memory. Without the
    shield the same scene runs."""
    beacons = AgentPolicy(layout=ChannelLayout(2))
    shielded = dataclasses.replace(beacons, shield=presets.CLOSED_LOOP_SHIELD)
    with pytest.raises(ValueError, match="give_way needs a channel for each of the 0 other"):
        init_agent_state(1, 3, policy=shielded)
    obs = AgentObservation.build(0.0, np.array([[1.5, 1.5, 5.8]]), np.zeros((1, 3)))
    with pytest.raises(ShapeError, match="init_agent_state"):
        agent_step(init_agent_state(1, 3), obs, shielded, np.random.default_rng(0))
    dec, _ = agent_step(init_agent_state(1, 3, policy=beacons), obs, beacons,
                        np.random.default_rng(0))  # fmt: skip
    assert dec.setpoint.shape == (1, 3) and np.isfinite(dec.setpoint).all()
