"""The predictors by name: one registry that the agent's users, the command line, the scenario
files and every study read.

Each family module of :mod:`ephemeral.predictors` registers its predictors with one line,
:meth:`Registry.register`, next to its implementation. An entry (:class:`PredictorSpec`) names
the factory ``build(n_agents, n_channels, *, estimator, sigma_range, params)`` and which
parameters of :class:`PredictorParams` it reads; :func:`make_predictor` builds any entry.
What only the experiments need registers itself the same way when :mod:`analysis` is imported
(the data flows one way: this package never imports it).

Adding a predictor is one module beside this one (a class behind
:class:`~ephemeral.predictors.Predictor`) and one ``REGISTRY.register(...)`` line in it, plus
its import in ``ephemeral/predictors/__init__.py``.

Examples
--------
>>> from ephemeral.estimator import EstimatorParams
>>> p = make_predictor("rls", 4, 3, estimator=EstimatorParams(), sigma_range=0.1)
>>> p.ready.shape, REGISTRY["rls"].reads
((4,), ('rls_forgetting',))
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Final, Literal, Protocol, get_args

from ephemeral.estimator import EstimatorParams
from ephemeral.predictors.base import Predictor
from ephemeral.records import field_docs

__all__ = [
    "FAMILIES",
    "REGISTRY",
    "VARIANCE_SCALE",
    "Family",
    "PredictorFactory",
    "PredictorParams",
    "PredictorSpec",
    "Registry",
    "make_predictor",
]

#: A predictor's family: the references (the agent's own basis, exact geometry), the
#: baselines (least squares over every window, range-only filters), the M/P variants.
Family = Literal["reference", "baseline", "mp"]
#: The families in the order the registry lists them.
FAMILIES: Final[tuple[Family, ...]] = get_args(Family)


@dataclass(frozen=True)
class PredictorParams:
    """The parameters of the registered predictors beyond the estimator's and the range noise.

    Each entry of :data:`REGISTRY` says which of these it reads (:attr:`PredictorSpec.reads`).
    A scenario file sets them in its ``[predictor]`` section.

    Attributes
    ----------
    q_acc : float
        ``"ekf"`` / ``"ukf"``: spectral density of a neighbour's white acceleration,
        m^2/s^3, >= 0.
    shared_sigma_du : float
        ``"ekf-shared"``: std of each shared displacement's error per tick and axis, m, >= 0.
    rls_forgetting : float
        ``"rls"``: forgetting factor per window, in (0, 1].
    static_q_rate : float
        ``"ekf-static"``: random-walk density of a "static" neighbour, m^2/s, >= 0.
    filter_ready_std : float
        ``"ekf"`` / ``"ukf"`` / ``"ekf-shared"``: a channel is used once its position std
        (largest axis) is below this, m, > 0; elsewhere the agent's own M/P basis decides.
    vel_tau : float
        ``"ekf"`` / ``"ukf"``: correlation time of a neighbour's velocity, s, > 0 (an
        Ornstein-Uhlenbeck velocity); ``inf`` is the constant-velocity (Wiener) model.
    static_target : bool
        ``"ekf"`` / ``"ukf"``: the last channel (the layout's target) is filtered as the
        fixed point it is (no velocity state); False models it as a moving neighbour.
    field_tau : float
        ``"field"``: forgetting time constant of the range-field regression, s, > 0 (a
        reading ``age`` s old has weight ``exp(-age / field_tau)``); tuned by the predictor
        study's rule on its tuning seeds (``papers/figures/predictors/field_tuning.json``).
    field_n_readings : int
        ``"field"``: readings kept per agent (the most recent), >= 8.
    field_min_spread : float
        ``"field"``: readiness threshold on the spread of the weighted own positions, in units
        of ``s_thr`` (dimensionless), > 0.
    variance : {"calibrated", "model"}
        Every predictor with ``predict_variance``: ``"model"`` is its own first-order variance
        (exact for channels linear in position under white range noise); ``"calibrated"``
        multiplies it by the predictor's entry of :data:`VARIANCE_SCALE` (fitted in open loop
        on neighbours static and moving; NaN there: no honest variance, so NaN is reported).

    Raises
    ------
    ValueError
        A value outside its range.
    """

    q_acc: float = 0.5
    shared_sigma_du: float = 0.005
    rls_forgetting: float = 0.8
    static_q_rate: float = 0.02
    filter_ready_std: float = 1.0
    vel_tau: float = math.inf
    static_target: bool = True
    field_tau: float = 1.0
    field_n_readings: int = 600
    field_min_spread: float = 0.05
    variance: Literal["calibrated", "model"] = "calibrated"

    def __post_init__(self) -> None:
        if self.variance not in ("calibrated", "model"):
            raise ValueError(f"variance must be 'calibrated' or 'model', got {self.variance!r}")
        if not (math.isfinite(self.field_tau) and self.field_tau > 0):
            raise ValueError(f"field_tau must be a finite number > 0 (s), got {self.field_tau}")
        if int(self.field_n_readings) != self.field_n_readings or self.field_n_readings < 8:
            raise ValueError(
                f"field_n_readings must be an integer >= 8, got {self.field_n_readings!r}"
            )
        if not (math.isfinite(self.field_min_spread) and self.field_min_spread > 0):
            raise ValueError(
                f"field_min_spread must be finite and > 0, got {self.field_min_spread}"
            )
        if not self.vel_tau > 0:
            raise ValueError(f"vel_tau must be > 0 s (inf: constant velocity), got {self.vel_tau}")
        if not self.filter_ready_std > 0:
            raise ValueError(f"filter_ready_std must be > 0 m, got {self.filter_ready_std}")
        for name in ("q_acc", "shared_sigma_du", "static_q_rate"):
            value = getattr(self, name)
            if not (value >= 0 and value < math.inf):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if not 0 < self.rls_forgetting <= 1:
            raise ValueError(f"rls_forgetting must be in (0, 1], got {self.rls_forgetting}")


#: The calibrated inflation of each predictor's model variance (``variance="calibrated"``):
#: ``k`` such that ``k`` times the model variance has a mean NEES of 1 in the geometric mean
#: of the two open-loop scenes (static neighbours and neighbours moving at the own speed,
#: range noise 0.1 m), fitted on other scenes than those it is scored on
#: (``python -m analysis predictor-honesty --part nees``, ``papers/figures/nees/nees.csv``,
#: rule :func:`analysis.studies.predictor_honesty.kept_scales`); NaN where no single factor
#: serves both scenes or where the fitted one left a scored scene's NEES outside [0.5, 2], so
#: that the predictor reports no variance at all. A predictor absent here (no variance of
#: its own, or not calibrated) reports its model variance.
VARIANCE_SCALE: Final[dict[str, float]] = {
    "mp-difference": 1.77,
    "mp-lsq": math.nan,
    "mp-unit": math.nan,
    "mp-unit-curved": math.nan,
    "wls": 2.11,
    "wls-unit": math.nan,
    "wls-unit-curved": math.nan,
    "wls-drift": math.nan,
    "wls-drift-unit": math.nan,
    "wls-drift-unit-curved": math.nan,
    "wls-transported": math.nan,
    "field": math.nan,
}


class PredictorFactory(Protocol):
    """Builds a predictor for B agents and K channels (neighbours, then targets)."""

    def __call__(
        self, n_agents: int, n_channels: int, *, estimator: EstimatorParams, sigma_range: float,
        params: PredictorParams,
    ) -> Predictor:  # fmt: skip
        """``estimator``: the agents' estimator parameters (windows, rows); ``sigma_range``:
        the range noise std the predictor assumes, m, >= 0."""


@dataclass(frozen=True)
class PredictorSpec:
    """One registered predictor.

    Attributes
    ----------
    name : str
        The name a user types (``search.predictor`` in a scenario file).
    build : PredictorFactory
        ``build(n_agents, n_channels, *, estimator, sigma_range, params)``.
    family : {"reference", "baseline", "mp"}
        See :data:`Family`.
    summary : str
        One line: what it is.
    reads : tuple of str
        The fields of :class:`PredictorParams` it reads (besides the estimator's parameters
        and the range noise, which every factory is given).
    own_basis : bool
        It is the agent's own M/P basis: the closed loop passes no external prediction
        (:func:`ephemeral.agent.agent_step` with ``prediction=None``) and only the library
        user who wants the basis as an object builds it.
    tags : frozenset of str
        Roles in the studies: ``"compared"`` (flown in the closed-loop comparison of the
        predictors), ``"slow"`` (its closed loop costs minutes per point).
    """

    name: str
    build: PredictorFactory
    family: Family
    summary: str
    reads: tuple[str, ...] = ()
    own_basis: bool = False
    tags: frozenset[str] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        if not self.name or self.name != self.name.strip().lower():
            raise ValueError(f"a predictor name is a non-empty lower-case word, got {self.name!r}")
        if self.family not in FAMILIES:
            raise ValueError(f"family must be one of {FAMILIES}, got {self.family!r}")
        unknown = set(self.reads) - set(field_docs(PredictorParams))
        if unknown:
            raise ValueError(f"{self.name}: reads unknown PredictorParams fields {sorted(unknown)}")

    def parameters(self) -> list[str]:
        """One line per parameter it reads: name, default and meaning (with the unit)."""
        docs = field_docs(PredictorParams)
        return [f"{n} = {docs[n].default!r}: {docs[n].text}" for n in self.reads]


class Registry(Mapping[str, PredictorSpec]):
    """Predictor name -> :class:`PredictorSpec`, listed by family (:data:`FAMILIES`) and, within
    a family, in the order of registration."""

    def __init__(self) -> None:
        self._specs: dict[str, PredictorSpec] = {}
        self._wraps: dict[str, Callable[[Predictor], Predictor]] = {}

    def __getitem__(self, name: str) -> PredictorSpec:
        try:
            return self._specs[name]
        except KeyError:
            raise KeyError(self._unknown(name)) from None

    def __iter__(self) -> Iterator[str]:
        order = {f: i for i, f in enumerate(FAMILIES)}
        specs = list(self._specs.values())
        return iter(s.name for s in sorted(specs, key=lambda s: order[s.family]))

    def __len__(self) -> int:
        return len(self._specs)

    def _unknown(self, name: str) -> str:
        return f"predictor name must be one of {', '.join(self)}, got {name!r}"

    def register(self, spec: PredictorSpec) -> PredictorSpec:
        """Add ``spec``; returns it.

        Raises
        ------
        ValueError
            A name that is registered already.
        """
        if spec.name in self._specs:
            raise ValueError(f"predictor {spec.name!r} is registered already")
        self._specs[spec.name] = spec
        return spec

    def names(self, *, family: Family | None = None, tag: str | None = None) -> tuple[str, ...]:
        """The registered names, in registry order, of one family and with one tag if given."""
        return tuple(
            n for n in self
            if (family is None or self._specs[n].family == family)
            and (tag is None or tag in self._specs[n].tags)
        )  # fmt: skip

    def build(
        self, name: str, n_agents: int, n_channels: int, *, estimator: EstimatorParams,
        sigma_range: float, params: PredictorParams,
    ) -> Predictor:  # fmt: skip
        """The predictor ``name`` (see :func:`make_predictor`), wrapped while :meth:`wrapped`
        is active for it."""
        spec = self[name]
        pred = spec.build(
            n_agents, n_channels, estimator=estimator, sigma_range=sigma_range, params=params
        )
        if params.variance == "calibrated" and name in VARIANCE_SCALE:
            pred.variance_scale = VARIANCE_SCALE[name]  # type: ignore[attr-defined]
        wrap = self._wraps.get(name)
        return pred if wrap is None else wrap(pred)

    @contextmanager
    def wrapped(self, name: str, wrap: Callable[[Predictor], Predictor]) -> Iterator[None]:
        """While active, every predictor ``name`` built here is passed through ``wrap`` (a
        study that records what a predictor does in a simulation); restored on exit."""
        self[name]
        before = self._wraps.get(name)
        self._wraps[name] = wrap
        try:
            yield
        finally:
            if before is None:
                self._wraps.pop(name, None)
            else:
                self._wraps[name] = before

    def describe(self) -> str:
        """Every entry with its family, summary and parameters, as plain text."""
        lines = []
        for name in self:
            spec = self._specs[name]
            lines.append(f"{name} ({spec.family}): {spec.summary}")
            lines.extend(f"    {p}" for p in spec.parameters())
        return "\n".join(lines)


#: The registry: filled by the family modules of :mod:`ephemeral.predictors` at import, and
#: by :mod:`analysis` with the predictors only the experiments use.
REGISTRY: Final = Registry()


def make_predictor(
    name: str,
    n_agents: int,
    n_channels: int,
    estimator: EstimatorParams | None = None,
    sigma_range: float = 0.0,
    *,
    params: PredictorParams | None = None,
) -> Predictor:
    """Build the registered predictor ``name`` for B agents and K channels.

    Parameters
    ----------
    name : str
        A name of :data:`REGISTRY` (``REGISTRY.describe()`` lists them with their parameters).
    n_agents, n_channels : int
        B and K (neighbours, then targets, as the agent's
        :class:`~ephemeral.decision.candidates.ChannelLayout`).
    estimator : EstimatorParams, optional
        The agents' estimator parameters (windows ``s_thr``, ``t_thr``; rows); default
        ``EstimatorParams()``.
    sigma_range : float
        Range noise std the predictor assumes, m, >= 0 (variances, filters' noise).
    params : PredictorParams, optional
        The other parameters (default ``PredictorParams()``).

    Returns
    -------
    Predictor

    Raises
    ------
    ValueError
        An unknown name (the message lists the registered ones) or invalid parameters.

    Examples
    --------
    >>> make_predictor("wls-drift", 4, 2).ready.shape
    (4,)
    """
    if name not in REGISTRY:
        raise ValueError(REGISTRY._unknown(name))
    return REGISTRY.build(
        name, n_agents, n_channels, estimator=EstimatorParams() if estimator is None else estimator,
        sigma_range=sigma_range, params=PredictorParams() if params is None else params,
    )  # fmt: skip
