"""The fitted vehicle sets against crazyflow's so_rpy model (issue: the same drone as a peer's).

Two comparisons of the same attitude-and-thrust command sequences (steps, ramps, the commands
of a flock-like set-point trace), from the same hover state, 500 Hz zero-order hold:

* against an independent re-implementation of the so_rpy equations written here from their
  published form (crazyflow / drone-models ``so_rpy``: ``pos' = vel``, ``vel' = R(rpy) (0, 0,
  acc_coef + cmd_f_coef T_cmd) / m + g_vec``, ``rpy'' = rpy_coef rpy + rpy_rates_coef rpy' +
  cmd_rpy_coef rpy_cmd``, ``R`` from scipy's extrinsic "xyz" Euler angles), with the
  coefficients transcribed from ``shared/reference.md`` section 2 (not read from
  :mod:`dynamics.params`) and classical RK4 at 0.25 ms: always runs;
* against crazyflow itself, when it is installed (``pip install -e .[peers]``; skipped
  otherwise): its so_rpy parameter file must hold the figures of :data:`dynamics.params.P250`
  and :data:`dynamics.params.L250`, and its simulator (so_rpy dynamics, attitude control,
  RK4 at 500 Hz) flown with the same commands must stay within the same tolerance of this
  model, and far closer to the RK4 reference.

Tolerances (``papers/dynamics_notes.md`` Section 1): over 2 s the position may differ by 1 cm
and the attitude by 15 mrad, about 1.5 times the largest gap measured (6.8 mm, 9.1 mrad); the
gap is the first-order integrator of :func:`dynamics.quadrotor.quad_step` (it halves with the
step, checked below), not a model difference. The default
``cf21`` set is not crazyflow's drone: its thrust lag, mass and thrust limit move the same
commands' trajectory by centimetres (measured below, not a tolerance).

Run the crazyflow leg: ``pip install -e '.[peers]'`` then
``SCIPY_ARRAY_API=1 python -m pytest tests/dynamics/test_so_rpy_crosscheck.py -q`` (crazyflow
refuses to import unless scipy's array-API mode is set before scipy is first imported; without
the variable its simulator tests are skipped with that reason, the parameter-file test runs).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dynamics.llc import init_llc_state, llc_command
from dynamics.params import CF21, L250, P250, CrazyflieParams, LLCParams
from dynamics.quadrotor import QuadState, hover_state, quad_step

DT = 0.002  # s, the project's physics step
SUB = 8  # RK4 sub-steps per held command (0.25 ms)
SECONDS = 2.0
POS_TOL = 1e-2  # m
ATT_TOL = 1.5e-2  # rad

#: crazyflow 0.4 ``so_rpy/params.toml`` as printed in shared/reference.md section 2.
SO_RPY: dict[str, dict[str, Any]] = {
    "p250": {"mass": 0.0318, "cmd_f_coef": 0.9828, "acc_coef": 0.0,
             "rpy_coef": (-319.14, -319.14, -284.28), "rpy_rates_coef": (-20.85, -20.85, -38.43),
             "cmd_rpy_coef": (263.30, 263.30, 502.58), "thrust": (4 * 0.0128, 4 * 0.12)},
    "l250": {"mass": 0.0328, "cmd_f_coef": 1.0232, "acc_coef": 0.0,
             "rpy_coef": (-485.86, -485.86, -333.24), "rpy_rates_coef": (-33.18, -33.18, -39.54),
             "cmd_rpy_coef": (448.02, 448.02, 306.32), "thrust": (4 * 0.0128, 4 * 0.12)},
}  # fmt: skip
SETS = {"p250": P250, "l250": L250}


def _xdot(x: np.ndarray, u: np.ndarray, c: dict[str, Any]) -> np.ndarray:
    """so_rpy in Euler form; x (12,) = pos, rpy, vel, rpy rates; u (4,) = rpy cmd, thrust."""
    rot = Rotation.from_euler("xyz", x[3:6]).as_matrix()
    force = np.array([0.0, 0.0, c["acc_coef"] + c["cmd_f_coef"] * u[3]])
    vel_dot = rot @ force / c["mass"] + np.array([0.0, 0.0, -9.81])
    ddrpy = (np.asarray(c["rpy_coef"]) * x[3:6] + np.asarray(c["rpy_rates_coef"]) * x[9:12]
             + np.asarray(c["cmd_rpy_coef"]) * u[:3])  # fmt: skip
    return np.concatenate([x[6:9], x[9:12], vel_dot, ddrpy])


def _reference(cmds: np.ndarray, c: dict[str, Any]) -> np.ndarray:
    """RK4 of :func:`_xdot` from hover at the origin; (n, 12) states after each command."""
    x, h, out = np.zeros(12), DT / SUB, []
    for u in cmds:
        for _ in range(SUB):
            k1 = _xdot(x, u, c)
            k2 = _xdot(x + 0.5 * h * k1, u, c)
            k3 = _xdot(x + 0.5 * h * k2, u, c)
            k4 = _xdot(x + h * k3, u, c)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return np.array(out)


def _model(cmds: np.ndarray, p: CrazyflieParams, dt: float = DT) -> np.ndarray:
    """The project's model; same layout as :func:`_reference` (one row per command)."""
    s, rep, out = hover_state(np.zeros((1, 3)), p), round(DT / dt), []
    for u in cmds:
        for _ in range(rep):
            s = quad_step(s, u[None, :3], u[None, 3], dt, p).state
        out.append(np.concatenate([s.pos[0], s.rpy[0], s.vel[0], s.rpy_rate[0]]))
    return np.array(out)


def _hover_cmd(c: dict[str, Any]) -> float:
    return float(c["mass"] * 9.81 / c["cmd_f_coef"])


def _steps(c: dict[str, Any]) -> np.ndarray:
    """Held attitude steps on every axis and a thrust step, then back to level."""
    n = round(SECONDS / DT)
    cmds = np.zeros((n, 4))
    cmds[:, 3] = _hover_cmd(c)
    cmds[25:400] = (0.12, -0.08, 0.3, _hover_cmd(c) * 1.15)
    cmds[400:600, :3] = (-0.05, 0.1, 0.0)
    return cmds


def _ramps(c: dict[str, Any]) -> np.ndarray:
    """Roll, pitch and yaw ramps up and back, thrust ramped about hover."""
    t = np.arange(round(SECONDS / DT)) * DT
    tri = 1.0 - np.abs(t / SECONDS * 2.0 - 1.0)
    return np.stack([0.2 * tri, -0.15 * tri, 0.6 * tri,
                     _hover_cmd(c) * (1.0 + 0.2 * np.sin(2 * np.pi * t))], axis=-1)  # fmt: skip


def _flock_trace(p: CrazyflieParams) -> np.ndarray:
    """The LLC's commands while it follows a flock-like set-point trace: every 29 steps
    (17 Hz tick) a displacement of at most 0.42 m (the closed-loop shield's top cap) in a
    random direction, seed 7; recorded from the closed loop on ``p``, then replayed open loop."""
    rng = np.random.default_rng(7)
    q = hover_state(np.zeros((1, 3)), p)
    llc, lp, cmds = init_llc_state(q), LLCParams(), []
    sp = q.pos.copy()
    for k in range(round(SECONDS / DT)):
        if k % 29 == 0:
            d = rng.normal(size=3)
            sp = q.pos + rng.uniform(0.0, 0.42) * d / np.linalg.norm(d)
        out = llc_command(q, llc, sp, None, DT, p, lp)
        cmds.append(np.concatenate([out.rpy_cmd[0], out.thrust_cmd]))
        q, llc = quad_step(q, out.rpy_cmd, out.thrust_cmd, DT, p).state, out.state
    return np.array(cmds)


def _sequences(name: str) -> dict[str, np.ndarray]:
    c = SO_RPY[name]
    return {"steps": _steps(c), "ramps": _ramps(c), "flock": _flock_trace(SETS[name])}


def _gap(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Largest position (m) and attitude (rad) difference of two state sequences."""
    pos = float(np.linalg.norm(a[:, 0:3] - b[:, 0:3], axis=-1).max())
    att = float(np.abs(a[:, 3:6] - b[:, 3:6]).max())
    return pos, att


def test_reference_coefficients_are_the_sets() -> None:
    """The named sets carry the so_rpy figures (to the reference's printed digits)."""
    for name, c in SO_RPY.items():
        p = SETS[name]
        assert p.mass == c["mass"]
        assert p.cmd_f_coef == pytest.approx(c["cmd_f_coef"], abs=5e-5)
        np.testing.assert_allclose(p.att_a, c["rpy_coef"], atol=5e-3)
        np.testing.assert_allclose(p.att_b, c["rpy_rates_coef"], atol=5e-3)
        np.testing.assert_allclose(p.att_c, c["cmd_rpy_coef"], atol=5e-3)
        assert (p.thrust_min, p.thrust_max) == pytest.approx(c["thrust"], abs=4 * 5e-5)
        assert p.thrust_tau == 0.0


@pytest.mark.parametrize("name", ["p250", "l250"])
@pytest.mark.parametrize("kind", ["steps", "ramps", "flock"])
def test_model_follows_so_rpy(name: str, kind: str) -> None:
    """Same commands, same start: within 1 cm and 15 mrad over 2 s, and the trajectory moved
    (the commands are not trivial)."""
    cmds = _sequences(name)[kind]
    assert np.all((cmds[:, 3] >= SETS[name].thrust_min) & (cmds[:, 3] <= SETS[name].thrust_max))
    ref, ours = _reference(cmds, SO_RPY[name]), _model(cmds, SETS[name])
    pos, att = _gap(ref, ours)
    print(name, kind, f"pos {pos * 1e3:.3f} mm, att {att * 1e3:.4f} mrad",
          f"travel {np.linalg.norm(ref[:, :3], axis=-1).max():.3f} m")
    assert pos < POS_TOL and att < ATT_TOL
    assert np.linalg.norm(ref[:, :3], axis=-1).max() > 0.05


def test_gap_is_the_integrator_and_halves_with_the_step() -> None:
    """The gap to the RK4 reference is first order in the project's step (ratio near 2)."""
    cmds = _steps(SO_RPY["p250"])
    ref = _reference(cmds, SO_RPY["p250"])
    g1 = _gap(ref, _model(cmds, P250, DT))[0]
    g2 = _gap(ref, _model(cmds, P250, DT / 2))[0]
    g4 = _gap(ref, _model(cmds, P250, DT / 4))[0]
    print(f"gap {g1 * 1e3:.3f} / {g2 * 1e3:.3f} / {g4 * 1e3:.3f} mm")
    assert 1.6 < g1 / g2 < 2.4 and 1.6 < g2 / g4 < 2.4


def test_default_set_is_not_crazyflows_drone() -> None:
    """The default ``cf21`` (0.03 s thrust lag, 0.027 kg, thrust = command) flown with the
    P250 set's commands leaves the so_rpy trajectory by far more than the tolerance, and the
    thrust lag alone accounts for a gap as well: the difference is the model's, not noise."""
    cmds = _steps(SO_RPY["p250"])
    ref = _reference(cmds, SO_RPY["p250"])
    cf21 = _gap(ref, _model(cmds, CF21))[0]
    lag = _gap(ref, _model(cmds, dataclasses.replace(P250, thrust_tau=0.03)))[0]
    print(f"cf21 {cf21 * 1e3:.1f} mm, P250 with a 0.03 s lag {lag * 1e3:.1f} mm")
    assert cf21 > 10 * POS_TOL and lag > 2 * POS_TOL


# --- crazyflow itself (optional extra "peers") -------------------------------------------------

_HAS_CRAZYFLOW = importlib.util.find_spec("crazyflow") is not None
needs_crazyflow = pytest.mark.skipif(not _HAS_CRAZYFLOW, reason="crazyflow not installed "
                                     "(pip install -e '.[peers]')")  # fmt: skip


def _so_rpy_params_file() -> Path:
    """crazyflow's (or its drone-models dependency's) so_rpy parameter file."""
    for pkg in ("crazyflow", "drone_models"):
        spec = importlib.util.find_spec(pkg)
        if spec is None or spec.origin is None:
            continue
        found = sorted(Path(spec.origin).parent.rglob("so_rpy/params.toml"))
        if found:
            return found[0]
    pytest.skip("no so_rpy/params.toml in the installed crazyflow")


@needs_crazyflow
@pytest.mark.parametrize("name", ["p250", "l250"])
def test_crazyflow_parameter_file_holds_the_sets(name: str) -> None:
    """crazyflow's ``cf2x_P250`` / ``cf2x_L250`` rows equal the named sets."""
    table = tomllib.loads(_so_rpy_params_file().read_text())[f"cf2x_{name.upper()}"]
    p = SETS[name]
    if "mass" in table:
        assert p.mass == pytest.approx(table["mass"], rel=1e-9)
    assert p.cmd_f_coef == pytest.approx(table["cmd_f_coef"], rel=1e-6)
    np.testing.assert_allclose(p.att_a, table["rpy_coef"], rtol=1e-6)
    np.testing.assert_allclose(p.att_b, table["rpy_rates_coef"], rtol=1e-6)
    np.testing.assert_allclose(p.att_c, table["cmd_rpy_coef"], rtol=1e-6)


def _crazyflow(cmds: np.ndarray, name: str, integrator: str) -> np.ndarray:
    """crazyflow's own simulator (so_rpy dynamics, attitude control at 500 Hz, float64) on
    ``cmds`` from hover at (0, 0, 1) m; same layout as :func:`_reference` for the position
    (relative to the start) and the attitude (the rest of the row is zero)."""
    if os.environ.get("SCIPY_ARRAY_API") != "1":
        pytest.skip("crazyflow's simulator needs SCIPY_ARRAY_API=1 set before scipy is "
                    "imported; run this file as the module docstring says")  # fmt: skip
    jax = pytest.importorskip("jax")
    jax.config.update("jax_enable_x64", True)
    sim_mod = pytest.importorskip("crazyflow.sim")
    sim = sim_mod.Sim(n_worlds=1, n_drones=1, drone=f"cf2x_{name.upper()}", dynamics="so_rpy",
                      control="attitude", integrator=integrator, freq=500,
                      attitude_freq=500)  # fmt: skip
    start = np.array([0.0, 0.0, 1.0])
    states = sim.data.states
    sim.data = sim.data.replace(states=states.replace(pos=states.pos.at[..., :].set(start)))
    out = np.zeros((len(cmds), 12))
    for k, u in enumerate(cmds):
        sim.attitude_control(np.asarray(u, dtype=np.float64).reshape(1, 1, 4))
        sim.step(1)
        out[k, 0:3] = np.asarray(sim.data.states.pos[0, 0]) - start
        out[k, 3:6] = Rotation.from_quat(np.asarray(sim.data.states.quat[0, 0])).as_euler("xyz")
    return out


@needs_crazyflow
@pytest.mark.parametrize("name", ["p250", "l250"])
@pytest.mark.parametrize("kind", ["steps", "ramps", "flock"])
def test_model_follows_crazyflow(
    name: str, kind: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """crazyflow's so_rpy (RK4, 500 Hz) and this model, same commands, same start: within the
    same tolerance as the reference; and crazyflow agrees with the reference's RK4 run on the
    coefficients of crazyflow's file (their full digits) within a hundredth of it."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its log file into the working directory
    cmds = _sequences(name)[kind]
    theirs = _crazyflow(cmds, name, "rk4")
    table = tomllib.loads(_so_rpy_params_file().read_text())[f"cf2x_{name.upper()}"]
    exact = {**SO_RPY[name], **{k: table[k] for k in ("mass", "cmd_f_coef", "acc_coef",
             "rpy_coef", "rpy_rates_coef", "cmd_rpy_coef")}}  # fmt: skip
    ours, ref = _model(cmds, SETS[name]), _reference(cmds, exact)
    pos, att = _gap(theirs, ours)
    pos_ref, att_ref = _gap(theirs, ref)
    print(name, kind, f"crazyflow vs model: pos {pos * 1e3:.3f} mm, att {att * 1e3:.4f} mrad;",
          f"vs reference: pos {pos_ref * 1e3:.4f} mm, att {att_ref * 1e3:.5f} mrad")
    assert pos < POS_TOL and att < ATT_TOL
    assert pos_ref < POS_TOL / 100 and att_ref < ATT_TOL / 100


def test_hover_state_is_an_so_rpy_equilibrium() -> None:
    """At the hover command the reference stays put: the sets' hover command balances m g."""
    for name, p in SETS.items():
        cmds = np.tile([0.0, 0.0, 0.0, p.hover_command], (200, 1))
        ref = _reference(cmds, {**SO_RPY[name], "cmd_f_coef": p.cmd_f_coef, "mass": p.mass})
        assert np.abs(ref).max() < 1e-9
        q: QuadState = hover_state(np.zeros((1, 3)), p)
        s = quad_step(q, np.zeros((1, 3)), np.array([p.hover_command]), DT, p).state
        assert np.abs(s.vel).max() < 1e-12
