"""The public surface in tiers: the agent's tier at the top, the rest in its namespaces, the
former top-level names still resolving (with a warning) to the same objects."""

from __future__ import annotations

import importlib

import pytest

import ephemeral

#: What the top level exported before it was cut to the agent's tier, with each name's home.
_SECOND_TIER = {
    "ephemeral.decision.candidates": ("Selection", "candidate_set", "oracle_change", "select"),
    "ephemeral.decision.costs": (
        "CostModel", "CostWeights", "aerial_target", "calm", "cohesion", "elevation",
        "equilibrium_distance", "ground_target", "obstacle", "separation", "total_cost",
    ),
    "ephemeral.decision.neighbourhood": ("metric_neighbourhood", "topological_neighbourhood"),
    "ephemeral.estimator": (
        "BasisEstimator", "EstimatorParams", "EstimatorState", "forget_rows", "init_state",
        "observe", "predict", "predict_covariance",
    ),
    "ephemeral.estimator.explore": ("exploration_moves", "is_ready"),
    "ephemeral.metrics": (
        "centroid", "centroid_target_error", "dist_threshold", "flock_radius", "min_distance",
        "radius_threshold",
    ),
}  # fmt: skip


def test_the_top_level_is_the_agents_tier() -> None:
    public = set(ephemeral.__all__)
    assert {"agent_step", "init_agent_state", "AgentPolicy", "presets", "ShieldParams",
            "Predictor", "REGISTRY", "make_predictor"} <= public  # fmt: skip
    assert not public & {n for names in _SECOND_TIER.values() for n in names}
    for name in public:
        assert getattr(ephemeral, name) is not None


@pytest.mark.parametrize(
    ("home", "name"), [(home, n) for home, names in _SECOND_TIER.items() for n in names]
)
def test_a_former_top_level_name_resolves_to_its_home_with_a_warning(home: str, name: str) -> None:
    with pytest.warns(DeprecationWarning, match=f"ephemeral.{name} moved to {home}.{name}"):
        obj = getattr(ephemeral, name)
    assert obj is getattr(importlib.import_module(home), name)


def test_an_unknown_top_level_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        ephemeral.nothing_here  # noqa: B018
    from ephemeral import metrics  # a submodule still imports by name

    assert metrics.__name__ == "ephemeral.metrics"


#: What ``ephemeral.agent`` exported before it was cut to the agent's API, and each home.
_AGENT_STAGES = {
    "ephemeral.agent.sign": (
        "EXPLORE_SIGNS", "compare_signs", "explore_away", "hold_exploration", "sign_checks",
    ),
    "ephemeral.agent.step": (
        "active_agents", "blend_prediction", "explore_step", "filter_ranges", "neighbour_mask",
        "schedule_reset",
    ),
    "ephemeral.shield": (
        "neighbour_classes", "shield_free", "shield_graded", "shield_inferred",
        "shield_setpoint",
    ),
}  # fmt: skip


def test_the_agent_package_exports_the_agent_api_only() -> None:
    import ephemeral.agent

    assert set(ephemeral.agent.__all__) == {
        "AgentDecision", "AgentObservation", "AgentPolicy", "AgentState", "ShieldParams",
        "agent_step", "forget_agent_channels", "init_agent_state",
    }  # fmt: skip
    assert ephemeral.ShieldParams is ephemeral.agent.ShieldParams
    assert ephemeral.ShieldParams is importlib.import_module("ephemeral.shield").ShieldParams


@pytest.mark.parametrize(
    ("home", "name"), [(home, n) for home, names in _AGENT_STAGES.items() for n in names]
)
def test_a_former_agent_name_resolves_to_its_home_with_a_warning(home: str, name: str) -> None:
    import ephemeral.agent

    with pytest.warns(DeprecationWarning, match=f"ephemeral.agent.{name} moved to {home}.{name}"):
        obj = getattr(ephemeral.agent, name)
    assert obj is getattr(importlib.import_module(home), name)


@pytest.mark.parametrize(
    ("old", "new", "name"),
    [
        ("ephemeral.agent.shield", "ephemeral.shield", "ShieldParams"),
        ("ephemeral.agent.shield", "ephemeral.shield", "shield_escape"),
        ("ephemeral.agent._shield_kernel", "ephemeral.shield._kernel", "get_kernels"),
    ],
)
def test_the_shields_former_modules_are_shims_that_warn(old: str, new: str, name: str) -> None:
    shim = importlib.import_module(old)
    with pytest.warns(DeprecationWarning, match=f"{old}.{name} moved to {new}.{name}"):
        obj = getattr(shim, name)
    assert obj is getattr(importlib.import_module(new), name)
    with pytest.raises(AttributeError):
        shim.nothing_here  # noqa: B018
