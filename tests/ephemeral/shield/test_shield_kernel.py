"""The compiled inferred shield (ephemeral.shield._kernel) against the array form.

Both paths get the same validated inputs; every result must be equal to the bit
(``numpy.array_equal``, NaN where NaN). Readings are drawn on and one ulp either side of the
rule's thresholds (``class_thresholds``, ``class_breaks``, ``give_way_range`` and their 2e
shifts) as well as at random, so that every comparison meets its ties.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from configs import sim_config
from hypothesis import given
from hypothesis import strategies as st

from analysis.engine.loop import simulate
from analysis.studies.shield_cost import VARIANTS
from ephemeral.agent import init_agent_state
from ephemeral.presets import CLOSED_LOOP_SHIELD
from ephemeral.shield import (
    ShieldParams,
    ShieldState,
    _fastpath,
    escape,
    inferred,
    shield_escape,
    shield_inferred,
    tick,
)
from ephemeral.shield import _kernel as _shield_kernel

pytest.importorskip("numba")


@st.composite
def _params(draw: st.DrawFn, escape_only: bool = False) -> ShieldParams:
    """Inferred-rule parameters: 1..5 classes, memory 1..10, give_way and escape on or off
    (``escape_only``: both on)."""
    n = draw(st.integers(1, 5))
    caps = np.cumsum(draw(st.lists(st.floats(0.01, 0.2), min_size=n, max_size=n)))
    lengths = np.cumsum(draw(st.lists(st.floats(0.01, 0.2), min_size=n, max_size=n)))
    rest = float(lengths[0]) * draw(st.sampled_from([0.0, 0.3, 1.0]))
    give_way = escape_only or draw(st.booleans())
    escape: dict[str, Any] = {}
    if give_way and (escape_only or draw(st.booleans())):
        rest_e = draw(st.floats(0.0, 0.5)) * float(lengths[0])  # g s_1 + R <= L_1
        gain = draw(st.floats(0.1, 2.0))
        gain = min(gain, 0.999 * (float(lengths[0]) - rest_e) / float(caps[0]))
        escape = {"escape_wait": draw(st.integers(1, 6)), "escape_rest": rest_e,
                  "escape_gain": gain}  # fmt: skip
    return ShieldParams(
        dist_thr=draw(st.floats(0.1, 0.5)), range_error=draw(st.sampled_from([0.0, 0.02, 0.1])),
        caps=tuple(float(c) for c in caps), stop_lengths=tuple(float(x) for x in lengths),
        memory=draw(st.integers(1, 10)), infer=True, rest_length=rest, give_way=give_way,
        **escape,
    )  # fmt: skip


def _readings(rng: np.random.Generator, params: ShieldParams, b: int, h: int) -> np.ndarray:
    """(B, H) readings, m: a third at random, the rest at a threshold (or 2e below one) and
    one ulp either side of it; about 1 in 8 NaN."""
    e = params.range_error
    edges = np.concatenate([params.class_thresholds.ravel(), params.class_breaks,
                            [params.give_way_range]])  # fmt: skip
    if params.escape_gain is not None and params.caps is not None:  # room an escape fits in
        base = params.dist_thr + e + np.concatenate([params.class_lengths,
                                                     [params.escape_rest]])  # fmt: skip
        base = base + float(params.escape_rest or 0.0)
        room = params.escape_gain * params.caps[0] * rng.uniform(0.0, 1.2, (4, base.size))
        edges = np.concatenate([edges, (base + room).ravel()])
    edges = np.concatenate([edges, edges - 2.0 * e])
    pick = rng.choice(edges, size=(b, h))
    pick = np.where(rng.random((b, h)) < 1 / 3, np.nextafter(pick, np.inf), pick)
    pick = np.where(rng.random((b, h)) < 1 / 3, np.nextafter(pick, -np.inf), pick)
    r = np.where(rng.random((b, h)) < 1 / 3, rng.uniform(0.0, 3.0, (b, h)), pick)
    return np.where(rng.random((b, h)) < 1 / 8, np.nan, r)


def _setpoints(rng: np.random.Generator, params: ShieldParams, b: int) -> np.ndarray:
    """(B, 3) set-points, m: random lengths, some zero, some of a cap's length, some tiny."""
    assert params.caps is not None
    q = rng.normal(size=(b, 3))
    unit = q / np.linalg.norm(q, axis=1, keepdims=True)
    length = rng.uniform(0.0, 1.5 * params.caps[-1], b)
    length = np.where(rng.random(b) < 0.2, rng.choice(params.caps, b), length)
    length = np.where(rng.random(b) < 0.1, 0.0, length)
    length = np.where(rng.random(b) < 0.05, 1e-310, length)
    q = unit * length[:, None]
    return np.asarray(np.where(rng.random((b, 3)) < 0.01, np.nan, q))  # a NaN component


def _inputs(seed: int, params: ShieldParams, b: int, h: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    n = len(params.caps or ())
    m1 = params.memory - 1
    # half the agents with an all-zero record (at rest), else random classes (-1: unknown)
    quiet = rng.random((b, 1)) < 0.5
    rec = np.where(quiet, 0, rng.integers(0, n + 1, (b, m1)))
    old = np.where(quiet[:, :, None], 0, rng.integers(-1, n + 1, (b, m1, h)))
    return {
        "r": _readings(rng, params, b, h), "q": _setpoints(rng, params, b), "rec": rec,
        "old": old, "ahead": rng.random((b, h)) < 0.5,
    }  # fmt: skip


def _assert_same(a: tuple[Any, ...], b: tuple[Any, ...]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        if isinstance(x, tuple):
            _assert_same(x, y)
            continue
        assert x.dtype == y.dtype and x.shape == y.shape
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), (x, y)


def _escape_args(seed: int, params: ShieldParams, inp: dict[str, Any]) -> tuple[Any, ...]:
    """shield_escape's arguments after ``shield_inferred`` (array form) on ``inp``."""
    assert params.escape_wait is not None
    rng = np.random.default_rng(seed + 1)
    b, h = inp["r"].shape
    w = params.escape_wait
    shielded = inferred._inferred_numpy(inp["r"], inp["q"], inp["rec"], inp["old"], params,
                                      inp["ahead"])[:3]  # fmt: skip
    chosen = _setpoints(rng, params, b)
    quiet = np.where(rng.random(b) < 0.6, w, rng.integers(0, w + 1, b))
    band = np.where(rng.random((b, h)) < 0.6, w, rng.integers(0, w + 1, (b, h)))
    return inp["r"], chosen, shielded, inp["old"], (quiet, band), params, inp["ahead"]


@given(
    params=_params(), seed=st.integers(0, 2**32 - 1), b=st.integers(1, 64),
    h=st.integers(0, 14),
)  # fmt: skip
def test_compiled_inferred_shield_has_the_array_forms_bits(
    params: ShieldParams, seed: int, b: int, h: int
) -> None:
    inp = _inputs(seed, params, b, h)
    got = shield_inferred(inp["r"], inp["q"], inp["rec"], inp["old"], params, inp["ahead"])
    ref = inferred._inferred_numpy(inp["r"], inp["q"], inp["rec"], inp["old"], params,
                                 inp["ahead"])  # fmt: skip
    _assert_same(got, ref)


@given(
    params=_params(escape_only=True), seed=st.integers(0, 2**32 - 1), b=st.integers(1, 64),
    h=st.integers(0, 14),
)  # fmt: skip
def test_compiled_escape_has_the_array_forms_bits(
    params: ShieldParams, seed: int, b: int, h: int
) -> None:
    args = _escape_args(seed, params, _inputs(seed, params, b, h))
    with np.errstate(invalid="ignore", over="ignore"):  # the array form scales rows it drops
        ref = escape._escape_numpy(*args)
    _assert_same(shield_escape(*args), ref)


def test_the_compared_inputs_reach_every_branch() -> None:
    """The inputs of the bit-identity tests go, stop, cap and escape (else they prove little)."""
    params = ShieldParams(dist_thr=0.28, range_error=0.02, caps=(0.05, 0.12, 0.2),
                          stop_lengths=(0.12, 0.17, 0.23), memory=4, infer=True,
                          rest_length=0.09, give_way=True, escape_wait=3, escape_rest=0.028,
                          escape_gain=0.887)  # fmt: skip
    inp = _inputs(7, params, 960, 1)
    q, stopped, _, _ = shield_inferred(inp["r"], inp["q"], inp["rec"], inp["old"], params,
                                       inp["ahead"])  # fmt: skip
    norm_in, norm_out = np.linalg.norm(inp["q"], axis=1), np.linalg.norm(q, axis=1)
    assert stopped.sum() > 20 and (~stopped).sum() > 20
    assert np.sum(~stopped & (norm_out < norm_in)) > 20  # capped
    args = _escape_args(7, params, inp)
    q_esc, after, _, _ = shield_escape(*args)
    escaped = args[2][1] & ~after
    assert np.sum(escaped) > 20
    short = np.linalg.norm(q_esc, axis=1) < np.minimum(np.linalg.norm(args[1], axis=1), 0.05)
    assert np.sum(escaped & short) > 20  # the margin, not the cap, sets the escape's length


def test_pure_python_kernels_are_the_compiled_ones() -> None:
    """The Python sources of the kernels give the compiled kernels' results (the source is
    what a reader checks against the array form)."""
    params = ShieldParams(dist_thr=0.3, range_error=0.02, caps=(0.05, 0.2),
                          stop_lengths=(0.1, 0.3), memory=3, infer=True, rest_length=0.05,
                          give_way=True, escape_wait=2, escape_rest=0.02,
                          escape_gain=1.0)  # fmt: skip
    inp = _inputs(3, params, 40, 5)
    compiled = shield_inferred(inp["r"], inp["q"], inp["rec"], inp["old"], params, inp["ahead"])
    b, h = inp["r"].shape
    out = (np.empty((b, 3)), np.empty(b, dtype=bool), np.empty((b, 2), dtype=np.intp),
           np.empty((b, 2, h), dtype=np.intp))  # fmt: skip
    _shield_kernel.inferred_py(
        inp["r"], inp["q"], np.linalg.norm(inp["q"], axis=1), inp["rec"], inp["old"],
        inp["ahead"], (params.class_breaks, params.class_thresholds, np.array(params.caps)),
        np.array([1, 1]), np.array([params.range_error, params.give_way_range]), out,
    )  # fmt: skip
    _assert_same(out, compiled)


def test_small_batches_take_the_array_form_below_the_kernel_size(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``KERNEL_FROM`` decides the path: above it the compiled pass runs, below it not."""
    calls: list[int] = []
    real = inferred._inferred_compiled

    def spy(*args: Any) -> Any:
        calls.append(args[0].shape[0])
        return real(*args)

    monkeypatch.setattr(inferred, "_inferred_compiled", spy)
    params = ShieldParams(dist_thr=0.3, range_error=0.0, caps=(0.05, 0.2),
                          stop_lengths=(0.1, 0.3), memory=2, infer=True,
                          rest_length=0.05)  # fmt: skip
    inp = _inputs(1, params, 4, 3)
    monkeypatch.setattr(_fastpath, "KERNEL_FROM", 5)
    shield_inferred(inp["r"], inp["q"], inp["rec"], inp["old"], params)
    monkeypatch.setattr(_fastpath, "KERNEL_FROM", 4)
    shield_inferred(inp["r"], inp["q"], inp["rec"], inp["old"], params)
    assert calls == [4]


def _flight(monkeypatch: pytest.MonkeyPatch, kernel_from: int) -> Any:
    monkeypatch.setattr(_fastpath, "KERNEL_FROM", kernel_from)
    cfg = sim_config({
        "flock.n_drones": 9, "timing.duration": 10.0, "shield.range_error": 0.0,
        **VARIANTS["inferred42"],
    }, "aerial-a")  # fmt: skip
    return simulate(cfg, seeds=[0, 1])


def test_a_flight_with_the_kernel_has_the_array_forms_positions(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """10 s of ``inferred42`` on aerial-a, 9 drones, 2 seeds: the one-pass shield of
    ``agent_step`` gives the array form's positions and set-points to the bit."""
    calls: list[int] = []
    real = _fastpath.inferred_tick

    def spy(*args: Any) -> Any:
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(tick, "inferred_tick", spy)
    compiled = _flight(monkeypatch, 1)
    assert calls  # the compiled pass ran
    n_calls = len(calls)
    reference = _flight(monkeypatch, 2**62)
    assert len(calls) == n_calls  # ... and not in the reference flight
    assert compiled.positions.tobytes() == reference.positions.tobytes()
    assert compiled.setpoints.tobytes() == reference.setpoints.tobytes()
    moves = np.linalg.norm(compiled.setpoints, axis=-1)
    assert np.any(moves == 0.0) and np.any(moves > 0.0)  # the shield stopped and let go


@pytest.mark.parametrize("compiled", [True, False])
def test_the_own_class_stays_within_k_where_give_way_would_afford_more(compiled: bool) -> None:
    """d = 0.3, e = 0, L_0..L_2 = (0, 0.2, 0.3) m: a neighbour that gives way, read at 0.65 m
    (below ``give_way_range`` 0.7 m), is charged L_0 = 0 and affords class 2 (0.65 >= 0.3 +
    0.3), but ``K(0.65)`` = 1 (the breaks are 0.5 and 0.8 m), so the agent goes with class 1's
    0.05 m cap. The random inputs above rarely meet this case."""
    p = ShieldParams(dist_thr=0.3, range_error=0.0, caps=(0.05, 0.2), stop_lengths=(0.2, 0.3),
                     memory=2, infer=True, rest_length=0.0, give_way=True)  # fmt: skip
    args = (np.array([[0.65]]), np.array([[0.2, 0.0, 0.0]]), np.zeros((1, 1), int),
            np.zeros((1, 1, 1), int), p, np.array([[False]]))  # fmt: skip
    q, stopped, rec, seen = (shield_inferred if compiled else inferred._inferred_numpy)(*args)
    assert q.tolist() == [[0.05, 0.0, 0.0]] and not stopped[0]
    assert rec.tolist() == [[1]] and seen.tolist() == [[[0]]]


def test_escape_inputs_the_kernel_does_not_take_go_to_the_array_form(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A float32 shielded set-point or float counts are not the compiled pass's: the array
    form serves the call, with its result."""
    params = ShieldParams(dist_thr=0.28, range_error=0.02, caps=(0.05, 0.2),
                          stop_lengths=(0.1, 0.3), memory=3, infer=True, rest_length=0.05,
                          give_way=True, escape_wait=2, escape_rest=0.02,
                          escape_gain=1.0)  # fmt: skip
    calls: list[int] = []
    monkeypatch.setattr(escape, "_escape_compiled", lambda *a: calls.append(1))
    r, chosen, (q_s, stopped, rec), old, counts, _, ahead = _escape_args(
        5, params, _inputs(5, params, 30, 4)
    )
    float_counts = (counts[0].astype(float), counts[1])
    for shielded, cnt in (((q_s.astype(np.float32), stopped, rec), counts),
                          ((q_s, stopped, rec), float_counts)):  # fmt: skip
        args = (r, chosen, shielded, old, cnt, params, ahead)
        with np.errstate(invalid="ignore"):
            _assert_same(shield_escape(*args), escape._escape_numpy(*args))
    assert calls == []


def _tick_case(
    seed: int, params: ShieldParams, b: int, h: int, extra: int, slopes: bool
) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray | None]:
    """An agent state with random shield records over K = H + ``extra`` channels, readings
    (B, K), chosen set-points (B, 3) and slopes (B, 3, K) or None for ``_shield_inferred``.

    Half the agents have been still for W ticks and half their band counts are W (so that
    escapes happen); probes are NaN (no escape yet), random, or hold a nearest reading equal
    to one of this tick's (the direction's tie); slopes have NaN rows (no basis), zero
    columns and axes along which every slope is 0.0 or -0.0. At least one channel (an agent
    state has one)."""
    extra = max(extra, 1 - h)
    inp = _inputs(seed, params, b, h + extra)
    rng = np.random.default_rng(seed + 2)
    k, w = h + extra, params.escape_wait or 1
    quiet = np.where(rng.random(b) < 0.5, w, rng.integers(0, w + 1, b))
    band = np.where(rng.random((b, k)) < 0.5, w, rng.integers(0, w + 1, (b, k)))
    unit = rng.normal(size=(b, 3))
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    was = np.where(rng.random(b) < 0.5, rng.choice(np.concatenate([inp["r"].ravel(), [1.0]]),
                                                   b), rng.uniform(0.2, 2.0, b))  # fmt: skip
    probe = np.concatenate([unit, was[:, None]], axis=1)
    probe = np.where(rng.random((b, 1)) < 0.3, np.nan, probe)
    state = dataclasses.replace(
        init_agent_state(b, k), index=rng.integers(0, h + 1, b), flock_size=h + 1,
        shield=ShieldState(inp["rec"], inp["old"], quiet, band, probe),
    )  # fmt: skip
    grad = rng.normal(size=(b, 3, k)) * np.exp(rng.normal(size=(b, 3, k)))
    grad = np.where(rng.random((b, 1, k)) < 0.05, 0.0, grad)
    signed_zero = np.where(rng.random((b, 3, 1)) < 0.5, 0.0, -0.0)  # a flat axis: -0.0 sums
    grad = np.where(rng.random((b, 3, 1)) < 0.15, signed_zero, grad)
    grad = np.where(rng.random((b, 1, 1)) < 0.2, np.nan, grad)
    return state, inp["r"], inp["q"], grad if slopes else None


def _tick_both(
    monkeypatch: pytest.MonkeyPatch, params: ShieldParams, case: tuple[Any, ...]
) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """``tick._shield_inferred`` by the one compiled pass and by the array forms."""
    state, r, q, slopes = case
    h = state.flock_size - 1
    ahead = tick.gives_way_to(state.index, h)
    got = tick._shield_inferred(params, state.shield, ahead, r[:, :h], q, slopes)
    monkeypatch.setattr(_fastpath, "KERNEL_FROM", 2**62)
    with np.errstate(invalid="ignore", over="ignore"):  # the array form scales rows it drops
        ref = tick._shield_inferred(params, state.shield, ahead, r[:, :h], q, slopes)
    monkeypatch.undo()
    return got, ref


@given(
    params=_params(), seed=st.integers(0, 2**32 - 1), b=st.integers(1, 40),
    h=st.integers(0, 14), extra=st.integers(0, 2), slopes=st.booleans(),
)  # fmt: skip
def test_the_agent_steps_one_pass_shield_has_the_array_forms_bits(
    params: ShieldParams, seed: int, b: int, h: int, extra: int, slopes: bool
) -> None:
    """At every threshold (the readings of ``_readings``), with and without the escape and
    its slopes, and with channels beyond the neighbours' (kept as they are): the same bits,
    -0.0 included, and the same dtypes and shapes."""
    with pytest.MonkeyPatch.context() as mp:
        got, ref = _tick_both(mp, params, _tick_case(seed, params, b, h, extra, slopes))
    _assert_same(got, ref)
    for x, y in zip(got[:4] + got[4] + got[5:], ref[:4] + ref[4] + ref[5:], strict=True):
        assert x.tobytes() == y.tobytes()


def test_the_one_pass_inputs_escape_by_every_direction(monkeypatch: pytest.MonkeyPatch) -> None:
    """The compared inputs escape along the last direction (or its opposite), along the
    slopes' way out, and along the chosen set-point (else the direction code is untested)."""
    params = ShieldParams(dist_thr=0.28, range_error=0.0, caps=(0.05, 0.12, 0.2),
                          stop_lengths=(0.12, 0.17, 0.23), memory=4, infer=True,
                          rest_length=0.09, give_way=True, escape_wait=3, escape_rest=0.028,
                          escape_gain=0.887)  # fmt: skip
    state, r, q, slopes = _tick_case(11, params, 2000, 3, 1, True)
    got, ref = _tick_both(monkeypatch, params, (state, r, q, slopes))
    _assert_same(got, ref)
    assert got[0].tobytes() == ref[0].tobytes() and got[5].tobytes() == ref[5].tobytes()
    setpoint, stopped, probe = got[0], got[1], got[5]
    escaped = ~stopped & ~np.all((probe == state.shield.probe) | np.isnan(probe), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):  # rows that stay still
        unit = setpoint / np.linalg.norm(setpoint, axis=1, keepdims=True)
        last = state.shield.probe[:, :3]
        along_last = np.isclose(np.abs(np.sum(unit * last, axis=1)), 1.0)
        along_chosen = np.isclose(np.sum(unit * q, axis=1) / np.linalg.norm(q, axis=1), 1.0)
    fresh = np.isnan(state.shield.probe[:, 3])
    assert np.sum(escaped & along_last & ~fresh) > 10
    assert np.sum(escaped & fresh & ~along_chosen) > 10  # the slopes' way out
    assert np.sum(escaped & fresh & along_chosen & np.isnan(slopes[:, 0, 0])) > 10
    assert np.sum(escaped & fresh & np.any(setpoint == 0.0, axis=1)) > 5  # a flat axis's sign


def test_the_kernels_norm_and_sum_are_numpys() -> None:
    """The scalar norm and pairwise sum of the one-pass shield against ``numpy.linalg.norm``
    and ``numpy.sum`` on values spread over many binades (where the order of the additions
    changes the result), both compiled and in Python."""
    _shield_kernel.get_kernels()
    rng = np.random.default_rng(5)
    x = rng.normal(size=(20000, 3)) * np.exp(rng.normal(size=(20000, 3)) * 3)
    ref = np.linalg.norm(x, axis=1)
    norm3 = np.vectorize(_shield_kernel._norm3)
    assert norm3(x[:, 0], x[:, 1], x[:, 2]).tobytes() == ref.tobytes()
    y = rng.normal(size=(40, 3, 14)) * np.exp(rng.normal(size=(40, 3, 14)) * 3)
    ref3 = np.linalg.norm(y, axis=1)
    assert norm3(y[:, 0], y[:, 1], y[:, 2]).tobytes() == ref3.tobytes()
    for n in (1, 2, 7, 8, 9, 14, 64, 128, 129, 199, 300, 1000):
        for _ in range(10):
            a = rng.normal(size=n) * np.exp(rng.normal(size=n) * 4)
            assert _shield_kernel._pairwise(a, n) == np.sum(a), n
            assert _shield_kernel._pairwise_py(a, n) == np.sum(a), n
    assert str(_shield_kernel._pairwise(np.array([-0.0]), 1)) == "-0.0"


def _assert_same_bytes(got: tuple[Any, ...], ref: tuple[Any, ...]) -> None:
    """The one pass's outputs (setpoint, stopped, recent, seen, (quiet, band), probe) equal
    the array form's, byte for byte."""
    _assert_same(got, ref)
    for x, y in zip(got[:4] + got[4] + got[5:], ref[:4] + ref[4] + ref[5:], strict=True):
        assert x.tobytes() == y.tobytes()


def _few_near(seed: int, params: ShieldParams, r: np.ndarray) -> np.ndarray:
    """(B, K) readings, m, as in a large flock: most far (5 m beyond ``r``, at or above
    every break and threshold, where the counts stop early; 8 m for a missing one), a few
    (about 3 of the channels, and the last 4, where the neighbours give way and escapes
    happen) as ``r`` (at the thresholds; 1 in 5 of the missing ones kept missing) in 60 % of
    the agents (the others: no one near)."""
    rng = np.random.default_rng(seed + 3)
    b, k = r.shape
    far = np.where(np.isnan(r), 8.0, r + 5.0)
    near = (rng.random((b, k)) < 3 / k) | (np.arange(k) >= k - 4)
    near &= ~np.isnan(r) | (rng.random((b, k)) < 0.2)
    return np.where(near & (rng.random((b, 1)) < 0.6), r, far)


@given(
    params=_params(), seed=st.integers(0, 2**32 - 1), b=st.integers(1, 24),
    h=st.integers(64, 199), extra=st.integers(0, 2), slopes=st.booleans(),
    flock=st.booleans(),
)  # fmt: skip
def test_the_one_pass_shield_has_the_array_forms_bits_on_many_channels(
    params: ShieldParams, seed: int, b: int, h: int, extra: int, slopes: bool, flock: bool
) -> None:
    """64..199 neighbour channels (the pass walks the record row by row, channels inside):
    random records, readings at every threshold (``flock``: only a few, :func:`_few_near`,
    the others far) give the array form's bytes."""
    state, r, q, grad = _tick_case(seed, params, b, h, extra, slopes)
    if flock:
        r = _few_near(seed, params, r)
    with pytest.MonkeyPatch.context() as mp:
        got, ref = _tick_both(mp, params, (state, r, q, grad))
    _assert_same_bytes(got, ref)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_200_drone_tick_of_the_default_shield_has_the_array_forms_bits(
    monkeypatch: pytest.MonkeyPatch, seed: int
) -> None:
    """The closed loop's shield, 200 agents, 199 neighbour channels of 200, readings of
    :func:`_few_near`: the array form's bytes, with agents that go, agents that stop and
    agents that escape."""
    params = CLOSED_LOOP_SHIELD
    state, r, q, slopes = _tick_case(seed, params, 200, 199, 1, True)
    r = _few_near(seed, params, r)
    top = max(float(params.class_breaks.max()), float(params.class_thresholds.max()))
    assert np.mean(r >= top) > 0.9
    got, ref = _tick_both(monkeypatch, params, (state, r, q, slopes))
    _assert_same_bytes(got, ref)
    stopped, probe, was = got[1], got[5], state.shield.probe
    assert stopped.sum() > 20 and (~stopped).sum() > 20
    same = (probe == was) | (np.isnan(probe) & np.isnan(was))
    assert np.sum(~np.all(same, axis=1)) >= 3  # agents that escaped (their probe changed)


def test_the_kernels_top_is_numpys_max() -> None:
    """``_top_py`` (the early exit of the counts) is ``numpy.max`` with NaN propagated and
    -inf for no entries, compiled and in Python."""
    _shield_kernel.get_kernels()
    rng = np.random.default_rng(2)
    cases = [np.empty(0), np.array([np.nan]), np.array([1.0, np.nan, 3.0]),
             np.array([-0.0, 0.0]), np.array([-np.inf]), rng.normal(size=7)]  # fmt: skip
    for a in cases:
        want = np.max(a, initial=-np.inf)
        for top in (_shield_kernel._top, _shield_kernel._top_py):
            got = top(a)
            assert (np.isnan(got) and np.isnan(want)) or got == want, (a, got)


def test_the_compiled_escape_takes_a_read_only_record() -> None:
    """The escape's windows only read the record: a read-only one (as an agent state's may
    be) gives the array form's bits."""
    params = ShieldParams(dist_thr=0.28, range_error=0.02, caps=(0.05, 0.12, 0.2),
                          stop_lengths=(0.12, 0.17, 0.23), memory=4, infer=True,
                          rest_length=0.09, give_way=True, escape_wait=3, escape_rest=0.028,
                          escape_gain=0.887)  # fmt: skip
    args = list(_escape_args(9, params, _inputs(9, params, 300, 6)))
    args[3] = np.ascontiguousarray(args[3], dtype=np.intp)
    args[3].flags.writeable = False
    with np.errstate(invalid="ignore", over="ignore"):
        ref = escape._escape_numpy(*args)
    got = shield_escape(*args)
    _assert_same(got, ref)
    assert np.sum(args[2][1] & ~got[1]) >= 3  # agents escaped
