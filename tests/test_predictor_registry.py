"""The predictor registry is the one list of predictor names: the scenario files, the command
line and every study read it, no other module spells a list of them, and a new predictor is
one registry line."""

from __future__ import annotations

import ast
import warnings
from pathlib import Path

import numpy as np
import pytest
from configs import sim_config

import analysis  # noqa: F401 - registers the experiments' predictors
from analysis.cli import build_parser
from analysis.engine.config import ConfigError, SearchSection, SimConfig, apply_overrides
from analysis.engine.openloop_sim import OPENLOOP_BASELINES
from analysis.engine.predictors import closed_loop_predictor
from analysis.report.openloop_figures import PLOTTED
from analysis.studies import curves, openloop_eval, predictor_study
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors import (
    FAMILIES,
    REGISTRY,
    Predictor,
    PredictorParams,
    PredictorSpec,
    make_predictor,
)
from ephemeral.predictors.oracle import OraclePredictor

ROOT = Path(__file__).resolve().parent.parent

#: Each family module spells its own names next to its implementation.
_FAMILY_MODULES = ROOT / "ephemeral" / "predictors"


def _selections() -> dict[frozenset[str], str]:
    """Every list the registry gives: all names, each family and union of families, each tag."""
    out = {frozenset(REGISTRY): "all"}
    for i, fam in enumerate(FAMILIES):
        out[frozenset(REGISTRY.names(family=fam))] = fam
        for other in FAMILIES[i + 1:]:
            both = REGISTRY.names(family=fam) + REGISTRY.names(family=other)
            out[frozenset(both)] = f"{fam}+{other}"
    for tag in {t for n in REGISTRY for t in REGISTRY[n].tags}:
        out[frozenset(REGISTRY.names(tag=tag))] = f"tag {tag}"
    return {k: v for k, v in out.items() if len(k) >= 2}


def _literal_name_lists(source: str, names: set[str]) -> list[tuple[int, frozenset[str]]]:
    """(line, the names) of every tuple / list / set literal of the source that holds two or
    more of ``names`` as string constants."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Tuple | ast.List | ast.Set):
            hits = frozenset(e.value for e in node.elts
                             if isinstance(e, ast.Constant) and isinstance(e.value, str)
                             and e.value in names)  # fmt: skip
            if len(hits) >= 2:
                found.append((node.lineno, hits))
    return found


def test_the_scanner_finds_a_hand_written_copy() -> None:
    src = 'P = ("estimator", "oracle")\nx = ("a", "rls")\nok = REGISTRY.names()\n'
    found = _literal_name_lists(src, set(REGISTRY))
    assert found == [(1, frozenset({"estimator", "oracle"}))]
    assert _selections()[found[0][1]] == "reference"


def test_no_module_outside_the_registry_copies_one_of_its_lists() -> None:
    """A module may pick a few names (a figure's curves, a quick plan), but a literal that is
    one of the registry's lists (every name, a family, a tag) is a second copy of it."""
    selections = _selections()
    copies = []
    for pkg in ("ephemeral", "dynamics", "analysis"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            if path.is_relative_to(_FAMILY_MODULES):
                continue
            rel = path.relative_to(ROOT).as_posix()
            for line, hits in _literal_name_lists(path.read_text(encoding="utf-8"), set(REGISTRY)):
                if hits in selections:
                    copies.append(f"{rel}:{line} copies {selections[hits]}")
    assert copies == []


def test_the_studies_picks_are_registered_names() -> None:
    assert set(predictor_study.quick_plan().predictors) <= set(REGISTRY)
    assert set(PLOTTED) <= set(openloop_eval.ESTIMATORS)


def test_the_registry_lists_every_family_and_is_ordered_by_family() -> None:
    families = [REGISTRY[n].family for n in REGISTRY]
    assert set(families) == set(FAMILIES)
    assert families == sorted(families, key=FAMILIES.index)
    assert len(set(REGISTRY)) == len(REGISTRY)


def test_the_config_accepts_exactly_the_registered_names() -> None:
    for name in REGISTRY:
        assert apply_overrides(SimConfig(), {"search.predictor": name}).search.predictor == name
    with pytest.raises(ConfigError) as info:
        SearchSection(predictor="kalman")
    listed = str(info.value).split("one of ")[1].split(", got")[0].split(", ")
    assert listed == list(REGISTRY)


def test_the_config_predictor_section_is_the_registry_parameters() -> None:
    assert type(SimConfig().predictor) is PredictorParams
    read = {f for n in REGISTRY for f in REGISTRY[n].reads}
    assert read == set(PredictorParams.__dataclass_fields__)


def test_the_command_line_offers_exactly_the_registered_names() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command" or a.choices)
    simulate = sub.choices["simulate"]  # type: ignore[index]
    action = next(a for a in simulate._actions if a.dest == "predictor")
    assert tuple(action.choices) == tuple(REGISTRY)


def test_the_studies_read_their_lists_from_the_registry() -> None:
    ref_base = {n for n in REGISTRY if REGISTRY[n].family in ("reference", "baseline")}
    assert set(curves.PREDICTORS) == ref_base
    compared = {n for n in REGISTRY if "compared" in REGISTRY[n].tags}
    assert set(predictor_study.PREDICTORS) == compared
    assert set(predictor_study.EXPENSIVE) <= set(predictor_study.PREDICTORS)
    n_mp = len(REGISTRY.names(family="mp"))
    assert openloop_eval.ESTIMATORS[:n_mp] == REGISTRY.names(family="mp")
    assert openloop_eval.ESTIMATORS[n_mp:] == OPENLOOP_BASELINES
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from ephemeral.estimator import variants

        assert variants.PREDICTOR_NAMES == REGISTRY.names(family="mp")


def test_the_studies_keep_the_row_order_of_their_former_lists() -> None:
    # the order the studies' tables had when each spelled its own list (their CSV rows)
    assert curves.PREDICTORS == (
        "estimator", "oracle", "rls", "ekf", "ukf", "ekf-shared", "ekf-static",
    )  # fmt: skip
    assert predictor_study.PREDICTORS == (
        "estimator", "oracle", "rls", "ekf", "ukf", "ekf-shared", "ekf-static",
        "mp-unit", "wls-transported", "field",
    )  # fmt: skip
    assert predictor_study.EXPENSIVE == ("wls-transported", "field")
    assert REGISTRY.names(family="mp") == (
        "mp-difference", "mp-lsq", "mp-unit", "mp-unit-curved", "wls", "wls-unit",
        "wls-unit-curved", "wls-drift", "wls-drift-unit", "wls-drift-unit-curved",
        "wls-transported", "field", "motion-filter", "point-fit",
    )  # fmt: skip


def test_every_entry_builds_behind_the_protocol_and_documents_its_parameters() -> None:
    cfg = SimConfig()
    for name in REGISTRY:
        spec = REGISTRY[name]
        pred = make_predictor(name, 3, 2, EstimatorParams(), 0.1)
        assert isinstance(pred, Predictor)
        assert (pred.n_agents, pred.n_channels, pred.ready.shape) == (3, 2, (3,))
        loop = closed_loop_predictor(apply_overrides(cfg, {"search.predictor": name}), 3, 2)
        assert (loop is None) == spec.own_basis
        for line in spec.parameters():
            field = line.split(" = ")[0]
            assert field in spec.reads and line.split(": ", 1)[1]  # a non-empty meaning


def test_an_unknown_name_is_rejected_with_the_registered_names() -> None:
    with pytest.raises(ValueError, match="predictor name must be one of estimator, oracle"):
        make_predictor("kalman", 2, 2)
    with pytest.raises(KeyError):
        REGISTRY["kalman"]


def test_a_spec_is_validated_and_a_name_registers_once() -> None:
    with pytest.raises(ValueError, match="reads unknown"):
        PredictorSpec("x", lambda *a, **k: OraclePredictor(1, 1), "mp", "x", reads=("nope",))
    with pytest.raises(ValueError, match="family"):
        PredictorSpec("x", lambda *a, **k: OraclePredictor(1, 1), "other", "x")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="registered already"):
        REGISTRY.register(REGISTRY["oracle"])


def test_a_new_predictor_is_one_registry_line(monkeypatch: pytest.MonkeyPatch) -> None:
    class Halved(OraclePredictor):
        def predict(self, candidates: object) -> np.ndarray:
            return 0.5 * super().predict(candidates)  # type: ignore[arg-type]

    def build(n_agents: int, n_channels: int, **_: object) -> Halved:
        return Halved(n_agents, n_channels)

    specs = dict(REGISTRY._specs)
    monkeypatch.setattr(REGISTRY, "_specs", specs)  # restored after the test
    REGISTRY.register(PredictorSpec("oracle-half", build, "reference", "half the truth"))
    cfg = sim_config({"search.predictor": "oracle-half"})
    pred = closed_loop_predictor(cfg, 1, 1)
    assert isinstance(pred, Halved)
    pred.set_geometry([[0.0, 0.0, 0.0]], [[[2.0, 0.0, 0.0]]])
    assert pred.predict([[1.0, 0.0, 0.0]])[0, 0, 0] == -0.5  # half of 1 m - 2 m
    assert "oracle-half (reference): half the truth" in REGISTRY.describe()
    simulate = next(a for a in build_parser()._actions if a.choices).choices["simulate"]  # type: ignore[index]
    assert "oracle-half" in next(a for a in simulate._actions if a.dest == "predictor").choices


def test_wrapped_restores_the_plain_build() -> None:
    made: list[Predictor] = []

    def wrap(inner: Predictor) -> Predictor:
        made.append(inner)
        return inner

    with REGISTRY.wrapped("oracle", wrap):
        make_predictor("oracle", 1, 1)
    make_predictor("oracle", 1, 1)
    assert len(made) == 1


@pytest.mark.parametrize(("old", "name", "new"), [
    ("ephemeral.estimator.variants", "WindowRegressionPredictor",
     "ephemeral.predictors.windows"),
    ("ephemeral.estimator.variants", "UnitNormMPPredictor", "ephemeral.predictors.mp"),
    ("ephemeral.estimator.field", "FieldPredictor", "ephemeral.predictors.field"),
    ("analysis.baselines.rls", "RLSPredictor", "ephemeral.predictors.rls"),
    ("analysis.baselines.relative_cv", "RelativeCVPredictor", "ephemeral.predictors.relative_cv"),
    ("analysis.baselines.common", "range_change", "ephemeral.predictors.common"),
    ("analysis.engine.predictors", "RLSBatchPredictor", "ephemeral.predictors.rls"),
    ("analysis.engine.predictors", "ExternalPredictor", "ephemeral.predictors.base"),
    ("analysis.engine.config", "PredictorSection", "ephemeral.predictors"),
])  # fmt: skip
def test_a_former_import_path_still_resolves_with_a_warning(old: str, name: str, new: str) -> None:
    import importlib

    module = importlib.import_module(old)
    with pytest.warns(DeprecationWarning, match=f"{old}.{name} moved"):
        obj = getattr(module, name)
    target = {"ExternalPredictor": "Predictor", "PredictorSection": "PredictorParams"}.get(
        name, name
    )
    assert obj is getattr(importlib.import_module(new), target)
    with pytest.raises(AttributeError):
        module.no_such_name  # noqa: B018


def test_the_package_keeps_the_former_module_names() -> None:
    import ephemeral.predictors as package

    for name in ("CovariancePredictor", "MPPredictor", "OraclePredictor", "Prediction",
                 "Predictor"):  # fmt: skip
        assert name in package.__all__ and getattr(package, name).__module__.startswith(
            "ephemeral.predictors."
        )


def test_the_former_builders_build_what_the_registry_builds() -> None:
    from analysis.engine import predictors as engine
    from ephemeral.estimator import variants

    rng = np.random.default_rng(5)
    with pytest.warns(DeprecationWarning):
        old_rls = engine.make_predictor("rls", 2, 2, s_thr=0.2, sigma_range=0.1, t_thr=2.0,
                                        forgetting=0.7)  # fmt: skip
    with pytest.warns(DeprecationWarning):
        old_wls = variants.make_predictor("wls-drift", 2, 2, EstimatorParams(), 0.1, n_windows=8)
    with pytest.warns(DeprecationWarning):
        factories = engine.PREDICTORS
    new_rls = make_predictor("rls", 2, 2, EstimatorParams(s_thr=0.2, t_thr=2.0),
                             params=PredictorParams(rls_forgetting=0.7))  # fmt: skip
    from ephemeral.predictors.windows import wls_predictor

    new_wls = wls_predictor("wls-drift", 2, 2, EstimatorParams(), 0.1, n_windows=8)
    cfg = sim_config({"search.predictor": "ukf", "range.sigma": 0.05})
    pairs = [(old_rls, new_rls), (old_wls, new_wls),
             (factories["ukf"](cfg, 2, 2), closed_loop_predictor(cfg, 2, 2))]  # fmt: skip
    assert factories["estimator"](cfg, 2, 2) is None
    c = rng.normal(0.0, 3.0, (2, 2, 3))
    p = np.zeros((2, 3))
    U = rng.normal(0.0, 0.2, (7, 3))
    for i in range(120):
        du = rng.normal(0.0, 0.05, (2, 3))
        p = p + du
        r = np.linalg.norm(c - p[:, None], axis=-1)
        for a, b in pairs:
            a.observe(0.05 * i, r, du)
            b.observe(0.05 * i, r, du)
    for a, b in pairs:
        assert np.array_equal(a.ready, b.ready)
        assert np.isfinite(a.predict(U)).any()
        assert np.array_equal(a.predict(U), b.predict(U), equal_nan=True)
