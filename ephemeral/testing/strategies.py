"""Hypothesis strategies for the toolkit's inputs: geometry, scenes, moves, M/P states, noise,
and parameter records within their validated ranges.

Conventions (as in :mod:`ephemeral`): positions and displacements in m, in the agent's own
odometry frame, with the agent at the origin; angles in rad; ranges in m. Every strategy
shrinks towards the simplest case: the fewest neighbours, directions towards +x, the identity
rotation, the shortest allowed ranges and moves, so that a counterexample reads as a small
flock in a plain geometry.

Examples
--------
>>> from hypothesis import given
>>> @given(scene=two_agent_scenes(2.0, 4.0))
... def test_range(scene):  # to rounding: the range is |d u| for a unit vector u
...     assert 2.0 - 1e-12 <= scene.ranges[0] <= 4.0 + 1e-12
>>> test_range()
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.typing import NDArray

from ephemeral.agent.policy import AgentPolicy
from ephemeral.agent.sign import EXPLORE_SIGNS
from ephemeral.decision.candidates import ChannelLayout
from ephemeral.decision.costs import SEPARATION_FLOORS, CostModel, CostWeights
from ephemeral.estimator import EstimatorParams, EstimatorState, init_state
from ephemeral.estimator.state import REPLACEMENT_RULES, SLOPE_RULES

__all__ = [
    "Approach",
    "LinearField",
    "Scene",
    "agent_policies",
    "approaches",
    "clustered_scenes",
    "cost_weights",
    "estimator_params",
    "line_of_sight_angles",
    "linear_fields",
    "move_sets",
    "mp_states",
    "neighbour_motions",
    "point_channels",
    "range_noise",
    "rotations",
    "scenes",
    "separations",
    "two_agent_scenes",
    "unit_move_sets",
    "unit_vectors",
]

FloatArray = NDArray[np.float64]


def _frozen(x: FloatArray) -> FloatArray:
    out = np.array(x, dtype=np.float64)
    out.flags.writeable = False
    return out


def _show(x: FloatArray) -> str:
    return repr(np.asarray(x).tolist())


# --- geometry ---------------------------------------------------------------------------


def _direction(azimuth: float, elevation: float) -> FloatArray:
    ce = np.cos(elevation)
    return np.array([ce * np.cos(azimuth), ce * np.sin(azimuth), np.sin(elevation)])


def unit_vectors() -> st.SearchStrategy[FloatArray]:
    """Unit vectors, shape (3,), dimensionless, covering the sphere.

    Drawn as azimuth in [-pi, pi] and elevation in [-pi/2, pi/2] (rad); shrinks to +x.
    """
    return st.builds(
        _direction, st.floats(-np.pi, np.pi), st.floats(-np.pi / 2, np.pi / 2)
    )


def _rotation_matrix(axis: FloatArray, angle: float) -> FloatArray:
    """Rodrigues' formula for a unit ``axis`` and ``angle`` (rad)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.asarray(np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k))


def rotations() -> st.SearchStrategy[FloatArray]:
    """Rotation matrices, shape (3, 3), proper (det = +1), as an axis and an angle.

    The angle lies in [0, pi] rad, the axis is a :func:`unit_vectors` draw; shrinks to the
    identity.
    """
    return st.builds(_rotation_matrix, unit_vectors(), st.floats(0.0, np.pi))


def separations(min_range: float, max_range: float) -> st.SearchStrategy[float]:
    """Ranges in [min_range, max_range], m (both finite, 0 <= min_range <= max_range)."""
    if not (0.0 <= min_range <= max_range < np.inf):
        raise ValueError(
            f"need 0 <= min_range <= max_range < inf, got {min_range!r}, {max_range!r}"
        )
    return st.floats(min_range, max_range)


def line_of_sight_angles(max_angle: float = np.pi) -> st.SearchStrategy[float]:
    """Angles between a move and the line of sight, in [0, max_angle] rad (max_angle <= pi)."""
    if not 0.0 <= max_angle <= np.pi:
        raise ValueError(f"max_angle must lie in [0, pi] rad, got {max_angle!r}")
    return st.floats(0.0, max_angle)


# --- scenes -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Scene:
    """An agent at the origin of its odometry frame, its neighbours and its targets.

    Attributes
    ----------
    neighbours : ndarray, shape (H, 3)
        Neighbour positions, m, H >= 1.
    targets : ndarray, shape (T, 3)
        Target positions, m, T >= 0.
    neighbour_steps : ndarray, shape (H, 3)
        Each neighbour's displacement during the agent's last move, m (zeros: static).
    """

    neighbours: FloatArray
    targets: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    neighbour_steps: FloatArray | None = None

    def __post_init__(self) -> None:
        nb = np.asarray(self.neighbours, dtype=np.float64)
        tg = np.asarray(self.targets, dtype=np.float64).reshape(-1, 3)
        if nb.ndim != 2 or nb.shape[1] != 3 or nb.shape[0] < 1:
            raise ValueError(f"neighbours must have shape (H, 3) with H >= 1, found {nb.shape}")
        steps = (np.zeros_like(nb) if self.neighbour_steps is None
                 else np.asarray(self.neighbour_steps, dtype=np.float64))
        if steps.shape != nb.shape:
            raise ValueError(f"neighbour_steps must have shape {nb.shape}, found {steps.shape}")
        for name, value in (("neighbours", nb), ("targets", tg), ("neighbour_steps", steps)):
            if not np.all(np.isfinite(value)):
                raise ValueError(f"{name} must be finite")
            object.__setattr__(self, name, _frozen(value))

    @property
    def steps(self) -> FloatArray:
        """(H, 3) neighbour steps, m (zeros for static neighbours)."""
        return np.asarray(self.neighbour_steps)

    @property
    def layout(self) -> ChannelLayout:
        """H neighbour channels, then T target channels, no obstacles."""
        return ChannelLayout(self.neighbours.shape[0], self.targets.shape[0])

    @property
    def channels(self) -> FloatArray:
        """(K, 3) positions of what each channel measures, m (neighbours, then targets)."""
        return np.concatenate([self.neighbours, self.targets])

    @property
    def ranges(self) -> FloatArray:
        """(K,) ranges from the agent at the origin, m."""
        return np.asarray(np.linalg.norm(self.channels, axis=1))

    def transformed(self, g: FloatArray) -> Scene:
        """The scene with every position and step mapped by the (3, 3) matrix ``g``."""
        return Scene(self.neighbours @ g.T, self.targets @ g.T, self.steps @ g.T)

    def permuted(self, perm: NDArray[np.intp]) -> Scene:
        """The scene with its neighbours reordered by ``perm`` (targets stay last)."""
        return Scene(self.neighbours[perm], self.targets, self.steps[perm])

    def __repr__(self) -> str:
        text = f"Scene(neighbours={_show(self.neighbours)}"
        if self.targets.shape[0]:
            text += f", targets={_show(self.targets)}"
        if self.neighbour_steps is not None and np.any(self.neighbour_steps):
            text += f", neighbour_steps={_show(self.neighbour_steps)}"
        return text + ")"


def neighbour_motions(n_neighbours: int, max_step: float) -> st.SearchStrategy[FloatArray]:
    """(H, 3) neighbour displacements over one agent move, m, each of length in
    [0, max_step] m in any direction; shrinks to static neighbours (zeros)."""
    if not (np.isfinite(max_step) and max_step >= 0):
        raise ValueError(f"max_step must be a finite number >= 0 m, got {max_step!r}")
    step = st.builds(lambda u, s: u * s, unit_vectors(), st.floats(0.0, max_step))
    return st.lists(step, min_size=n_neighbours, max_size=n_neighbours).map(
        lambda rows: np.array(rows, dtype=np.float64).reshape(n_neighbours, 3)
    )


@st.composite
def scenes(
    draw: st.DrawFn,
    min_range: float,
    max_range: float = 6.0,
    *,
    max_neighbours: int = 6,
    target_range: tuple[float, float] | None = (0.5, 10.0),
    max_step: float = 0.0,
) -> Scene:
    """An agent at the origin with 1..max_neighbours neighbours and one target.

    Parameters
    ----------
    min_range, max_range : float
        Neighbour ranges, m.
    max_neighbours : int
        H is drawn in [1, max_neighbours]; shrinks to 1.
    target_range : (float, float) or None
        Target range bounds, m; None: no target channel.
    max_step : float
        Largest neighbour step (:func:`neighbour_motions`), m; 0 (default): static
        neighbours.
    """
    n = draw(st.integers(1, max_neighbours))
    dirs = [draw(unit_vectors()) for _ in range(n)]
    dists = [draw(separations(min_range, max_range)) for _ in range(n)]
    neighbours = np.array([r * u for r, u in zip(dists, dirs, strict=True)])
    targets = np.zeros((0, 3))
    if target_range is not None:
        targets = (draw(unit_vectors()) * draw(separations(*target_range)))[None]
    steps = draw(neighbour_motions(n, max_step)) if max_step > 0 else None
    return Scene(neighbours, targets, steps)


@st.composite
def two_agent_scenes(draw: st.DrawFn, min_range: float, max_range: float) -> Scene:
    """One static neighbour at a range in [min_range, max_range] m, any direction, no target
    (the two-agent setting of the seed's Section 4.2)."""
    d = draw(separations(min_range, max_range))
    return Scene((d * draw(unit_vectors()))[None])


@st.composite
def clustered_scenes(
    draw: st.DrawFn,
    min_distance: float,
    max_distance: float = 15.0,
    *,
    spread: float = 1.0,
    max_neighbours: int = 6,
) -> Scene:
    """A far agent: 1..max_neighbours neighbours within ``spread`` m of a centre at a distance
    in [min_distance, max_distance] m from the agent; no target."""
    n = draw(st.integers(1, max_neighbours))
    centre = draw(unit_vectors()) * draw(separations(min_distance, max_distance))
    offsets = [draw(unit_vectors()) * draw(st.floats(0.0, spread)) for _ in range(n)]
    return Scene(centre + np.array(offsets))


@st.composite
def point_channels(
    draw: st.DrawFn, min_channels: int = 1, max_channels: int = 4,
    min_range: float = 2.0, max_range: float = 8.0,
) -> FloatArray:
    """(K, 3) static points, m, at ranges in [min_range, max_range] from the origin."""
    k = draw(st.integers(min_channels, max_channels))
    pts = [draw(unit_vectors()) * draw(separations(min_range, max_range)) for _ in range(k)]
    return np.array(pts)


@dataclass(frozen=True)
class Approach:
    """The seed's Section 4.2 step 4: an agent that knows its basis moves towards a neighbour.

    The agent learned its rows from three exact moves along the rows of ``frame`` (static
    neighbour), ending at the origin; the neighbour sits at ``(d, 0, 0)``. The agent then moves
    ``toward`` (times the learning move length) while the neighbour moves ``neighbour_step``.

    Attributes
    ----------
    d : float
        Range to the neighbour before the approach move, m.
    toward : ndarray, shape (3,)
        Unit direction of the agent's approach move (+x is straight at the neighbour).
    neighbour_step : ndarray, shape (3,)
        The neighbour's displacement during that move, m.
    frame : ndarray, shape (3, 3)
        Rows: the unit directions of the three learning moves (a rotation matrix).
    """

    d: float
    toward: FloatArray
    neighbour_step: FloatArray
    frame: FloatArray

    def __post_init__(self) -> None:
        if not (np.isfinite(self.d) and self.d > 0):
            raise ValueError(f"d must be a finite number > 0 m, got {self.d!r}")
        toward = np.asarray(self.toward, dtype=np.float64)
        if toward.shape != (3,) or abs(np.linalg.norm(toward) - 1.0) > 1e-9:
            raise ValueError(f"toward must be a unit vector of shape (3,), got {toward!r}")
        step = np.asarray(self.neighbour_step, dtype=np.float64)
        frame = np.asarray(self.frame, dtype=np.float64)
        if step.shape != (3,) or frame.shape != (3, 3):
            raise ValueError("neighbour_step must have shape (3,) and frame (3, 3)")
        object.__setattr__(self, "d", float(self.d))
        object.__setattr__(self, "toward", _frozen(toward))
        object.__setattr__(self, "neighbour_step", _frozen(step))
        object.__setattr__(self, "frame", _frozen(frame))

    def __repr__(self) -> str:
        return (f"Approach(d={self.d!r}, toward={_show(self.toward)}, "
                f"neighbour_step={_show(self.neighbour_step)}, frame={_show(self.frame)})")


def _toward(angle: float, roll: float) -> FloatArray:
    return np.array([np.cos(angle), np.sin(angle) * np.cos(roll), np.sin(angle) * np.sin(roll)])


@st.composite
def approaches(
    draw: st.DrawFn,
    min_range: float,
    max_range: float,
    *,
    max_angle: float = np.pi / 3,
    max_closing: float = 0.0,
) -> Approach:
    """Approach moves towards a neighbour (seed Sec. 4.2 step 4).

    Parameters
    ----------
    min_range, max_range : float
        Range ``d`` before the move, m.
    max_angle : float
        Largest angle of the approach to the line of sight, rad, in [0, pi/2].
    max_closing : float
        The neighbour moves straight at the agent by a drawn length in [0, max_closing] m
        (0: a static neighbour). Shrinks to a static neighbour, a head-on approach and the
        identity frame.
    """
    d = draw(separations(min_range, max_range))
    toward = _toward(draw(line_of_sight_angles(max_angle)), draw(st.floats(0.0, 2 * np.pi)))
    closing = draw(st.floats(0.0, max_closing)) if max_closing > 0 else 0.0
    return Approach(d, toward, np.array([-closing, 0.0, 0.0]), draw(rotations()))


# --- moves, fields and M/P states ---------------------------------------------------------


def _unit_rows(x: FloatArray) -> FloatArray:
    return np.asarray(x / np.linalg.norm(x, axis=-1, keepdims=True))


@st.composite
def unit_move_sets(
    draw: st.DrawFn, *, max_skew: float = 0.2, near_degenerate: bool = False
) -> FloatArray:
    """Three unit move directions, shape (3, 3) (rows), for an M/P basis (seed Eq. 10).

    Well conditioned (default): rows of ``I + A``, ``|A_ij| <= max_skew`` (at most 0.3), then
    rotated; pairwise ``|cos| < 0.85`` for ``max_skew = 0.2``. ``near_degenerate=True``: the
    third row lies within 1e-6 to 1e-2 rad of the plane of the first two, so ``|det M|`` is
    between about 1e-6 and 1e-2 (the rows a basis test must catch, seed Sec. 2.2 step 4(b)).
    """
    if not 0.0 <= max_skew <= 0.3:
        raise ValueError(f"max_skew must lie in [0, 0.3], got {max_skew!r}")
    a = draw(arrays(np.float64, (3, 3), elements=st.floats(-max_skew, max_skew)))
    rows = _unit_rows(np.eye(3) + a)
    if near_degenerate:
        tilt = draw(st.floats(1e-6, 1e-2))
        mix = draw(st.floats(-1.0, 1.0))
        in_plane = _unit_rows(rows[0] + mix * rows[1])
        normal = _unit_rows(np.cross(rows[0], rows[1]))
        rows = np.array([rows[0], rows[1], np.cos(tilt) * in_plane + np.sin(tilt) * normal])
    return np.asarray(rows @ draw(rotations()).T)


@st.composite
def move_sets(
    draw: st.DrawFn, min_length: float = 0.36, max_length: float = 1.0, *, max_skew: float = 0.2
) -> FloatArray:
    """Three exact moves, shape (3, 3) m (rows), along a well-conditioned
    :func:`unit_move_sets` draw, each of length in [min_length, max_length] m. The default
    minimum exceeds the seed's window threshold s_thr = 0.35 m, so each move writes a row."""
    if not 0.0 < min_length <= max_length:
        raise ValueError(f"need 0 < min_length <= max_length, got {min_length!r}, {max_length!r}")
    rows = draw(unit_move_sets(max_skew=max_skew))
    lengths = np.array([draw(st.floats(min_length, max_length)) for _ in range(3)])
    return np.asarray(rows * lengths[:, None])


@dataclass(frozen=True)
class LinearField:
    """Range channels that are linear in the agent's position: ``r(p) = c + G p``.

    The M/P estimator is exact on such fields (seed Eqs. 4-11 are linear).

    Attributes
    ----------
    c : ndarray, shape (K,)
        Ranges at the origin, m (> 0).
    G : ndarray, shape (K, 3)
        Gradients, m/m.
    """

    c: FloatArray
    G: FloatArray

    def __post_init__(self) -> None:
        c, g = np.asarray(self.c, dtype=np.float64), np.asarray(self.G, dtype=np.float64)
        if c.ndim != 1 or g.shape != (c.shape[0], 3):
            raise ValueError(f"c must have shape (K,) and G (K, 3), found {c.shape}, {g.shape}")
        object.__setattr__(self, "c", _frozen(c))
        object.__setattr__(self, "G", _frozen(g))

    @property
    def n_channels(self) -> int:
        """K."""
        return int(self.c.shape[0])

    def ranges(self, p: FloatArray) -> FloatArray:
        """(..., K) ranges at positions ``p`` (..., 3), m."""
        return np.asarray(self.c + np.asarray(p) @ self.G.T)

    def __repr__(self) -> str:
        return f"LinearField(c={_show(self.c)}, G={_show(self.G)})"


@st.composite
def linear_fields(
    draw: st.DrawFn, min_channels: int = 1, max_channels: int = 4,
    max_gradient: float = 1.0, offset: tuple[float, float] = (5.0, 20.0),
) -> LinearField:
    """Linear range fields with K in [min_channels, max_channels] channels, gradient entries
    in [-max_gradient, max_gradient] m/m and ranges at the origin in ``offset`` m (far enough
    above 0 that moves of a metre keep them positive)."""
    k = draw(st.integers(min_channels, max_channels))
    c = draw(arrays(np.float64, (k,), elements=st.floats(*offset)))
    g = draw(arrays(np.float64, (k, 3), elements=st.floats(-max_gradient, max_gradient)))
    return LinearField(c, g)


@st.composite
def mp_states(
    draw: st.DrawFn, n_agents: int = 1, n_channels: int = 2, *, near_degenerate: bool = False,
    max_slope: float = 2.0,
) -> EstimatorState:
    """M/P estimator states with a full basis (seed Sec. 2.1), marked ready.

    ``M`` (B, 3, 3): :func:`unit_move_sets` rows (``near_degenerate`` as there); ``P``
    (B, 3, K): range changes per metre in [-max_slope, max_slope] m/m. The other fields are
    those of a fresh state, so the result suits :func:`ephemeral.estimator.predict` and
    :func:`ephemeral.estimator.predict_covariance`, not further observation.
    """
    from dataclasses import replace

    m = np.array([draw(unit_move_sets(near_degenerate=near_degenerate)) for _ in range(n_agents)])
    p = draw(arrays(np.float64, (n_agents, 3, n_channels),
                    elements=st.floats(-max_slope, max_slope)))
    state = init_state(n_agents, n_channels)
    return replace(state, M=m, P=p, ready=np.ones(n_agents, dtype=np.bool_))


def range_noise(shape: tuple[int, ...], sigma: float, *, clip: float = 4.0
                ) -> st.SearchStrategy[FloatArray]:
    """Range-noise draws, m: arrays of ``shape`` with entries in [-clip sigma, clip sigma].

    For searches over bounded noise (worst cases). Statistical properties need Gaussian noise
    from a seeded ``numpy.random.Generator`` instead (see
    :func:`ephemeral.testing.check_covariance_consistency`).
    """
    if not (np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma must be a finite number >= 0 m, got {sigma!r}")
    bound = clip * sigma
    return arrays(np.float64, shape, elements=st.floats(-bound, bound))


# --- parameter records ----------------------------------------------------------------------


@st.composite
def estimator_params(draw: st.DrawFn) -> EstimatorParams:
    """:class:`~ephemeral.estimator.EstimatorParams` within their validated ranges:
    s_thr and w_expl in [0.05, 1] m, t_thr in [0.1, 10] s, kappa_thr in [0.5, 0.99],
    det_min in [0, 0.5], max_age None or [0.5, 60] s, any replacement and slope rule."""
    return EstimatorParams(
        s_thr=draw(st.floats(0.05, 1.0)),
        t_thr=draw(st.floats(0.1, 10.0)),
        w_expl=draw(st.floats(0.05, 1.0)),
        kappa_thr=draw(st.floats(0.5, 0.99)),
        det_min=draw(st.floats(0.0, 0.5)),
        replacement=draw(st.sampled_from(REPLACEMENT_RULES)),
        max_age=draw(st.none() | st.floats(0.5, 60.0)),
        slope=draw(st.sampled_from(SLOPE_RULES)),
    )


@st.composite
def cost_weights(draw: st.DrawFn) -> CostWeights:
    """:class:`~ephemeral.decision.costs.CostWeights` within their validated ranges:
    w_coh in [0, 100] per m^2, w_sep in [0, 500] m^2, w_tar in [0, 20000] per m, w_elev in
    [0, 5000] per m^2, chi_sep in [0, 2] m, r_drone in [0, 0.2] m, zero_hat in [1e-6, 1e-3] m,
    zeta_elev in [0, 10] m, either separation floor; calm and obstacle terms at defaults."""
    return CostWeights(
        w_coh=draw(st.floats(0.0, 100.0)),
        w_sep=draw(st.floats(0.0, 500.0)),
        w_tar=draw(st.floats(0.0, 20000.0)),
        w_elev=draw(st.floats(0.0, 5000.0)),
        chi_sep=draw(st.floats(0.0, 2.0)),
        r_drone=draw(st.floats(0.0, 0.2)),
        zero_hat=draw(st.floats(1e-6, 1e-3)),
        zeta_elev=draw(st.floats(0.0, 10.0)),
        separation_floor=draw(st.sampled_from(SEPARATION_FLOORS)),
    )


@st.composite
def agent_policies(draw: st.DrawFn, n_neighbours: int = 1, n_targets: int = 1) -> AgentPolicy:
    """:class:`~ephemeral.agent.AgentPolicy` records within their validated ranges (AERIAL-A):
    :func:`estimator_params`, :func:`cost_weights`, eps_q in [0.01, 0.2] m, n_q in [1, 8],
    any sign, hold and neighbourhood rule (r_h in [0.5, 10] m, k in [1, 8]), veto None or
    [0.05, 1] m, either schedule (slice_time in [0.5, 5] s), the numpy backend."""
    sign = draw(st.sampled_from(EXPLORE_SIGNS))
    hold = "window" if sign == "cost-once" else draw(st.sampled_from(("window", "none")))
    kwargs: dict[str, Any] = {
        "estimator": draw(estimator_params()),
        "cost": CostModel("AERIAL-A", draw(cost_weights())),
        "layout": ChannelLayout(n_neighbours, n_targets),
        "eps_q": draw(st.floats(0.01, 0.2)),
        "n_q": draw(st.integers(1, 8)),
        "explore_sign": sign,
        "hold": hold,
        "neighbourhood": draw(st.sampled_from(("global", "metric", "topological"))),
        "r_h": draw(st.floats(0.5, 10.0)),
        "k": draw(st.integers(1, 8)),
        "veto_distance": draw(st.none() | st.floats(0.05, 1.0)),
        "schedule": draw(st.sampled_from(("simultaneous", "cyclic"))),
        "slice_time": draw(st.floats(0.5, 5.0)),
        "backend": "numpy",
    }
    return AgentPolicy(**kwargs)
