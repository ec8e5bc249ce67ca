"""One agent's M/P estimator as an object, for interactive use."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.errors import NotReadyError, ShapeError, as_float_array, check_shape
from ephemeral.estimator.explore import exploration_moves, is_ready
from ephemeral.estimator.observe import forget_rows, observe
from ephemeral.estimator.predict import predict, predict_covariance
from ephemeral.estimator.state import EstimatorParams, EstimatorState, init_state

__all__ = ["BasisEstimator"]


class BasisEstimator:
    """One agent's estimator: a batch-of-one :class:`EstimatorState` with a per-agent API.

    Parameters
    ----------
    n_channels : int
        Number of range channels K.
    params : EstimatorParams, optional

    Examples
    --------
    >>> import numpy as np
    >>> est = BasisEstimator(n_channels=2)
    >>> est.observe(0.0, [1.0, 2.0], [0.0, 0.0, 0.0])
    False
    >>> est.ready
    False
    """

    def __init__(self, n_channels: int, params: EstimatorParams | None = None) -> None:
        self.params = EstimatorParams() if params is None else params
        self._state = init_state(1, n_channels)

    @property
    def state(self) -> EstimatorState:
        """The batch-of-one state (immutable)."""
        return self._state

    @property
    def n_channels(self) -> int:
        """Number of range channels K."""
        return self._state.n_channels

    def observe(self, t: float, ranges: ArrayLike, du: ArrayLike) -> bool:
        """Feed one reading; see :func:`observe`. Returns whether a row was written.

        ``ranges`` is (K,) in m (NaN = missing), ``du`` (3,) in m (odometry frame). Raises
        before changing anything on bad input.
        """
        t_arr = as_float_array("t", t)
        check_shape("t", t_arr, ())
        r = as_float_array("ranges", ranges)
        check_shape("ranges", r, (self.n_channels,))
        d = as_float_array("du", du)
        check_shape("du", d, (3,))
        new_state, written = observe(self._state, self.params, t_arr, r[None], d[None])
        self._state = new_state
        return bool(written[0])

    def forget(self) -> None:
        """Drop all rows, the snapshot and the window sums; see :func:`forget_rows`."""
        self._state = forget_rows(self._state, np.ones(1, dtype=np.bool_))

    @property
    def ready(self) -> bool:
        """Whether M is an accepted basis (exactly when :meth:`exploration_action` is None)."""
        return bool(is_ready(self._state, self.params)[0])

    def exploration_action(self, rng: np.random.Generator) -> NDArray[np.float64] | None:
        """Exploration move (3,) in m (Eqs. 6-9), or None when ready. State is unchanged.

        Each call draws a new move: it takes a fresh standard-normal draw from ``rng``, so
        with fewer than two rows (Eqs. 6-7: a random direction) two calls give two different
        moves, and the estimator keeps no record of the move it handed out. Calling it on
        every tick and flying a fraction of each answer makes the agent wander without ever
        covering one move, and a row is written late or not at all.

        To fly one move over several ticks, hold it: call once, keep the vector, feed its
        increments (``du``) on each tick until :meth:`observe` returns True (a row was
        written), then call again for the next move. A row is written once the displacement
        since the window's start exceeds ``params.s_thr`` (strictly) within ``params.t_thr``
        seconds (Sec. 2.1 step 3). Hence, with the defaults (``w_expl = s_thr = 0.35`` m,
        ``t_thr = 0.5`` s): keep flying in the move's direction a little past its length, and
        faster than ``s_thr / t_thr`` (0.7 m/s), else the window times out and nothing is
        written. :func:`ephemeral.agent.agent_step` holds its exploration move itself.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of the random direction; one (1, 3) standard-normal draw per call.

        Returns
        -------
        ndarray, shape (3,), or None
            A move of length ``params.w_expl`` (m, odometry frame); None when :attr:`ready`.

        Examples
        --------
        Hold each move, a quarter of it per 17 Hz tick, until a row is written:

        >>> import numpy as np
        >>> est, rng = BasisEstimator(n_channels=1), np.random.default_rng(0)
        >>> source, p, t, ticks = np.array([3.0, 0.0, 0.0]), np.zeros(3), 0.0, 0
        >>> est.observe(t, [3.0], np.zeros(3))
        False
        >>> while not est.ready:
        ...     move = est.exploration_action(rng)  # one draw per move, not per tick
        ...     written = False
        ...     while not written:
        ...         du = 0.25 * move
        ...         p, t, ticks = p + du, t + 1 / 17, ticks + 1
        ...         written = est.observe(t, [float(np.linalg.norm(source - p))], du)
        >>> est.ready, ticks
        (True, 15)
        """
        q = exploration_moves(self._state, self.params, rng)[0]
        return None if bool(np.isnan(q).any()) else q

    def _require_ready(self) -> None:
        if not self.ready:
            raise NotReadyError("M is not yet an accepted basis; explore first")

    def predict(self, U: ArrayLike) -> NDArray[np.float64]:
        """Range changes (..., K) in m for displacements U (..., 3) (Eq. 11).

        Raises
        ------
        NotReadyError
            If the basis is not ready.
        """
        self._require_ready()
        u_arr = as_float_array("U", U)
        if u_arr.ndim < 1 or u_arr.shape[-1] != 3:
            raise ShapeError(f"U must have shape (..., 3), found {u_arr.shape}")
        flat = u_arr.reshape(-1, 3)
        out = predict(self._state, flat)[0]
        return np.asarray(out.reshape(*u_arr.shape[:-1], self.n_channels), dtype=np.float64)

    def predict_ranges(self, U: ArrayLike, ranges: ArrayLike) -> NDArray[np.float64]:
        """Predicted ranges (..., K) in m after moving by U (..., 3) (Eqs. 12-13)."""
        r = as_float_array("ranges", ranges)
        check_shape("ranges", r, (self.n_channels,))
        return np.asarray(r + self.predict(U), dtype=np.float64)

    def predict_covariance(
        self, U: ArrayLike, sigma_range: float, sigma_disp: float = 0.0
    ) -> NDArray[np.float64]:
        """Variance (..., K) in m^2 of :meth:`predict`; see :func:`predict_covariance`."""
        self._require_ready()
        u_arr = as_float_array("U", U)
        if u_arr.ndim < 1 or u_arr.shape[-1] != 3:
            raise ShapeError(f"U must have shape (..., 3), found {u_arr.shape}")
        flat = u_arr.reshape(-1, 3)
        out = predict_covariance(self._state, flat, sigma_range, sigma_disp)[0]
        return np.asarray(out.reshape(*u_arr.shape[:-1], self.n_channels), dtype=np.float64)

    @property
    def M(self) -> NDArray[np.float64]:
        """(3, 3) read-only view: rows are unit displacements (zeros where empty)."""
        return np.asarray(self._state.M[0], dtype=np.float64)

    @property
    def P(self) -> NDArray[np.float64]:
        """(3, K) read-only view: range change per metre along each row (NaN where empty)."""
        return np.asarray(self._state.P[0], dtype=np.float64)

    @property
    def filled(self) -> NDArray[np.bool_]:
        """(3,) read-only: which rows are filled."""
        out = np.asarray(self._state.filled[0], dtype=np.bool_)
        out.flags.writeable = False
        return out
