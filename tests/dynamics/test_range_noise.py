"""Tests of the range-error families and their maximum-likelihood fits (dynamics.range_noise).

Each fit is checked against an independent computation: scipy.stats' own fit (white,
Student-t), an expectation-maximisation written here (the two-Gaussian mixture), numerical
integration (densities, the link-bias integral) and sampling (tail probabilities).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, stats

from dynamics.range_noise import (
    NOISE_FAMILIES,
    fit_noise,
    heldback_loglik,
    noise_cdf,
    noise_logpdf,
    noise_quantile,
    noise_sample,
    tail_probability,
)
from dynamics.sensors import UWB_FIT

_PARAMS = {
    "white": {"bias": 0.02, "sigma": 0.1},
    "white-outliers": {"bias": 0.0, "sigma": 0.06, "outlier_prob": 0.2, "outlier_magnitude": 0.3},
    "student-t": {"loc": 0.01, "scale": 0.07, "df": 2.5},
    "mixture": {k: v for k, v in UWB_FIT.items() if k != "link_bias_std"},
    "mixture-link-bias": dict(UWB_FIT),
}


def _loglik(name: str, params: dict[str, float], x: np.ndarray) -> float:
    return float(np.sum(noise_logpdf(name, params, x)))


def test_white_fit_is_scipy_norm_fit() -> None:
    x = noise_sample("white", _PARAMS["white"], np.random.default_rng(1), (500,))
    p = fit_noise("white", x)
    loc, scale = stats.norm.fit(x)
    assert p["bias"] == pytest.approx(loc, abs=1e-12)
    assert p["sigma"] == pytest.approx(scale, rel=1e-12)


def test_student_t_fit_matches_scipy() -> None:
    x = noise_sample("student-t", _PARAMS["student-t"], np.random.default_rng(2), (3000,))
    p = fit_noise("student-t", x)
    df, loc, scale = stats.t.fit(x)
    ours = _loglik("student-t", p, x)
    theirs = float(np.sum(stats.t.logpdf(x, df, loc, scale)))
    assert ours >= theirs - 1e-3  # at least as likely as scipy's optimum
    assert p["df"] == pytest.approx(df, rel=0.02)
    assert p["loc"] == pytest.approx(loc, abs=2e-3)
    assert p["scale"] == pytest.approx(scale, rel=0.02)


def _em_two_gaussians(x: np.ndarray, iters: int = 2000) -> dict[str, float]:
    """A plain EM for a two-component 1-D Gaussian mixture (the narrower is the core)."""
    q, m1, s1 = 0.3, float(np.median(x)), 0.5 * float(np.std(x))
    m2, s2 = float(np.mean(x)) + float(np.std(x)), 2.0 * float(np.std(x))
    for _ in range(iters):
        a = (1 - q) * stats.norm.pdf(x, m1, s1)
        b = q * stats.norm.pdf(x, m2, s2)
        w = b / (a + b)
        q = float(np.mean(w))
        m1 = float(np.sum((1 - w) * x) / np.sum(1 - w))
        m2 = float(np.sum(w * x) / np.sum(w))
        s1 = float(np.sqrt(np.sum((1 - w) * (x - m1) ** 2) / np.sum(1 - w)))
        s2 = float(np.sqrt(np.sum(w * (x - m2) ** 2) / np.sum(w)))
    if s2 < s1:
        q, m1, s1, m2, s2 = 1 - q, m2, s2, m1, s1
    return {"core_mean": m1, "core_std": s1, "tail_prob": q, "tail_mean": m2, "tail_std": s2}


def test_mixture_fit_matches_an_independent_em() -> None:
    x = noise_sample("mixture", _PARAMS["mixture"], np.random.default_rng(3), (4000,))
    ours = fit_noise("mixture", x)
    em = _em_two_gaussians(x)
    assert _loglik("mixture", ours, x) >= _loglik("mixture", em, x) - 1e-3
    for key, value in em.items():
        assert ours[key] == pytest.approx(value, abs=5e-3), key


def test_white_outliers_fit_recovers_its_parameters() -> None:
    truth = _PARAMS["white-outliers"]
    x = noise_sample("white-outliers", truth, np.random.default_rng(4), (20000,))
    p = fit_noise("white-outliers", x)
    assert _loglik("white-outliers", p, x) >= _loglik("white-outliers", truth, x)
    assert p["sigma"] == pytest.approx(truth["sigma"], rel=0.05)
    assert p["outlier_prob"] == pytest.approx(truth["outlier_prob"], abs=0.03)
    assert p["outlier_magnitude"] == pytest.approx(truth["outlier_magnitude"], rel=0.1)


@pytest.mark.parametrize("name", NOISE_FAMILIES)
def test_density_integrates_to_one_and_cdf_is_its_integral(name: str) -> None:
    p = _PARAMS[name]
    total = integrate.quad(lambda e: float(np.exp(noise_logpdf(name, p, e))), -5, 5, limit=400)[0]
    outside = float(noise_cdf(name, p, -5.0)) + float(tail_probability(name, p, 5.0))
    assert outside < 1e-4  # the Student-t's tails hold a little mass beyond 5 m
    assert total + outside == pytest.approx(1.0, abs=1e-6)
    part = integrate.quad(
        lambda e: float(np.exp(noise_logpdf(name, p, e))), -5, 0.2, limit=400,
        points=[-0.1, 0.0, 0.1], epsabs=1e-11,
    )  # fmt: skip
    part = (part[0] + float(noise_cdf(name, p, -5.0)), part[1])
    assert float(noise_cdf(name, p, 0.2)) == pytest.approx(part[0], abs=1e-6)
    probs = np.array([0.01, 0.3, 0.5, 0.9, 0.995])
    np.testing.assert_allclose(noise_cdf(name, p, noise_quantile(name, p, probs)), probs, atol=1e-9)


@pytest.mark.parametrize("name", NOISE_FAMILIES)
def test_tail_probability_matches_samples(name: str) -> None:
    p = _PARAMS[name]
    n = 200_000
    shape = (n // 50, 50) if name == "mixture-link-bias" else (n,)  # 50 links
    x = noise_sample(name, p, np.random.default_rng(5), shape).ravel()
    xs = np.array([0.1, 0.3, 0.6, 1.0])
    model = tail_probability(name, p, xs)
    seen = np.array([np.mean(x > v) for v in xs])
    se = np.sqrt(model * (1 - model) / n) + 1e-5
    if name == "mixture-link-bias":
        se *= 3.0  # readings of one link share its bias: fewer independent draws
    assert np.all(np.abs(seen - model) <= 5 * se), (seen, model)


def test_link_bias_integral_matches_quadrature() -> None:
    """The joint density of one link's readings, bias integrated out, against quad."""
    p = _PARAMS["mixture-link-bias"]
    mix = _PARAMS["mixture"]
    x = np.array([0.03, -0.05, 0.4, 0.01])
    fit = x[:2]
    test = x[2:]

    def joint(values: np.ndarray) -> float:
        def integrand(b: float) -> float:
            prior = stats.norm.pdf(b, 0.0, p["link_bias_std"])
            return float(prior * np.exp(np.sum(noise_logpdf("mixture", mix, values - b))))

        s = p["link_bias_std"]
        return float(integrate.quad(integrand, -10 * s, 10 * s, limit=200)[0])

    expected = (np.log(joint(x)) - np.log(joint(fit))) / 2  # log p(test | fit) per reading
    got = heldback_loglik(
        "mixture-link-bias", p, test, test_links=[7, 7], fit=fit, fit_links=[7, 7]
    )
    assert got == pytest.approx(expected, abs=1e-6)
    # links never fitted are scored by their prior: one reading each, its marginal density
    alone = heldback_loglik(
        "mixture-link-bias", p, test, test_links=[8, 9], fit=fit, fit_links=[7, 7]
    )
    marginal = float(np.mean(noise_logpdf("mixture-link-bias", p, test)))
    assert alone == pytest.approx(marginal, abs=1e-6)


def test_link_bias_integral_with_many_readings_matches_quadrature() -> None:
    """60 readings on one link pin its bias far inside the prior: the adaptive nodes must
    still find the integrand (a fixed 16-node rule on the prior misses it)."""
    p = {**_PARAMS["mixture"], "link_bias_std": 0.08}
    mix = _PARAMS["mixture"]
    x = noise_sample("mixture", mix, np.random.default_rng(9), (60,)) + 0.1
    s = p["link_bias_std"]

    def integrand(b: float) -> float:
        inner = float(np.sum(noise_logpdf("mixture", mix, x - b)))
        return float(stats.norm.pdf(b, 0.0, s) * np.exp(inner + 40))

    quad = np.log(integrate.quad(integrand, -10 * s, 10 * s, points=[0.1], limit=400)[0]) - 40
    half = heldback_loglik("mixture-link-bias", p, x[30:], test_links=np.zeros(30, int),
                           fit=x[:30], fit_links=np.zeros(30, int))  # fmt: skip
    first = heldback_loglik("mixture-link-bias", p, x[:30], test_links=np.zeros(30, int),
                            fit=x[:2], fit_links=[1, 1])  # fmt: skip
    # log p(x) = log p(x[:30]) + log p(x[30:] | x[:30]); the first term is scored with no
    # fitted reading on that link (the fitted one is on link 1): its joint prior density
    total = 30 * first + 30 * half
    assert total == pytest.approx(quad, abs=1e-4)


@pytest.mark.slow
def test_link_bias_fit_finds_a_planted_bias_spread() -> None:
    p = {**_PARAMS["mixture"], "link_bias_std": 0.08}
    e = noise_sample("mixture-link-bias", p, np.random.default_rng(6), (80, 40))  # 40 links
    links = np.broadcast_to(np.arange(40), (80, 40))
    fit_e, fit_l = e[:60].ravel(), links[:60].ravel()
    test_e, test_l = e[60:].ravel(), links[60:].ravel()
    fitted = fit_noise("mixture-link-bias", fit_e, fit_l)
    assert fitted["link_bias_std"] == pytest.approx(0.08, rel=0.3)
    # later readings of the same links are better predicted knowing each link's bias
    plain = fit_noise("mixture", fit_e)
    with_bias = heldback_loglik(
        "mixture-link-bias", fitted, test_e, test_links=test_l, fit=fit_e, fit_links=fit_l
    )
    assert with_bias > heldback_loglik("mixture", plain, test_e) + 0.05


def test_bad_input_is_rejected() -> None:
    with pytest.raises(ValueError, match="noise family must be one of"):
        fit_noise("gamma", [0.0, 1.0])
    with pytest.raises(ValueError, match="at least 2 finite values"):
        fit_noise("white", [0.1])
    with pytest.raises(ValueError, match="at least 2 finite values"):
        fit_noise("student-t", [0.1, np.nan, 0.2])
    with pytest.raises(ValueError, match="needs the link of every reading"):
        fit_noise("mixture-link-bias", [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match=r"links must have shape \(3,\)"):
        fit_noise("mixture-link-bias", [0.1, 0.2, 0.3], [1, 2])
