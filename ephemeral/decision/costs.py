"""Cost terms of the seed's case studies (Eqs. 15-21), a spherical-obstacle term and a floor
term (extensions).

Every term is a pure function over predicted ranges with agents and candidates on leading
axes: ``d_hat (..., H)`` predicted ranges to the neighbours with a boolean ``mask (..., H)``
saying which channels belong to the neighbourhood H_i, ``l_hat (...)`` the predicted range to
the target, ``z (...)`` the agent's altitude (or depth, MARITIME). Entries outside the mask may
hold anything, NaN included; they never reach the result.

Defaults are the authors' final parameter set (see ``/work/shared/reference.md``). With the
seed's equations they imply, for two agents and no target term, the equilibrium distance
``d_eq = 2.58 m`` (root of ``w_coh d (d - a)^3 = w_sep``, ``a = 2 r_drone + chi_sep = 1.49 m``,
see :func:`equilibrium_distance`). The aerial target term ``w_tar l`` with ``w_tar = 6000`` has a
gradient of 6000 per metre, while the cohesion gradient per neighbour is ``2 w_coh d`` = 155 at
d_eq: the target term dominates cohesion by a factor of about 40, so near the target the flock is
held together by the target alone and compressed against the separation barrier (two agents on
opposite sides of the target settle at about 1.81 m). The value is kept because it is what the
authors flew, but cohesion is then nearly inactive there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from ephemeral.choices import check_choice, choices
from ephemeral.decision._kernels import barrier, sum_channels
from ephemeral.errors import ShapeError, as_float_array

__all__ = [
    "CASES",
    "SEPARATION_FLOORS",
    "Case",
    "CostModel",
    "CostWeights",
    "SeparationFloor",
    "aerial_target",
    "calm",
    "cohesion",
    "elevation",
    "equilibrium_distance",
    "floor",
    "ground_target",
    "obstacle",
    "separation",
    "total_cost",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: A case study's cost composition (:class:`CostModel`).
Case = Literal["AERIAL-A", "AERIAL-G", "MARITIME"]
#: Eq. 17 at or below its floor 0-hat (:func:`separation`).
SeparationFloor = Literal["flat", "ramp"]
CASES: Final = choices(Case)
SEPARATION_FLOORS: Final = choices(SeparationFloor)


@dataclass(frozen=True)
class CostWeights:
    """Weights and geometric constants of the cost terms (seed Section 3).

    Attributes
    ----------
    w_coh : float
        Cohesion weight (Eq. 16), cost per m^2. Default 30 (authors' code).
    w_sep : float
        Separation weight (Eq. 17), cost times m^2. Default 100 (authors' code).
    w_tar : float
        Target weight (Eqs. 18, 20), cost per m. Default 6000 (authors' code). Questionable with
        the seed's equations: its gradient (6000 per m) is about 40 times the cohesion gradient
        at the two-agent equilibrium distance, so near the target cohesion is nearly inactive.
    w_calm : float
        Calm weight (Eq. 19), cost per m of candidate displacement. Default 0 (the seed gives
        no value and does not use the term).
    w_elev : float
        Elevation weight (Eq. 21), cost per m^2. Default 800 (authors' code).
    w_obs : float
        Obstacle weight (extension, the seed's Figure 2d), cost times m^2. Default 100, our
        choice (same as ``w_sep``); no published value.
    chi_sep : float
        Separation slack chi_sep (Eq. 17), m. Default 1.35 (authors' final set).
    r_drone : float
        Radius of the circumscribed sphere of a drone, m. Default 0.07 (Crazyflie 2.1).
    r_obs : float
        Radius of the spherical obstacles, m. Default 0 (point obstacles), our choice.
    zero_hat : float
        The small positive floor written 0-hat in Eq. 17, m. Default 1e-6 (authors' code).
    zeta_elev : float
        Reference elevation zeta_elev (Eq. 21), m (altitude, or depth for MARITIME).
        Default 5.0, the flight altitude of the authors' scenario; our choice.
    separation_floor : {"ramp", "flat"}
        What the separation and obstacle terms do for a gap ``x`` (range minus offset, m) at
        or below ``x0 = zero_hat``. ``"flat"``: the seed's literal Eq. 17, constant
        ``1 / x0^2`` (no gradient, see ``papers/decision_findings.md``, Finding 1).
        ``"ramp"`` (default): the tangent line of ``1 / x^2`` at ``x0`` continued,
        ``1 / x0^2 + 2 (x0 - x) / x0^3``, so the term keeps growing as the range falls and
        is continuously differentiable. The default because the literal reading lets pairs
        pushed inside the offset stay there in closed loop.
    w_floor : float
        Floor weight (extension, :func:`floor`; not in the seed), cost times m^2. Default 0:
        off, as in the seed, whose cost knows nothing of the ground. The large scenarios
        switch it on (``papers/large_flocks_notes.md``).
    z_floor : float
        Floor offset, m: the altitude (world z, up) at which the floor barrier reaches its
        0-hat floor. Default 0.5, our choice (a Crazyflie's ToF ranger reads from a few cm).

    The floor term is for the aerial cases (altitude up); MARITIME, whose ``z`` is a depth,
    takes ``w_floor = 0`` only.

    Raises
    ------
    ValueError
        If a weight, ``chi_sep``, ``r_drone`` or ``r_obs`` is negative or not finite, if
        ``zero_hat`` is not positive (or so small that the ramp slope ``2 / zero_hat^3``
        overflows), ``zeta_elev`` is not finite, or ``separation_floor`` is unknown.

    Examples
    --------
    >>> CostWeights().w_sep
    100.0
    >>> CostWeights(w_tar=0.0).w_tar
    0.0
    """

    w_coh: float = 30.0
    w_sep: float = 100.0
    w_tar: float = 6000.0
    w_calm: float = 0.0
    w_elev: float = 800.0
    w_obs: float = 100.0
    chi_sep: float = 1.35
    r_drone: float = 0.07
    r_obs: float = 0.0
    zero_hat: float = 1e-6
    zeta_elev: float = 5.0
    separation_floor: SeparationFloor = "ramp"
    w_floor: float = 0.0
    z_floor: float = 0.5

    def __post_init__(self) -> None:
        for name in (
            "w_coh", "w_sep", "w_tar", "w_calm", "w_elev", "w_obs", "chi_sep", "r_drone", "r_obs",
            "w_floor",
        ):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")
            object.__setattr__(self, name, value)
        zero_hat = float(self.zero_hat)
        if not np.isfinite(zero_hat) or zero_hat <= 0.0:
            raise ValueError(f"zero_hat must be a finite number > 0, got {zero_hat}")
        object.__setattr__(self, "zero_hat", zero_hat)
        zeta = float(self.zeta_elev)
        if not np.isfinite(zeta):
            raise ValueError(f"zeta_elev must be finite, got {zeta}")
        object.__setattr__(self, "zeta_elev", zeta)
        z_floor = float(self.z_floor)
        if not np.isfinite(z_floor):
            raise ValueError(f"z_floor must be finite (m), got {z_floor}")
        object.__setattr__(self, "z_floor", z_floor)
        check_choice("separation_floor", self.separation_floor, SeparationFloor)
        if self.separation_floor == "ramp" and not np.isfinite(self.floor_constants[2]):
            raise ValueError(f"zero_hat must be large enough for 2 / zero_hat^3 to be finite, "
                             f"got {zero_hat}")

    @property
    def sep_offset(self) -> float:
        """Range at which the separation term hits its floor, ``2 r_drone + chi_sep`` (m)."""
        return 2.0 * self.r_drone + self.chi_sep

    @property
    def floor_constants(self) -> tuple[float, float, float]:
        """``(x0, 1 / x0^2, 2 / x0^3)`` of the floor, ``x0 = zero_hat`` (m, 1/m^2, 1/m^3).

        Computed once here so that every implementation of the barrier uses the same floats.
        """
        x0 = self.zero_hat
        inv = 1.0 / x0
        return x0, inv * inv, 2.0 * inv * inv * inv


@dataclass(frozen=True)
class CostModel:
    """A case study's cost composition (seed Sections 3.3, 3.4, 3.2).

    Attributes
    ----------
    case : str
        ``"AERIAL-A"``: cohesion + separation + aerial target (Eq. 15).
        ``"AERIAL-G"``: cohesion + separation + ground target (Eq. 20) + elevation (Eq. 21);
        needs the agent's altitude z (m, up).
        ``"MARITIME"``: AERIAL-G with the z axis flipped; ``z`` is the depth below the surface
        (m, down) and a candidate's vertical component ``q_z`` (odometry frame, up) changes
        it by ``-q_z``.
    weights : CostWeights
        Weights and constants.
    use_calm : bool
        Add the calm term (Eq. 19). Default False, as in the seed.
    use_obstacles : bool
        Add the obstacle term for obstacle channels. Default True (it is zero when there are
        no obstacle channels).

    Examples
    --------
    >>> CostModel("AERIAL-G").needs_altitude
    True
    """

    case: Case = "AERIAL-A"
    weights: CostWeights = field(default_factory=CostWeights)
    use_calm: bool = False
    use_obstacles: bool = True

    def __post_init__(self) -> None:
        check_choice("case", self.case, Case)
        if not isinstance(self.weights, CostWeights):
            raise ValueError(f"weights must be a CostWeights, got {type(self.weights).__name__}")
        if self.case == "MARITIME" and self.weights.w_floor > 0.0:
            raise ValueError("the floor term (w_floor > 0) needs an altitude (aerial cases); "
                             "MARITIME's z is a depth: set w_floor = 0")

    @property
    def needs_altitude(self) -> bool:
        """True for the cases with a ground target and elevation term."""
        return self.case != "AERIAL-A"

    @property
    def uses_floor(self) -> bool:
        """True when the floor term is on (``w_floor > 0``)."""
        return self.weights.w_floor > 0.0

    @property
    def uses_altitude(self) -> bool:
        """True when the cost reads the agent's altitude: a ground target or the floor."""
        return self.needs_altitude or self.uses_floor

    @property
    def z_sign(self) -> float:
        """+1 when ``z`` is altitude (up), -1 when it is depth (MARITIME)."""
        return -1.0 if self.case == "MARITIME" else 1.0


def _mask(mask: ArrayLike, shape: tuple[int, ...]) -> tuple[BoolArray, FloatArray, bool]:
    """Membership mask broadcast to ``shape``, the member count (...) and whether all are in.

    The count is taken on the mask before broadcasting (cheap for a (B, 1, H) mask).
    """
    m = np.asarray(mask, dtype=bool)
    if m.ndim == 0:
        m = m.reshape(1)
    if m.shape[-1] not in (1, shape[-1]):
        raise ShapeError(f"mask must broadcast to {shape}, found {m.shape}")
    count = np.count_nonzero(np.broadcast_to(m, m.shape[:-1] + shape[-1:]), axis=-1)
    count_b = np.broadcast_to(np.asarray(count, dtype=np.float64), np.broadcast_shapes(
        m.shape[:-1], shape[:-1]))
    return np.broadcast_to(m, shape), count_b, bool(m.all())


def cohesion(d_hat: ArrayLike, mask: ArrayLike, w: CostWeights) -> FloatArray:
    """Cohesion term, Eq. 16: ``w_coh / |H| * sum_j d_j^2``; zero for an empty neighbourhood.

    Parameters
    ----------
    d_hat : array_like, shape (..., H)
        Predicted ranges to the neighbours, m.
    mask : array_like of bool, shape broadcastable to (..., H)
        True where the channel is in the neighbourhood.
    w : CostWeights
        Weights.

    Returns
    -------
    ndarray, shape (...)

    Examples
    --------
    >>> float(cohesion([1.0, 3.0], [True, True], CostWeights(w_coh=2.0)))
    10.0
    """
    d = as_float_array("d_hat", d_hat)
    m, count, everyone = _mask(mask, d.shape)
    dm = d if everyone else np.where(m, d, 0.0)
    total = sum_channels(dm * dm)
    return np.asarray(w.w_coh * total / np.maximum(count, 1.0), dtype=np.float64)


def separation(d_hat: ArrayLike, mask: ArrayLike, w: CostWeights) -> FloatArray:
    """Separation term, Eq. 17; zero for an empty neighbourhood.

    ``w_sep / |H| * sum_j f(d_j - 2 r_drone - chi_sep)`` with ``f(x) = 1 / x^2`` for
    ``x > 0-hat``. At or below 0-hat, ``w.separation_floor`` decides: ``"flat"`` (Eq. 17
    literally, ``f = 1 / 0-hat^2``, no gradient) or ``"ramp"`` (default, the tangent line
    ``1 / 0-hat^2 + 2 (0-hat - x) / 0-hat^3``, still growing as the range falls). See
    ``papers/decision_findings.md``, Finding 1.

    Parameters
    ----------
    d_hat : array_like, shape (..., H)
        Predicted ranges to the neighbours, m.
    mask : array_like of bool, shape broadcastable to (..., H)
        True where the channel is in the neighbourhood.
    w : CostWeights
        Weights.

    Returns
    -------
    ndarray, shape (...)

    Examples
    --------
    >>> w = CostWeights(w_sep=1.0, r_drone=0.0, chi_sep=1.0)
    >>> float(separation([3.0], [True], w))
    0.25
    >>> flat = CostWeights(w_sep=1.0, r_drone=0.0, chi_sep=1.0, separation_floor="flat")
    >>> bool(separation([0.5], [True], flat) == separation([0.9], [True], flat))
    True
    >>> bool(separation([0.5], [True], w) > separation([0.9], [True], w))
    True
    """
    d = as_float_array("d_hat", d_hat)
    m, count, everyone = _mask(mask, d.shape)
    # one temporary, then in place
    gap = d - w.sep_offset
    if not everyone:
        np.copyto(gap, np.inf, where=~m)
    total = sum_channels(barrier(gap, w))
    return np.asarray(w.w_sep * total / np.maximum(count, 1.0), dtype=np.float64)


def aerial_target(l_hat: ArrayLike, w: CostWeights) -> FloatArray:
    """Aerial target term, Eq. 18: ``w_tar * l``.

    Parameters
    ----------
    l_hat : array_like, shape (...)
        Predicted range to the target, m.
    w : CostWeights
        Weights.

    Examples
    --------
    >>> float(aerial_target(2.0, CostWeights(w_tar=3.0)))
    6.0
    """
    return np.asarray(w.w_tar * as_float_array("l_hat", l_hat), dtype=np.float64)


def calm(v: ArrayLike, w: CostWeights) -> FloatArray:
    """Calm term, Eq. 19: ``w_calm * ||v||``.

    Parameters
    ----------
    v : array_like, shape (..., 3)
        Velocity, or (as used by :func:`ephemeral.decision.candidates.select`) the candidate
        displacement; the constant between the two is absorbed in ``w_calm``.
    w : CostWeights
        Weights.

    Examples
    --------
    >>> float(calm([3.0, 4.0, 0.0], CostWeights(w_calm=2.0)))
    10.0
    """
    vec = as_float_array("v", v)
    if vec.ndim < 1 or vec.shape[-1] != 3:
        raise ShapeError(f"v must have shape (..., 3), found {vec.shape}")
    return np.asarray(w.w_calm * np.linalg.norm(vec, axis=-1), dtype=np.float64)


def ground_target(l_hat: ArrayLike, z: ArrayLike, w: CostWeights) -> FloatArray:
    """Ground target term, Eq. 20: ``w_tar * sqrt(max(l^2 - z^2, 0))``.

    Parameters
    ----------
    l_hat : array_like, shape (...)
        Predicted range to the target on the ground, m.
    z : array_like, shape broadcastable to (...)
        Altitude of the agent (depth for MARITIME), m.
    w : CostWeights
        Weights.

    Examples
    --------
    >>> float(ground_target(5.0, 3.0, CostWeights(w_tar=1.0)))
    4.0
    """
    lv = as_float_array("l_hat", l_hat)
    zv = as_float_array("z", z)
    return np.asarray(w.w_tar * np.sqrt(np.maximum(lv * lv - zv * zv, 0.0)), dtype=np.float64)


def elevation(z: ArrayLike, w: CostWeights) -> FloatArray:
    """Elevation term, Eq. 21: ``w_elev * (zeta_elev - z)^2``.

    Parameters
    ----------
    z : array_like, shape (...)
        Altitude of the agent (depth for MARITIME), m.
    w : CostWeights
        Weights.

    Examples
    --------
    >>> float(elevation(4.0, CostWeights(w_elev=2.0, zeta_elev=5.0)))
    2.0
    """
    diff = w.zeta_elev - as_float_array("z", z)
    return np.asarray(w.w_elev * (diff * diff), dtype=np.float64)


def obstacle(d_obs: ArrayLike, w: CostWeights, mask: ArrayLike | None = None) -> FloatArray:
    """Spherical-obstacle term (extension; the seed's Figure 2d, not implemented there).

    ``sum_o w_obs f(d_o - r_obs - r_drone)`` over the obstacle channels (a sum, not a mean:
    each obstacle repels on its own), with the barrier ``f`` of :func:`separation` (same
    floor, ``w.separation_floor``). Unknown (NaN) or masked channels add zero.

    Parameters
    ----------
    d_obs : array_like, shape (..., O)
        Predicted ranges to obstacle centres, m.
    w : CostWeights
        Weights.
    mask : array_like of bool, shape broadcastable to (..., O), optional
        Channels to use; default: the finite ones.

    Examples
    --------
    >>> w = CostWeights(w_obs=1.0, r_obs=0.5, r_drone=0.5)
    >>> float(obstacle([3.0], w))
    0.25
    """
    d = as_float_array("d_obs", d_obs)
    m = np.isfinite(d) if mask is None else np.broadcast_to(np.asarray(mask, bool), d.shape)
    gap = np.asarray(np.where(m, d, np.inf) - w.r_obs - w.r_drone, dtype=np.float64)
    return np.asarray(w.w_obs * sum_channels(barrier(gap, w)), dtype=np.float64)


def floor(z: ArrayLike, w: CostWeights) -> FloatArray:
    """Floor term (extension; not in the seed): ``w_floor f(z - z_floor)``.

    ``f`` is the barrier of :func:`separation` (``1 / x^2`` above 0-hat, then
    ``w.separation_floor``), applied to the agent's own height above the floor offset: the
    ground acts on a drone as a neighbour straight below it would, but always (it is never
    out of the neighbourhood). The agent's height comes from its own altimeter (a Crazyflie's
    ToF ranger or barometer), so the term needs no range to another drone. The role of
    Olfati-Saber's beta-agents for a plane obstacle.

    Parameters
    ----------
    z : array_like, shape (...)
        Altitude of the agent, m (world z, up).
    w : CostWeights
        Weights (``w_floor``, ``z_floor``, ``zero_hat``, ``separation_floor``).

    Returns
    -------
    ndarray, shape (...)

    Examples
    --------
    >>> float(floor(2.5, CostWeights(w_floor=4.0, z_floor=0.5)))
    1.0
    """
    gap = np.asarray(as_float_array("z", z) - w.z_floor, dtype=np.float64)
    return np.asarray(w.w_floor * barrier(gap, w), dtype=np.float64)


def total_cost(
    model: CostModel,
    d_hat: ArrayLike,
    mask: ArrayLike,
    l_hat: ArrayLike,
    *,
    z: ArrayLike | None = None,
    v: ArrayLike | None = None,
    d_obs: ArrayLike | None = None,
) -> FloatArray:
    """Total cost of a case study: Eq. 15 (AERIAL-A) or Eqs. 16, 17, 20, 21 (AERIAL-G, MARITIME).

    Parameters
    ----------
    model : CostModel
        Case study and weights.
    d_hat : array_like, shape (..., H)
        Predicted neighbour ranges, m.
    mask : array_like of bool, shape broadcastable to (..., H)
        Neighbourhood membership.
    l_hat : array_like, shape broadcastable to (...)
        Predicted target range, m. NaN means no target information: the target term is zero.
    z : array_like, shape broadcastable to (...), optional
        Predicted altitude (depth for MARITIME), m; required unless the case is AERIAL-A and
        the floor is off.
    v : array_like, shape (..., 3), optional
        Velocity or candidate displacement for the calm term (used when ``model.use_calm``).
    d_obs : array_like, shape (..., O), optional
        Predicted obstacle ranges, m (NaN: unknown, ignored).

    Returns
    -------
    ndarray, shape (...)

    Raises
    ------
    ValueError
        If ``z`` is missing for AERIAL-G or MARITIME or with the floor term, or ``v`` is
        missing with ``use_calm``.

    Examples
    --------
    >>> model = CostModel("AERIAL-A", CostWeights(w_coh=1.0, w_sep=0.0, w_tar=2.0))
    >>> float(total_cost(model, [2.0], [True], 1.0))
    6.0
    """
    w = model.weights
    if model.uses_altitude and z is None:
        raise ValueError(f"case {model.case} needs the agent's altitude z" +
                         (" for the floor term" if not model.needs_altitude else ""))
    if model.use_calm and v is None:
        raise ValueError("use_calm needs v")
    d = as_float_array("d_hat", d_hat)
    cost = cohesion(d, mask, w) + separation(d, mask, w)
    lv = as_float_array("l_hat", l_hat)
    known = np.isfinite(lv)
    lv = np.where(known, lv, 0.0)
    if model.needs_altitude and z is not None:
        zv = as_float_array("z", z)
        target = np.where(known, ground_target(lv, zv, w), 0.0)
        cost = cost + target + elevation(zv, w)
    else:
        cost = cost + np.where(known, aerial_target(lv, w), 0.0)
    if model.use_calm and v is not None:
        cost = cost + calm(v, w)
    if model.use_obstacles and d_obs is not None:
        cost = cost + obstacle(d_obs, w)
    if model.uses_floor and z is not None:
        cost = cost + floor(z, w)
    return np.asarray(cost, dtype=np.float64)


def equilibrium_distance(w: CostWeights) -> float:
    """Two-agent equilibrium distance of cohesion + separation, no target (Section 4.2, step 3).

    For one neighbour at range d the cost is ``f(d) = w_coh d^2 + w_sep / (d - a)^2`` with
    ``a = 2 r_drone + chi_sep`` (for d > a). ``f'(d) = 0`` gives ``w_coh d (d - a)^3 = w_sep``;
    the left side increases strictly from 0 on ``(a, inf)``, so the root is unique and f is
    strictly convex there (decreasing below d_eq, increasing above). The floor 0-hat is
    ignored (it only acts for ``d <= a + 0-hat``), and so is ``separation_floor``.

    Returns
    -------
    float
        d_eq in m; ``inf`` when ``w_coh == 0`` and ``w_sep > 0``; ``a`` when ``w_sep == 0``.

    Examples
    --------
    >>> round(equilibrium_distance(CostWeights()), 3)
    2.579
    """
    a = w.sep_offset
    if w.w_sep == 0.0:
        return a
    if w.w_coh == 0.0:
        return float("inf")

    def g(d: float) -> float:
        return w.w_coh * d * (d - a) ** 3 - w.w_sep

    hi = a + 1.0
    while g(hi) < 0.0:
        hi = a + 2.0 * (hi - a)
    return float(brentq(g, a, hi, xtol=1e-14, rtol=1e-14))
