"""The shield's bounds follow the vehicle a config flies (analysis.engine.shield_bounds)."""

from __future__ import annotations

import dataclasses
import re
import tomllib

import numpy as np
import pytest

from analysis.engine.config import (
    ConfigError,
    SimConfig,
    apply_overrides,
    load_scenario,
    scenario_names,
)
from analysis.engine.shield_bounds import (
    ShieldBoundsError,
    check_shield_bounds,
    derive_bounds,
    shipped_shield,
)
from dynamics.control_design import escape_bounds, graded_stop_lengths
from dynamics.params import CF21, P250, VEHICLE_NAMES, CrazyflieParams, LLCParams
from ephemeral.presets import CLOSED_LOOP_SHIELD, VEHICLE_SHIELDS


@pytest.mark.slow
@pytest.mark.parametrize("name", VEHICLE_NAMES)
def test_shipped_bounds_are_the_linear_bounds_rounded_up(name: str) -> None:
    """Each set's shipped shield: its stop lengths and L_0 within 0.01 m above the linear
    bound at the closed loop's rule (29 steps of 2 ms), R and g within 0.001 above; the rule
    itself (caps, memory, reset, escape wait) is the default's."""
    p, s = CrazyflieParams.preset(name), VEHICLE_SHIELDS[name]
    assert s.caps == CLOSED_LOOP_SHIELD.caps and s.memory == CLOSED_LOOP_SHIELD.memory
    assert s.stop_lengths is not None and s.rest_length is not None
    assert s.escape_rest is not None and s.escape_gain is not None and s.escape_wait
    caps = s.caps or ()
    ell = graded_stop_lengths((0.0, *caps), s.memory, p, LLCParams(), tick=0.058,
                              reset_on_stop=True)  # fmt: skip
    got = np.array([s.rest_length, *s.stop_lengths])
    assert np.all(got >= ell) and np.all(got <= ell + 0.01)
    rest, gain = escape_bounds(caps[-1], s.escape_wait, p, LLCParams(), tick=0.058,
                               reset_on_stop=True)  # fmt: skip
    assert rest <= s.escape_rest <= rest + 0.001 and gain <= s.escape_gain <= gain + 0.001
    assert shipped_shield(p) is s


def test_preset_key_swaps_the_vehicle_and_its_shield() -> None:
    cfg = apply_overrides(SimConfig(), {"vehicle.preset": "p250"})
    assert cfg.vehicle == P250
    want = VEHICLE_SHIELDS["p250"]
    assert cfg.shield.stop_lengths == want.stop_lengths
    assert (cfg.shield.rest_length, cfg.shield.escape_rest, cfg.shield.escape_gain) == (
        want.rest_length, want.escape_rest, want.escape_gain)  # fmt: skip
    # later vehicle keys apply on top of the set
    cfg2 = apply_overrides(SimConfig(), {"vehicle.preset": "p250", "vehicle.r_drone": 0.08})
    assert cfg2.vehicle == dataclasses.replace(P250, r_drone=0.08)
    back = apply_overrides(cfg, {"vehicle.preset": "cf21"})
    assert back.vehicle == CF21 and back.shield == SimConfig().shield


def test_unknown_preset_and_short_bounds_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"vehicle\.preset: unknown vehicle preset 'x'"):
        apply_overrides(SimConfig(), {"vehicle.preset": "x"})
    with pytest.raises(ConfigError, match="expects a name"):
        apply_overrides(SimConfig(), {"vehicle.preset": 3})
    # the default's escape R (0.028 m) is below P250's 0.029 m
    with pytest.raises(ConfigError, match="shorter than those derived for this drone"):
        apply_overrides(SimConfig(), {"vehicle.preset": "p250", "shield.escape_rest": 0.028})
    # with the shield off nothing is checked
    cfg = apply_overrides(SimConfig(), {"vehicle.preset": "p250", "shield.escape_rest": 0.028,
                                        "shield.enabled": False})  # fmt: skip
    assert cfg.vehicle == P250


def test_check_derives_for_a_vehicle_that_is_no_named_set() -> None:
    """A heavier drone under the same LLC: the bounds are derived for it (a few seconds), and
    the message gives them as config keys."""
    heavy = dataclasses.replace(P250, mass=0.036)
    want = derive_bounds(heavy, LLCParams(), CLOSED_LOOP_SHIELD.caps or (), 10, True, 40,
                         0.058, 0.002)  # fmt: skip
    short = dataclasses.replace(CLOSED_LOOP_SHIELD, escape_rest=(want.escape_rest or 0) - 0.001)
    with pytest.raises(ShieldBoundsError, match=r"--set shield.escape_rest="):
        check_shield_bounds(short, heavy, LLCParams(), 29, 0.002)
    ok = dataclasses.replace(CLOSED_LOOP_SHIELD, stop_lengths=want.stop_lengths,
                             rest_length=want.rest_length, escape_rest=want.escape_rest,
                             escape_gain=want.escape_gain)  # fmt: skip
    check_shield_bounds(ok, heavy, LLCParams(), 29, 0.002)


def _set_values(message: str) -> dict[str, object]:
    """The ``--set key=value`` pairs of a refusal's message, values parsed as TOML."""
    pairs = re.findall(r"--set (shield\.\w+)=(\[[^\]]*\]|[^ )]+)", message)
    return {k: tomllib.loads(f"v = {v}")["v"] for k, v in pairs}


def test_a_slower_tick_than_the_shipped_bounds_is_refused_with_its_own_bounds() -> None:
    """timing.range_hz = 10 (50 steps of 2 ms): the shipped stop lengths are the 17 Hz tick's
    and shorter than the slower tick's, so the config is refused; the message names the tick
    and gives bounds that cover the linear stop lengths at 0.1 s, and with them it is
    accepted. With the shield off nothing is checked."""
    s = CLOSED_LOOP_SHIELD
    with pytest.raises(ConfigError, match=r"a tick of 50 x 0\.002 s .*timing\.range_hz = 17"
                       ) as err:  # fmt: skip
        apply_overrides(SimConfig(), {"timing.range_hz": 10.0})
    sets = _set_values(str(err.value))
    ell = graded_stop_lengths((0.0, *(s.caps or ())), s.memory, CF21, LLCParams(), tick=0.1,
                              dt=0.002, reset_on_stop=s.reset_on_stop)  # fmt: skip
    got = np.asarray(sets["shield.stop_lengths"])
    assert got.shape == (len(ell) - 1,)
    assert np.all(got >= ell[1:]) and np.all(got < ell[1:] + 0.01 + 1e-12)
    assert float(sets["shield.rest_length"]) >= ell[0]  # type: ignore[arg-type]
    assert sets["shield.stop_lengths"] != list(s.stop_lengths or ())  # 17 Hz's do not do
    cfg = apply_overrides(SimConfig(), {"timing.range_hz": 10.0, **sets})
    shield = cfg.agent_policy().shield
    assert shield is not None and shield.tick == pytest.approx(0.1)
    off = apply_overrides(SimConfig(), {"timing.range_hz": 10.0, "shield.enabled": False})
    assert off.agent_policy().shield is None


def test_the_shipped_scenarios_keep_the_reference_tick_unchecked() -> None:
    """Every shipped scenario flies the 29 x 2 ms tick, as does a range rate that rounds to
    it: none is refused and the shield's bounds are the shipped ones."""
    for name in scenario_names():
        cfg = load_scenario(name)
        assert cfg.timing.substeps == 29 and cfg.timing.physics_hz == 500.0, name
    near = apply_overrides(SimConfig(), {"timing.range_hz": 17.5})  # round(500 / 17.5) = 29
    shield = near.agent_policy().shield
    assert shield is not None and shield.stop_lengths == CLOSED_LOOP_SHIELD.stop_lengths
