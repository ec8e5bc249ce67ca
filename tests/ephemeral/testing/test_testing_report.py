"""ephemeral.testing: report objects, the optional-dependency error, and the pytest suites."""

from __future__ import annotations

import builtins
import importlib
import sys
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import Phase, settings

from ephemeral import presets
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors import MPPredictor
from ephemeral.testing import (
    ConformanceError,
    ConformanceReport,
    PolicyConformance,
    PredictorConformance,
    SuiteReport,
    approach_outcome,
    assert_conforms,
    check_approach_moving_neighbour,
    format_arguments,
    register_profiles,
)
from ephemeral.testing.strategies import Approach

FAIL = ConformanceReport("linear_exactness", "Broken", "fail", "exact on linear fields",
                         counterexample="d = 2.5", message="error 3 > 1e-11", seed=4,
                         reproduce="@reproduce_failure('x', b'AA==')", n_examples=12)
PASS = ConformanceReport("rotation_invariance", "Broken", "pass")


def test_report_prints_everything_needed_to_replay() -> None:
    text = str(FAIL)
    for part in ("linear_exactness [FAIL] Broken", "property: exact on linear fields",
                 "error 3 > 1e-11", "counterexample:", "d = 2.5", "replay: seed=4",
                 "replay exactly: @reproduce_failure('x', b'AA==')"):
        assert part in text
    assert not FAIL.passed and PASS.passed


def test_report_validates_its_fields() -> None:
    with pytest.raises(ValueError, match="verdict"):
        ConformanceReport("p", "s", "maybe")
    with pytest.raises(ValueError, match="property"):
        ConformanceReport("", "s", "pass")
    with pytest.raises(ValueError, match="unique"):
        SuiteReport("s", (PASS, PASS))


def test_suite_report_lookup_and_failures() -> None:
    suite = SuiteReport("Broken", (FAIL, PASS))
    assert len(suite) == 2 and not suite.passed and suite.failures == (FAIL,)
    assert suite["rotation_invariance"] is PASS and list(suite) == [FAIL, PASS]
    with pytest.raises(KeyError, match="no property 'nees'"):
        suite["nees"]
    assert str(suite).startswith("Broken: 1 of 2 properties pass")


def test_assert_conforms_raises_with_the_report() -> None:
    assert_conforms(PASS)
    assert_conforms(SuiteReport("ok", (PASS,)))
    assert_conforms([PASS])
    with pytest.raises(ConformanceError, match=r"d = 2\.5") as info:
        assert_conforms(SuiteReport("Broken", (FAIL, PASS)))
    assert isinstance(info.value, AssertionError)
    assert "1 of 2 properties do not pass" in str(info.value)
    assert "rotation_invariance" not in str(info.value)  # only the failures are printed
    with pytest.raises(TypeError, match="ConformanceReport"):
        assert_conforms("pass")  # type: ignore[arg-type]


def test_assert_conforms_hides_its_frame_from_pytest() -> None:
    """pytest leaves out frames whose locals set ``__tracebackhide__``: a failure shows the
    report, not the source of assert_conforms."""
    with pytest.raises(ConformanceError) as info:
        assert_conforms(SuiteReport("Broken", (FAIL, PASS)))
    frames = []
    tb = info.value.__traceback__
    while tb is not None:
        frames.append(tb.tb_frame)
        tb = tb.tb_next
    [frame] = [f for f in frames if f.f_code.co_name == "assert_conforms"]
    assert frame.f_locals.get("__tracebackhide__") is True
    assert info.value.failures == (FAIL,)


def test_one_error_carries_every_failing_property() -> None:
    other = replace(FAIL, property="channel_permutation", message="channel 1 differs")
    with pytest.raises(ConformanceError) as info:
        assert_conforms([FAIL, PASS, other])
    assert info.value.failures == (FAIL, other)
    text = str(info.value)
    assert text.startswith("reports: 2 of 3 properties do not pass")
    assert "error 3 > 1e-11" in text and "channel 1 differs" in text


_USER_TEST = """
import numpy as np
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors import MPPredictor
from ephemeral.testing import PredictorConformance


class IgnoresTime(MPPredictor):
    def __init__(self, n_agents, n_channels):
        super().__init__(n_agents, n_channels, EstimatorParams(replacement="paper", det_min=0.0))
        self._tick = 0

    def observe(self, t, ranges, du):
        super().observe(0.1 * self._tick, ranges, du)
        self._tick += 1


class TestMine(PredictorConformance):
    seed = 0

    def make_predictor(self, n_agents, n_channels):
        return IgnoresTime(n_agents, n_channels)
"""


@pytest.mark.slow
def test_pytest_prints_every_broken_rule_and_no_suite_source(tmp_path) -> None:
    """A user's test file as the README shows it, run by pytest in a process of its own."""
    import os
    import subprocess
    from pathlib import Path

    root = Path(__file__).resolve().parents[3]
    (tmp_path / "test_mine.py").write_text(_USER_TEST)
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "test_mine.py", "-k", "rejects_bad_input", "-q",
         "-p", "no:cacheprovider", "-o", "addopts=", "--rootdir", str(tmp_path)],
        cwd=tmp_path, capture_output=True, text=True, timeout=600, check=False,
        env={**os.environ, "PYTHONPATH": str(root)},
    )  # fmt: skip
    out = proc.stdout
    assert proc.returncode == 1, out + proc.stderr
    assert "1 failed" in out and "2 of 8 bad inputs mishandled" in out
    assert "t_nan: observe accepted it" in out and "t_backwards: observe accepted it" in out
    assert "def assert_conforms" not in out and "target = report" not in out
    assert "ConformanceError" in out


def test_format_arguments_shows_arrays_at_full_precision() -> None:
    text = format_arguments({"u": np.array([0.1, 1 / 3]), "k": 2})
    assert text == f"u = [0.1, {1 / 3!r}]\nk = 2"


def test_import_without_hypothesis_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    real_import = builtins.__import__

    def no_hypothesis(name, *args, **kwargs):
        if name == "hypothesis" or name.startswith("hypothesis."):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    for mod in [m for m in sys.modules if m == "ephemeral.testing" or
                m.startswith("ephemeral.testing.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setattr(builtins, "__import__", no_hypothesis)
    with pytest.raises(ImportError, match=r'pip install "ephemeral-flocking\[testing\]"'):
        importlib.import_module("ephemeral.testing")


def test_register_profiles_follows_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    from hypothesis import settings

    before = settings._current_profile  # restored below: profiles are process-wide
    try:
        monkeypatch.setenv("HYPOTHESIS_PROFILE", "thorough")
        assert register_profiles() == "thorough"
        assert settings().max_examples == 2000 and settings().deadline is None
        monkeypatch.delenv("HYPOTHESIS_PROFILE")
        monkeypatch.setenv("CI", "true")
        assert register_profiles() == "ci" and settings().derandomize
        monkeypatch.delenv("CI")
        assert register_profiles() == "dev" and settings().max_examples == 60
    finally:
        settings.load_profile(before)


# --- the suites as pytest classes: the toolkit's own estimator, collected by pytest ----------


class TestMPPredictorConforms(PredictorConformance):
    """The M/P predictor through the same test class a user subclasses."""

    def make_predictor(self, n_agents: int, n_channels: int) -> MPPredictor:
        return MPPredictor(n_agents, n_channels, EstimatorParams(replacement="paper", det_min=0.0),
                           sigma_range=self.sigma_range)


# A counterexample the random search found for the closed-loop rule (finding F7): the agent
# approaches 28.6 deg off the line of sight while the neighbour closes 0.25 m head-on
CLOSING_OBLIQUE = Approach(
    2.6875,
    np.array([0.8775825618903728, 0.47568490101325483, 0.0597722512035482]),
    np.array([-0.25, 0.0, 0.0]),
    np.array([[0.08642203507710489, -0.7859362171703028, 0.6122381026963009],
              [0.17150663433266838, 0.6170994308067521, 0.7679672954480958],
              [-0.981385095787078, 0.03863359985837633, 0.18812426406227045]]),
)  # fmt: skip


class TestClosedLoopPolicyConforms(PolicyConformance):
    """The shipped closed-loop rule with its own M/P estimator (one neighbour, one target;
    the checks replace the layout by each scene's)."""

    policy = presets.closed_loop().policy(n_neighbours=1, shield=False)  # the decision rule alone
    predictor = "mp"

    @pytest.mark.xfail(
        strict=True,
        reason="finding F7: the neighbour's motion enters P; with the neighbour closing 0.25 m "
        "head-on during an approach 28.6 deg off the line of sight, the chosen move takes the "
        "distance from 2.0953 m to 2.0885 m",
    )
    def test_approach_moving_neighbour(self) -> None:
        # the stored counterexample, so the failure does not depend on the search finding it
        assert_conforms(check_approach_moving_neighbour(
            self.policy, predictor="mp", examples=[{"approach": CLOSING_OBLIQUE}],
            settings=settings(phases=[Phase.explicit]),
        ))  # fmt: skip


def test_closed_loop_counterexample_is_the_neighbours_motion() -> None:
    # the same approach to a neighbour that holds still ends with the distance opening
    policy = presets.closed_loop().policy(n_neighbours=1, shield=False)  # the decision rule alone
    cont, before, after = approach_outcome(policy, CLOSING_OBLIQUE, "mp", None)
    assert cont < 0.0 and after < before  # moving: continuing shrinks, the choice closes in
    static = replace(CLOSING_OBLIQUE, neighbour_step=np.zeros(3))
    cont, before, after = approach_outcome(policy, static, "mp", None)
    assert cont < 0.0 and after > before


class _IgnoresLastChannel(MPPredictor):
    def predict(self, candidates):
        out = super().predict(candidates).copy()
        out[..., -1] = 0.0
        return out


def test_a_broken_subclass_fails_its_suite_test() -> None:
    class Broken(PredictorConformance):
        def make_predictor(self, n_agents: int, n_channels: int):
            return _IgnoresLastChannel(n_agents, n_channels, EstimatorParams())

    with pytest.raises(ConformanceError, match="linear_exactness"):
        Broken().test_linear_exactness()
    with pytest.raises(NotImplementedError, match="make_predictor"):
        PredictorConformance().make_predictor(1, 1)
