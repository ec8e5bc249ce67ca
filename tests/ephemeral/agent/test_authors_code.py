"""The authors' C++ node, point by point: each option of ``presets.authors_code`` against the
behaviour of ``rotors_control/src/nodes/relative_distance_controller.cpp`` (branch ``eel`` of
the authors' CrazyS fork; line numbers of that file unless another is named) and of its range
simulator ``distance_measurement_sim.cpp``. Parameter values from
``rotors_gazebo/resource/crazyflie2_mpc1_fin.yaml``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from configs import sim_config

from analysis.engine.config import (
    ConfigError,
    SimConfig,
    apply_overrides,
    load_scenario,
    preset_overrides,
)
from analysis.engine.loop import simulate
from dynamics.sensors import PINK_COEFF, RangeSensorParams, init_range_state, range_advance
from ephemeral import presets
from ephemeral.agent import AgentObservation, AgentPolicy, agent_step, init_agent_state
from ephemeral.agent.sign import compare_signs
from ephemeral.agent.step import filter_ranges
from ephemeral.decision import ChannelLayout, CostModel, CostWeights
from ephemeral.estimator import (
    EstimatorParams,
    exploration_moves,
    init_state,
    is_ready,
    observe,
)

LAYOUT = ChannelLayout(1)  # one neighbour, one target


def _rows_state(rows: np.ndarray) -> object:
    """One estimator holding the given unit rows (filled in index order)."""
    n = rows.shape[0]
    row_time = np.full((1, 3), np.nan)
    row_time[0, :n] = np.arange(n, dtype=float)
    M = np.zeros((1, 3, 3))
    M[0, :n] = rows
    return dataclasses.replace(
        init_state(1, 1),
        M=M,
        row_time=row_time,
        row_end=np.where(np.isnan(row_time), -1, np.arange(3)[None, :]),
    )


def _unit(v: list[float]) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    return a / np.linalg.norm(a)


# ------------------------------------------------------------------ window and row age, counts


def test_window_and_row_age_are_callback_counts_read_at_the_assumed_rate() -> None:
    """relative_distance_controller.h:59 (``HISTORY_CNT_MAX 512``) and .cpp:549-557 (a window
    with too little motion restarts after 512 callbacks); .cpp:518-547 (a row expires after
    ``HISTORY_CNT_MAX * 5`` callbacks). The counts stay counts; the rate turns them into s."""
    for hz in (100.0, 256.0, 1000.0):
        cfg = sim_config({"authors.callback_hz": hz})
        est = cfg.estimator_params()
        assert est.t_thr * hz == pytest.approx(512)
        assert est.max_age is not None and est.max_age * hz == pytest.approx(2560)
        code = presets.authors_code(hz).estimator
        assert (code.t_thr, code.max_age) == (est.t_thr, est.max_age)
    # without a rate the estimator section is used as given
    plain = SimConfig()
    assert plain.estimator_params() is plain.estimator


def test_window_times_out_after_512_callbacks_at_the_assumed_rate() -> None:
    """.cpp:549-557: no row for a window that has not moved ``s_thr`` in 512 callbacks; at
    256 Hz that is 2 s. A hovering agent's window restarts on the first reading after 2 s."""
    params = presets.authors_code(256.0).estimator
    s = init_state(1, 1)
    t0s = []
    for i in range(48):  # readings every 1/8 s (exact in binary)
        s, _ = observe(s, params, i * 0.125, [[3.0]], [[0.001, 0.0, 0.0]])
        t0s.append(float(s.t0[0]))
    assert sorted(set(t0s)) == [0.0, 2.125, 4.25]


def test_ranges_age_out_after_2560_callbacks_and_the_basis_is_lost() -> None:
    """.cpp:522-547: a row older than 2560 callbacks is deleted and ``transform_ok_`` cleared
    (the agent explores again); at 256 Hz that is 10 s."""
    params = presets.authors_code(256.0).estimator
    s = init_state(1, 1)
    s, _ = observe(s, params, 0.0, [[5.0]], np.zeros((1, 3)))
    for i, e in enumerate(np.eye(3)):
        s, _ = observe(s, params, 0.1 * (i + 1), [[5.0 - 0.4 * (i + 1)]], [0.4 * e])
    assert bool(s.ready[0])
    s, _ = observe(s, params, 10.05, [[3.8]], np.zeros((1, 3)))
    assert bool(s.ready[0])  # the oldest row is 9.95 s old
    s, _ = observe(s, params, 10.15, [[3.8]], np.zeros((1, 3)))
    assert not bool(s.ready[0]) and int(s.filled[0].sum()) == 2


# ------------------------------------------------------------------ three rows but no basis


def test_three_rows_without_basis_explore_along_the_first_dissimilar_pair() -> None:
    """.cpp:795-836: with three rows but no basis, the move is the cross product of the first
    pair in the order (0, 1), (1, 2), (2, 0) with ``|dot| < 0.5``, else the first with
    ``< 0.9``, else (0, 1). The seed's Eq. 9 takes the most similar pair instead."""
    authors = EstimatorParams(replacement="weighted", exploration="first-dissimilar")
    seed = EstimatorParams(replacement="weighted")
    r0, r1 = _unit([1, 0, 0]), _unit([1, 0.2, 0])  # similar: no basis
    r2 = _unit([0, 1, 0.1])  # (1, 2): |dot| about 0.19 < 0.5; (0, 1) is 0.98
    rng = np.random.default_rng(0)
    q = exploration_moves(_rows_state(np.array([r0, r1, r2])), authors, rng)[0]
    assert np.allclose(np.abs(_unit(q)), np.abs(_unit(np.cross(r1, r2))))
    q_seed = exploration_moves(_rows_state(np.array([r0, r1, r2])), seed, rng)[0]
    assert np.allclose(np.abs(_unit(q_seed)), np.abs(_unit(np.cross(r0, r1))))
    # no pair below 0.5: the first below 0.9 in cycle order, here (2, 0)
    a, b, c = _unit([1, 0, 0]), _unit([1, 0.1, 0]), _unit([0.6, 0.0, 0.8])
    assert abs(a @ b) > 0.9 and 0.5 <= abs(b @ c) < 0.9 and 0.5 <= abs(c @ a) < 0.9
    q = exploration_moves(_rows_state(np.array([a, b, c])), authors, rng)[0]
    assert np.allclose(np.abs(_unit(q)), np.abs(_unit(np.cross(b, c))))
    # every pair at or above 0.9: the normal of (0, 1)
    a, b, c = _unit([1, 0, 0]), _unit([1, 0.3, 0]), _unit([1, 0, 0.3])
    q = exploration_moves(_rows_state(np.array([a, b, c])), authors, rng)[0]
    assert np.allclose(np.abs(_unit(q)), np.abs(_unit(np.cross(a, b))))


def test_two_parallel_rows_explore_off_their_line() -> None:
    """.cpp:781-788: with two rows more similar than 0.99 the move is ``M_0 x (M_1 + r)``
    (orthogonal to row 0 but random about it), not the ill-defined normal of the pair."""
    authors = EstimatorParams(exploration="first-dissimilar")
    a, b = _unit([1, 0, 0]), _unit([1, 0.01, 0])
    moves = np.array(
        [exploration_moves(_rows_state(np.array([a, b])), authors, np.random.default_rng(s))[0]
         for s in range(20)]
    )
    assert np.allclose(moves @ a, 0.0, atol=1e-12)
    # the direction varies with the draw (the pair's own normal would be the same each time)
    assert np.ptp(np.abs(moves[:, 2])) > 0.1


# ------------------------------------------------------------------ readiness


def test_readiness_needs_strictly_dissimilar_pairs_and_a_spread_on_every_axis() -> None:
    """.cpp:649-661: a basis when every pair has ``|dot| < 0.9`` and on each axis the rows'
    components spread (max - min) by more than 0.01; the seed's rule accepts ``|dot| = 0.9``
    and three coplanar rows."""
    span = EstimatorParams(replacement="weighted", readiness="similarity-span")
    sim = EstimatorParams(replacement="weighted")
    # three rows in the xy plane at 120 degrees: pairwise |dot| 0.5, but det 0, z spread 0
    c, s = np.cos(2 * np.pi / 3), np.sin(2 * np.pi / 3)
    flat = _rows_state(np.array([[1.0, 0, 0], [c, s, 0], [c, -s, 0]]))
    assert bool(is_ready(flat, sim)[0]) and not bool(is_ready(flat, span)[0])
    # a pair at exactly 0.9
    edge = _rows_state(np.array([[1.0, 0, 0], [0.9, np.sqrt(0.19), 0], [0, 0, 1.0]]))
    assert bool(is_ready(edge, sim)[0]) and not bool(is_ready(edge, span)[0])
    tilted = _rows_state(np.array([_unit([1, 0.1, 0.1]), _unit([0.1, 1, 0.1]), [0, 0, 1.0]]))
    assert bool(is_ready(tilted, span)[0])


# ------------------------------------------------------------------ P rows


def test_p_rows_are_lsq_slopes_against_the_reading_index_without_the_closing_reading() -> None:
    """.cpp:509-517 (the raw range stored at each callback), .cpp:605-629 with 2224-2248 (the
    slope of a least-squares line over the window's readings against their index, the current
    reading not among them, times the count, over ``|u|``)."""
    params = EstimatorParams(slope="lsq-index", s_thr=0.35, t_thr=10.0)
    rng = np.random.default_rng(4)
    n, step = 8, 0.05  # the window closes at the 8th move, |u| = 0.4 m
    readings = 5.0 - 0.7 * step * np.arange(n + 1) + rng.normal(0.0, 0.03, n + 1)
    results = []
    for last in (readings[-1], readings[-1] + 1.0):  # the closing reading does not count
        s = init_state(1, 1)
        s, _ = observe(s, params, 0.0, [[readings[0]]], np.zeros((1, 3)))
        for j in range(1, n + 1):
            r = last if j == n else readings[j]
            s, w = observe(s, params, 0.1 * j, [[r]], [[step, 0.0, 0.0]])
        assert bool(w[0])
        results.append(float(s.P[0, 0, 0]))
    slope_per_reading = np.polyfit(np.arange(n), readings[:n], 1)[0]
    assert results[0] == pytest.approx(slope_per_reading * n / (n * step), rel=1e-9)
    assert results[1] == results[0]


# ------------------------------------------------------------------ range pre-filter


def test_range_filter_is_a_per_reading_low_pass_that_rejects_short_readings() -> None:
    """.cpp:1780-1789 with the yaml's ``distance_iir_filter 0.05`` and ``distance_min_filter
    0.25``: ``f <- f (1 - 0.05) + d 0.05`` per reading; a reading not above 0.25 m leaves
    ``f`` as it was."""
    p = AgentPolicy(layout=LAYOUT, range_filter=0.05, range_floor=0.25)
    f = filter_ranges(p, np.full((1, 2), np.nan), np.array([[2.0, 6.0]]))
    for _ in range(30):
        f = filter_ranges(p, f, np.array([[1.0, 6.0]]))
    assert f[0, 0] == pytest.approx(1.0 + (2.0 - 1.0) * 0.95**30, rel=1e-12)
    assert f[0, 1] == pytest.approx(6.0, rel=1e-14)
    kept = filter_ranges(p, f, np.array([[0.25, np.nan]]))
    assert np.array_equal(kept, f)


def _exact_agent(policy: AgentPolicy) -> tuple[object, np.ndarray]:
    """An agent at the origin that has written three exact rows; neighbour and target."""
    ch = np.array([[1.4, 0.3, 0.0], [3.0, 3.0, 1.0]])
    state = init_agent_state(1, 2)
    p = np.zeros(3)
    rng = np.random.default_rng(0)
    t = 0.0
    moves = [np.zeros(3), *(0.4 * e for e in np.eye(3))]
    for du in moves:
        p = p + du
        obs = AgentObservation.build(t, np.linalg.norm(ch - p, axis=1)[None], du[None])
        _, state = agent_step(state, obs, policy, rng)
        t += 0.1
    return state, p


def test_filtered_ranges_feed_the_cost_while_the_rows_use_raw_ranges() -> None:
    """.cpp:509-517 (the row history stores ``distances_``, the raw readings) against
    .cpp:708 and 1175-1178 (neighbourhood and cost use ``distances_filtered_``)."""
    raw = AgentPolicy(layout=LAYOUT, estimator=presets.authors_code().estimator)
    filt = dataclasses.replace(raw, range_filter=0.05, range_floor=0.25)
    s_raw, p = _exact_agent(raw)
    s_f, _ = _exact_agent(filt)
    for name in ("M", "P", "row_time"):
        assert np.array_equal(getattr(s_raw.estimator, name), getattr(s_f.estimator, name),
                              equal_nan=True)
    assert bool(s_f.estimator.ready[0])
    # a spike on the neighbour's range: the filtered agent's decision barely sees it
    spike = np.array([[0.3, np.linalg.norm(np.array([3.0, 3.0, 1.0]) - p)]])
    obs = AgentObservation.build(0.5, spike, np.zeros((1, 3)))
    dec_f, new_f = agent_step(s_f, obs, filt, np.random.default_rng(1))
    dec_r, _ = agent_step(s_raw, obs, raw, np.random.default_rng(1))
    assert new_f.filtered[0, 0] == pytest.approx(0.95 * s_f.filtered[0, 0] + 0.05 * 0.3)
    expected = dataclasses.replace(raw)
    ref, _ = agent_step(
        s_raw, AgentObservation.build(0.5, new_f.filtered, np.zeros((1, 3))), expected,
        np.random.default_rng(1),
    )
    assert np.array_equal(dec_f.setpoint, ref.setpoint) and dec_f.cost[0] == ref.cost[0]
    # unfiltered, the 0.3 m spike puts the neighbour inside the separation offset
    assert dec_r.cost[0] > 1e6 * dec_f.cost[0]


# ------------------------------------------------------------------ exploration sign


def test_compare_sign_turns_toward_the_target_and_away_from_a_neighbour() -> None:
    """.cpp:841-905: both signs of the unit direction, stepped ``2 eps_move`` (0.14 m) through
    the stored transform, scored by ``w_sep`` times the mean separation term over the
    neighbourhood plus ``w_tar`` times the target range; the positive sign is kept only if
    strictly cheaper (a tie turns the move)."""
    w = CostWeights(separation_floor="flat")
    g = np.zeros((1, 3, 2))
    g[0, 0, 1] = 1.0  # the target range grows along +x
    mask = np.array([[True]])
    move = np.array([[0.35, 0.0, 0.0]])
    out = compare_signs(move, g, np.array([[3.0, 4.0]]), mask, w, 0.14)
    assert np.array_equal(out, -move)
    g2 = np.zeros((1, 3, 2))
    g2[0, 1, 0] = -1.0  # the neighbour comes closer along +y; target indifferent
    out = compare_signs(np.array([[0.0, 0.35, 0.0]]), g2, np.array([[1.6, 4.0]]), mask, w, 0.14)
    assert out[0, 1] < 0.0
    # cost of the two sides by hand: separation of d +- 0.14, target unchanged
    off = w.sep_offset
    pos = w.w_sep / (1.6 - 0.14 - off) ** 2
    neg = w.w_sep / (1.6 + 0.14 - off) ** 2
    assert neg < pos
    tie = compare_signs(move, np.zeros((1, 3, 2)), np.array([[3.0, 4.0]]), mask, w, 0.14)
    assert np.array_equal(tie, -move)
    none = compare_signs(move, np.full((1, 3, 2), np.nan), np.array([[3.0, 4.0]]), mask, w, 0.14)
    assert np.array_equal(none, move)


def test_compare_sign_keeps_the_basis_through_ageing_and_drops_it_on_a_bad_write() -> None:
    """.cpp:522-547 clear ``transform_ok_`` when a row expires but leave
    ``transform_available_`` (the old transform still scores the signs, .cpp:841); .cpp:682-687
    clear it when a write leaves no acceptable basis."""
    est = dataclasses.replace(presets.authors_code().estimator, max_age=1.0)
    policy = AgentPolicy(layout=LAYOUT, estimator=est, explore_sign="compare")
    state, p = _exact_agent(policy)
    assert np.isfinite(state.gradient).all()
    ch = np.array([[1.4, 0.3, 0.0], [3.0, 3.0, 1.0]])
    r = np.linalg.norm(ch - p, axis=1)[None]
    dec, state = agent_step(
        state, AgentObservation.build(1.25, r, np.zeros((1, 3))), policy, np.random.default_rng(2)
    )
    assert bool(dec.explored[0]) and np.isfinite(state.gradient).all()
    stored = state.gradient.copy()
    # hover until every row has expired: still the old gradient
    dec, state = agent_step(
        state, AgentObservation.build(2.0, r, np.zeros((1, 3))), policy, np.random.default_rng(3)
    )
    assert int(state.estimator.filled[0].sum()) == 0 and np.array_equal(state.gradient, stored)
    # one new row (no basis with one row): the old gradient is dropped
    du = np.array([[0.0, 0.4, 0.0]])
    r2 = np.linalg.norm(ch - (p + du[0]), axis=1)[None]
    dec, state = agent_step(
        state, AgentObservation.build(2.1, r2, du), policy, np.random.default_rng(4)
    )
    assert bool(dec.written[0]) and np.isnan(state.gradient).all()


# ------------------------------------------------------------------ pink noise per callback


def test_pink_filter_steps_once_per_callback_between_readings() -> None:
    """distance_measurement_sim.cpp:301-306: the pink IIR (0.995) steps in the odometry
    callback; lines 389-397 only rate-limit the publication. Over one 1/17 s reading interval
    at 1 kHz the filter takes 1000/17 steps: its lag-one autocorrelation is ``0.995^(1000/17)``
    and its stationary std is the one of a single step's recursion."""
    hz, dt, n = 1000.0, 1.0 / 17.0, 4000
    p = RangeSensorParams(sigma=0.1, noise="pink", pink_step_hz=hz)
    st = init_range_state((n, 1), p, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    x0 = st.corr[:, 0].copy()
    st = range_advance(st, p, dt, rng)
    x1 = st.corr[:, 0]
    a = PINK_COEFF
    assert np.corrcoef(x0, x1)[0, 1] == pytest.approx(a ** (hz * dt), abs=0.03)
    # the same interval by the explicit recursion, one step per callback
    y = x0.copy()
    gen = np.random.default_rng(2)
    for _ in range(round(hz * dt)):
        y = a * y + (1 - a) * 0.1 * gen.standard_normal(n)
    assert np.std(x1) == pytest.approx(np.std(y), rel=0.05)
    assert np.corrcoef(x0, y)[0, 1] == pytest.approx(np.corrcoef(x0, x1)[0, 1], abs=0.04)
    per_reading = RangeSensorParams(sigma=0.1, noise="pink")
    st2 = range_advance(init_range_state((n, 1), per_reading, np.random.default_rng(0)),
                        per_reading, dt, np.random.default_rng(1))
    assert np.corrcoef(x0, st2.corr[:, 0])[0, 1] == pytest.approx(a, abs=0.01)


# ------------------------------------------------------------------ preset, config, scenario


def test_authors_code_preset_and_scenario_carry_every_point() -> None:
    """Every row of the comparison as a named option (no special case in the loop)."""
    cfg = load_scenario("authors-code")
    pol = cfg.agent_policy()
    hz = cfg.authors.callback_hz
    assert hz is not None and pol.estimator.t_thr * hz == pytest.approx(512)
    assert pol.estimator.slope == "lsq-index" and pol.estimator.readiness == "similarity-span"
    assert pol.estimator.exploration == "first-dissimilar" and pol.explore_sign == "compare"
    assert (pol.range_filter, pol.range_floor, pol.sign_step) == (0.05, 0.25, 0.14)
    assert cfg.range_params().pink_step_hz == hz and cfg.search.action == "velocity"
    assert preset_overrides("authors-code")["authors.callback_hz"] == presets.AUTHORS_CALLBACK_HZ
    with pytest.raises(ConfigError, match="pink_step_hz"):
        apply_overrides(cfg, {"range.pink_step_hz": 100.0})
    with pytest.raises(ConfigError, match="callback_hz"):
        apply_overrides(cfg, {"authors.callback_hz": 0.0})


@pytest.mark.parametrize(
    "kwargs",
    [{"range_filter": 0.0}, {"range_filter": 1.5}, {"range_floor": -0.1}, {"sign_step": 0.0},
     {"explore_sign": "both"}],
)
def test_policy_rejects_invalid_authors_options(kwargs: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        AgentPolicy(layout=LAYOUT, cost=CostModel(), **kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kwargs", [{"slope": "index"}, {"readiness": "span"}, {"span_min": 1.0},
               {"exploration": "cycle"}],
)
def test_estimator_rejects_invalid_authors_options(kwargs: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        EstimatorParams(**kwargs)  # type: ignore[arg-type]


def test_at_the_nominal_kilohertz_no_exploration_move_reaches_s_thr() -> None:
    """The arithmetic of the comparison: 512 callbacks at 1 kHz are 0.51 s, and a 0.35 m move
    commanded as 1.5 x 0.35 = 0.525 m/s from hover covers less than s_thr = 0.35 m in that
    time, so no row is ever written. At 256 Hz (2 s) every agent writes rows and gets a
    basis."""
    base = load_scenario("authors-code")
    for hz, expect_rows in ((1000.0, False), (256.0, True)):
        cfg = apply_overrides(base, {"authors.callback_hz": hz, "timing.duration": 12.0})
        run = simulate(cfg, seeds=[1])
        after = run.times >= 0.0
        assert bool(run.ready[0][after].any()) is expect_rows


def test_the_seconds_reading_is_the_authors_code_at_one_kilohertz() -> None:
    """The earlier reading of the authors' set (scenario ``authors``: 0.5 s window, 2.6 s rows)
    flies exactly as ``authors-code`` with 1000 callbacks per second: no window ever closes,
    so none of the other points (slopes, readiness, three-row rule, sign, pre-filter, pink
    stepping) ever acts."""
    over = {"timing.duration": 15.0}
    seconds = simulate(sim_config(over, "authors"), seeds=[3])
    code = simulate(
        sim_config({**over, "authors.callback_hz": 1000.0}, "authors-code"),
        seeds=[3],
    )
    assert not seconds.ready.any()
    assert np.array_equal(seconds.positions, code.positions)
