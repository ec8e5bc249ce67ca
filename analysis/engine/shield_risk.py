"""The risk the shield takes on a configured flight's range readings.

:func:`reading_tail` is the law of one reading's error under a config's range sensor, as a
Gaussian mixture (:class:`ephemeral.shield.risk.GaussianMixtureTail`); :func:`shield_risk`
the shield's error bound for the config (``shield.range_error``, the margin of
``shield.delta``, or 3 sigma) with the risk per reading and for the flight
(:mod:`ephemeral.shield.risk`: the union bound over the N readings the shield decides on).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

from dynamics.sensors import RangeSensorParams
from ephemeral.shield.risk import GaussianMixtureTail, margin_for_risk, per_reading_risk

if TYPE_CHECKING:
    from analysis.engine.config import SimConfig

__all__ = ["NoTailError", "ShieldRisk", "reading_tail", "shield_risk", "window_tail"]


class NoTailError(ValueError):
    """The range noise's law has no Gaussian-mixture form (outliers, a range-proportional
    bias): no risk can be computed for it."""


@dataclass(frozen=True)
class ShieldRisk:
    """The shield's error bound on a flight and the risk it takes.

    Attributes
    ----------
    range_error : float
        The bound A1 assumes on every reading's error, m.
    source : {"range_error", "delta", "3 sigma"}
        Where it comes from: set by hand, the margin of the risk budget, the default.
    delta : float or None
        The configured risk budget of the flight (``shield.delta``).
    n_readings : int
        N: agents x neighbour channels x ticks after the switch-on.
    per_reading : float or None
        ``P(|error| > range_error)`` for one reading the shield decides on (with
        ``shield.window = k > 1`` the mean of k readings, whose error against the distance
        now is its noise plus at most the window's motion) under the noise's law (None:
        the law has no Gaussian-mixture form).
    flight : float or None
        ``N per_reading``: the union bound on P(some pair closer than dist_thr); a value
        >= 1 guarantees nothing.
    """

    range_error: float
    source: str
    delta: float | None
    n_readings: int
    per_reading: float | None
    flight: float | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return asdict(self)


def _std(tail: GaussianMixtureTail) -> float:
    """The mixture's standard deviation, m."""
    mean = sum(w * m for w, m in zip(tail.weights, tail.means, strict=True))
    second = sum(w * (s**2 + m**2)
                 for w, m, s in zip(tail.weights, tail.means, tail.stds, strict=True))  # fmt: skip
    return math.sqrt(max(second - mean**2, 0.0))


def reading_tail(rp: RangeSensorParams) -> GaussianMixtureTail:
    """The law of one reading's error ``y - r`` under the range sensor ``rp``, m.

    White, Gauss-Markov and pink noise have Gaussian marginals of std ``rp.noise_std`` (for
    pink noise the stationary std: the sensors start their correlated state from its
    stationary law, :func:`dynamics.sensors.init_range_state`), shifted by the constant
    ``bias``. ``"uwb"``: the fitted two-component mixture, each component
    widened by the per-link bias std (the bias is Gaussian and independent of the reading's
    component), shifted by ``bias``.

    Raises
    ------
    NoTailError
        Outliers (``outlier_prob > 0``) or a range-proportional bias (``scale_bias != 0``):
        not a Gaussian mixture.

    Examples
    --------
    >>> t = reading_tail(RangeSensorParams(sigma=0.2))
    >>> t.stds, t.means
    ((0.2,), (0.0,))
    """
    if rp.outlier_prob > 0.0 or rp.scale_bias != 0.0:
        raise NoTailError(
            "the shield's risk needs a range noise with Gaussian-mixture marginals; outliers "
            "(range.outlier_prob) and range-proportional bias (range.scale_bias) have none: "
            "set shield.range_error by hand"
        )
    if rp.noise == "uwb":
        sb = rp.uwb_link_bias_std
        q = rp.uwb_tail_prob
        return GaussianMixtureTail(
            (1.0 - q, q),
            (rp.uwb_core_mean + rp.bias, rp.uwb_tail_mean + rp.bias),
            (math.hypot(rp.uwb_core_std, sb), math.hypot(rp.uwb_tail_std, sb)),
        )
    return GaussianMixtureTail.gaussian(rp.noise_std, rp.bias)


def window_tail(rp: RangeSensorParams, k: int) -> GaussianMixtureTail:
    """The law of the error of the mean of ``k`` readings of one channel against their mean
    true distance, m: :func:`reading_tail` for ``k = 1``.

    The readings must be independent given the link: white noise (Gaussian, std
    ``sigma / sqrt(k)``) or ``"uwb"`` (each reading's component drawn independently: a
    mixture over the number j of tail readings, binomial weights, mean and variance of the
    j tail and k - j core readings averaged, plus the link's bias, which the mean does not
    average out).

    Raises
    ------
    NoTailError
        ``k > 1`` with correlated noise (Gauss-Markov, pink), held readings
        (``range.rate_hz`` set) or a law without a Gaussian-mixture form.

    Examples
    --------
    >>> round(window_tail(RangeSensorParams(sigma=0.2), 4).stds[0], 3)
    0.1
    """
    if k == 1:
        return reading_tail(rp)
    if rp.noise not in ("white", "uwb") or rp.rate_hz is not None:
        raise NoTailError(
            f"the shield's window of {k} readings needs independent readings (range.noise "
            f"white or uwb, range.rate_hz unset), got {rp.noise!r} at rate {rp.rate_hz!r}"
        )
    reading_tail(rp)  # the same refusals (outliers, scale bias)
    if rp.noise == "white":
        return GaussianMixtureTail.gaussian(rp.sigma / math.sqrt(k), rp.bias)
    q, sb = rp.uwb_tail_prob, rp.uwb_link_bias_std
    mc, sc, mt, st = rp.uwb_core_mean, rp.uwb_core_std, rp.uwb_tail_mean, rp.uwb_tail_std
    weights, means, stds = [], [], []
    for j in range(k + 1):
        weights.append(math.comb(k, j) * q**j * (1.0 - q) ** (k - j))
        means.append(((k - j) * mc + j * mt) / k + rp.bias)
        stds.append(math.sqrt(((k - j) * sc**2 + j * st**2) / k**2 + sb**2))
    total = sum(weights)
    return GaussianMixtureTail(tuple(w / total for w in weights), tuple(means), tuple(stds))


def shield_risk(cfg: SimConfig, sigmas_per_bound: float) -> ShieldRisk:
    """The shield's error bound for ``cfg`` and the risk it takes (see :class:`ShieldRisk`);
    ``sigmas_per_bound``: the default bound in noise stds (the config's 3).

    Raises
    ------
    NoTailError
        ``shield.delta`` (or a window) set for a noise law without a Gaussian-mixture form
        (the config turns it into its ConfigError).
    """
    t = cfg.timing
    tick = t.substeps / t.physics_hz
    n_ticks = max(1, round(t.duration / tick))
    n = cfg.flock.n_drones * cfg.flock.n_neighbour_channels * n_ticks
    sec = cfg.shield
    rate = cfg.range.rate_hz
    if sec.delta is not None and sec.range_error is None and rate is not None and (
        rate * tick < 1.0 - 1e-9
    ):
        raise NoTailError(
            f"shield.delta: range.rate_hz = {rate:g} Hz holds readings over several ticks of "
            f"{tick:g} s; a held reading's error includes the motion since it was taken, which "
            "the noise law does not bound: set shield.range_error by hand"
        )
    k = int(sec.rules.window)
    motion = dataclasses.replace(sec.rules, tick=tick).window_motion
    try:
        tail: GaussianMixtureTail | None = window_tail(cfg.range_params(), k)
    except NoTailError as exc:
        if (sec.delta is not None or k > 1) and sec.range_error is None:
            raise NoTailError(f"shield.delta: {exc}" if sec.delta is not None
                              else f"shield.window: {exc}; set shield.range_error") from None
        tail = None
    if sec.range_error is not None:
        error, source = float(sec.range_error), "range_error"
    elif sec.delta is not None:
        assert tail is not None
        error = motion + margin_for_risk(tail, per_reading_risk(sec.delta, max(n, 1)))
        source = "delta"
    else:
        std = cfg.range.noise_scale if tail is None or k == 1 else _std(tail)
        error, source = motion + sigmas_per_bound * std, "3 sigma"
    per = None if tail is None else (1.0 if error < motion else tail.outside(error - motion))
    return ShieldRisk(
        range_error=error,
        source=source,
        delta=sec.delta,
        n_readings=int(n),
        per_reading=per,
        flight=None if per is None else per * n,
    )
