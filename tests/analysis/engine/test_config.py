"""Tests of analysis.engine.config: keys, overrides, coercion, scenario files, errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from analysis.engine.config import (
    ConfigError,
    SimConfig,
    apply_overrides,
    config_keys,
    config_to_dict,
    load_scenario,
    parse_override,
    preset_overrides,
    scenario_names,
)
from ephemeral import presets
from ephemeral.agent import ShieldParams


def test_every_section_field_is_a_key() -> None:
    cfg = SimConfig()
    keys = set(config_keys(cfg))
    for f in dataclasses.fields(cfg):
        if f.name == "name":
            assert "name" in keys
            continue
        for g in dataclasses.fields(getattr(cfg, f.name)):
            assert f"{f.name}.{g.name}" in keys


def test_override_changes_only_that_key() -> None:
    cfg = SimConfig()
    new = apply_overrides(cfg, {"cost.w_sep": 120, "flock.n_drones": 9})
    assert new.cost.w_sep == 120.0 and isinstance(new.cost.w_sep, float)
    assert new.flock.n_drones == 9
    assert new.cost.w_coh == cfg.cost.w_coh
    assert new.estimator == cfg.estimator
    assert cfg.cost.w_sep != 120.0  # the input is not modified


def test_unknown_key_lists_valid_keys() -> None:
    with pytest.raises(ConfigError, match=r"unknown config key 'cost\.w_sepp'.*cost\.w_sep"):
        apply_overrides(SimConfig(), {"cost.w_sepp": 1.0})


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("flock.n_drones", 1, "n_drones"),
        ("flock.n_drones", 2.5, "integer"),
        ("timing.duration", 0.0, "duration"),
        ("timing.duration", "long", "number"),
        ("cost.w_sep", -1.0, "w_sep"),
        ("estimator.s_thr", 0.0, "s_thr"),
        ("estimator.replacement", "best", "replacement"),
        ("search.action", "teleport", "action"),
        ("flock.target", [1.0, 2.0], "3 values"),
        ("metrics.radius_form", "square", "radius_form"),
        ("timing.log_every", 0, r"timing\.log_every must be an integer >= 1, got 0"),
        ("flock.target_path", [[5.0, 1, 0, 5], [5.0, 2, 0, 5]], "times must increase from row"),
        ("flock.target_path", [[9.0, 1, 0, 5], [5.0, 2, 0, 5]], "found t = 5.0 s in row 1"),
    ],
)
def test_invalid_values_rejected(key: str, value: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        apply_overrides(SimConfig(), {key: value})


def test_none_and_lists_coerced() -> None:
    cfg = apply_overrides(
        SimConfig(),
        {"estimator.max_age": 2.6, "search.veto_distance": 0.5, "flock.target": [1, 2, 3]},
    )
    assert cfg.estimator.max_age == 2.6
    assert cfg.flock.target == (1.0, 2.0, 3.0)
    back = apply_overrides(cfg, {"estimator.max_age": "none", "search.veto_distance": None})
    assert back.estimator.max_age is None and back.search.veto_distance is None


def test_parse_override_reads_toml_values() -> None:
    assert parse_override("cost.w_sep=120") == ("cost.w_sep", 120)
    assert parse_override("flock.case=AERIAL-G") == ("flock.case", "AERIAL-G")
    assert parse_override('flock.case="MARITIME"') == ("flock.case", "MARITIME")
    assert parse_override("flock.target=[1.0, 0, 2]") == ("flock.target", [1.0, 0, 2])
    with pytest.raises(ConfigError, match="key=value"):
        parse_override("cost.w_sep")


def test_every_shipped_scenario_loads() -> None:
    names = scenario_names()
    for required in ("aerial-a", "aerial-g", "maritime", "moving-target", "literal", "authors"):
        assert required in names
    for name in names:
        cfg = load_scenario(name)
        assert cfg.name == name
        assert config_to_dict(cfg)["flock"]["n_drones"] == cfg.flock.n_drones


def test_unknown_scenario_and_bad_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"unknown scenario 'nope'.*aerial-a"):
        load_scenario("nope")
    bad = tmp_path / "bad.toml"
    bad.write_text("[flock\nn_drones = 3\n")
    with pytest.raises(ConfigError, match="malformed TOML"):
        load_scenario(bad)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[flock]\nn_drone = 3\n")
    with pytest.raises(ConfigError, match=r"unknown config key 'flock\.n_drone'"):
        load_scenario(wrong)
    with pytest.raises(ConfigError, match="does not exist"):
        load_scenario(tmp_path / "missing.toml")


def test_file_scenario_overrides_defaults(tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text('name = "mine"\n[flock]\nn_drones = 3\n[cost]\nw_sep = 50\n')
    cfg = load_scenario(f)
    assert (cfg.name, cfg.flock.n_drones, cfg.cost.w_sep) == ("mine", 3, 50.0)


def test_spawn_spacing_defaults_follow_the_authors() -> None:
    assert apply_overrides(SimConfig(), {"flock.n_drones": 5}).flock.grid_spacing == 2.0
    assert apply_overrides(SimConfig(), {"flock.n_drones": 9}).flock.grid_spacing == 1.5
    cfg = apply_overrides(SimConfig(), {"flock.n_drones": 9, "flock.spacing": 1.8})
    assert cfg.flock.grid_spacing == 1.8


def test_spawn_positions_must_match_flock_size() -> None:
    with pytest.raises(ConfigError, match="spawn_positions has 1 rows"):
        apply_overrides(SimConfig(), {"flock.spawn_positions": [[0, 0, 1]]})


def test_timing_substeps() -> None:
    t = SimConfig().timing
    assert t.substeps == round(500 / 17)
    assert abs(t.physics_hz / t.substeps - 17.24) < 0.01


#: Every shield key but the error bound at the library's ShieldParams defaults (the binary rule).
_BINARY = {f"shield.{f.name}": getattr(ShieldParams(), f.name)
           for f in dataclasses.fields(ShieldParams)
           if f.name not in ("dist_thr", "tick", "range_error")}  # fmt: skip


def test_shield_section_builds_the_policy_shield() -> None:
    """On by default with the closed-loop preset's rules; separation and tick from the
    simulation; the error bound 3 sigma of the range section unless set; off gives None."""
    shield = SimConfig().agent_policy().shield
    preset = presets.CLOSED_LOOP_SHIELD
    assert shield is not None
    for f in dataclasses.fields(ShieldParams):
        if f.name not in ("dist_thr", "tick", "range_error"):
            assert getattr(shield, f.name) == getattr(preset, f.name), f.name
    assert shield.range_error == pytest.approx(3 * SimConfig().range.sigma)
    exact = apply_overrides(SimConfig(), {"range.sigma": 0.0}).agent_policy().shield
    assert exact is not None and exact.range_error == 0.0
    set_e = apply_overrides(SimConfig(), {"range.sigma": 0.0, "shield.range_error": 0.05})
    assert set_e.agent_policy().shield is not None
    assert set_e.agent_policy().shield.range_error == 0.05  # type: ignore[union-attr]
    assert apply_overrides(SimConfig(), {"shield.enabled": False}).agent_policy().shield is None
    binary = {**_BINARY, "shield.enabled": True, "shield.max_step": 0.12, "metrics.r_safety": 0.2}
    cfg = apply_overrides(SimConfig(), binary)
    shield = cfg.agent_policy().shield
    assert shield is not None and shield.caps is None
    assert shield.dist_thr == pytest.approx(2 * cfg.vehicle.r_drone + 0.2)
    assert shield.tick == pytest.approx(cfg.timing.substeps / cfg.timing.physics_hz)
    assert shield.max_step == 0.12


def test_the_closed_loop_shields_separation_is_the_simulations() -> None:
    """The preset's shield is stated for dist_thr 0.28 m: the simulation's default."""
    cfg = SimConfig()
    assert 2 * cfg.vehicle.r_drone + cfg.metrics.r_safety == pytest.approx(
        presets.CLOSED_LOOP_SHIELD.dist_thr)


def test_presets_set_the_shield() -> None:
    """Only the closed-loop preset has a shield; the others switch it off, and a scenario on
    them flies without it."""
    assert preset_overrides("closed-loop")["shield.enabled"] is True
    assert "shield.range_error" not in preset_overrides("closed-loop")
    for name in ("seed-literal", "authors", "authors-code"):
        assert preset_overrides(name)["shield.enabled"] is False
    assert load_scenario("literal").agent_policy().shield is None
    assert load_scenario("aerial-a").agent_policy().shield is not None


def test_shield_give_way_needs_a_channel_per_drone() -> None:
    """With fewer channels than drones the give-way rule cannot tell the drones apart: the
    config says so; the large scenarios with channels fly without the shield."""
    with pytest.raises(ConfigError, match="give_way"):
        apply_overrides(SimConfig(), {"flock.n_drones": 9, "flock.channels": 4})
    no_way = {"shield.give_way": False, "shield.escape_wait": None, "shield.escape_rest": None,
              "shield.escape_gain": None}  # fmt: skip
    cfg = apply_overrides(SimConfig(), {"flock.n_drones": 9, "flock.channels": 4, **no_way})
    assert cfg.agent_policy().shield is not None
    for name in ("large-1000", "large-1000-metric"):
        assert load_scenario(name).agent_policy().shield is None


def test_shield_section_rejects_bad_bounds() -> None:
    with pytest.raises(ConfigError, match="speed_limit"):
        apply_overrides(SimConfig(), {"shield.speed_limit": 0.0})


@pytest.mark.parametrize("option", ["reset_on_stop", "brake_on_stop"])
def test_shield_section_carries_its_stop_options(option: str) -> None:
    cfg = apply_overrides(SimConfig(), {**_BINARY, "shield.enabled": True,
                                        f"shield.{option}": True})  # fmt: skip
    shield = cfg.agent_policy().shield
    assert shield is not None and getattr(shield, option) is True
    assert getattr(SimConfig().shield, option) is getattr(presets.CLOSED_LOOP_SHIELD, option)
    with pytest.raises(ConfigError, match=option):
        apply_overrides(SimConfig(), {f"shield.{option}": "yes"})


def test_shield_section_carries_the_inferred_rule() -> None:
    """The inferred rule's keys reach ShieldParams; by default they are the closed-loop
    preset's, and one that the rule rejects (an escape without give-way) is a ConfigError
    naming the section."""
    over = {"shield.enabled": True, "shield.caps": [0.05, 0.2], "shield.stop_lengths": [0.1, 0.3],
            "shield.memory": 3, "shield.infer": True, "shield.rest_length": 0.05,
            "shield.give_way": True, "shield.escape_wait": 4, "shield.escape_rest": 0.01,
            "shield.escape_gain": 1.0}  # fmt: skip
    shield = apply_overrides(SimConfig(), over).agent_policy().shield
    assert shield is not None and shield.infer and shield.give_way
    assert (shield.rest_length, shield.escape_wait, shield.escape_rest, shield.escape_gain) == (
        0.05, 4, 0.01, 1.0)
    default = SimConfig().shield
    assert default.infer and default.give_way and default.escape_wait == 40
    with pytest.raises(ConfigError, match=r"shield: .*give_way"):
        apply_overrides(SimConfig(), {**over, "shield.give_way": False})
