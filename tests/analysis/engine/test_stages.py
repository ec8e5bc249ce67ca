"""The loop's stages: the integrator reset and the brake that a stopping shield asks for."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from configs import sim_config

import analysis.engine.stages as stages
from analysis.engine.loop import initial_state, loop_context
from analysis.engine.stages import Command, reset_stopped
from analysis.studies.shield_cost import LIBRARY_BASE, VARIANTS
from dynamics.llc import LLCState
from ephemeral.agent.state import AgentDecision


def _command(stopped: np.ndarray | None) -> Command:
    b = 6
    decision = AgentDecision(
        setpoint=np.zeros((b, 3)), explored=np.zeros(b, bool), index=np.zeros(b, np.intp),
        ready=np.ones(b, bool), written=np.zeros(b, bool), cost=np.zeros(b),
        active=np.ones(b, bool), stopped=stopped,
    )  # fmt: skip
    return Command(pos_W=np.zeros((2, 3, 3)), vel_W=None, setpoint_O=np.zeros((2, 3, 3)),
                   decision=decision)  # fmt: skip


def _ctx(reset: bool):  # type: ignore[no-untyped-def]
    over = {**LIBRARY_BASE, "flock.n_drones": 3, "shield.enabled": True,
            "shield.reset_on_stop": reset}  # the binary rule, with or without the reset
    return loop_context(sim_config(over), seeds=[0, 1])


@pytest.fixture()
def llc() -> LLCState:
    rng = np.random.default_rng(5)
    return LLCState(rng.uniform(-0.1, 0.1, (2, 3, 3)), rng.uniform(-1.0, 1.0, (2, 3)))


def test_reset_zeroes_only_the_stopped_agents_horizontal_integrators(llc: LLCState) -> None:
    stopped = np.array([True, False, False, False, True, True])  # agent b = run * 3 + drone
    before = llc.vel_int.copy()
    out = reset_stopped(_ctx(True), llc, _command(stopped))
    mask = stopped.reshape(2, 3)
    assert np.all(out.vel_int[mask][:, :2] == 0.0)
    assert np.array_equal(out.vel_int[~mask], before[~mask])  # free agents untouched
    assert np.array_equal(out.vel_int[..., 2], before[..., 2])  # the hover trim is kept
    assert np.array_equal(out.yaw_sp, llc.yaw_sp)
    assert np.array_equal(llc.vel_int, before)  # the input is not modified


def test_no_reset_without_the_option_or_a_decision(llc: LLCState) -> None:
    stopped = np.ones(6, bool)
    assert reset_stopped(_ctx(False), llc, _command(stopped)) is llc
    ctx = _ctx(True)
    assert reset_stopped(ctx, llc, _command(None)) is llc
    assert reset_stopped(ctx, llc, dataclasses.replace(_command(stopped), decision=None)) is llc
    off = loop_context(sim_config({"shield.enabled": False}), seeds=[0, 1])
    zeros = LLCState.zeros((2, off.n_drones))
    assert reset_stopped(off, zeros, _command(stopped)) is zeros


class _Reached(Exception):
    """Raised by the stand-in rollout once it has seen its arguments."""


def _given_to_rollout(monkeypatch: pytest.MonkeyPatch, ctx, llc: LLCState, command: Command):  # type: ignore[no-untyped-def]
    """The LLC state and brake mask that the physics stage hands to the rollout."""
    seen: dict[str, object] = {}

    def stand_in(quad, llc_in, *args, brake=None, **kwargs):  # type: ignore[no-untyped-def]
        seen.update(llc=llc_in, brake=brake)
        raise _Reached

    monkeypatch.setattr(stages, "rollout", stand_in)
    ls = dataclasses.replace(initial_state(ctx), llc=llc)
    with pytest.raises(_Reached):
        stages.physics(ctx, ls, command, False, 0.0)
    return seen


@pytest.mark.parametrize(
    ("variant", "option"), [("graded12r", "reset_on_stop"), ("brake15", "brake_on_stop")]
)
def test_a_variants_stop_option_reaches_the_llc(
    monkeypatch: pytest.MonkeyPatch, llc: LLCState, variant: str, option: str
) -> None:
    """The shield variants of the cost study with an LLC option (``reset_on_stop`` zeroes the
    stopped agents' horizontal integrators, ``brake_on_stop`` brakes them): the physics stage
    passes the stopped agents to the rollout, and passes nothing without the option."""
    over = {"flock.n_drones": 3, "shield.range_error": 0.0, **VARIANTS[variant]}
    ctx = loop_context(sim_config(over, "aerial-a"), seeds=[0, 1])
    shield = ctx.policy.shield
    assert shield is not None and getattr(shield, option) is True
    stopped = np.array([True, False, False, False, True, True])  # agent b = run * 3 + drone
    mask = stopped.reshape(2, 3)
    seen = _given_to_rollout(monkeypatch, ctx, llc, _command(stopped))
    out = seen["llc"]
    assert isinstance(out, LLCState)
    if option == "reset_on_stop":
        assert seen["brake"] is None
        assert np.all(out.vel_int[mask][:, :2] == 0.0)
        assert np.array_equal(out.vel_int[~mask], llc.vel_int[~mask])
    else:
        assert out is llc
        assert np.array_equal(np.asarray(seen["brake"]), mask)
    plain = loop_context(sim_config({**over, f"shield.{option}": False}, "aerial-a"), seeds=[0, 1])
    seen = _given_to_rollout(monkeypatch, plain, llc, _command(stopped))
    assert seen["llc"] is llc and seen["brake"] is None
