"""Random streams per run and per role: a seed names one run, alone or inside any batch.

Each run's seed ``s`` is expanded by ``numpy.random.SeedSequence(s).spawn`` into one stream per
role (:data:`ROLES`): range noise, IMU noise, IMU bias walk, velocity aiding, altimeter,
exploration, spawn, flow deck (``SeedSequence.spawn`` numbers its children, so a role
appended at the end leaves every earlier role's stream as it was). A batch of R runs draws,
for every role, each run's share of an array from that run's own stream, so

* run ``s`` gives the same bits whether it is simulated alone or as part of any batch;
* two variants of a study that draw the same shapes share their noise (common random
  numbers): e.g. the same range noise for the literal method and for the default.

:class:`RunStreams` presents the R per-run generators of one role as a single
:class:`numpy.random.Generator` over the batch; the run axis of each draw is fixed per role.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

__all__ = ["ROLES", "RunStreams", "Streams"]

#: Role names, in the order of ``SeedSequence(seed).spawn`` (append only: reordering would
#: change every run).
ROLES: Final = (
    "range", "imu_noise", "imu_bias", "aiding", "altimeter", "explore", "spawn", "flowdeck",
)  # fmt: skip


class RunStreams(np.random.Generator):
    """R per-run generators behind the :class:`numpy.random.Generator` interface.

    A draw of ``size`` splits the run axis ``axis`` (length a multiple ``R m`` of the number
    of runs R, run-major) into R blocks of ``m``; block r comes from ``generators[r]``. Only
    ``standard_normal``, ``random`` and ``exponential`` are provided (what the sensor, IMU and
    exploration models draw); every other sampler raises ``TypeError`` rather than draw from
    an unrelated stream.

    Parameters
    ----------
    generators : sequence of numpy.random.Generator
        One per run, in batch order.
    axis : int
        Which axis of each requested size indexes the runs.

    Examples
    --------
    >>> gens = [np.random.default_rng(1), np.random.default_rng(2)]
    >>> both = RunStreams(gens, axis=0).standard_normal((4, 3))
    >>> alone = RunStreams([np.random.default_rng(2)], axis=0).standard_normal((2, 3))
    >>> bool(np.array_equal(both[2:], alone))
    True
    """

    def __init__(self, generators: Sequence[np.random.Generator], axis: int = 0) -> None:
        super().__init__(np.random.PCG64(0))  # never drawn from: every sampler is replaced
        if not generators:
            raise ValueError("RunStreams needs at least one generator")
        self._gens = list(generators)
        self._axis = int(axis)
        self.draws = 0  # number of draws served so far (any sampler)

    @property
    def n_runs(self) -> int:
        """Number of runs R."""
        return len(self._gens)

    def _draw(self, size: Any, fn: Callable[[np.random.Generator, tuple[int, ...]], Any]) -> Any:
        if size is None:
            raise TypeError("RunStreams draws need an explicit size with a run axis")
        self.draws += 1
        if len(self._gens) == 1:  # one run: its generator draws the whole size
            return fn(self._gens[0], size)
        shape = (int(size),) if isinstance(size, (int, np.integer)) else tuple(int(s) for s in size)
        ax = self._axis
        r = len(self._gens)
        if len(shape) <= ax or shape[ax] % r != 0:
            raise ValueError(
                f"size {shape} has no run axis {ax} divisible by the {r} runs of this stream"
            )
        block = (*shape[:ax], shape[ax] // r, *shape[ax + 1 :])
        return np.concatenate([fn(g, block) for g in self._gens], axis=ax)

    def standard_normal(self, size: Any = None, dtype: Any = np.float64, out: Any = None) -> Any:
        """Standard normal draws of ``size``, each run's block from its own stream."""
        if out is not None:
            raise TypeError("RunStreams.standard_normal does not take out=")
        return self._draw(size, lambda g, s: g.standard_normal(s, dtype=dtype))

    def random(self, size: Any = None, dtype: Any = np.float64, out: Any = None) -> Any:
        """Uniform [0, 1) draws of ``size``, each run's block from its own stream."""
        if out is not None:
            raise TypeError("RunStreams.random does not take out=")
        return self._draw(size, lambda g, s: g.random(s, dtype=dtype))

    def exponential(self, scale: Any = 1.0, size: Any = None) -> Any:
        """Exponential draws of ``size`` (scalar ``scale``), each run's block from its stream."""
        if not isinstance(scale, (int, float, np.floating, np.integer)):
            raise TypeError("RunStreams.exponential takes a scalar scale")
        value = float(scale)
        return self._draw(size, lambda g, s: g.exponential(value, s))


def _refuse(name: str) -> Callable[..., Any]:
    def method(self: RunStreams, *args: Any, **kwargs: Any) -> Any:
        raise TypeError(f"RunStreams does not provide {name}(); draw from a per-run generator")

    method.__name__ = name
    method.__doc__ = f"Refused (raises TypeError): draw ``{name}`` from a per-run generator."
    return method


for _name in dir(np.random.Generator):
    if not _name.startswith("_") and _name not in (
        "standard_normal",
        "random",
        "exponential",
        "bit_generator",
    ):
        setattr(RunStreams, _name, _refuse(_name))


#: Run axis of each role's draws: (R, N, ...) arrays, except the IMU's per-sub-step noise
#: (S, R, N, 3), the flow deck's per-update noise (M, R, N, ...) and the exploration
#: directions (R N, 3).
_AXIS: Final = {"imu_noise": 1, "flowdeck": 1}


@dataclass(frozen=True)
class Streams:
    """One random source per role for a batch of runs.

    Attributes
    ----------
    range, imu_noise, imu_bias, aiding, altimeter, explore, spawn, flowdeck
        (numpy.random.Generator) The role's draws for the whole batch.
    """

    range: np.random.Generator
    imu_noise: np.random.Generator
    imu_bias: np.random.Generator
    aiding: np.random.Generator
    altimeter: np.random.Generator
    explore: np.random.Generator
    spawn: np.random.Generator
    flowdeck: np.random.Generator

    @classmethod
    def for_seeds(cls, seeds: Sequence[int]) -> Streams:
        """Per-run, per-role streams: ``SeedSequence(seed).spawn(len(ROLES))`` for each run.

        Raises
        ------
        ValueError
            A negative seed (``SeedSequence`` needs a non-negative integer).
        """
        per_run = []
        for s in seeds:
            if int(s) < 0:
                raise ValueError(f"seeds must be integers >= 0, got {s}")
            children = np.random.SeedSequence(int(s)).spawn(len(ROLES))
            per_run.append([np.random.default_rng(c) for c in children])
        roles = {
            role: RunStreams([run[i] for run in per_run], axis=_AXIS.get(role, 0))
            for i, role in enumerate(ROLES)
        }
        return cls(**roles)

    @classmethod
    def shared(cls, rng: np.random.Generator) -> Streams:
        """Every role drawing from one generator, in the loop's order of calls.

        The draws then depend on the whole batch; use it only to replay results made that
        way (it is how the loop drew before per-run streams).
        """
        return cls(**{role: rng for role in ROLES})

    def align_explore(self, drew: bool, n_agents: int) -> None:
        """Keep each run's exploration stream at one (B, 3) draw per tick.

        The agent draws exploration directions only on ticks where some agent of the batch
        explores; a run's stream would then depend on the other runs. With per-run streams
        the loop calls this after every decision, and a tick without a draw consumes the same
        (B, 3) draw unused. Shared streams are left as they are.
        """
        if not drew and isinstance(self.explore, RunStreams):
            self.explore.standard_normal((n_agents, 3))

    def explore_draws(self) -> int:
        """How many exploration draws were made so far (-1 for a plain generator)."""
        return self.explore.draws if isinstance(self.explore, RunStreams) else -1
