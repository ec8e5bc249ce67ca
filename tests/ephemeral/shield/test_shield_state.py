"""The shield's records as one state (``AgentState.shield``), sized by the policy."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ephemeral import presets
from ephemeral.agent import AgentPolicy, init_agent_state
from ephemeral.decision import ChannelLayout
from ephemeral.shield import ShieldParams, ShieldState, forget_shield_channels, init_shield_state

_GRADED = ShieldParams(dist_thr=0.3, range_error=0.0, caps=(0.05, 0.2),
                       stop_lengths=(0.1, 0.3), memory=4)  # fmt: skip


def test_the_policy_sizes_the_shield_records() -> None:
    """memory m of the policy's shield: (B, m - 1) classes, (B, m - 1, K) neighbour classes,
    all zero (at rest); counters zero, probes NaN; no shield: m = 1."""
    policy = presets.closed_loop().policy(n_neighbours=3)
    assert policy.shield is not None
    m = policy.shield.memory
    s = init_agent_state(8, 4, flock_size=4, policy=policy).shield
    assert s.recent.shape == (8, m - 1) and s.seen.shape == (8, m - 1, 4) and s.memory == m
    assert s.quiet.shape == (8,) and s.band.shape == (8, 4) and s.probe.shape == (8, 4)
    assert not s.recent.any() and not s.seen.any() and not s.quiet.any() and not s.band.any()
    assert np.isnan(s.probe).all()
    bare = init_agent_state(8, 4, policy=AgentPolicy(layout=ChannelLayout(3))).shield
    assert bare.recent.shape == (8, 0) and bare.seen.shape == (8, 0, 4)


def test_the_former_shield_memory_keyword_warns_and_builds_the_same_state() -> None:
    policy = AgentPolicy(layout=ChannelLayout(1), shield=_GRADED)
    new = init_agent_state(2, 2, policy=policy).shield
    with pytest.warns(DeprecationWarning, match="shield_memory is deprecated: pass policy"):
        old = init_agent_state(2, 2, shield_memory=4).shield
    for f in dataclasses.fields(ShieldState):
        a, b = getattr(new, f.name), getattr(old, f.name)
        if a is None or b is None:  # the window record (one reading) and the links (none yet)
            assert a is None and b is None and f.name in ("window", "links")
            continue
        assert a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_array_equal(a, b)
    with pytest.warns(DeprecationWarning), pytest.raises(ValueError, match="not the policy's"):
        init_agent_state(2, 2, shield_memory=3, policy=policy)
    with pytest.warns(DeprecationWarning), pytest.raises(ValueError, match=">= 1 ticks"):
        init_agent_state(2, 2, shield_memory=0)


def test_a_state_that_does_not_fit_the_policy_is_refused_at_the_start() -> None:
    policy = presets.closed_loop().policy(n_neighbours=2)  # give-way: a flock of 3
    with pytest.raises(ValueError, match="n_channels must be the policy's layout's 3, got 4"):
        init_agent_state(3, 4, policy=policy)
    with pytest.raises(ValueError, match="give_way needs a channel for each of the 3 other"):
        init_agent_state(4, 3, policy=policy)
    assert init_agent_state(6, 3, flock_size=3, policy=policy).flock_size == 3


def test_the_former_fields_read_through_with_a_warning() -> None:
    state = init_agent_state(2, 2, policy=AgentPolicy(layout=ChannelLayout(1), shield=_GRADED))
    for name in ("recent", "seen", "quiet", "band", "probe"):
        with pytest.warns(DeprecationWarning, match=f"shield_{name} moved to AgentState.shield"):
            value = getattr(state, f"shield_{name}")
        assert value is getattr(state.shield, name)


def test_forgetting_channels_touches_only_their_neighbour_records() -> None:
    rng = np.random.default_rng(2)
    s = dataclasses.replace(
        init_shield_state(3, 4, _GRADED), seen=rng.integers(0, 3, (3, 3, 4)),
        band=rng.integers(1, 5, (3, 4)), quiet=rng.integers(0, 5, 3),
    )  # fmt: skip
    mask = rng.random((3, 4)) < 0.5
    new = forget_shield_channels(s, mask)
    want_seen = s.seen.copy()
    want_seen.transpose(0, 2, 1)[mask] = -1
    want_band = s.band.copy()
    want_band[mask] = 0
    np.testing.assert_array_equal(new.seen, want_seen)
    np.testing.assert_array_equal(new.band, want_band)
    assert new.recent is s.recent and new.quiet is s.quiet and new.probe is s.probe
