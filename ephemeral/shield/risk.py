"""The shield's guarantee as a probability: a risk budget for the range readings.

The shield's separation proof (:mod:`ephemeral.shield`) rests on assumption A1: every present
range reading is within ``range_error`` of the true distance. For noise with unbounded
support no finite ``range_error`` makes A1 certain, so the proof alone guarantees nothing.
This module turns it into a probability.

Theorem (union bound)
---------------------
Let a flight make at most ``N`` readings on which the shield decides (``N = n (n - 1) T`` for
``n`` drones that each read every other drone at each of ``T`` ticks after the switch-on), and
let every single reading ``y`` of a true distance ``r`` satisfy, under the noise model,
``P(|y - r| > e) <= eps``. If the other assumptions of the proof hold (A2/A2g the stop
lengths, A3 rest at the switch-on, A4 the tick), then

    P(some pair closer than dist_thr during the flight) <= N eps.

Proof: the induction of :mod:`ephemeral.shield` shows that on the event "A1 holds at every
reading" no pair comes closer than ``dist_thr``; so a violation implies that A1 failed on at
least one of the ``N`` readings, and ``P(union of N events) <= sum of their probabilities <=
N eps``. Nothing is assumed about the dependence between readings (correlated noise such as
pink noise and a per-link bias are allowed), only about each reading's marginal law; a held
reading is not covered (its error against the distance now includes the motion since it was
taken: assumption A4, fresh readings at the tick). Choosing ``eps = delta / N`` gives
``P(violation) <= delta``: :func:`margin_for_risk` is the smallest ``e`` with
``P(|y - r| > e) <= eps``.

The bound charges every reading, also those of far neighbours whose error could not matter;
it is loose, not wrong (``papers/robust_shield.md`` measures by how much).

Noise laws
----------
:class:`GaussianMixtureTail` is a mixture of Gaussians for the reading error ``y - r``. It
covers white, Gauss-Markov and pink noise (Gaussian marginals), a constant bias (a shifted
mean), and the fitted ``"uwb"`` model (two components, each widened by the per-link bias
std). :func:`window_margin` is the bound for the mean of the last ``k`` readings of a
channel under independent Gaussian errors and a bound on the relative speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, special

__all__ = [
    "GaussianMixtureTail",
    "best_window",
    "margin_for_risk",
    "per_reading_risk",
    "window_margin",
]


def _finite(name: str, value: float, low: float, strict: bool, unit: str) -> float:
    v = float(value)
    if not math.isfinite(v) or (v <= low if strict else v < low):
        op = ">" if strict else ">="
        raise ValueError(f"{name} must be a finite number {op} {low:g} {unit}, got {value!r}")
    return v


@dataclass(frozen=True)
class GaussianMixtureTail:
    """The law of one reading's error ``y - r`` as a mixture of Gaussians, m.

    Attributes
    ----------
    weights : tuple of float
        Component probabilities, each >= 0, summing to 1 (within 1e-9).
    means : tuple of float
        Component means, m (positive: readings too long, the unsafe side).
    stds : tuple of float
        Component standard deviations, m, >= 0 (0: a point mass at the mean).

    Raises
    ------
    ValueError
        Lengths that differ, no component, a weight or std out of range, weights not
        summing to 1.

    Examples
    --------
    >>> t = GaussianMixtureTail.gaussian(0.1)
    >>> round(t.beyond(0.3) + t.below(0.3), 6)  # 2 (1 - Phi(3))
    0.0027
    """

    weights: tuple[float, ...]
    means: tuple[float, ...]
    stds: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.weights)
        if n < 1 or len(self.means) != n or len(self.stds) != n:
            raise ValueError(
                f"weights, means and stds must be non-empty and of one length, got "
                f"{len(self.weights)}, {len(self.means)} and {len(self.stds)}"
            )
        w = tuple(_finite("each weight", x, 0.0, False, "") for x in self.weights)
        mu = tuple(_finite("each mean", x, -math.inf, True, "m") for x in self.means)
        s = tuple(_finite("each std", x, 0.0, False, "m") for x in self.stds)
        if abs(sum(w) - 1.0) > 1e-9:
            raise ValueError(f"weights must sum to 1, got {sum(w)!r}")
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "means", mu)
        object.__setattr__(self, "stds", s)

    @classmethod
    def gaussian(cls, std: float, mean: float = 0.0) -> GaussianMixtureTail:
        """One Gaussian of std ``std`` (m) and mean ``mean`` (m)."""
        return cls((1.0,), (mean,), (std,))

    def _upper(self, x: float) -> float:
        """``P(y - r > x)``."""
        total = 0.0
        for w, mu, s in zip(self.weights, self.means, self.stds, strict=True):
            if s == 0.0:
                total += w * float(mu > x)
            else:
                total += w * 0.5 * float(special.erfc((x - mu) / (s * math.sqrt(2.0))))
        return total

    def beyond(self, margin: float) -> float:
        """``P(y - r > margin)``: the reading too long by more than ``margin`` m (the unsafe
        side: a neighbour looks farther than it is)."""
        return self._upper(float(margin))

    def below(self, margin: float) -> float:
        """``P(y - r < -margin)``: the reading too short by more than ``margin`` m."""
        x, total = float(margin), 0.0
        for w, mu, s in zip(self.weights, self.means, self.stds, strict=True):
            if s == 0.0:
                total += w * float(mu < -x)
            else:
                total += w * 0.5 * float(special.erfc((x + mu) / (s * math.sqrt(2.0))))
        return total

    def outside(self, margin: float) -> float:
        """``P(|y - r| > margin)``, the risk A1 takes on one reading at ``margin`` m."""
        return self.beyond(margin) + self.below(margin)


def per_reading_risk(delta: float, n_readings: int) -> float:
    """The risk each reading may take so that ``n_readings`` of them take at most ``delta``.

    Parameters
    ----------
    delta : float
        The flight's risk budget, in (0, 1).
    n_readings : int
        N, the readings the shield decides on in the flight, >= 1.

    Returns
    -------
    float
        ``delta / N``.

    Raises
    ------
    ValueError
        ``delta`` outside (0, 1) or ``n_readings`` < 1.

    Examples
    --------
    >>> f"{per_reading_risk(1e-3, 434_490):.4g}"  # 15 drones, 120 s at 17.24 Hz
    '2.302e-09'
    """
    d = float(delta)
    if not 0.0 < d < 1.0:
        raise ValueError(f"delta must be a probability in (0, 1), got {delta!r}")
    if isinstance(n_readings, bool) or int(n_readings) != n_readings or n_readings < 1:
        raise ValueError(f"n_readings must be an integer >= 1, got {n_readings!r}")
    return d / int(n_readings)


def margin_for_risk(tail: GaussianMixtureTail, risk: float) -> float:
    """The smallest margin ``e`` (m) with ``P(|y - r| > e) <= risk`` under ``tail``.

    Raises
    ------
    ValueError
        ``risk`` outside (0, 1).

    Examples
    --------
    >>> round(margin_for_risk(GaussianMixtureTail.gaussian(1.0), 0.0027), 3)  # about 3 sigma
    3.0
    """
    eps = float(risk)
    if not 0.0 < eps < 1.0:
        raise ValueError(f"risk must be a probability in (0, 1), got {risk!r}")
    if tail.outside(0.0) <= eps:
        return 0.0
    spread = max(abs(m) + 40.0 * s for m, s in zip(tail.means, tail.stds, strict=True))
    hi = max(spread, 1e-9)
    while tail.outside(hi) > eps:  # pragma: no cover - 40 std covers any eps > 1e-300
        hi *= 2.0
    # log of the risk is smooth and monotone in the margin: solve on it
    return float(optimize.brentq(lambda e: math.log(max(tail.outside(e), 1e-320)) - math.log(eps),
                                 0.0, hi, xtol=1e-12, rtol=1e-12))  # fmt: skip


def window_margin(
    std: float, k: int, relative_speed: float, tick: float, risk: float
) -> float:
    """Margin (m) of the mean of a channel's last ``k`` readings as a bound on the distance now.

    With independent Gaussian errors of std ``std`` and true distances that change by at most
    ``relative_speed * tick`` per tick, the mean ``ybar`` of readings 0 .. k - 1 ticks old
    satisfies ``|ybar - r_now| <= relative_speed tick (k - 1) / 2 + z std / sqrt(k)`` except
    with probability ``risk`` (``z`` the two-sided Gaussian quantile of ``risk``): the first
    term bounds the motion since the readings (the mean age is ``(k - 1) / 2`` ticks), the
    second the mean's noise.

    Parameters
    ----------
    std : float
        Reading error std, m, >= 0.
    k : int
        Readings in the window, >= 1.
    relative_speed : float
        Bound on the rate of change of a true distance, m/s, >= 0.
    tick : float
        Time between readings, s, > 0.
    risk : float
        Allowed probability that the bound fails, in (0, 1).

    Returns
    -------
    float
        The margin, m.

    Examples
    --------
    >>> round(window_margin(0.1, 1, 1.6, 0.058, 0.0027), 3)  # one reading: 3 sigma
    0.3
    >>> round(window_margin(0.1, 4, 0.0, 0.058, 0.0027), 3)  # still pair: 3 sigma / 2
    0.15
    """
    s = _finite("std", std, 0.0, False, "m")
    v = _finite("relative_speed", relative_speed, 0.0, False, "m/s")
    dt = _finite("tick", tick, 0.0, True, "s")
    if isinstance(k, bool) or int(k) != k or k < 1:
        raise ValueError(f"k must be an integer >= 1 readings, got {k!r}")
    noise = margin_for_risk(GaussianMixtureTail.gaussian(s / math.sqrt(k)), risk) if s else 0.0
    return float(v * dt * (int(k) - 1) / 2.0 + noise)


def best_window(
    std: float, relative_speed: float, tick: float, risk: float, k_max: int = 64
) -> tuple[int, float]:
    """The window length ``k`` (1 .. ``k_max``) with the smallest :func:`window_margin`, and
    that margin (m)."""
    margins = np.array([window_margin(std, k, relative_speed, tick, risk)
                        for k in range(1, int(k_max) + 1)])  # fmt: skip
    k = int(np.argmin(margins)) + 1
    return k, float(margins[k - 1])
