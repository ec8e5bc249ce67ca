"""The predictor-honesty study: the calibration rule, the calibrated variances the registry
hands out, consumers of a variance that is NaN, and the committed table against its file."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from analysis.engine.openloop_sim import SceneParams, make_scene
from analysis.studies.openloop_eval import run_fair, summary_rows
from analysis.studies.predictor_honesty import (
    BAND,
    SCENES,
    VARIANCE_ESTIMATORS,
    fit_scale,
    kept_scales,
    nees_rows,
)
from ephemeral.estimator import EstimatorParams
from ephemeral.predictors import PredictorParams, make_predictor
from ephemeral.predictors import registry as predictor_registry

ROOT = Path(__file__).resolve().parents[3]
SCENE = SceneParams(duration=8.0, warmup=5.0, eval_every=25)
PARAMS = EstimatorParams(s_thr=0.35, t_thr=1.4, replacement="fresh", max_age=30.0)


def test_fit_scale_is_the_geometric_mean_within_the_band_ratio() -> None:
    assert fit_scale({"static": 2.0, "moving-1x": 8.0}) == pytest.approx(4.0)
    # calibrated: 2 / 4 and 8 / 4, both inside [0.5, 2]
    assert fit_scale({"static": 1.0, "moving-1x": 4.0}) == pytest.approx(2.0)
    assert math.isnan(fit_scale({"static": 1.0, "moving-1x": 4.01}))  # no factor serves both
    assert math.isnan(fit_scale({"static": float("nan"), "moving-1x": 1.0}))
    assert math.isnan(fit_scale({}))


def _feed(names: tuple[str, ...], variance: str) -> dict[str, np.ndarray]:
    """Each predictor's (prediction, variance) after 8 s of a wandering agent, 0.1 m noise."""
    rng = np.random.default_rng(3)
    traj = make_scene(rng, 2, SCENE)
    preds = {n: make_predictor(n, 2, traj.p_nb.shape[2], PARAMS, 0.1,
                               params=PredictorParams(variance=variance))  # type: ignore[arg-type]
             for n in names}  # fmt: skip
    for n in range(traj.p_nb.shape[0]):
        ranges = np.linalg.norm(traj.p_nb[n] - traj.p_self[n][:, None, :], axis=-1)
        ranges = ranges + 0.1 * rng.normal(size=ranges.shape)
        du = traj.p_self[n] - traj.p_self[n - 1] if n else np.zeros((2, 3))
        for p in preds.values():
            p.observe(n * SCENE.dt, np.maximum(ranges, 0.0), du)
    U = np.array([[0.3, 0.0, 0.0], [0.0, 0.2, -0.2]])
    return {n: np.stack([p.predict(U), p.predict_variance(U)]) for n, p in preds.items()}  # type: ignore[attr-defined]


def test_the_registry_hands_out_the_model_variance_times_its_calibrated_factor(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(predictor_registry, "VARIANCE_SCALE", {"wls": 3.0, "mp-lsq": math.nan})
    names = ("wls", "mp-lsq", "mp-difference")
    cal, model = _feed(names, "calibrated"), _feed(names, "model")
    for n in names:
        np.testing.assert_array_equal(cal[n][0], model[n][0])  # predictions untouched
    assert np.isfinite(model["wls"][1]).any()
    np.testing.assert_allclose(cal["wls"][1], 3.0 * model["wls"][1], rtol=1e-15)
    assert np.all(np.isnan(cal["mp-lsq"][1]))  # no honest variance: none at all
    np.testing.assert_array_equal(cal["mp-difference"][1], model["mp-difference"][1])  # absent
    with pytest.raises(ValueError, match="variance"):
        PredictorParams(variance="inflated")  # type: ignore[arg-type]


def test_open_loop_scoring_copes_with_a_predictor_that_states_no_variance(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """NaN variances count no NEES term (NEES NaN), and the errors are scored as before."""
    def once(scale: float) -> list[dict[str, float | int | str]]:
        monkeypatch.setattr(predictor_registry, "VARIANCE_SCALE", {"mp-lsq": scale})
        rng = np.random.default_rng(8)
        traj = make_scene(rng, 3, SCENE, speed_ratio=1.0)
        res = run_fair(rng, traj, SCENE, PARAMS, 0.1, estimators=("mp-lsq",), speed_ratio=1.0)
        return summary_rows(np.random.default_rng(0), res, np.ones(3, bool), {})

    honest, none = once(1.0)[0], once(math.nan)[0]
    assert math.isfinite(float(honest["nees"])) and math.isnan(float(none["nees"]))
    assert honest["rmse"] == none["rmse"] and honest["coverage"] == none["coverage"]


def test_a_common_noise_builds_as_the_closed_loop_does_and_agrees_with_the_scaled_build() -> None:
    """One noise std for every agent: the predictors are built with it; slightly different
    ones: built with 1 m and scaled by each sigma^2. For a variance linear in sigma^2 the two
    paths give the same NEES (an independent check of the scaling)."""
    def nees(sigma: float | np.ndarray) -> float:
        rng = np.random.default_rng(9)
        traj = make_scene(rng, 2, SCENE)
        res = run_fair(rng, traj, SCENE, PARAMS, sigma, estimators=("mp-lsq",),
                       predictor_params=PredictorParams(variance="model"))
        return float(res.nees_sum["mp-lsq"].sum() / res.nees_n["mp-lsq"].sum())

    assert nees(0.1) == pytest.approx(nees(np.array([0.1, 0.1 * (1 + 1e-12)])), rel=1e-6)


def test_nees_rows_from_hand_built_sums() -> None:
    """Per-agent sums whose NEES are 1.0 / 4.0 on the fit scenes and 2.0 / 2.0 on the score
    scenes: inflation 2, calibrated NEES 1 and 1, in the band."""
    def res(nees: float) -> dict[str, object]:
        per = {n: [nees * 10.0, nees * 10.0] for n in VARIANCE_ESTIMATORS}
        return {"nees_sum": per, "nees_n": {n: [10.0, 10.0] for n in VARIANCE_ESTIMATORS},
                "ready": {n: [5.0, 5.0] for n in VARIANCE_ESTIMATORS}, "count": [10.0, 10.0]}

    static, moving = SCENES
    results = {f"fit/{static}": res(1.0), f"fit/{moving}": res(4.0),
               f"score/{static}": res(2.0), f"score/{moving}": res(2.0)}
    rows = nees_rows(results)  # type: ignore[arg-type]
    assert len(rows) == 2 * len(VARIANCE_ESTIMATORS)
    for row in rows:
        assert row["scale"] == pytest.approx(2.0)
        assert row["nees_model"] == pytest.approx(2.0) and row["nees"] == pytest.approx(1.0)
        assert row["in_band"] and row["coverage"] == pytest.approx(0.5)



def test_the_registry_table_is_the_committed_fit() -> None:
    """:data:`VARIANCE_SCALE` holds, for every registered M/P-family predictor of
    ``papers/figures/nees/nees.csv``, the inflation the file's rows keep (:func:`kept_scales`:
    fitted on the ``fit`` scenes and in the band on both scored ones; 3 significant digits),
    NaN for the others; so every finite calibrated NEES the registry hands out was scored
    inside [0.5, 2] on scenes it was not fitted on."""
    rows = list(csv.DictReader((ROOT / "papers" / "figures" / "nees" / "nees.csv").open()))
    kept = kept_scales(rows)
    table = predictor_registry.VARIANCE_SCALE
    # the open-loop "ekf" row is the baseline of analysis.baselines, not the registry's filter
    registered = [n for n in kept if n in predictor_registry.REGISTRY.names(family="mp")]
    assert registered and set(registered) == set(table)
    for name in registered:
        if math.isnan(kept[name]):
            assert math.isnan(table[name]), name
        else:
            assert table[name] == pytest.approx(kept[name], rel=5e-3), name
            for r in (r for r in rows if r["estimator"] == name):
                assert BAND[0] <= float(r["nees"]) <= BAND[1]
    assert sum(math.isfinite(v) for v in table.values()) >= 1


def test_kept_scales_withdraws_a_factor_that_fails_on_one_scene() -> None:
    rows = [{"estimator": "a", "scale": 2.0, "nees": 1.0}, {"estimator": "a", "scale": 2.0,
            "nees": 0.4}, {"estimator": "b", "scale": 3.0, "nees": 0.6},
            {"estimator": "b", "scale": 3.0, "nees": 1.9},
            {"estimator": "c", "scale": math.nan, "nees": math.nan}]  # fmt: skip
    got = kept_scales(rows)
    assert math.isnan(got["a"]) and got["b"] == 3.0 and math.isnan(got["c"])


def test_real_data_scoring_copes_with_a_predictor_that_states_no_variance() -> None:
    """``summarise_scores`` of the real-data study: NaN variances give no NEES (None), the
    errors and coverage are those of the same predictions with a variance; the finite case is
    the mean of err^2 / var computed here by hand."""
    from analysis.studies.realdata import Samples, summarise_scores

    rng = np.random.default_rng(4)
    S = 40
    truth = rng.normal(scale=0.1, size=S)
    pred = truth + rng.normal(scale=0.02, size=S)
    pred[:5] = np.nan  # not ready
    var = np.full(S, 0.02**2)
    samples = Samples(agent=np.zeros(S, int), channel=np.zeros(S, int), tick=np.arange(S),
                      u=np.zeros((S, 3)), truth=truth, measured=truth, static=np.ones(S, bool),
                      block=np.arange(S) // 4)  # fmt: skip
    rows = summarise_scores({"with": (pred, var), "without": (pred, np.full(S, np.nan))},
                            samples, np.random.default_rng(0), 50)  # fmt: skip
    by = {r["name"]: r for r in rows}
    ok = np.isfinite(pred)
    assert by["with"]["nees"] == pytest.approx(np.mean((pred[ok] - truth[ok]) ** 2 / 0.02**2))
    assert by["without"]["nees"] is None
    assert by["with"]["rmse"] == by["without"]["rmse"]
    assert by["with"]["coverage"] == by["without"]["coverage"] == pytest.approx(35 / 40)
