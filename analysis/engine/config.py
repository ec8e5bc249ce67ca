"""Simulation configuration: nested frozen dataclasses with flat ``section.key`` overrides.

A :class:`SimConfig` is built from sections. Some sections are the library's own parameter
classes (``estimator`` is :class:`ephemeral.estimator.EstimatorParams`, ``cost`` is
:class:`ephemeral.decision.costs.CostWeights`, ``range`` is
:class:`dynamics.sensors.RangeSensorParams`,
``imu`` is :class:`dynamics.sensors.ImuParams`, ``flowdeck`` is
:class:`dynamics.flowdeck.FlowDeckParams`, ``predictor`` is
:class:`ephemeral.predictors.PredictorParams`). The others hold a library record whose fields
are keys of the section (:func:`embedded`): ``search`` and ``flock`` the decision rules of
:class:`ephemeral.agent.AgentPolicy`, ``shield`` the bounds of :class:`ephemeral.ShieldParams`.
The TOML key is the field's name, and its type, default, unit and validation are the record's:
every parameter is declared, documented and validated exactly once (:func:`section_keys`).
Scenario files (TOML) and ``--set section.key=value`` override any key; unknown keys are an
error that names, for each, at most five valid keys close to it.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import tomllib
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Literal

from analysis.engine.shield_bounds import (
    REFERENCE_DT,
    REFERENCE_SUBSTEPS,
    ShieldBoundsError,
    check_shield_bounds,
    shipped_shield,
)
from dynamics.flowdeck import FlowDeckParams
from dynamics.params import CF21, CrazyflieParams, LLCParams
from dynamics.sensors import AltimeterParams, ImuParams, RangeSensorParams
from ephemeral import ShieldParams, presets
from ephemeral._deprecated import moved
from ephemeral.agent import AgentPolicy
from ephemeral.choices import choices
from ephemeral.decision import ChannelLayout, CostModel
from ephemeral.decision.costs import Case, CostWeights
from ephemeral.estimator import EstimatorParams
from ephemeral.metrics import RadiusForm
from ephemeral.predictors import REGISTRY, PredictorParams
from ephemeral.presets import Actuation

if TYPE_CHECKING:
    from analysis.engine.shield_risk import ShieldRisk

__all__ = [
    "MAX_SUGGESTIONS",
    "NO_SHIELD",
    "SCENARIO_DIR",
    "VEHICLE_PRESET_KEY",
    "AuthorsSection",
    "ConfigError",
    "FlockSection",
    "MetricsSection",
    "OdometrySection",
    "SearchSection",
    "ShieldSection",
    "SimConfig",
    "TimingSection",
    "apply_overrides",
    "config_from_json",
    "config_keys",
    "config_to_dict",
    "load_scenario",
    "parse_override",
    "preset_overrides",
    "scenario_names",
    "section_keys",
    "unknown_keys_message",
]

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"


#: At most this many close keys follow an unknown key's error (:func:`unknown_keys_message`).
MAX_SUGGESTIONS: Final = 5


class ConfigError(ValueError):
    """A configuration key, value or scenario file is invalid."""


#: Where odometry comes from (``odometry.source``).
OdometrySource = Literal["truth", "imu", "flowdeck"]

_EMBED: Final = "embedded"
_AFTER: Final = "after"


@dataclass(frozen=True)
class _Embed:
    keys: tuple[str, ...]
    exclude: tuple[str, ...]
    quiet: tuple[str, ...]


def embedded(
    *keys: str, exclude: tuple[str, ...] = (), quiet: tuple[str, ...] = ()
) -> dict[str, Any]:
    """Field metadata for a section field that holds a library record whose fields are keys.

    The section's keys are then the record's fields ``keys`` (or all its fields but
    ``exclude``), under their own names; the record validates them. A section reads them as
    attributes (``cfg.search.eps_q`` is ``cfg.search.rules.eps_q``). The keys ``quiet`` (of
    those) are left out of a written config while they hold their default
    (:attr:`SectionKey.quiet`).
    """
    return {_EMBED: _Embed(keys, exclude, quiet)}


def after(key: str) -> dict[str, Any]:
    """Field metadata that lists a section's field right after the key ``key`` (one of its
    records' keys), so that written configs keep their key order; for a field that holds a
    record (:func:`embedded`), its keys in their order."""
    return {_AFTER: key}


@dataclass(frozen=True)
class SectionKey:
    """Where a section's key lives.

    Attributes
    ----------
    holder : str or None
        The section's field holding the library record the key is a field of; None: the key
        is the section's own field.
    owner : type
        The dataclass that declares the field (the section or the record's class).
    hint : Any
        The field's type annotation.
    quiet : bool
        :func:`config_to_dict` leaves the key out while it holds its default (a key added
        after configs were stored, so that the stored rows and their hashes stay as they
        were; a row without the key reads back as the default).
    """

    holder: str | None
    owner: type
    hint: Any
    quiet: bool = False


def section_keys(section: type) -> dict[str, SectionKey]:
    """The keys of a section class, in order: its own fields and its records' (:func:`embedded`).

    Raises
    ------
    TypeError
        If two fields would give the same key.

    Examples
    --------
    >>> keys = section_keys(ShieldSection)
    >>> keys["enabled"].owner.__name__, keys["caps"].owner.__name__, "dist_thr" in keys
    ('ShieldSection', 'ShieldParams', False)
    """
    if section in _KEYS:
        return _KEYS[section]
    hints = typing.get_type_hints(section)
    out: dict[str, SectionKey] = {}

    def add(name: str, key: SectionKey) -> None:
        if name in out:
            raise TypeError(f"{section.__name__}: key {name!r} is declared twice")
        out[name] = key

    placed: list[tuple[list[tuple[str, SectionKey]], str]] = []
    for f in dataclasses.fields(section):
        spec = f.metadata.get(_EMBED)
        if spec is None:
            group = [(f.name, SectionKey(None, section, hints[f.name]))]
        else:
            record = hints[f.name]
            record_hints = typing.get_type_hints(record)
            names = spec.keys or tuple(
                g.name for g in dataclasses.fields(record) if g.name not in spec.exclude
            )
            group = [(name, SectionKey(f.name, record, record_hints[name], name in spec.quiet))
                     for name in names]  # fmt: skip
        if _AFTER in f.metadata:
            placed.append((group, f.metadata[_AFTER]))
            continue
        for name, key in group:
            add(name, key)
    for group, anchor in placed:
        items = list(out.items())
        at = [k for k, _ in items].index(anchor) + 1
        for name, key in group:
            add(name, key)
        out = dict([*items[:at], *((name, out[name]) for name, _ in group), *items[at:]])
    _KEYS[section] = out
    return out


_KEYS: dict[type, dict[str, SectionKey]] = {}


class _Embeds:
    """Attribute access to the keys a section's records hold (``section.key``)."""

    def __getattr__(self, name: str) -> Any:
        key = section_keys(type(self)).get(name)
        if key is None or key.holder is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return getattr(object.__getattribute__(self, key.holder), name)


def _section_value(section: Any, key: str) -> Any:
    holder = section_keys(type(section))[key].holder
    return getattr(section if holder is None else getattr(section, holder), key)


def _section_dict(section: Any) -> dict[str, Any]:
    """A section as ``{key: value}``, its records' keys in place of the records; a quiet key
    (:attr:`SectionKey.quiet`) only when it is not at its default."""
    if not dataclasses.is_dataclass(section):
        raise TypeError(f"not a section: {section!r}")
    cls: Any = type(section)
    keys = section_keys(cls)
    out = {key: _section_value(section, key) for key in keys}
    quiet = [key for key, where in keys.items() if where.quiet]
    if quiet:
        default = cls()
        for key in quiet:
            if out[key] == _section_value(default, key):
                del out[key]
    return out


def _replace_section(section: Any, name: str, changes: Mapping[str, Any]) -> Any:
    """``section`` with the keys ``changes`` replaced; the records validate their fields."""
    keys = section_keys(type(section))
    own: dict[str, Any] = {}
    held: dict[str, dict[str, Any]] = {}
    for key, value in changes.items():
        holder = keys[key].holder
        if holder is None:
            own[key] = value
        else:
            held.setdefault(holder, {})[key] = value
    try:
        for holder, values in held.items():
            own[holder] = dataclasses.replace(getattr(section, holder), **values)
        return dataclasses.replace(section, **own)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        text = str(exc)
        if text.split(" ", 1)[0] in keys:  # the record names its field: name the key
            raise ConfigError(f"{name}.{text}") from exc
        raise ConfigError(f"{name}: {text}") from exc


def _choice(key: str, value: Any, alias: Any) -> None:
    if value not in choices(alias):
        raise ConfigError(f"{key} must be one of {choices(alias)}, got {value!r}")


@dataclass(frozen=True)
class FlockSection(_Embeds):
    """The flock, its spawn grid, its target and its neighbourhood rule.

    Attributes
    ----------
    case : {"AERIAL-A", "AERIAL-G", "MARITIME"}
        Cost composition: ``"AERIAL-A"`` (aerial target), ``"AERIAL-G"`` (ground target and
        elevation, needs the altimeter) or ``"MARITIME"`` (AERIAL-G with z flipped: depth below
        the surface at ``surface_z``).
    n_drones : int
        Number of drones |D| (>= 2).
    spacing : float or None
        Spawn grid spacing, m. None: the authors' grids (2.0 m up to 5 drones, 1.5 m above).
    spawn_height : float
        Spawn (hover) height, m, world z.
    spawn_center : tuple of float
        Horizontal centre of the spawn grid (x, y), m.
    spawn_positions : tuple of tuple of float
        Explicit spawn positions (x, y, z), m, one row per drone; overrides the grid when not
        empty (its length must equal ``n_drones``).
    target : tuple of float
        Target position (x, y, z) in the world frame, m. For AERIAL-G it is on the ground (z = 0).
    target_path : tuple of tuple of float
        Moving target: rows (t, x, y, z): from time t (s after the switch) the target is at
        (x, y, z). Empty for a fixed target.
    rules : AgentPolicy
        Holds the neighbourhood rule's keys ``neighbourhood``, ``r_h`` (m) and ``k``
        (:class:`ephemeral.agent.AgentPolicy`); its other fields are not read.
    channels : int or None
        Neighbour channels per agent, 1 <= channels <= n_drones - 1, for flocks where an agent
        hears only its nearest: each agent's radio links to the ``channels`` nearest drones
        within ``range.max_range`` (true distance), and each link holds its channel while the
        neighbour stays among them; a channel that changes neighbour is forgotten by the
        estimator (:func:`ephemeral.agent.forget_agent_channels`). The neighbourhood rule then
        picks ``H_i`` among the heard. None (default): every agent has a channel for each of
        the ``n_drones - 1`` others, as in the seed.
    surface_z : float
        MARITIME only: world z of the surface, m; depth = surface_z - z.
    spawn_layers : int
        Horizontal layers of the spawn grid (>= 1), ``spacing`` apart, the lowest at
        ``spawn_height`` (:func:`analysis.engine.world.spawn_grid`). 1 (default): the
        authors' sheet; more: a block, so a large flock starts about as compact as it flies.
    """

    case: Case = "AERIAL-A"
    n_drones: int = 5
    spacing: float | None = None
    spawn_height: float = 2.0
    spawn_center: tuple[float, float] = (0.0, 0.0)
    spawn_positions: tuple[tuple[float, float, float], ...] = ()
    target: tuple[float, float, float] = (0.0, 0.0, 2.0)
    target_path: tuple[tuple[float, float, float, float], ...] = ()
    rules: AgentPolicy = field(
        default_factory=AgentPolicy, metadata=embedded("neighbourhood", "r_h", "k")
    )
    channels: int | None = None
    surface_z: float = 6.0
    spawn_layers: int = 1

    def __post_init__(self) -> None:
        _choice("flock.case", self.case, Case)
        if self.n_drones < 2:
            raise ConfigError(f"flock.n_drones must be >= 2, got {self.n_drones}")
        if self.spacing is not None and not self.spacing > 0:
            raise ConfigError(f"flock.spacing must be > 0 m or none, got {self.spacing}")
        if len(self.target) != 3 or len(self.spawn_center) != 2:
            raise ConfigError("flock.target needs 3 coordinates and flock.spawn_center 2")
        if self.spawn_positions and len(self.spawn_positions) != self.n_drones:
            raise ConfigError(
                f"flock.spawn_positions has {len(self.spawn_positions)} rows, "
                f"flock.n_drones is {self.n_drones}"
            )
        for row in self.target_path:
            if len(row) != 4:
                raise ConfigError(f"flock.target_path rows are (t, x, y, z), got {row!r}")
        times = [row[0] for row in self.target_path]
        for i in range(1, len(times)):
            if not times[i] > times[i - 1]:
                raise ConfigError(
                    "flock.target_path times must increase from row to row (each row starts "
                    f"a new target), found t = {times[i]} s in row {i} after t = "
                    f"{times[i - 1]} s in row {i - 1}"
                )
        if isinstance(self.spawn_layers, bool) or not 1 <= self.spawn_layers <= self.n_drones:
            raise ConfigError(f"flock.spawn_layers must be an integer in [1, n_drones = "
                              f"{self.n_drones}], got {self.spawn_layers!r}")
        if self.channels is not None and not 1 <= self.channels <= self.n_drones - 1:
            raise ConfigError(
                f"flock.channels must be none or in [1, n_drones - 1 = {self.n_drones - 1}], "
                f"got {self.channels}"
            )

    @property
    def n_neighbour_channels(self) -> int:
        """Neighbour channels per agent: ``channels`` or all ``n_drones - 1`` others."""
        return self.n_drones - 1 if self.channels is None else self.channels

    @property
    def grid_spacing(self) -> float:
        """The spawn spacing in use, m (``spacing`` or the authors' default for the size)."""
        if self.spacing is not None:
            return self.spacing
        return 2.0 if self.n_drones <= 5 else 1.5


@dataclass(frozen=True)
class TimingSection:
    """Multi-rate loop timing.

    Attributes
    ----------
    duration : float
        Simulated time after the switch-on, s.
    hover_time : float
        Hover at the spawn positions before the swarm is switched on, s (the seed's
        initialisation; metrics count from the switch).
    physics_hz : float
        Physics, low-level controller and IMU rate, Hz (default 500).
    range_hz : float
        Range update rate, Hz (17 Hz as on the authors' hardware). One SPC step is taken at each
        new range reading. The loop uses ``round(physics_hz / range_hz)`` physics steps per range
        update, so the effective rate is ``physics_hz / round(physics_hz / range_hz)``
        (17.24 Hz at the defaults).
    log_every : int
        Log decimation, control ticks per logged sample (>= 1; dimensionless). 1 logs every
        tick (about 17 samples per second); ``k`` logs the first tick and every k-th after
        it, which divides the log's memory (:func:`analysis.engine.results.log_bytes`) by
        about k. The summaries (Eqs. 22-25, crashes, contacts) are computed from the logged
        samples only.
    """

    duration: float = 60.0
    hover_time: float = 2.0
    physics_hz: float = 500.0
    range_hz: float = 17.0
    log_every: int = 1

    def __post_init__(self) -> None:
        for name in ("duration", "physics_hz", "range_hz"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"timing.{name} must be > 0, got {getattr(self, name)}")
        if self.hover_time < 0:
            raise ConfigError(f"timing.hover_time must be >= 0 s, got {self.hover_time}")
        if self.range_hz > self.physics_hz:
            raise ConfigError("timing.range_hz must not exceed timing.physics_hz")
        if isinstance(self.log_every, bool) or not isinstance(self.log_every, int):
            raise ConfigError(f"timing.log_every must be an integer >= 1, got {self.log_every!r}")
        if self.log_every < 1:
            raise ConfigError(f"timing.log_every must be an integer >= 1, got {self.log_every}")

    @property
    def substeps(self) -> int:
        """Physics steps per range update (>= 1)."""
        return max(1, round(self.physics_hz / self.range_hz))


@dataclass(frozen=True)
class SearchSection(_Embeds):
    """Candidate search, the agents' decision rules and the action handed to the LLC.

    The decision rules are :class:`ephemeral.agent.AgentPolicy`'s own fields, each a key of
    this section with the policy's default, unit and check: ``eps_q`` (m), ``n_q``,
    ``explore_sign``, ``sign_step`` (m), ``range_filter``, ``range_floor`` (m),
    ``veto_distance`` (m), ``schedule``, ``slice_time`` (s), ``hold`` and ``backend``; the
    other sections set the rest (see :meth:`SimConfig.agent_policy`). ``hold`` and
    ``backend`` are written into a stored config only when they are not at their defaults
    (``"window"``, ``"auto"``): configs stored before they were keys keep their bytes.

    Attributes
    ----------
    rules : AgentPolicy
        Holds the decision rules' keys (the policy's defaults: the closed-loop default,
        ``explore_sign = "cost-once"``; see ``papers/mitigations_notes.md`` and
        ``papers/authors_notes.md``); its estimator, cost, layout, neighbourhood and shield
        are not read.
    actuation : Actuation
        Holds the keys ``action`` (``"position"``: the selected displacement is a position
        set-point relative to the current odometry position, the seed's action;
        ``"velocity"``: ``velocity_gain`` times it is a velocity set-point, the authors'
        code) and ``velocity_gain`` (1/s, > 0), :class:`ephemeral.presets.Actuation`'s
        fields with its defaults and checks (the record a preset holds).
    use_calm : bool
        Add the calm term (Eq. 19, weight ``cost.w_calm`` per metre of candidate displacement) to
        the cost (:class:`ephemeral.decision.CostModel`). The seed reports it did not help; off
        by default.
    predictor : str
        A name of :data:`ephemeral.predictors.REGISTRY` (``REGISTRY.describe()`` lists them
        with their parameters, which the ``[predictor]`` section sets): ``"estimator"`` (the
        agents' own M/P basis), ``"oracle"`` (exact range changes from the true geometry: the
        controller's best case), the baselines (``"rls"``, ``"ekf"``, ``"ukf"``,
        ``"ekf-shared"``, which needs communication, ``"ekf-static"``) and the M/P variants
        (``"wls-transported"``, ``"field"``, ...). The others replace the agent's basis where
        they are ready; agents explore with the M/P exploration moves until then.
    """

    rules: AgentPolicy = field(
        default_factory=AgentPolicy,
        metadata=embedded("eps_q", "n_q", "veto_distance", "explore_sign", "sign_step",
                          "range_filter", "range_floor", "schedule", "slice_time", "hold",
                          "backend", quiet=("hold", "backend")),
    )  # fmt: skip
    actuation: Actuation = field(
        default_factory=Actuation, metadata={**embedded(), **after("n_q")}
    )
    use_calm: bool = False
    predictor: str = "estimator"

    def __post_init__(self) -> None:
        if self.predictor not in REGISTRY:
            raise ConfigError(
                f"search.predictor must be one of {', '.join(REGISTRY)}, got {self.predictor!r}"
            )


@dataclass(frozen=True)
class OdometrySection:
    """Where each agent's own displacement comes from.

    Attributes
    ----------
    source : {"truth", "imu", "flowdeck"}
        ``"truth"`` (ground-truth odometry, as the authors' simulator), ``"imu"`` (strapdown
        dead reckoning of the simulated IMU, see :mod:`dynamics.dead_reckoning`) or
        ``"flowdeck"`` (the same, corrected by the Flow deck v2's optical flow and ranger,
        section ``flowdeck``, see :mod:`dynamics.flow_fusion`: the Crazyflie's own sensing).
    velocity_aiding_sigma : float or None
        With ``"imu"``: standard deviation of a velocity measurement (optical-flow-like) that
        aids the dead reckoning, m/s; None means pure inertial.
    calibrate_bias : bool
        With ``"imu"``: estimate the accelerometer and gyro biases while hovering before the
        switch (the seed's experiments start with a hover).
    height_band : (float, float) or None
        ``(z_min, z_max)``, m above the floor, ``0 < z_min < z_max``: each drone clips the
        height of its set-point to this band, read from its own height estimate (the flow
        deck's ranger through the fusion; the true height with the other sources), so it stays
        where its sensors work (:func:`analysis.engine.stages.height_band_setpoint`). None
        (default): no band. On in the flow-deck scenarios.
    """

    source: OdometrySource = "truth"
    velocity_aiding_sigma: float | None = None
    calibrate_bias: bool = False
    height_band: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        _choice("odometry.source", self.source, OdometrySource)
        if self.source == "flowdeck" and self.velocity_aiding_sigma is not None:
            raise ConfigError(
                "odometry.velocity_aiding_sigma (an idealised velocity sensor) and "
                "odometry.source = flowdeck exclude each other"
            )
        if self.velocity_aiding_sigma is not None and not self.velocity_aiding_sigma >= 0:
            raise ConfigError("odometry.velocity_aiding_sigma must be >= 0 m/s or none")
        band = self.height_band
        if band is not None and not (len(band) == 2 and 0.0 < band[0] < band[1]
                                     and math.isfinite(band[1])):  # fmt: skip
            raise ConfigError(
                "odometry.height_band must be [z_min, z_max] m with 0 < z_min < z_max, "
                f"got {band!r}"
            )


@dataclass(frozen=True)
class MetricsSection:
    """Flock-quality thresholds (seed Eqs. 23 and 25).

    Attributes
    ----------
    r_safety : float
        Safety margin, m: dist_thr = 2 r_drone + r_safety (Eq. 23). The default 0.14 m puts
        dist_thr at 0.28 m, the collision line of the authors' plots.
    radius_factor : float
        F in radius_thr (Eq. 25 and the text below it).
    radius_form : {"cube-root", "seed"}
        ``"cube-root"`` (radius_thr = F r_drone |D|^(1/3), grows like a packed flock) or
        ``"seed"`` (the printed F r_drone |D|^(-1/3), which shrinks as the flock grows).
    settle_window : float
        Samples before this time after the switch do not count for ``radius_ok_fraction``, s;
        also the STL compactness deadline.
    r_tar : float
        Target-holding radius of the STL specification (centroid within r_tar of the target), m.
    t_hold : float
        How long the centroid must be held within r_tar at the end of a run, s.
    tau : float
        Longest tolerated violation of dist_thr in the bounded-violation specification, s (the
        seed's "violated only for very short moments").
    """

    r_safety: float = 0.14
    radius_factor: float = 20.0
    radius_form: RadiusForm = "cube-root"
    settle_window: float = 20.0
    r_tar: float = 1.0
    t_hold: float = 10.0
    tau: float = 1.0

    def __post_init__(self) -> None:
        for name in ("r_tar", "tau"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"metrics.{name} must be > 0, got {getattr(self, name)}")
        if self.t_hold < 0:
            raise ConfigError(f"metrics.t_hold must be >= 0 s, got {self.t_hold}")
        if self.r_safety < 0:
            raise ConfigError(f"metrics.r_safety must be >= 0 m, got {self.r_safety}")
        if not self.radius_factor > 0:
            raise ConfigError(f"metrics.radius_factor must be > 0, got {self.radius_factor}")
        _choice("metrics.radius_form", self.radius_form, RadiusForm)
        if self.settle_window < 0:
            raise ConfigError(f"metrics.settle_window must be >= 0 s, got {self.settle_window}")


@dataclass(frozen=True)
class AuthorsSection:
    """The clock of the authors' code: window and row age counted in odometry callbacks.

    Their node counts a window's timeout and a row's lifetime in odometry callbacks
    (``relative_distance_controller.h``: ``HISTORY_CNT_MAX 512``; rows expire after five
    windows, ``relative_distance_controller.cpp`` lines 522-547) and its range simulator
    steps the pink noise filter once per callback; the callback rate itself is never stated.

    Attributes
    ----------
    callback_hz : float or None
        Assumed odometry callback rate, Hz (> 0). When set, ``estimator.t_thr`` becomes
        ``window_callbacks / callback_hz`` s, ``estimator.max_age`` becomes
        ``age_callbacks / callback_hz`` s (both replace the estimator section's values) and the
        pink range noise steps at this rate (``range.pink_step_hz``, which must then be left
        unset). None (default): the estimator and range sections as given.
    window_callbacks : int
        Window timeout, callbacks (authors: 512).
    age_callbacks : int
        Row lifetime, callbacks (authors: 2560 = 5 windows).
    """

    callback_hz: float | None = None
    window_callbacks: int = 512
    age_callbacks: int = 2560

    def __post_init__(self) -> None:
        if self.callback_hz is not None and not self.callback_hz > 0:
            raise ConfigError(f"authors.callback_hz must be > 0 Hz or none, got {self.callback_hz}")
        for name in ("window_callbacks", "age_callbacks"):
            if getattr(self, name) < 1:
                raise ConfigError(f"authors.{name} must be >= 1, got {getattr(self, name)}")

    @property
    def t_thr(self) -> float | None:
        """Window timeout in seconds at ``callback_hz`` (None without a rate)."""
        return None if self.callback_hz is None else self.window_callbacks / self.callback_hz

    @property
    def max_age(self) -> float | None:
        """Row lifetime in seconds at ``callback_hz`` (None without a rate)."""
        return None if self.callback_hz is None else self.age_callbacks / self.callback_hz


#: The config's range error bound per metre of ``range.sigma`` when ``shield.range_error`` is
#: not set: 3 sigma (no bound for Gaussian noise; outliers and biases are not in it).
SIGMAS_PER_BOUND: Final = 3.0
#: The override of the studies that measure the estimator and the decision rule alone: the
#: shield off, so that a flock's figures are the rule's (the predictors, the mitigations, the
#: closed-loop curves, the GPS-free cases and the cost per stage). The shield's own cost is
#: measured against it (:mod:`analysis.studies.shield_cost`).
NO_SHIELD: Final[Mapping[str, Any]] = {"shield.enabled": False}


@dataclass(frozen=True)
class ShieldSection(_Embeds):
    """The range-only safety shield (:class:`ephemeral.ShieldParams`).

    On by default with the closed-loop preset's shield
    (:data:`ephemeral.presets.CLOSED_LOOP_SHIELD`: the inferred-class rule with give-way and
    escape, ``papers/formal_notes.md`` Section 5.2). Every field of
    :class:`ephemeral.ShieldParams` is a key of this section under its own name, with its
    unit and check (``speed_limit``, ``braking_distance``, ``delay``, ``max_step``, ``caps``,
    ``stop_lengths``, ``memory``, ``reset_on_stop``, ``brake_on_stop``, ``infer``,
    ``rest_length``, ``give_way``, ``escape_wait``, ``escape_rest``, ``escape_gain``), except
    three the simulation sets: the separation ``dist_thr`` is the metrics' dist_thr
    (``2 r_drone + r_safety``), the tick the loop's (``timing.substeps /
    timing.physics_hz``) and the error bound ``range_error`` this section's. The shipped stop
    bounds are the 17 Hz tick's (29 steps of 2 ms): at another tick, as on another vehicle,
    a config whose bounds are shorter than those derived for it is refused
    (:func:`analysis.engine.shield_bounds.check_shield_bounds`).

    Attributes
    ----------
    enabled : bool
        Apply the shield to every agent's set-point (default True). With ``flock.channels``
        it reads the drone on each channel (:mod:`ephemeral.shield.links`).
    range_error : float or None
        Assumed bound on a range reading's error, m, >= 0. None (default): 3 times the range
        noise's scale (``range.sigma``; for ``range.noise = "uwb"`` the core's std,
        :attr:`dynamics.sensors.RangeSensorParams.noise_scale`). 0 for exact ranges; for
        Gaussian noise 3 sigma is no bound, for the heavy-tailed ``"uwb"`` noise no finite
        value is (its tail readings exceed it), and outliers and biases are not in it: set it
        for them.
    delta : float or None
        Risk budget of the flight, in (0, 1): with ``range_error`` unset, the error bound is
        the smallest margin that each reading exceeds with probability at most
        ``delta / N`` under the range noise's law, N the readings the shield decides on (every
        agent's neighbour channels at every tick of ``timing.duration``), so that
        P(some pair closer than dist_thr in the flight) <= delta
        (:mod:`ephemeral.shield.risk`; :meth:`SimConfig.shield_risk`). None (default): the
        3 sigma bound, which guarantees nothing under Gaussian noise (its risk is reported
        as ``shield_risk_spent`` in the run summary).
    rules : ShieldParams
        Holds the shield's other keys (default :data:`ephemeral.presets.CLOSED_LOOP_SHIELD`);
        its ``dist_thr``, ``tick`` and ``range_error`` are not read.
    """

    enabled: bool = True
    range_error: float | None = None
    delta: float | None = None
    rules: ShieldParams = field(
        default=presets.CLOSED_LOOP_SHIELD,
        metadata=embedded(exclude=("dist_thr", "tick", "range_error")),
    )

    def __post_init__(self) -> None:
        if self.delta is not None and not (
            isinstance(self.delta, int | float) and 0.0 < float(self.delta) < 1.0
        ):
            raise ConfigError(f"shield.delta must be a probability in (0, 1), got {self.delta!r}")
        try:  # the error bound is ShieldParams's field: its check
            self.params(self.rules.dist_thr, self.rules.tick, 0.0)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"shield.{exc}") from None

    def params(
        self, dist_thr: float, tick: float, sigma: float, *, error: float | None = None
    ) -> ShieldParams:
        """The shield's parameters for separation ``dist_thr`` (m), tick ``tick`` (s) and the
        range noise ``sigma`` (m; used when neither ``range_error`` nor ``error`` is given).
        ``error`` (m): the bound derived from ``delta`` (:meth:`SimConfig.shield_risk`)."""
        if self.range_error is not None:
            error = self.range_error
        elif error is None:
            error = SIGMAS_PER_BOUND * sigma
        out = dataclasses.replace(self.rules, dist_thr=dist_thr, tick=tick, range_error=error)
        if self.range_error is not None:
            try:
                out.check_window()
            except ValueError as exc:
                raise ConfigError(f"shield.{exc}") from None
        return out


def preset_overrides(name: str) -> dict[str, Any]:
    """The ``section.key`` overrides that put a config on the preset ``name``.

    Every key that holds one of the preset's rules (:attr:`ephemeral.presets.Preset.rules`:
    the estimator and cost records, the keys of :class:`ephemeral.agent.AgentPolicy` in the
    search and flock sections, ``search.use_calm``), its set-point action and callback clock,
    and its shield (``shield.enabled``, and the shield's rules when it has one; the error
    bound stays the range section's) (:mod:`ephemeral.presets`).

    Raises
    ------
    ConfigError
        For an unknown preset name.

    Examples
    --------
    >>> preset_overrides("seed-literal")["estimator.replacement"]
    'paper'
    """
    try:
        preset = presets.get(name)
    except KeyError as exc:
        raise ConfigError(str(exc.args[0])) from None
    rules = preset.rules
    out: dict[str, Any] = {}
    for sec, record in (("estimator", rules.estimator), ("cost", rules.cost.weights)):
        out.update({f"{sec}.{f.name}": getattr(record, f.name) for f in dataclasses.fields(record)})
    for sec, cls in (("flock", FlockSection), ("search", SearchSection)):
        keys = section_keys(cls)
        out.update({f"{sec}.{k}": getattr(rules, k) for k in keys if keys[k].owner is AgentPolicy})
    out["search.use_calm"] = rules.cost.use_calm
    out["search.action"] = preset.action
    out["search.velocity_gain"] = preset.velocity_gain
    out["authors.callback_hz"] = preset.callback_hz
    out["shield.enabled"] = rules.shield is not None
    if rules.shield is not None:
        out.update({f"shield.{key}": getattr(rules.shield, key)
                    for key, where in section_keys(ShieldSection).items()
                    if where.owner is ShieldParams})  # fmt: skip
    return out


@dataclass(frozen=True)
class SimConfig:
    """A complete closed-loop experiment: every section, every default documented once.

    The sections' defaults are those of their classes; the decision rules' are
    :class:`ephemeral.agent.AgentPolicy`'s, the closed-loop default (the estimator
    :data:`ephemeral.agent.policy.CLOSED_LOOP_ESTIMATOR`, the cost weights
    :data:`ephemeral.agent.policy.CLOSED_LOOP_WEIGHTS`, the ``"cost-once"`` sign rule, each
    departure from the seed explained there and measured in ``papers/tuning.md`` and
    ``papers/reproduction.md``), with the closed-loop preset's shield
    (:func:`ephemeral.presets.closed_loop`).
    """

    name: str = "custom"
    flock: FlockSection = field(default_factory=FlockSection)
    timing: TimingSection = field(default_factory=TimingSection)
    estimator: EstimatorParams = field(default_factory=lambda: AgentPolicy().estimator)
    cost: CostWeights = field(default_factory=lambda: AgentPolicy().cost.weights)
    search: SearchSection = field(default_factory=SearchSection)
    predictor: PredictorParams = field(default_factory=PredictorParams)
    range: RangeSensorParams = field(default_factory=RangeSensorParams)
    odometry: OdometrySection = field(default_factory=OdometrySection)
    imu: ImuParams = field(default_factory=ImuParams)
    flowdeck: FlowDeckParams = field(default_factory=FlowDeckParams)
    altimeter: AltimeterParams = field(default_factory=AltimeterParams)
    vehicle: CrazyflieParams = field(default_factory=CrazyflieParams)
    llc: LLCParams = field(default_factory=LLCParams)
    metrics: MetricsSection = field(default_factory=MetricsSection)
    authors: AuthorsSection = field(default_factory=AuthorsSection)
    shield: ShieldSection = field(default_factory=ShieldSection)

    def __post_init__(self) -> None:
        if self.flock.channels is not None and self.search.predictor != "estimator":
            raise ConfigError(
                "flock.channels needs search.predictor = 'estimator' (the external predictors "
                f"keep one channel per drone), got {self.search.predictor!r}"
            )
        if self.authors.callback_hz is not None and self.range.pink_step_hz is not None:
            raise ConfigError(
                "range.pink_step_hz must be unset when authors.callback_hz is set "
                "(the callback rate steps the pink filter)"
            )
        t = self.timing
        reference = (t.substeps == REFERENCE_SUBSTEPS
                     and math.isclose(1.0 / t.physics_hz, REFERENCE_DT, rel_tol=1e-12))
        # the shipped bounds are CF21's at the 17 Hz tick: another drone or tick is checked
        if self.shield.enabled and (self.vehicle != CF21 or not reference):
            shield = self.shield.params(2.0 * self.vehicle.r_drone + self.metrics.r_safety,
                                        t.substeps / t.physics_hz, self.range.sigma,
                                        error=self.shield_risk().range_error)  # fmt: skip
            try:
                check_shield_bounds(shield, self.vehicle, self.llc, t.substeps, 1.0 / t.physics_hz)
            except ShieldBoundsError as exc:
                raise ConfigError(str(exc)) from None

    def estimator_params(self) -> EstimatorParams:
        """The estimator section, with ``t_thr`` and ``max_age`` from the callback clock if set.

        Examples
        --------
        >>> cfg = apply_overrides(SimConfig(), {"authors.callback_hz": 256.0})
        >>> cfg.estimator_params().t_thr, cfg.estimator_params().max_age
        (2.0, 10.0)
        """
        a = self.authors
        if a.t_thr is None:
            return self.estimator
        return dataclasses.replace(self.estimator, t_thr=a.t_thr, max_age=a.max_age)

    def range_params(self) -> RangeSensorParams:
        """The range section, its pink filter stepped at ``authors.callback_hz`` if set."""
        if self.authors.callback_hz is None:
            return self.range
        return dataclasses.replace(self.range, pink_step_hz=self.authors.callback_hz)

    def shield_risk(self) -> ShieldRisk:
        """The shield's error bound and the risk it takes on this flight's readings.

        N is the readings the shield decides on: ``flock.n_drones`` agents, each with its
        neighbour channels, at every tick of ``timing.duration``. The bound is
        ``shield.range_error`` if set, else the margin of ``shield.delta``
        (:func:`ephemeral.shield.risk.margin_for_risk` at ``delta / N`` under the range
        noise's law, :func:`analysis.engine.shield_risk.reading_tail`), else 3 sigma. The risk
        per reading is ``P(|error| > bound)`` under that law (None when the law is not a
        Gaussian mixture: outliers, range-proportional bias); the risk of the flight is N
        times it, the union bound of :mod:`ephemeral.shield.risk` (a value >= 1 guarantees
        nothing).

        Raises
        ------
        ConfigError
            ``shield.delta`` set for a noise law without a Gaussian-mixture form.
        """
        from analysis.engine.shield_risk import NoTailError, shield_risk

        try:
            return shield_risk(self, SIGMAS_PER_BOUND)
        except NoTailError as exc:
            raise ConfigError(str(exc)) from None

    def agent_policy(self) -> AgentPolicy:
        """The agents' decision rules under this config (:class:`ephemeral.agent.AgentPolicy`).

        Examples
        --------
        >>> SimConfig().agent_policy().explore_sign
        'cost-once'
        """
        s, f = self.search, self.flock
        shield = None
        if self.shield.enabled:
            dist_thr = 2.0 * self.vehicle.r_drone + self.metrics.r_safety
            tick = self.timing.substeps / self.timing.physics_hz
            shield = self.shield.params(dist_thr, tick, self.range.noise_scale,
                                        error=self.shield_risk().range_error)
        # the policy's keys of the search and flock sections, then what the others set
        held = {key: _section_value(sec, key) for sec in (s, f)
                for key, where in section_keys(type(sec)).items()
                if where.owner is AgentPolicy}  # fmt: skip
        return AgentPolicy(
            estimator=self.estimator_params(),
            cost=CostModel(case=f.case, weights=self.cost, use_calm=s.use_calm),
            layout=ChannelLayout(n_neighbours=f.n_neighbour_channels, n_targets=1),
            shield=shield,
            **held,
        )


def _sections(cfg: SimConfig) -> dict[str, Any]:
    return {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg) if f.name != "name"}


def config_keys(cfg: SimConfig | None = None) -> list[str]:
    """All valid ``section.key`` names (plus ``name``), sorted."""
    cfg = SimConfig() if cfg is None else cfg
    keys = ["name", VEHICLE_PRESET_KEY]
    for sec_name, sec in _sections(cfg).items():
        keys.extend(f"{sec_name}.{key}" for key in section_keys(type(sec)))
    return sorted(keys)


def _coerce(value: Any, hint: Any, key: str) -> Any:
    """Coerce a TOML/JSON value to the annotated field type (tuples, floats from ints)."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin is Literal:
        if value not in args:
            raise ConfigError(f"{key} must be one of {args}, got {value!r}")
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None or (isinstance(value, str) and value.lower() == "none"):
            if type(None) in args:
                return None
        last: Exception | None = None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, key)
            except (ConfigError, TypeError, ValueError) as exc:
                last = exc
        raise ConfigError(f"{key}: cannot use {value!r} ({last})")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key} expects a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], key) for v in value)
        if len(args) != len(value):
            raise ConfigError(f"{key} expects {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a, key) for v, a in zip(value, args, strict=True))
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key} expects a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} expects an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} expects true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} expects a string, got {value!r}")
        return value
    return value


#: The key that selects a named vehicle set (:data:`dynamics.params.VEHICLE_NAMES`).
VEHICLE_PRESET_KEY: Final = "vehicle.preset"
#: The shield's keys that hold bounds derived for a vehicle.
_VEHICLE_BOUNDS: Final = ("stop_lengths", "rest_length", "escape_rest", "escape_gain")


def _vehicle_preset(
    cfg: SimConfig, name: Any, overrides: Mapping[str, Any]
) -> tuple[CrazyflieParams, dict[str, Any]]:
    """The vehicle set ``name`` and the shield bounds that go with it: when the config's
    shield carries the bounds shipped for its current vehicle and the overrides set none of
    them, those shipped for the new one (:data:`ephemeral.presets.VEHICLE_SHIELDS`)."""
    if not isinstance(name, str):
        raise ConfigError(f"{VEHICLE_PRESET_KEY} expects a name, got {name!r}")
    try:
        vehicle = CrazyflieParams.preset(name)
    except ValueError as exc:
        raise ConfigError(f"{VEHICLE_PRESET_KEY}: {exc}") from None
    current, new = shipped_shield(cfg.vehicle), shipped_shield(vehicle)
    sec = cfg.shield
    if current is None or new is None or any(f"shield.{k}" in overrides for k in _VEHICLE_BOUNDS):
        return vehicle, {}
    names = ("caps", "memory", "reset_on_stop", "brake_on_stop", "infer", "give_way",
             "escape_wait", *_VEHICLE_BOUNDS)  # fmt: skip
    if any(getattr(sec, n) != getattr(current, n) for n in names):
        return vehicle, {}
    return vehicle, {k: getattr(new, k) for k in _VEHICLE_BOUNDS}


def unknown_keys_message(unknown: Sequence[str], valid: Sequence[str]) -> str:
    """The one-line error for unknown ``section.key`` names: each with at most
    :data:`MAX_SUGGESTIONS` valid keys close to it (:func:`difflib.get_close_matches`), not
    the whole list of keys.

    A key whose section exists but whose name is close to no full key gets the closest names
    of that section (a looser cutoff); a key close to nothing gets the list of sections.

    Parameters
    ----------
    unknown : sequence of str
        The keys that are not valid, in the order given.
    valid : sequence of str
        Every valid key (:func:`config_keys`).

    Examples
    --------
    >>> unknown_keys_message(["cost.w_sepp"], ["cost.w_coh", "cost.w_sep", "flock.n_drones"])
    "unknown config key 'cost.w_sepp'; did you mean cost.w_sep, cost.w_coh?"
    >>> print(unknown_keys_message(["zz", "flok.n"], ["cost.w", "flock.n"]))
    ... # doctest: +NORMALIZE_WHITESPACE
    unknown config keys 'zz' (no key is close; the sections: cost, flock),
    'flok.n' (did you mean flock.n?)
    """
    sections = sorted({k.split(".", 1)[0] for k in valid if "." in k})

    def hint(key: str) -> str:
        close = difflib.get_close_matches(key, valid, n=MAX_SUGGESTIONS)
        sec, _, name = key.partition(".")
        if not close and sec in sections:
            names = [k.split(".", 1)[1] for k in valid if k.startswith(f"{sec}.")]
            close = [f"{sec}.{n}" for n in
                     difflib.get_close_matches(name, names, n=MAX_SUGGESTIONS, cutoff=0.3)]
        if close:
            return f"did you mean {', '.join(close)}?"
        return f"no key is close; the sections: {', '.join(sections)}"

    if len(unknown) == 1:
        return f"unknown config key {unknown[0]!r}; {hint(unknown[0])}"
    return "unknown config keys " + ", ".join(f"{k!r} ({hint(k)})" for k in unknown)


def apply_overrides(cfg: SimConfig, overrides: Mapping[str, Any]) -> SimConfig:
    """Return a new config with ``{"section.key": value}`` overrides applied.

    ``vehicle.preset = NAME`` puts the vehicle section on the named set
    (:meth:`dynamics.params.CrazyflieParams.preset`) before the other ``vehicle.*`` keys
    apply; if the shield carries the bounds shipped for the config's vehicle, it gets those
    shipped for the new one (:data:`ephemeral.presets.VEHICLE_SHIELDS`), unless the overrides
    set them. On a vehicle other than the default (:data:`dynamics.params.CF21`) a shield
    whose bounds are shorter than those derived for the config's drone is refused
    (:func:`analysis.engine.shield_bounds.check_shield_bounds`).

    Raises
    ------
    ConfigError
        For unknown keys (all of them in one message, each with at most five close valid
        keys, :func:`unknown_keys_message`), values the fields reject (every section's, in
        one message), an unknown vehicle set, or a shield whose bounds do not hold for the
        drone.

    Examples
    --------
    >>> cfg = apply_overrides(SimConfig(), {"vehicle.preset": "p250"})
    >>> cfg.vehicle.mass, cfg.shield.escape_rest
    (0.0318, 0.029)
    """
    valid = config_keys(cfg)
    unknown = [key for key in overrides if key not in valid]
    if unknown:
        raise ConfigError(unknown_keys_message(unknown, valid))
    per_section: dict[str, dict[str, Any]] = {}
    new_name = cfg.name
    vehicle_base: CrazyflieParams | None = None
    errors: list[str] = []
    for key, value in overrides.items():
        if key == "name":
            new_name = str(value)
            continue
        if key == VEHICLE_PRESET_KEY:
            try:
                vehicle_base, bounds = _vehicle_preset(cfg, value, overrides)
            except ConfigError as exc:
                errors.append(str(exc))
                continue
            for fname, bound in bounds.items():
                per_section.setdefault("shield", {})[fname] = bound
            continue
        sec_name, fname = key.split(".", 1)
        per_section.setdefault(sec_name, {})[fname] = value
    sections = _sections(cfg)
    if vehicle_base is not None:
        sections["vehicle"] = vehicle_base
        per_section.setdefault("vehicle", {})
    replaced: dict[str, Any] = {}
    for sec_name, changes in per_section.items():  # every section's errors, not the first
        sec = sections[sec_name]
        keys = section_keys(type(sec))
        coerced: dict[str, Any] = {}
        bad = len(errors)
        for k, v in changes.items():
            try:
                coerced[k] = _coerce(v, keys[k].hint, f"{sec_name}.{k}")
            except ConfigError as exc:
                errors.append(str(exc))
        if len(errors) > bad:
            continue
        try:
            replaced[sec_name] = _replace_section(sec, sec_name, coerced)
        except ConfigError as exc:
            errors.append(str(exc))
    if errors:
        raise ConfigError(errors[0] if len(errors) == 1 else
                          f"{len(errors)} invalid values: " + "; ".join(errors))
    return dataclasses.replace(cfg, name=new_name, **replaced)


def parse_override(text: str) -> tuple[str, Any]:
    """Parse one ``--set key=value``; the value is read as TOML, else taken as a string."""
    if "=" not in text:
        raise ConfigError(f"--set expects key=value, got {text!r}")
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in table.items():
        full = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, f"{full}."))
        else:
            flat[full] = value
    return flat


def scenario_names() -> list[str]:
    """Names of the scenarios shipped in ``analysis/scenarios``."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load_scenario(name_or_path: str | Path) -> SimConfig:
    """Load a shipped scenario by name, or a TOML file by path.

    A top-level ``preset = "NAME"`` (:mod:`ephemeral.presets`) sets the estimator, cost,
    exploration sign and action first; the file's sections then override single keys.
    A file that sets nothing (empty, only comments, or only empty sections) is an error
    rather than a silent run on the defaults; ``name = "..."`` alone flies the defaults.

    Raises
    ------
    ConfigError
        Unknown scenario, malformed TOML, a file that sets nothing, or invalid keys/values
        (every unknown key and every rejected value in one message, :func:`apply_overrides`).
    """
    path = Path(name_or_path)
    if not path.suffix:
        path = SCENARIO_DIR / f"{name_or_path}.toml"
        if not path.exists():
            raise ConfigError(
                f"unknown scenario {str(name_or_path)!r}; shipped: {', '.join(scenario_names())}"
            )
    if not path.is_file():
        raise ConfigError(f"scenario file {str(path)!r} does not exist")
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"malformed TOML in {path}: {exc}") from exc
    preset = table.pop("preset", None)
    flat = _flatten(table)
    if not flat and preset is None:  # an empty file (or empty sections) is a mistake
        raise ConfigError(
            f"scenario file {str(path)!r} sets nothing (no key in it); a scenario sets at "
            f'least one key: name = "{path.stem}" alone flies the defaults'
        )
    flat.setdefault("name", path.stem)
    base = SimConfig()
    if preset is not None:
        if not isinstance(preset, str):
            raise ConfigError(f"{path}: preset must be a name, got {preset!r}")
        base = apply_overrides(base, preset_overrides(preset))
    return apply_overrides(base, flat)


def config_from_json(data: Mapping[str, Any]) -> dict[str, Any]:
    """Undo the strict-JSON form of :func:`config_to_dict`: ``null`` floats become ``inf``.

    Strict JSON has no infinity (:func:`analysis.engine.io.strict_json` writes ``null``); the
    only non-finite values a config holds are unlimited ranges (``range.max_range``,
    ``altimeter.max_range``, m), so a ``null`` where the config's field is a float is read
    back as ``+inf``. Other values are returned as they are.

    Examples
    --------
    >>> config_from_json({"altimeter": {"max_range": None, "sigma": 0.01}})["altimeter"]
    {'max_range': inf, 'sigma': 0.01}
    """
    hints = {
        f.name: {key: where.hint for key, where in section_keys(type(section)).items()}
        for f in dataclasses.fields(SimConfig)
        if dataclasses.is_dataclass(section := getattr(SimConfig(), f.name))
    }
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, Mapping) and key in hints:
            out[key] = {
                k: math.inf if v is None and hints[key].get(k) is float else v
                for k, v in value.items()
            }
        else:
            out[key] = value
    return out


def config_to_dict(cfg: SimConfig) -> dict[str, Any]:
    """The config as a JSON-able nested dict ``{section: {key: value}}`` (tuples become lists).

    A quiet key (:attr:`SectionKey.quiet`: ``search.hold``, ``search.backend``) is left out
    while it holds its default.
    """
    data = {"name": cfg.name, **{name: _section_dict(sec) for name, sec in _sections(cfg).items()}}
    return typing.cast(dict[str, Any], json.loads(json.dumps(data)))


#: ``PredictorSection``, the former ``[predictor]`` section, is
#: :class:`ephemeral.predictors.PredictorParams` (one release, with a warning).
__getattr__ = moved(__name__, {"PredictorSection": "ephemeral.predictors:PredictorParams"})
