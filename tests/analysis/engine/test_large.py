"""Large flocks: neighbour channels that change (``flock.channels``) and a sensing range."""

from __future__ import annotations

import numpy as np
import pytest
from configs import sim_config

from analysis.engine.config import ConfigError, SimConfig
from analysis.engine.loop import initial_state, loop_context, simulate
from analysis.engine.results import contact_summary, fragment_summary
from analysis.engine.stages import evolve, sense
from analysis.engine.world import heard_neighbours, others_index, true_ranges


def _cfg(**over: object) -> SimConfig:
    base: dict[str, object] = {
        "timing.duration": 3.0, "timing.hover_time": 0.5, "flock.n_drones": 12,
        "range.sigma": 0.0,
        "shield.enabled": False,  # the channels alone (test_local_shield.py: with the shield)
    }  # fmt: skip
    base.update(over)
    return sim_config(base, "aerial-a")


def _brute_heard(pos: np.ndarray, c: int, max_range: float) -> list[set[int]]:
    """The c nearest others within max_range of each drone, from all pairwise distances."""
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    out = []
    for row in d:
        order = [int(j) for j in np.argsort(row, kind="stable")[:c] if row[j] <= max_range]
        out.append(set(order))
    return out


@pytest.mark.parametrize("max_range", [np.inf, 3.0, 1.0])
def test_heard_neighbours_are_the_nearest_in_range(max_range: float) -> None:
    rng = np.random.default_rng(5)
    pos = rng.uniform(0.0, 6.0, (2, 40, 3))
    got = heard_neighbours(pos, 5, max_range)
    for r in range(2):
        want = _brute_heard(pos[r], 5, max_range)
        for i in range(40):
            ids = got[r, i][got[r, i] >= 0]
            assert set(ids.tolist()) == want[i]
            d = np.linalg.norm(pos[r, ids] - pos[r, i], axis=-1)
            assert np.all(np.diff(d) >= 0.0)  # nearest first
            assert np.all(got[r, i][len(ids):] == -1)  # padding only at the end


def test_all_channels_without_range_limit_read_the_dense_ranges_permuted() -> None:
    """channels = N - 1, unlimited range: every drone is heard at the first reading and keeps
    its channel; each reading is the dense reading of the drone its channel carries."""
    cfg = _cfg(**{"flock.channels": 11})
    ctx = loop_context(cfg, [1, 2])
    ls = initial_state(ctx)
    rng = np.random.default_rng(0)
    others = others_index(12)
    for tick in range(4):
        quad = evolve(ls.quad, pos=ls.quad.pos + rng.normal(0.0, 0.3, ls.quad.pos.shape))
        ls = evolve(ls, quad=quad)
        reading, ls = sense(ctx, ls, 0.1 * tick)
        assert ls.slots is not None and reading.changed is not None
        assert reading.changed[:, :-1].all() == (tick == 0)
        assert not reading.changed.any() or tick == 0
        dense = true_ranges(ls.quad.pos, reading.target, others).reshape(24, 12)
        slots = ls.slots.reshape(24, 11)
        me = np.arange(24) % 12
        col = np.where(slots > me[:, None], slots - 1, slots)  # index among the others
        np.testing.assert_array_equal(reading.ranges[:, :-1], dense[np.arange(24)[:, None], col])
        np.testing.assert_array_equal(reading.ranges[:, -1], dense[:, -1])


def test_limited_range_links_only_drones_in_range_and_rereads_a_changed_channel() -> None:
    cfg = _cfg(**{"flock.channels": 3, "range.max_range": 2.0})
    ctx = loop_context(cfg, [1])
    ls = initial_state(ctx)
    reading, ls = sense(ctx, ls, 0.0)
    pos = ls.quad.pos[0]
    assert ls.slots is not None
    for i in range(12):
        for s, j in enumerate(ls.slots[0, i]):
            if j < 0:
                assert np.isnan(reading.ranges[i, s])
            else:
                assert reading.ranges[i, s] == pytest.approx(np.linalg.norm(pos[j] - pos[i]))
                assert reading.ranges[i, s] <= 2.0
    # drone 0 jumps far away: its channels empty, and the channels that carried it change
    far = ls.quad.pos.copy()
    far[0, 0] += 50.0
    before = ls.slots.copy()
    reading, ls = sense(ctx, evolve(ls, quad=evolve(ls.quad, pos=far)), 0.1)
    assert (ls.slots[0, 0] == -1).all() and np.isnan(reading.ranges[0, :-1]).all()
    carried = before[0] == 0
    assert carried.any()
    assert reading.changed is not None
    assert reading.changed.reshape(12, 4)[:, :-1][carried].all()
    assert not (ls.slots[0] == 0).any()


def test_flock_with_channels_flies_deterministically() -> None:
    cfg = _cfg(**{"flock.channels": 4, "range.max_range": 4.0, "flock.neighbourhood":
                  "topological", "flock.k": 3, "range.sigma": 0.05})  # fmt: skip
    a = simulate(cfg, seeds=[1, 2])
    b = simulate(cfg, seeds=[1, 2])
    assert np.isfinite(a.positions).all()
    np.testing.assert_array_equal(a.positions, b.positions)
    assert not np.array_equal(a.positions[0], a.positions[1])
    assert a.explored[:, a.times > 0].any()  # the agents do explore and decide


def test_channels_config_is_validated() -> None:
    with pytest.raises(ConfigError, match=r"flock\.channels"):
        _cfg(**{"flock.channels": 12})
    with pytest.raises(ConfigError, match=r"flock\.channels"):
        _cfg(**{"flock.channels": 0})
    with pytest.raises(ConfigError, match=r"search\.predictor"):
        _cfg(**{"flock.channels": 4, "search.predictor": "oracle"})
    assert _cfg(**{"flock.channels": 4}).agent_policy().layout.n_neighbours == 4
    assert _cfg().agent_policy().layout.n_neighbours == 11


def test_tree_contacts_equal_the_dense_pairs() -> None:
    rng = np.random.default_rng(2)
    pos = rng.uniform(0.0, 6.0, (5, 300, 3))  # dense enough for contacts
    times = np.arange(5) * 0.1
    tree = contact_summary(times, pos, 0.07)
    dense = contact_summary(times, pos, 0.07, chunk=2)  # an explicit chunk: the pairwise path
    assert tree["n_contacts"] > 0
    assert tree == dense


def test_fragment_summary_of_a_flock_that_splits() -> None:
    cfg = _cfg(**{"flock.channels": 3, "flock.neighbourhood": "topological", "flock.k": 3})
    run = simulate(cfg, seeds=[1])
    whole = fragment_summary(run, 0)
    assert whole["n_fragments"] == 1 and whole["largest_fragment"] == 12
    run.positions[0, -1, 6:] += 100.0  # half the flock moved far away at the last sample
    split = fragment_summary(run, 0)
    assert split["n_fragments"] == 2 and split["max_fragments"] == 2
    assert split["largest_fragment"] == 6 and len(split["fragment_radii"]) == 2


def test_layered_spawn_is_a_block_of_sheets() -> None:
    from analysis.engine.world import spawn_grid, spawn_positions

    cfg = _cfg(**{"flock.n_drones": 12, "flock.spawn_layers": 3, "flock.spawn_height": 1.0,
                  "flock.spacing": 1.5})  # fmt: skip
    pos = spawn_positions(cfg)
    np.testing.assert_array_equal(np.unique(pos[:, 2]), [1.0, 2.5, 4.0])
    for layer, z in enumerate((1.0, 2.5, 4.0)):  # each layer the sheet of its 4 drones
        np.testing.assert_array_equal(pos[4 * layer : 4 * layer + 4],
                                      spawn_grid(4, 1.5, z, cfg.flock.spawn_center))
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + 10 * np.eye(12)
    assert d.min() == pytest.approx(1.5)
    f = _cfg(**{"flock.n_drones": 12}).flock  # one layer: the authors' sheet
    np.testing.assert_array_equal(spawn_positions(_cfg(**{"flock.n_drones": 12})),
                                  spawn_grid(12, f.grid_spacing, f.spawn_height, f.spawn_center))
    with pytest.raises(ConfigError, match="spawn_layers"):
        _cfg(**{"flock.spawn_layers": 0})


def test_floor_term_reads_the_altimeter_in_aerial_a() -> None:
    cfg = _cfg(**{"cost.w_floor": 1000.0, "flock.spawn_height": 1.6, "timing.duration": 2.0})
    ctx = loop_context(cfg, [1])
    reading, _ = sense(ctx, initial_state(ctx), 0.0)
    assert reading.z is not None and reading.z.shape == (12,)
    assert np.allclose(reading.z, 1.6, atol=0.1)  # the altimeter's 0.01 m noise
    plain = loop_context(_cfg(), [1])
    assert sense(plain, initial_state(plain), 0.0)[0].z is None
