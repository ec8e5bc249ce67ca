"""The shield on local channels (ephemeral.shield.links): ids per link, unheard drones.

* The guarantee: a worst-case kinematic flock (the allowances of ``worst_case.Escape``) whose
  radio links each drone to its c nearest drones (by true distance, A6) keeps every pair at
  least dist_thr apart; without the charge for unheard drones it does not.
* The seed's layout with its ids is the same bits as without them; the compiled pass and
  the array form agree with links.
* The records of a channel whose drone changed are forgotten; give-way compares ids.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_shield_escape import _ESC
from test_shield_kernel import _assert_same_bytes, _params, _tick_case
from worst_case import Adversary, Escape, Flight, min_over_tick, nearest, pairwise, towards

from ephemeral.decision import assign_channels
from ephemeral.errors import ShapeError
from ephemeral.presets import CLOSED_LOOP_SHIELD
from ephemeral.shield import ShieldParams, ShieldState, _fastpath, init_shield_state, tick
from ephemeral.shield.links import check_links, follow_links, link_inputs, unheard_reading
from ephemeral.shield.tick import gives_way_to, shield_tick


def _nearest_ids(p: np.ndarray, c: int, max_range: float | None) -> np.ndarray:
    """(n, c) the c nearest drones of each drone by true distance, nearest first, -1 where
    fewer are within ``max_range`` (the radio of A6, from all pairwise distances)."""
    d = pairwise(p)
    np.fill_diagonal(d, np.inf)
    ids = np.argsort(d, axis=1, kind="stable")[:, :c]
    far = np.take_along_axis(d, ids, axis=1) > (np.inf if max_range is None else max_range)
    return np.where(far, -1, ids)


class Linked(Escape):
    """:class:`worst_case.Escape` with the shield of the closed loop on local channels:
    :func:`ephemeral.shield.tick.shield_tick` with the links and its own records; a drone
    that escaped is one whose probe changed (the escape's last move)."""

    def __init__(self, params: ShieldParams, c: int) -> None:
        super().__init__(params)
        self.c = c

    def start(self, n: int, adv: Adversary) -> None:
        super().start(n, adv)
        self.state = init_shield_state(n, self.c + 1, self.params)  # the target channel last
        self.n = n

    def decide_linked(self, meas: np.ndarray, links: np.ndarray, want: np.ndarray) -> np.ndarray:
        before = self.state.probe
        q, stopped, self.state = shield_tick(
            self.params, self.state, np.arange(self.n), meas, want, None, links, self.n
        )
        assert stopped is not None
        same = (self.state.probe == before) | (np.isnan(self.state.probe) & np.isnan(before))
        self.escaped = ~np.all(same, axis=1)
        self.lengths.append(np.linalg.norm(q, axis=1))
        return self.lengths[-1]


def fly_linked(
    p: np.ndarray, rule: Linked, rng: np.random.Generator, ticks: int,
    adv: Adversary, max_range: float | None = None,
) -> Flight:  # fmt: skip
    """``worst_case.fly`` on local channels: each tick the c nearest drones (kept in their
    channels by :func:`assign_channels`), readings off by ``range_error`` times a sign of
    ``adv.signs``; the closest approach over the flight (on each tick's segments)."""
    n = len(p)
    rule.start(n, adv)
    slots = np.full((n, rule.c), -1, dtype=np.intp)
    budget = np.zeros(n)
    frac = np.broadcast_to(np.asarray(adv.step_frac, dtype=float), (n,))
    top = rule.top(adv)
    flight = Flight(worst=float(pairwise(p)[~np.eye(n, dtype=bool)].min()))
    e = rule.params.range_error
    for _ in range(ticks):
        slots, _ = assign_channels(slots, _nearest_ids(p, rule.c, max_range))
        d = pairwise(p)
        true_r = np.where(slots >= 0, d[np.arange(n)[:, None], np.maximum(slots, 0)], np.nan)
        meas = true_r + e * rng.choice(np.asarray(adv.signs), size=true_r.shape)
        lengths = rule.decide_linked(meas, slots, rule.moves(rng, n, adv))
        budget = rule.allow(budget, lengths, adv)
        way = towards(p, nearest(p) if adv.aim is None else adv.aim)
        step = np.minimum(frac * top, budget) * (rng.random(n) >= np.asarray(adv.hold))
        p_new = p + step[:, None] * way
        budget = budget - step
        flight.worst = min(flight.worst, min_over_tick(p, p_new))
        p = p_new
    return flight


#: The worst-case flocks' grid spacing, m: close enough that drones approach (the closest
#: pairs end at dist_thr + e), far enough that they move.
SPACING = 0.9


def _scene(seed: int, n: int, spacing: float) -> tuple[np.ndarray, Adversary]:
    """n drones on a jittered grid ``spacing`` apart (every pair at least 0.6 spacing), each
    flying at a drawn other drone (often one it does not hear), some holding still."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(n ** (1 / 3)))
    grid = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    p = (grid[:n] + rng.uniform(-0.2, 0.2, (n, 3))) * spacing
    aim = (np.arange(n) + rng.integers(1, n, n)) % n
    adv = Adversary(step_frac=rng.uniform(0.2, 1.0, n), hold=rng.uniform(0.0, 0.5, n), aim=aim)
    return p, adv


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("c", [2, 4])
def test_a_local_worst_case_flock_never_comes_closer_than_dist_thr(seed: int, c: int) -> None:
    """27 drones ``SPACING`` apart, each hearing its c nearest, flying at a drawn drone for 120
    ticks with every allowance of the escape rule: no pair below dist_thr, and the shield let
    drones move (a flock that only stands still proves nothing)."""
    p, adv = _scene(seed, 27, SPACING)
    rule = Linked(_ESC, c)
    flight = fly_linked(p, rule, np.random.default_rng(seed + 100), 120, adv)
    assert flight.worst >= _ESC.dist_thr
    moved = np.array(rule.lengths) > 0.0
    assert moved.mean() > 0.03


@pytest.mark.parametrize("seed", range(6))
def test_a_range_cut_radio_keeps_the_guarantee(seed: int) -> None:
    """The same with a 1.2 m range cut (empty channels): a drone beyond the cut is farther
    than every heard one, so A6 holds and the flock keeps dist_thr."""
    p, adv = _scene(seed, 27, SPACING)
    rule = Linked(_ESC, 4)
    flight = fly_linked(p, rule, np.random.default_rng(seed + 200), 120, adv, max_range=1.2)
    assert flight.worst >= _ESC.dist_thr


def _no_unheard(r: np.ndarray, links: np.ndarray, index: np.ndarray, n: int) -> tuple[
    np.ndarray, np.ndarray
]:  # fmt: skip
    """:func:`link_inputs` without the column of the unheard drones (a broken rule)."""
    out, ahead = link_inputs(r, links, index, n)
    return out[:, : r.shape[1]], ahead[:, : r.shape[1]]


def test_without_the_charge_for_unheard_drones_the_guarantee_breaks(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Drones 0 and 2, 0.46 m apart, each hearing only (c = 1) a drone 0.455 m behind it
    that gives way to it and holds still (read exactly): each may go with class 1 (0.455 -
    e >= dist_thr + L_1 + L_0) and flies its L_1 = 0.1 m at the other, so the pair ends 0.26
    m apart, below dist_thr, when the shield charges only the drones it hears. With the
    unheard drones' column (read at 0.455 m, class n, below give_way_range) both stop."""
    p = np.array([[0.0, 0.0, 0.0], [-0.455, 0.0, 0.0], [0.46, 0.0, 0.0], [0.915, 0.0, 0.0]])
    adv = Adversary(signs=(0.0,), hold=np.array([0.0, 1.0, 0.0, 1.0]),
                    aim=np.array([2, 0, 0, 2]))  # fmt: skip
    kept = fly_linked(p, Linked(_ESC, 1), np.random.default_rng(0), 20, adv)
    assert kept.worst >= _ESC.dist_thr
    monkeypatch.setattr(tick, "link_inputs", _no_unheard)
    broken = fly_linked(p, Linked(_ESC, 1), np.random.default_rng(0), 20, adv)
    assert broken.worst == pytest.approx(0.26, abs=1e-9) and broken.worst < _ESC.dist_thr


# --- the seed's layout: the same bits with and without ids -------------------------------


@pytest.mark.parametrize("compiled", [True, False])
def test_the_seed_layout_with_its_ids_is_the_same_bits(
    monkeypatch: pytest.MonkeyPatch, compiled: bool
) -> None:
    """Nine drones, the seed's channel order (channel c of drone i carries ``c + (c >= i)``),
    40 ticks of the deployed shield chained on its own records with and without the ids:
    every output and record byte for byte."""
    if not compiled:
        monkeypatch.setattr(_fastpath, "KERNEL_FROM", 2**62)
    n, params = 9, dataclasses.replace(CLOSED_LOOP_SHIELD, range_error=0.02)
    ids = np.array([[c + (c >= i) for c in range(n - 1)] for i in range(n)])
    rng = np.random.default_rng(3)
    p = rng.uniform(0.0, 1.5, (n, 3))
    a = b = init_shield_state(n, n, params)
    for _ in range(40):
        d = pairwise(p)[np.arange(n)[:, None], ids]
        r = d + rng.uniform(-0.02, 0.02, d.shape)
        want = rng.normal(size=(n, 3)) * 0.2
        qa, sa, a = shield_tick(params, a, np.arange(n), r, want, None)
        qb, sb, b = shield_tick(params, b, np.arange(n), r, want, None, ids, n)
        assert qa.tobytes() == qb.tobytes() and sa is not None and sb is not None
        assert sa.tobytes() == sb.tobytes()
        for f in ("recent", "seen", "quiet", "band", "probe"):
            assert getattr(a, f).tobytes() == getattr(b, f).tobytes(), f
        p = p + qa
    assert b.links is not None and a.links is None


def _random_links(rng: np.random.Generator, b: int, h: int, n: int) -> np.ndarray:
    """(B, H) ids: each row H distinct drones of n other than the agent (b % n), some -1."""
    rows = []
    for i in range(b):
        pool = np.array([j for j in range(n) if j != i % n])
        rows.append(rng.permutation(pool)[:h])
    out = np.array(rows, dtype=np.intp).reshape(b, h)
    return np.where(rng.random((b, h)) < 0.15, -1, out)


@given(params=_params(), seed=st.integers(0, 2**32 - 1), h=st.integers(1, 8),
       slopes=st.booleans())  # fmt: skip
def test_the_compiled_pass_with_links_has_the_array_forms_bits(
    params: ShieldParams, seed: int, h: int, slopes: bool
) -> None:
    """Random records and readings at the thresholds (the kernel tests' cases), random links
    with empty channels and unheard drones: the one pass and the array form, byte for byte,
    and the records of the channels beyond the neighbours' as they were."""
    with pytest.MonkeyPatch.context() as mp:
        _compare_linked(mp, params, seed, h, slopes)


def _compare_linked(
    monkeypatch: pytest.MonkeyPatch, params: ShieldParams, seed: int, h: int, with_slopes: bool
) -> None:
    b = 30
    state, r, q, slopes = _tick_case(seed, params, b, h, 1, with_slopes)
    links = _random_links(np.random.default_rng(seed), b, h, h + 3)
    index = np.arange(b) % (h + 3)
    shield = dataclasses.replace(state.shield, links=None)
    got = shield_tick(params, shield, index, r[:, :h], q, slopes, links, h + 3)
    monkeypatch.setattr(_fastpath, "KERNEL_FROM", 2**62)
    with np.errstate(invalid="ignore", over="ignore"):
        ref = shield_tick(params, shield, index, r[:, :h], q, slopes, links, h + 3)
    _assert_same_bytes(_flat(got), _flat(ref))
    np.testing.assert_array_equal(got[2].seen[:, :, h:], shield.seen[:, :, h:])


def _flat(out: tuple[Any, ...]) -> tuple[Any, ...]:
    q, stopped, s = out
    return q, stopped, s.recent, s.seen, (s.quiet, s.band), s.probe


# --- what the links do --------------------------------------------------------------------


def test_give_way_follows_the_ids_not_the_channel_positions() -> None:
    """Drone 5 reads drone 2 at 0.455 m (below ``give_way_range`` 0.5 m) on its second
    channel: it gives way (stops). Drone 2 reads drone 5 on its first channel, which by
    position (channel 0 < 2) it would give way to: by the ids it does not, charges drone 5
    ``L_0`` (it stands still) and goes with class 1 (0.455 - e >= dist_thr + L_1 + L_0)."""
    params = dataclasses.replace(_ESC, escape_wait=None, escape_rest=None, escape_gain=None)
    state = init_shield_state(2, 3, params)
    r = np.array([[3.0, 0.455], [0.455, 3.0]])
    links = np.array([[7, 2], [5, 8]])
    q, stopped, _ = shield_tick(params, state, np.array([5, 2]), r, np.full((2, 3), 0.01),
                                None, links, 9)  # fmt: skip
    assert stopped is not None and stopped.tolist() == [True, False]
    assert q[0].tolist() == [0.0, 0.0, 0.0] and np.all(q[1] != 0.0)


def test_the_unheard_reading_bounds_every_unheard_drone() -> None:
    """Random flocks, the 3 nearest heard, readings within e: for every unheard drone j of
    agent i, ``v_i - e <= d_ij``, and ``v_i <= x_ji + 2e`` where j hears i (the two facts of
    the proof, against distances computed here)."""
    rng = np.random.default_rng(0)
    e, c = 0.05, 3
    for _ in range(50):
        n = int(rng.integers(5, 15))
        p = rng.uniform(0.0, 3.0, (n, 3))
        ids = _nearest_ids(p, c, None)
        d = pairwise(p)
        x = d[np.arange(n)[:, None], ids] + rng.uniform(-e, e, (n, c))
        v = unheard_reading(x, ids, n)
        for i in range(n):
            for j in set(range(n)) - set(ids[i].tolist()) - {i}:
                assert v[i] - e <= d[i, j] + 1e-12
                if i in ids[j]:
                    assert v[i] <= x[j, list(ids[j]).index(i)] + 2 * e + 1e-12


def test_the_unheard_reading_is_inf_when_all_are_heard_and_nan_when_blind() -> None:
    r = np.array([[1.0, 2.0], [1.0, np.nan], [np.nan, np.nan], [1.5, 0.5]])
    links = np.array([[1, 2], [0, 2], [-1, -1], [0, 1]])
    assert unheard_reading(r, links, 3).tolist()[:1] == [np.inf]
    v = unheard_reading(r, links, 5)
    assert np.isnan(v[1]) and np.isnan(v[2]) and v[3] == 1.5 and v[0] == 2.0


def test_empty_channels_constrain_nothing_and_the_unheard_column_is_given_way_to() -> None:
    r, ahead = link_inputs(np.array([[0.3, 2.0]]), np.array([[-1, 1]]), np.array([0]), 5)
    assert r.tolist() == [[np.inf, 2.0, 2.0]] and ahead.tolist() == [[False, False, True]]
    same, ahead = link_inputs(np.array([[0.3, 2.0]]), np.array([[1, 2]]), np.array([0]), 3)
    assert same.shape == (1, 2) and ahead.tolist() == [[False, False]]
    assert np.array_equal(ahead, gives_way_to(np.array([0]), 2))


def test_a_channel_whose_drone_changed_is_forgotten() -> None:
    """Two ticks: channel 0 keeps drone 3, channel 1 goes from drone 4 to drone 6: its
    neighbour record becomes unknown (-1, then this tick's class), its band count 0; the
    kept channel's record runs on."""
    params = _ESC
    state = init_shield_state(1, 3, params)
    r = np.array([[0.9, 0.9]])
    want = np.zeros((1, 3))
    _, _, s1 = shield_tick(params, state, np.array([0]), r, want, None, np.array([[3, 4]]), 8)
    s1 = dataclasses.replace(s1, band=np.array([[2, 2, 0]]))
    _, _, s2 = shield_tick(params, s1, np.array([0]), r, want, None, np.array([[3, 6]]), 8)
    assert s2.seen[0, :, 1].tolist()[:-1] == [-1] * (params.memory - 2)
    assert s2.seen[0, :, 0].tolist()[:-1] == s1.seen[0, 1:, 0].tolist()
    assert s2.band[0].tolist()[:2] == [0, 0]  # channel 0: out of the band (0.9 m), reset too
    assert s2.links is not None and s2.links.tolist() == [[3, 6]]


def test_a_drone_that_moves_to_another_channel_takes_its_records_along() -> None:
    """Drone 4 moves from channel 1 to channel 0, drone 9 takes channel 1, drone 5 stays on
    channel 2, a window of 3 readings: each drone's neighbour classes, band count and
    readings are where its channel is now; the new drone's are unknown; the target column
    is untouched (checked against the records built by hand)."""
    params = dataclasses.replace(_ESC, window=3)
    s = init_shield_state(1, 4, params)
    seen = np.array([[[0, 1, 2, 0], [1, 2, 0, 1]]])
    band = np.array([[1, 2, 3, 4]])
    window = np.array([[[0.1, 0.2, 0.3, 0.4], [0.5, 0.6, 0.7, 0.8]]])
    s = ShieldState(s.recent, seen, s.quiet, band, s.probe, window, np.array([[7, 4, 5]]))
    out = follow_links(s, np.array([[4, 9, 5]]))
    assert out.seen.tolist() == [[[1, -1, 2, 0], [2, -1, 0, 1]]]
    assert out.band.tolist() == [[2, 0, 3, 4]]
    assert out.window is not None
    np.testing.assert_array_equal(out.window, [[[0.2, np.nan, 0.3, 0.4],
                                                [0.6, np.nan, 0.7, 0.8]]])  # fmt: skip
    assert s.seen.tolist() == seen.tolist()  # the input is not modified
    assert follow_links(s, np.array([[7, 4, 5]])) is s


@pytest.mark.parametrize(
    ("links", "error", "match"),
    [
        (np.array([[1.0, 2.0]]), ShapeError, "integer"),
        (np.array([[1, 2, 3]]), ShapeError, "shape"),
        (np.array([[1, 9]]), ValueError, "-1 .. 4"),
        (np.array([[0, 1]]), ValueError, "own index"),
        (np.array([[2, 2]]), ValueError, "two channels"),
    ],
)
def test_bad_links_raise_and_leave_the_state_as_it_was(
    links: np.ndarray, error: type[Exception], match: str
) -> None:
    state = init_shield_state(1, 3, _ESC)
    keep = {f.name: getattr(state, f.name) for f in dataclasses.fields(ShieldState)}
    with pytest.raises(error, match=match):
        shield_tick(_ESC, state, np.array([0]), np.array([[1.0, 1.0]]), np.zeros((1, 3)), None,
                    links, 5)  # fmt: skip
    for name, value in keep.items():
        assert getattr(state, name) is value
    with pytest.raises(ValueError, match="flock_size"):
        shield_tick(_ESC, state, np.array([0]), np.array([[1.0, 1.0]]), np.zeros((1, 3)), None,
                    np.array([[1, 2]]))  # fmt: skip
    assert check_links(np.array([[1, -1]]), (1, 2), np.array([0]), 5).dtype == np.intp


def test_the_last_ticks_read_only_links_are_not_checked_again_and_others_are() -> None:
    """A read-only array that is the last tick's links comes back as it is (the seed
    layout's ids, the same object every tick); a writeable one is checked each time."""
    frozen = np.array([[1, 2]], dtype=np.intp)
    frozen.flags.writeable = False
    assert check_links(frozen, (1, 2), np.array([0]), 5, frozen) is frozen
    bad = np.array([[2, 2]], dtype=np.intp)
    with pytest.raises(ValueError, match="two channels"):
        check_links(bad, (1, 2), np.array([0]), 5, bad)


def test_agent_step_rejects_bad_links_before_it_draws() -> None:
    """An observation whose links name the agent itself: agent_step raises, and the
    exploration source has drawn nothing."""
    from ephemeral.agent import AgentObservation, AgentPolicy, agent_step, init_agent_state
    from ephemeral.decision import ChannelLayout

    policy = AgentPolicy(layout=ChannelLayout(2), shield=_ESC)
    state = init_agent_state(2, 3, flock_size=2, policy=policy, linked=True)
    obs = dataclasses.replace(
        AgentObservation.build(0.0, np.full((2, 3), 3.0), np.zeros((2, 3))),
        links=np.array([[0, -1], [0, -1]]),
    )
    rng = np.random.default_rng(1)
    before = rng.bit_generator.state
    with pytest.raises(ValueError, match="own index"):
        agent_step(state, obs, policy, rng)
    assert rng.bit_generator.state == before
    ok = dataclasses.replace(obs, links=np.array([[1, -1], [0, -1]]))
    dec, new = agent_step(state, ok, policy, rng)
    assert dec.stopped is not None and new.shield.links is not None
