"""Range-error models fitted by maximum likelihood to real readings (measured minus true, m).

Each family is a density of one reading's error ``e`` (m), fitted by maximum likelihood:

``white``
    The toolkit's white model with a constant bias: ``e ~ N(bias, sigma^2)``
    (:class:`dynamics.sensors.RangeSensorParams` with ``noise = "white"``).
``white-outliers``
    The toolkit's white model plus its outliers: with probability ``outlier_prob`` an
    exponential excess of mean ``outlier_magnitude`` is added (``outlier_prob`` and
    ``outlier_magnitude`` of :class:`~dynamics.sensors.RangeSensorParams`). The density is
    ``(1 - p) N(e; b, s) + p EMG(e; b, s, m)`` with EMG the exponentially modified Gaussian.
``student-t``
    ``e = loc + scale t_df`` (three parameters).
``mixture``
    Two Gaussians: a narrow core (``core_mean``, ``core_std``) and, with probability
    ``tail_prob``, a wide, shifted tail (``tail_mean``, ``tail_std``): line-of-sight readings
    and the rest.
``mixture-link-bias``
    The mixture with a constant bias per link (pair of ends), drawn once per link from
    ``N(0, link_bias_std^2)``: a random effect, integrated out by Gauss-Hermite quadrature
    (``_NODES`` nodes, placed on each link's bias posterior) in the likelihood. The
    held-back score of a link is its predictive density given the link's fitted readings,
    so a link's bias learnt early counts later.

Functions are pure: :func:`fit_noise` returns the parameters, :func:`noise_logpdf` and
:func:`noise_cdf` evaluate the marginal density and distribution of one reading (a link bias
integrated over its prior), :func:`heldback_loglik` scores readings not used for the fit,
:func:`noise_sample` draws errors with a ``numpy.random.Generator``.

Examples
--------
>>> rng = np.random.default_rng(0)
>>> e = noise_sample("student-t", {"loc": 0.0, "scale": 0.05, "df": 2.0}, rng, (4000,))
>>> p = fit_noise("student-t", e)
>>> abs(p["df"] - 2.0) < 0.3, abs(p["scale"] - 0.05) < 0.005
(True, True)
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize, special, stats

__all__ = [
    "NOISE_FAMILIES",
    "fit_noise",
    "heldback_loglik",
    "noise_cdf",
    "noise_logpdf",
    "noise_quantile",
    "noise_sample",
    "tail_probability",
]

FloatArray = NDArray[np.float64]
Params = dict[str, float]
_NODES = 16  # Gauss-Hermite nodes of the link-bias integral
_MIN_STD = 1e-4  # m: floor of every fitted scale (a scale of zero has no density)


def _logit(p: float) -> float:
    return float(np.log(p) - np.log1p(-p))


@dataclass(frozen=True)
class _Family:
    names: tuple[str, ...]
    to_params: Callable[[FloatArray], Params]
    starts: Callable[[FloatArray], list[list[float]]]
    logpdf: Callable[[FloatArray, Mapping[str, float]], FloatArray]
    cdf: Callable[[FloatArray, Mapping[str, float]], FloatArray]
    sample: Callable[[Mapping[str, float], np.random.Generator, tuple[int, ...]], FloatArray]


def _robust_scale(x: FloatArray) -> float:
    return max(1.4826 * float(np.median(np.abs(x - np.median(x)))), 1e-3)


# -- white --------------------------------------------------------------------------------


def _white_logpdf(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return np.asarray(stats.norm.logpdf(x, p["bias"], p["sigma"]), dtype=np.float64)


def _white_cdf(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return np.asarray(stats.norm.cdf(x, p["bias"], p["sigma"]), dtype=np.float64)


def _white_sample(
    p: Mapping[str, float], rng: np.random.Generator, shape: tuple[int, ...]
) -> FloatArray:
    return p["bias"] + p["sigma"] * rng.standard_normal(shape)


# -- white plus exponential outliers ------------------------------------------------------


def _emg(x: FloatArray, b: float, s: float, m: float, log: bool) -> FloatArray:
    k = m / s
    f = stats.exponnorm.logpdf if log else stats.exponnorm.cdf
    return np.asarray(f(x, k, loc=b, scale=s), dtype=np.float64)


def _outlier_logpdf(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    b, s, q, m = p["bias"], p["sigma"], p["outlier_prob"], p["outlier_magnitude"]
    core = stats.norm.logpdf(x, b, s)
    return np.asarray(np.logaddexp(np.log1p(-q) + core, np.log(q) + _emg(x, b, s, m, True)))


def _outlier_cdf(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    b, s, q, m = p["bias"], p["sigma"], p["outlier_prob"], p["outlier_magnitude"]
    return np.asarray((1 - q) * stats.norm.cdf(x, b, s) + q * _emg(x, b, s, m, False))


def _outlier_sample(
    p: Mapping[str, float], rng: np.random.Generator, shape: tuple[int, ...]
) -> FloatArray:
    white = p["bias"] + p["sigma"] * rng.standard_normal(shape)
    hit = rng.random(shape) < p["outlier_prob"]
    return np.asarray(white + hit * p["outlier_magnitude"] * rng.exponential(1.0, shape))


# -- Student-t -----------------------------------------------------------------------------


def _t_logpdf(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return np.asarray(stats.t.logpdf(x, p["df"], p["loc"], p["scale"]), dtype=np.float64)


def _t_cdf(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return np.asarray(stats.t.cdf(x, p["df"], p["loc"], p["scale"]), dtype=np.float64)


def _t_sample(
    p: Mapping[str, float], rng: np.random.Generator, shape: tuple[int, ...]
) -> FloatArray:
    return np.asarray(p["loc"] + p["scale"] * rng.standard_t(p["df"], shape))


# -- two-Gaussian mixture ------------------------------------------------------------------


def _mix_logpdf(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    q = p["tail_prob"]
    core = np.log1p(-q) + stats.norm.logpdf(x, p["core_mean"], p["core_std"])
    tail = np.log(q) + stats.norm.logpdf(x, p["tail_mean"], p["tail_std"])
    return np.asarray(np.logaddexp(core, tail), dtype=np.float64)


def _mix_cdf(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    q = p["tail_prob"]
    core = stats.norm.cdf(x, p["core_mean"], p["core_std"])
    return np.asarray((1 - q) * core + q * stats.norm.cdf(x, p["tail_mean"], p["tail_std"]))


def _mix_sample(
    p: Mapping[str, float], rng: np.random.Generator, shape: tuple[int, ...]
) -> FloatArray:
    w = rng.standard_normal(shape)
    tail = rng.random(shape) < p["tail_prob"]
    core = p["core_mean"] + p["core_std"] * w
    return np.asarray(np.where(tail, p["tail_mean"] + p["tail_std"] * w, core))


# -- the mixture with a per-link bias --------------------------------------------------------

_GH_X, _GH_W = np.polynomial.hermite_e.hermegauss(_NODES)  # nodes and weights for N(0, 1)
_GH_LOGW = np.log(_GH_W / _GH_W.sum())


def _link_bias_nodes(p: Mapping[str, float]) -> FloatArray:
    return np.asarray(p["link_bias_std"] * _GH_X)


def _link_logpdf(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    """Marginal density of one reading (its link's bias integrated over the prior)."""
    shifted = x[..., None] - _link_bias_nodes(p)
    return np.asarray(special.logsumexp(_mix_logpdf(shifted, p) + _GH_LOGW, axis=-1))


def _link_cdf(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    shifted = np.asarray(x)[..., None] - _link_bias_nodes(p)
    return np.asarray(np.sum(_mix_cdf(shifted, p) * np.exp(_GH_LOGW), axis=-1))


def _link_sample(
    p: Mapping[str, float], rng: np.random.Generator, shape: tuple[int, ...]
) -> FloatArray:
    """Errors with one link bias per entry of the last axis (the links), drawn first."""
    bias = p["link_bias_std"] * rng.standard_normal(shape[-1:])
    return np.asarray(bias + _mix_sample(p, rng, shape))


def _link_loglik(x: FloatArray, links: NDArray[np.int64], p: Mapping[str, float]) -> FloatArray:
    """Per link: log of the joint density of its readings, the bias integrated out (L,).

    Adaptive Gauss-Hermite: a link with n readings pins its bias to about
    ``core_std / sqrt(n)``, far narrower than the prior when n is large, so the nodes are
    placed on a Gaussian approximation of the bias's posterior (mean ``m``, std ``w``: the
    prior combined with n core readings about the link's median) and the integrand is
    ``p(x | b) N(b; 0, s^2) / N(b; m, w^2)``. With one reading ``w`` is near the prior's
    std and this is the plain rule.
    """
    _, inv = np.unique(links, return_inverse=True)
    n_links = int(inv.max()) + 1
    count = np.bincount(inv, minlength=n_links).astype(np.float64)
    order = np.argsort(inv, kind="stable")
    starts = np.concatenate([[0], np.cumsum(count[:-1])]).astype(np.int64)
    centre = np.array(
        [np.median(x[order[a : a + int(c)]]) for a, c in zip(starts, count, strict=True)]
    )
    s2, c2 = p["link_bias_std"] ** 2, p["core_std"] ** 2
    w2 = 1.0 / (1.0 / s2 + count / c2)  # (L,)
    m = w2 * count / c2 * (centre - p["core_mean"])
    nodes = m[:, None] + np.sqrt(w2)[:, None] * _GH_X[None, :]  # (L, nodes)
    per_node = _mix_logpdf(x[:, None] - nodes[inv], p)  # (N, nodes)
    sums = np.zeros((n_links, _NODES))
    np.add.at(sums, inv, per_node)
    prior = -0.5 * nodes**2 / s2 - 0.5 * np.log(2 * np.pi * s2)
    proposal = -0.5 * _GH_X[None, :] ** 2 - 0.5 * np.log(2 * np.pi * w2)[:, None]
    return np.asarray(special.logsumexp(sums + prior - proposal + _GH_LOGW, axis=1))


def _mix_params(th: FloatArray) -> Params:
    return {
        "core_mean": float(th[0]),
        "core_std": _MIN_STD + float(np.exp(th[1])),
        "tail_prob": float(special.expit(th[2])),
        "tail_mean": float(th[3]),
        "tail_std": _MIN_STD + float(np.exp(th[4])),
    }


def _mix_starts(x: FloatArray) -> list[list[float]]:
    med, s = float(np.median(x)), _robust_scale(x)
    wide = max(float(np.std(x)), 2 * s)
    return [
        [med, np.log(s), _logit(q), med + shift * wide, np.log(wide)]
        for q in (0.1, 0.25)
        for shift in (0.0, 1.0)
    ]


FAMILIES: dict[str, _Family] = {
    "white": _Family(
        ("bias", "sigma"),
        lambda th: {"bias": float(th[0]), "sigma": _MIN_STD + float(np.exp(th[1]))},
        lambda x: [[float(np.mean(x)), float(np.log(np.std(x) + 1e-6))]],
        _white_logpdf,
        _white_cdf,
        _white_sample,
    ),
    "white-outliers": _Family(
        ("bias", "sigma", "outlier_prob", "outlier_magnitude"),
        lambda th: {
            "bias": float(th[0]),
            "sigma": _MIN_STD + float(np.exp(th[1])),
            "outlier_prob": float(special.expit(th[2])),
            "outlier_magnitude": _MIN_STD + float(np.exp(th[3])),
        },
        lambda x: [
            [float(np.median(x)), np.log(_robust_scale(x)), _logit(q), np.log(m)]
            for q in (0.05, 0.2)
            for m in (0.2, 0.5)
        ],
        _outlier_logpdf,
        _outlier_cdf,
        _outlier_sample,
    ),
    "student-t": _Family(
        ("loc", "scale", "df"),
        lambda th: {
            "loc": float(th[0]),
            "scale": _MIN_STD + float(np.exp(th[1])),
            "df": 0.05 + float(np.exp(th[2])),
        },
        lambda x: [[float(np.median(x)), np.log(_robust_scale(x)), np.log(d)] for d in (1.5, 4.0)],
        _t_logpdf,
        _t_cdf,
        _t_sample,
    ),
    "mixture": _Family(
        ("core_mean", "core_std", "tail_prob", "tail_mean", "tail_std"),
        _mix_params,
        _mix_starts,
        _mix_logpdf,
        _mix_cdf,
        _mix_sample,
    ),
    "mixture-link-bias": _Family(
        ("core_mean", "core_std", "tail_prob", "tail_mean", "tail_std", "link_bias_std"),
        lambda th: {**_mix_params(th), "link_bias_std": _MIN_STD + float(np.exp(th[5]))},
        lambda x: [],  # started from the plain mixture's fit (fit_noise)
        _link_logpdf,
        _link_cdf,
        _link_sample,
    ),
}
#: The fitted families, in the order of every table.
NOISE_FAMILIES = tuple(FAMILIES)


def _family(name: str) -> _Family:
    if name not in FAMILIES:
        raise ValueError(f"noise family must be one of {NOISE_FAMILIES}, got {name!r}")
    return FAMILIES[name]


def _errors(x: ArrayLike, name: str = "errors") -> FloatArray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1 or arr.size < 2 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a 1-D array of at least 2 finite values (m)")
    return arr


def _links(links: ArrayLike | None, n: int) -> NDArray[np.int64]:
    if links is None:
        raise ValueError("mixture-link-bias needs the link of every reading (links=...)")
    arr = np.asarray(links, dtype=np.int64)
    if arr.shape != (n,):
        raise ValueError(f"links must have shape ({n},), found {arr.shape}")
    return arr


def fit_noise(name: str, errors: ArrayLike, links: ArrayLike | None = None) -> Params:
    """Maximum-likelihood parameters of a family for a set of errors.

    Parameters
    ----------
    name : str
        One of :data:`NOISE_FAMILIES`.
    errors : array_like, shape (N,)
        Measured minus true range, m.
    links : array_like of int, shape (N,), optional
        The link of every reading; needed by ``mixture-link-bias``.

    Returns
    -------
    dict
        Parameter name -> value (m for means, stds and magnitudes; probabilities; ``df``).

    Raises
    ------
    ValueError
        Unknown family, fewer than 2 or non-finite errors, or missing links.
    """
    fam = _family(name)
    x = _errors(errors)
    if name == "white":  # closed form
        return {"bias": float(np.mean(x)), "sigma": max(float(np.std(x)), _MIN_STD)}
    starts = fam.starts(x)
    if name == "mixture-link-bias":
        lk = _links(links, x.size)
        mix = fit_noise("mixture", x)  # the link-bias fit starts from the plain mixture
        th = [
            mix["core_mean"], np.log(mix["core_std"] - _MIN_STD), _logit(mix["tail_prob"]),
            mix["tail_mean"], np.log(mix["tail_std"] - _MIN_STD),
        ]  # fmt: skip
        starts = [[*th, np.log(ls)] for ls in (0.01, 0.04)]

        def nll(th: FloatArray) -> float:
            return -float(np.sum(_link_loglik(x, lk, fam.to_params(th))))
    else:

        def nll(th: FloatArray) -> float:
            return -float(np.sum(fam.logpdf(x, fam.to_params(th))))

    best: optimize.OptimizeResult | None = None
    for start in starts:
        with np.errstate(all="ignore"):
            res = optimize.minimize(
                nll, np.array(start, dtype=np.float64), method="Nelder-Mead",
                options={"maxiter": 6000, "xatol": 1e-7, "fatol": 1e-9},
            )  # fmt: skip
        if np.isfinite(res.fun) and (best is None or res.fun < best.fun):
            best = res
    if best is None:
        raise ValueError(f"the {name} fit found no finite likelihood")
    return fam.to_params(np.asarray(best.x))


def noise_logpdf(name: str, params: Mapping[str, float], x: ArrayLike) -> FloatArray:
    """Log density of one reading's error ``x`` (m), 1/m; a link bias is integrated out."""
    return _family(name).logpdf(np.asarray(x, dtype=np.float64), params)


def noise_cdf(name: str, params: Mapping[str, float], x: ArrayLike) -> FloatArray:
    """Distribution function of one reading's error at ``x`` (m)."""
    return _family(name).cdf(np.asarray(x, dtype=np.float64), params)


def tail_probability(name: str, params: Mapping[str, float], x: ArrayLike) -> FloatArray:
    """``P(error > x)`` under the model, for thresholds ``x`` (m).

    Examples
    --------
    >>> float(tail_probability("white", {"bias": 0.0, "sigma": 1.0}, 0.0))
    0.5
    """
    return np.asarray(1.0 - noise_cdf(name, params, x), dtype=np.float64)


def noise_quantile(name: str, params: Mapping[str, float], probs: ArrayLike) -> FloatArray:
    """Quantiles of one reading's error (m) for probabilities in (0, 1), by bisection on
    :func:`noise_cdf` (60 halvings of a bracket that holds them all)."""
    p = np.asarray(probs, dtype=np.float64)
    lo, hi = np.full(p.shape, -1.0), np.full(p.shape, 1.0)
    for _ in range(60):  # widen until the bracket holds every quantile
        lo = np.where(noise_cdf(name, params, lo) > p, 2 * lo, lo)
        hi = np.where(noise_cdf(name, params, hi) < p, 2 * hi, hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        below = noise_cdf(name, params, mid) < p
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return np.asarray(0.5 * (lo + hi), dtype=np.float64)


def noise_sample(
    name: str, params: Mapping[str, float], rng: np.random.Generator, shape: tuple[int, ...]
) -> FloatArray:
    """Errors (m) of the family; for ``mixture-link-bias`` the last axis is the links (one
    bias each, drawn first)."""
    return _family(name).sample(params, rng, tuple(int(s) for s in shape))


def heldback_loglik(
    name: str,
    params: Mapping[str, float],
    test: ArrayLike,
    *,
    test_links: ArrayLike | None = None,
    fit: ArrayLike | None = None,
    fit_links: ArrayLike | None = None,
) -> float:
    """Log-likelihood per reading of errors not used for the fit (nats per reading).

    For ``mixture-link-bias`` each link's held-back readings are scored by their predictive
    density given that link's fitted readings: ``log p(test_l | fit_l) = log p(fit_l, test_l)
    - log p(fit_l)``, summed over links and divided by the number of held-back readings (a
    link with no fitted reading gets its prior). The other families score each reading alone.

    Parameters
    ----------
    name, params
        The family and its fitted parameters.
    test : array_like, shape (M,)
        Held-back errors, m.
    test_links, fit, fit_links
        Links of the held-back readings, and the fitted errors with their links
        (``mixture-link-bias`` only).
    """
    x = _errors(test, "test")
    if name != "mixture-link-bias":
        return float(np.mean(noise_logpdf(name, params, x)))
    lt = _links(test_links, x.size)
    if fit is None:
        raise ValueError("mixture-link-bias scores held-back readings given the fitted (fit=...)")
    xf = _errors(fit, "fit")
    lf = _links(fit_links, xf.size)
    joint = _link_loglik(np.concatenate([xf, x]), np.concatenate([lf, lt]), params)
    fitted = _link_loglik(xf, lf, params)
    # a link with fitted readings only adds log p(fit_l) to both sums, which cancels; one with
    # held-back readings only adds its prior density to the joint sum
    return (float(np.sum(joint)) - float(np.sum(fitted))) / x.size
