"""Tests of analysis.engine.config: keys, overrides, coercion, scenario files, errors."""

from __future__ import annotations

import dataclasses
import re
import typing
from pathlib import Path

import pytest

from analysis.engine.config import (
    MAX_SUGGESTIONS,
    ConfigError,
    SearchSection,
    SimConfig,
    apply_overrides,
    config_keys,
    config_to_dict,
    load_scenario,
    parse_override,
    preset_overrides,
    scenario_names,
    section_keys,
)
from ephemeral import AgentPolicy, ShieldParams, presets
from ephemeral.decision import ChannelLayout, CostModel


def _records(cls: type) -> list[type]:
    """``cls`` and the parameter records nested in its fields, depth first."""
    out = [cls]
    for f in dataclasses.fields(cls):
        hint = typing.get_type_hints(cls)[f.name]
        for arg in (hint, *typing.get_args(hint)):
            if dataclasses.is_dataclass(arg) and isinstance(arg, type) and arg not in out:
                out += [r for r in _records(arg) if r not in out]
    return out


#: The fields of the records the loop flies that no key names: set from other keys (each with
#: the keys that set it) or fixed by the loop (one target channel, no obstacle channels).
_DERIVED = {
    (AgentPolicy, "estimator"): ("estimator.*", "authors.callback_hz"),
    (AgentPolicy, "cost"): ("flock.case", "cost.*", "search.use_calm"),
    (AgentPolicy, "layout"): ("flock.n_drones", "flock.channels"),
    (AgentPolicy, "shield"): ("shield.*",),
    (CostModel, "case"): ("flock.case",),
    (CostModel, "weights"): ("cost.*",),
    (CostModel, "use_calm"): ("search.use_calm",),
    (ChannelLayout, "n_neighbours"): ("flock.n_drones", "flock.channels"),
    (ShieldParams, "dist_thr"): ("vehicle.r_drone", "metrics.r_safety"),
    (ShieldParams, "tick"): ("timing.physics_hz", "timing.range_hz"),
    (ShieldParams, "range_error"): ("shield.range_error", "range.sigma"),
}
_FIXED = {(ChannelLayout, "n_targets"), (ChannelLayout, "n_obstacles"),
          (CostModel, "use_obstacles")}  # fmt: skip


def _key_fields() -> dict[tuple[type, str], list[str]]:
    """(declaring class, field) -> the TOML keys that name it, walking the sections."""
    named: dict[tuple[type, str], list[str]] = {}
    for f in dataclasses.fields(SimConfig):
        if f.name == "name":
            continue
        for key, where in section_keys(typing.get_type_hints(SimConfig)[f.name]).items():
            assert key in {g.name for g in dataclasses.fields(where.owner)}, key
            named.setdefault((where.owner, key), []).append(f"{f.name}.{key}")
    return named


def test_every_toml_key_is_exactly_one_field() -> None:
    """The keys are the sections' fields and their records' fields, by name: no key names two
    fields, no field has two keys, and nothing else is a key."""
    named = _key_fields()
    assert all(len(keys) == 1 for keys in named.values()), {
        f: k for f, k in named.items() if len(k) > 1}
    walked = {keys[0] for keys in named.values()}
    assert set(config_keys()) == walked | {"name", "vehicle.preset"}
    assert "shield.dist_thr" not in walked and "shield.tick" not in walked


def test_every_field_the_loop_flies_is_reachable_from_a_scenario_toml() -> None:
    """Walk the sections and the records the loop builds (the policy, its estimator, cost,
    layout and shield): each field has a key, or is set from named keys, or fixed."""
    named = _key_fields()
    roots = [typing.get_type_hints(SimConfig)[f.name] for f in dataclasses.fields(SimConfig)
             if f.name != "name"]  # fmt: skip
    records = {r for root in (*roots, AgentPolicy) for r in _records(root)}
    missing = []
    for record in records:
        for f in dataclasses.fields(record):
            where = (record, f.name)
            if where in named or where in _FIXED:
                continue
            if where in _DERIVED:
                keys = _DERIVED[where]
                assert all(k.endswith("*") or k in config_keys() for k in keys), keys
                continue
            missing.append(f"{record.__name__}.{f.name}")
    # the embedding records' own fields are how a section holds its keys
    assert sorted(missing) == ["FlockSection.rules", "SearchSection.actuation",
                               "SearchSection.rules", "ShieldSection.rules"]


def test_the_set_point_action_has_one_declaration() -> None:
    """search.action and search.velocity_gain are the preset's Actuation fields, not fields of
    the section: one type, default and check, and a preset's overrides carry its values."""
    keys = section_keys(SearchSection)
    assert keys["action"].owner is presets.Actuation is keys["velocity_gain"].owner
    own = {f.name for f in dataclasses.fields(SearchSection)}
    assert {"action", "velocity_gain"}.isdisjoint(own)
    assert list(keys)[:4] == ["eps_q", "n_q", "action", "velocity_gain"]  # the written order
    over = preset_overrides("authors")
    assert (over["search.action"], over["search.velocity_gain"]) == ("velocity", 1.5)
    cfg = apply_overrides(SimConfig(), {"search.action": "velocity", "search.velocity_gain": 2})
    assert cfg.search.actuation == presets.Actuation("velocity", 2.0)
    with pytest.raises(ConfigError, match=r"search\.velocity_gain must be > 0 1/s, got -1\.0"):
        apply_overrides(SimConfig(), {"search.velocity_gain": -1})


def _changed(value: object, hint: object) -> object:
    """A different value of the annotated type (independent of the config's code)."""
    if typing.get_origin(hint) is typing.Literal:
        args = typing.get_args(hint)
        return args[(args.index(value) + 1) % len(args)]
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return value * 1.25 if value else 0.5
    if isinstance(value, tuple):
        return [v * 1.1 for v in value]
    return 0.5  # None: an optional length or coefficient


_NO_ESCAPE = {"shield.give_way": False, "shield.escape_wait": None, "shield.escape_rest": None,
              "shield.escape_gain": None}  # fmt: skip


def test_every_policy_and_shield_key_reaches_the_flown_policy() -> None:
    """Change one key of the policy's or the shield's rules in a scenario file: the policy
    the loop flies has that value in that field (on the default, or, where the shield's rules
    need a partner, on the binary rule or the rule without give-way)."""
    bases = [{}, {**_BINARY, "shield.enabled": True}, _NO_ESCAPE,
             {"search.explore_sign": "random"}]  # hold "none" needs a sign decided per tick
    named = _key_fields()
    reached, rejected = set(), {}
    for (owner, name), (key,) in named.items():
        if owner not in (AgentPolicy, ShieldParams):
            continue
        for base in bases:
            cfg = apply_overrides(SimConfig(), base)
            sec = getattr(cfg, key.split(".")[0])
            hint = typing.get_type_hints(owner)[name]
            new = _changed(getattr(sec, name), hint)
            try:
                flown = apply_overrides(cfg, {key: new}).agent_policy()
            except ConfigError as exc:
                rejected[key] = str(exc)
                continue
            record = flown if owner is AgentPolicy else flown.shield
            got = getattr(record, name)
            assert got == (tuple(new) if isinstance(new, list) else new), key
            reached.add(key)
            break
    assert len(reached) == 14 + 17 and not set(rejected) - reached, rejected
    assert {"search.hold", "search.backend", "shield.window", "shield.relative_speed"} <= reached


def test_override_changes_only_that_key() -> None:
    cfg = SimConfig()
    new = apply_overrides(cfg, {"cost.w_sep": 120, "flock.n_drones": 9})
    assert new.cost.w_sep == 120.0 and isinstance(new.cost.w_sep, float)
    assert new.flock.n_drones == 9
    assert new.cost.w_coh == cfg.cost.w_coh
    assert new.estimator == cfg.estimator
    assert cfg.cost.w_sep != 120.0  # the input is not modified


def _named_keys(message: str) -> list[str]:
    """The valid keys a message names, in order of appearance."""
    valid = set(config_keys())
    return [w for w in re.findall(r"[a-z_]+\.[a-z_0-9]+", message) if w in valid]


@pytest.mark.parametrize(
    ("typo", "meant"),
    [("cost.w_sepp", "cost.w_sep"), ("flock.n_drone", "flock.n_drones"),
     ("flok.n_drones", "flock.n_drones"), ("timing.durration", "timing.duration"),
     ("range.sigm", "range.sigma")],
)  # fmt: skip
def test_unknown_key_suggests_at_most_five_close_keys(typo: str, meant: str) -> None:
    """The key meant comes first, at most five keys are named (not the ~170 valid ones),
    and the message stays one short line."""
    with pytest.raises(ConfigError) as exc:
        apply_overrides(SimConfig(), {typo: 1.0})
    message = str(exc.value)
    assert message.startswith(f"unknown config key {typo!r}; did you mean {meant}")
    named = _named_keys(message)
    assert named[0] == meant and 1 <= len(named) <= MAX_SUGGESTIONS == 5
    assert len(config_keys()) > 100 and len(message) < 300 and "\n" not in message


def test_a_key_close_to_nothing_gets_the_sections() -> None:
    with pytest.raises(ConfigError) as exc:
        apply_overrides(SimConfig(), {"qqqq": 1})
    message = str(exc.value)
    assert "no key is close; the sections: altimeter, authors, cost," in message
    assert _named_keys(message) == []


def test_every_unknown_key_is_reported_at_once_and_nothing_applies(tmp_path: Path) -> None:
    """A scenario file with three bad keys: one error names all three, each with its own
    suggestion (the first bad key used to hide the others)."""
    f = tmp_path / "typos.toml"
    f.write_text("[flock]\nn_drone = 3\n[cost]\nw_sepp = 50\n[timing]\ndurration = 3\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(f)
    message = str(exc.value)
    assert message.startswith("unknown config keys 'flock.n_drone' (did you mean flock.n_drones")
    for typo, meant in (("cost.w_sepp", "cost.w_sep"), ("timing.durration", "timing.duration")):
        assert f"{typo!r} (did you mean {meant}" in message
    assert "\n" not in message


def test_every_rejected_value_is_reported_at_once() -> None:
    """Values rejected in several sections (coercion and a record's own check) in one error."""
    cfg = SimConfig()
    bad = {"flock.n_drones": "x", "timing.duration": -1.0, "cost.w_sep": "a", "cost.w_coh": "b"}
    with pytest.raises(ConfigError) as exc:
        apply_overrides(cfg, bad)
    message = str(exc.value)
    assert message.startswith("4 invalid values: ")
    for part in ("flock.n_drones expects an integer, got 'x'", "timing.duration must be > 0",
                 "cost.w_sep expects a number, got 'a'", "cost.w_coh expects a number, got 'b'"):
        assert part in message
    assert cfg == SimConfig()  # the input is not modified
    with pytest.raises(ConfigError) as one:  # a single bad value keeps its own message
        apply_overrides(cfg, {"timing.duration": -1.0})
    assert str(one.value).startswith("timing.duration must be > 0")


@pytest.mark.parametrize("text", ["", "# only a comment\n", "[flock]\n[cost]\n"])
def test_a_scenario_file_that_sets_nothing_is_an_error(tmp_path: Path, text: str) -> None:
    f = tmp_path / "empty.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=r"empty\.toml' sets nothing \(no key in it\)"):
        load_scenario(f)


def test_a_name_alone_flies_the_defaults(tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text('name = "mine"\n')
    assert load_scenario(f) == dataclasses.replace(SimConfig(), name="mine")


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


def test_shield_give_way_flies_on_local_channels() -> None:
    """With fewer channels than drones the give-way rule reads the drone on each channel
    (``ephemeral.shield.links``): the config accepts it; the large scenarios' files still
    turn the shield off."""
    cfg = apply_overrides(SimConfig(), {"flock.n_drones": 9, "flock.channels": 4})
    shield = cfg.agent_policy().shield
    assert shield is not None and shield.give_way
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


def test_the_closed_loop_default_scenario_flies_the_default_policy() -> None:
    """The shipped default (aerial-a: the closed-loop preset, exact ranges, 5 drones) flies
    the closed-loop preset's policy for its 4 neighbour channels, and without its shield the
    default config flies ``AgentPolicy()`` (the defaults' one source)."""
    assert load_scenario("aerial-a").agent_policy() == presets.closed_loop().policy(4)
    plain = apply_overrides(SimConfig(), {"shield.enabled": False}).agent_policy()
    assert plain == AgentPolicy(layout=ChannelLayout(4))
    assert SimConfig().estimator == AgentPolicy().estimator
    assert SimConfig().cost == AgentPolicy().cost.weights


def test_a_bad_choice_names_its_key_and_the_choices() -> None:
    with pytest.raises(ConfigError, match=r"search\.explore_sign must be one of \('random', "
                                          r"'cost', 'cost-once', 'compare'\), got 'up'"):
        apply_overrides(SimConfig(), {"search.explore_sign": "up"})
    with pytest.raises(ConfigError, match=r"flock\.neighbourhood must be one of \('global', "):
        apply_overrides(SimConfig(), {"flock.neighbourhood": "all"})
    with pytest.raises(ConfigError, match=r"search\.eps_q must be a finite number > 0 m, got 0"):
        apply_overrides(SimConfig(), {"search.eps_q": 0.0})
    with pytest.raises(ConfigError, match=r"shield\.memory must be an integer >= 1 ticks"):
        apply_overrides(SimConfig(), {"shield.memory": 0})


def test_hold_and_backend_are_keys_written_only_off_their_defaults(tmp_path: Path) -> None:
    """search.hold and search.backend are AgentPolicy's fields, set from a scenario file; a
    stored config (config_to_dict, the rows of summary.json and run.json) holds them only
    when they differ from the defaults, so rows stored before they were keys are unchanged,
    and a row without them reads back as the defaults."""
    default = config_to_dict(SimConfig())["search"]
    assert "hold" not in default and "backend" not in default
    assert list(default) == ["eps_q", "n_q", "action", "velocity_gain", "veto_distance",
                             "explore_sign", "sign_step", "range_filter", "range_floor",
                             "schedule", "slice_time", "use_calm", "predictor"]
    assert {"search.hold", "search.backend"} <= set(config_keys())
    path = tmp_path / "held.toml"
    path.write_text('[search]\nexplore_sign = "random"\nhold = "none"\nbackend = "numpy"\n')
    cfg = load_scenario(path)
    policy = cfg.agent_policy()
    assert (policy.hold, policy.backend, policy.explore_sign) == ("none", "numpy", "random")
    written = config_to_dict(cfg)["search"]
    assert (written["hold"], written["backend"]) == ("none", "numpy")
    assert list(written)[-4:] == ["hold", "backend", "use_calm", "predictor"]
    # one key off its default: only that one is written; the policy flies the other's default
    one = apply_overrides(SimConfig(), {"search.backend": "numpy"})
    assert "hold" not in config_to_dict(one)["search"]
    assert one.agent_policy().hold == "window" == AgentPolicy().hold
    with pytest.raises(ConfigError, match=r"search\.hold must be one of \('window', 'none'\)"):
        apply_overrides(SimConfig(), {"search.hold": "always"})
    with pytest.raises(ConfigError, match='cost-once" needs hold "window"'):
        apply_overrides(SimConfig(), {"search.hold": "none"})
