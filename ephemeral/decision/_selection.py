"""Internal: the back end of the selection (Eqs. 28-30) from checked arrays, by either
implementation. Not part of the API.

:func:`ephemeral.decision.select` and :func:`ephemeral.decision.select_linear` check their
arguments and call :func:`dispatch`; so does the pre-checked fast path of the agent's tick
(:mod:`ephemeral.decision._fastpath`). The names are public within the toolkit and may change
without notice; no module imports another module's ``_name``
(``tests/ephemeral/test_internal_imports.py``). Arrays live in the agent's odometry frame with
the shapes of :func:`ephemeral.decision.select`.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ephemeral.choices import Backend, check_choice
from ephemeral.decision import _select_kernel
from ephemeral.decision._kernels import sum_channels
from ephemeral.decision.costs import (
    CostModel,
    aerial_target,
    calm,
    cohesion,
    elevation,
    floor,
    ground_target,
    obstacle,
    separation,
)
from ephemeral.errors import as_float_array, check_shape

if TYPE_CHECKING:
    from ephemeral.decision.candidates import ChannelLayout

__all__ = [
    "EMPTY_CHANGE",
    "EMPTY_GRADIENT",
    "INF_CHANGE",
    "check_veto",
    "checked_altitude",
    "dispatch",
    "kernel_params",
    "last_argmin",
    "linear_change_checked",
    "select_numba",
    "select_numpy",
    "use_numba_for",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


def last_argmin(values: FloatArray) -> IntArray:
    """Index of the last minimum along axis 1 (the seed's tie rule)."""
    n = values.shape[1]
    return np.asarray(n - 1 - np.argmin(values[:, ::-1], axis=1), dtype=np.intp)


def linear_change_checked(q: FloatArray, g: FloatArray) -> FloatArray:
    """:func:`~ephemeral.decision.linear_change` of checked arrays: (C, 3) candidates, m, and a
    (B, 3, K) gradient; (B, C, K), m, computed as ``(q_c0 g_0k + q_c1 g_1k) + q_c2 g_2k``."""
    qb = q[None, :, :, None]
    gb = g[:, None, :, :]
    with np.errstate(invalid="ignore"):  # 0 * inf: NaN, rejected by select as infinite input
        out = (qb[:, :, 0] * gb[:, :, 0] + qb[:, :, 1] * gb[:, :, 1]) + qb[:, :, 2] * gb[:, :, 2]
    return np.asarray(out, dtype=np.float64)


def use_numba_for(backend: Backend) -> bool:
    """Whether ``backend`` runs the compiled kernel; checks the name and that numba is there."""
    check_choice("backend", backend, Backend)
    if backend == "numba" and not _select_kernel.NUMBA_AVAILABLE:
        raise ImportError("backend='numba' needs numba, which is not installed")
    return backend == "numba" or (backend == "auto" and _select_kernel.NUMBA_AVAILABLE)


def checked_altitude(model: CostModel, z: ArrayLike | None, b: int) -> FloatArray | None:
    """The altitude z (B,), m, checked, for a cost that reads it (a ground target or the floor
    term); None for one that does not."""
    if not model.uses_altitude:
        return None
    if z is None:
        why = "" if model.needs_altitude else " for the floor term (w_floor > 0)"
        raise ValueError(f"case {model.case} needs the altitude z of every agent{why}")
    zv = as_float_array("z", z)
    check_shape("z", zv, (b,))
    if not np.isfinite(zv).all():
        raise ValueError("z must be finite")
    return zv


def check_veto(veto_distance: float | None) -> None:
    """Reject a veto distance that is not None or a finite number >= 0 (m)."""
    if veto_distance is not None and (not np.isfinite(veto_distance) or veto_distance < 0.0):
        raise ValueError(f"veto_distance must be a finite number >= 0, got {veto_distance}")


def dispatch(
    model: CostModel,
    layout: ChannelLayout,
    q: FloatArray,
    change: FloatArray | None,
    grad: FloatArray | None,
    r: FloatArray,
    mask: BoolArray,
    zv: FloatArray | None,
    veto_distance: float | None,
    use_numba: bool,
) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """The selection from checked arrays (``change`` or ``grad`` given), by either backend.

    Returns the fields of :class:`~ephemeral.decision.Selection` in order: index (B,), move
    (B, 3), cost (B,), predicted (B, K).
    """
    rows = np.arange(r.shape[0])
    if use_numba:
        index, cost = select_numba(model, layout, q, change, grad, r, mask, zv, veto_distance)
        if change is not None:
            picked = change[rows, index]
        else:
            assert grad is not None
            qi = q[index][:, :, None]  # (B, 3, 1), same order as linear_change
            picked = (qi[:, 0] * grad[:, 0] + qi[:, 1] * grad[:, 1]) + qi[:, 2] * grad[:, 2]
    else:
        if change is None:
            assert grad is not None
            change = linear_change_checked(q, grad)
        index, cost = select_numpy(model, layout, q, change, r, mask, zv, veto_distance)
        picked = change[rows, index]
    picked = np.where(np.isnan(picked), 0.0, picked)
    return index, q[index].copy(), cost, np.asarray(r + picked, dtype=np.float64)


INF_CHANGE = "d_change must be finite or NaN, found infinite entries"
EMPTY_CHANGE = np.zeros((0, 0, 0))
EMPTY_GRADIENT = np.zeros((0, 3, 0))


def select_numpy(
    model: CostModel,
    layout: ChannelLayout,
    q: FloatArray,
    change: FloatArray,
    r: FloatArray,
    mask: BoolArray,
    zv: FloatArray | None,
    veto_distance: float | None,
) -> tuple[IntArray, FloatArray]:
    """Index and cost (B,) of :func:`select` from (B, C, K) array expressions.

    The order of operations is the one of :func:`ephemeral.decision._select_kernel.select_py`.
    """
    finite_change = bool(np.isfinite(change).all())
    if not finite_change and np.isinf(change).any():
        raise ValueError(INF_CHANGE)
    k = layout.n_channels
    h = layout.n_neighbours
    n_t = layout.n_targets
    w = model.weights
    known = np.isfinite(r)
    if not finite_change:
        change = np.where(np.isnan(change), 0.0, change)

    def d_hat(lo: int, hi: int) -> FloatArray:
        # predicted ranges of channels lo:hi, (B, C, hi - lo), contiguous (Eqs. 29-30)
        return np.asarray(r[:, None, lo:hi] + change[:, :, lo:hi], dtype=np.float64)

    d_nb = d_hat(0, h)
    nb_mask = (mask & known[:, :h])[:, None, :]
    cost = cohesion(d_nb, nb_mask, w) + separation(d_nb, nb_mask, w)
    z_hat: FloatArray | None = None
    if zv is not None:
        z_hat = zv[:, None] + model.z_sign * q[None, :, 2]
        if model.needs_altitude:
            cost += elevation(z_hat, w)
    if n_t:
        l_hat = d_hat(h, h + n_t)
        t_known = known[:, None, h : h + n_t]
        l_safe = np.where(t_known, l_hat, 0.0)
        if z_hat is not None and model.needs_altitude:
            target = ground_target(l_safe, z_hat[:, :, None], w)
        else:
            target = aerial_target(l_safe, w)
        cost += sum_channels(np.where(t_known, target, 0.0))
    if model.use_calm:
        cost += calm(q, w)[None, :]
    if model.use_obstacles and layout.n_obstacles:
        d_ob = d_hat(h + n_t, k)
        cost += obstacle(d_ob, w, mask=np.broadcast_to(known[:, None, h + n_t :], d_ob.shape))
    if z_hat is not None and model.uses_floor:
        cost += floor(z_hat, w)

    rows = np.arange(r.shape[0])
    if veto_distance is None:
        index = last_argmin(cost)
    else:
        nearest = np.where(nb_mask, d_nb, np.inf).min(axis=-1, initial=np.inf)
        vetoed = nearest < veto_distance
        index = last_argmin(np.where(vetoed, np.inf, cost))
        all_vetoed = vetoed.all(axis=1)
        if all_vetoed.any():
            fallback = last_argmin(-nearest)
            index = np.where(all_vetoed, fallback, index)
        cost = np.where(vetoed, np.inf, cost)
    return index, np.asarray(cost[rows, index], dtype=np.float64)


@lru_cache(maxsize=64)
def kernel_params(model: CostModel, has_z: bool, veto_distance: float | None) -> FloatArray:
    """The kernel's parameter vector (order ``_select_kernel.PARAM_INDEX``); read-only."""
    w = model.weights
    x0, floor_value, floor_slope = w.floor_constants
    values = {
        "w_coh": w.w_coh, "w_sep": w.w_sep, "w_tar": w.w_tar, "w_elev": w.w_elev,
        "w_obs": w.w_obs, "sep_offset": w.sep_offset, "r_obs": w.r_obs, "r_drone": w.r_drone,
        "zeta_elev": w.zeta_elev, "x0": x0, "floor_value": floor_value,
        "floor_slope": floor_slope, "ramp": float(w.separation_floor == "ramp"),
        "z_sign": model.z_sign, "has_z": float(has_z),
        "ground": float(model.needs_altitude), "use_obs": float(model.use_obstacles),
        "veto": 0.0 if veto_distance is None else float(veto_distance),
        "has_veto": float(veto_distance is not None),
        "w_floor": w.w_floor, "z_floor": w.z_floor, "use_floor": float(model.uses_floor),
    }  # fmt: skip
    wp = np.empty(len(_select_kernel.PARAM_INDEX))
    for name, i in _select_kernel.PARAM_INDEX.items():
        wp[i] = values[name]
    wp.flags.writeable = False
    return wp


def select_numba(
    model: CostModel,
    layout: ChannelLayout,
    q: FloatArray,
    change: FloatArray | None,
    grad: FloatArray | None,
    r: FloatArray,
    mask: BoolArray,
    zv: FloatArray | None,
    veto_distance: float | None,
) -> tuple[IntArray, FloatArray]:
    """Index and cost (B,) of :func:`select` from the compiled kernel."""
    w = model.weights
    wp = kernel_params(model, zv is not None, veto_distance)
    b = r.shape[0]
    calm_c = calm(q, w) if model.use_calm else np.zeros(q.shape[0])
    index = np.empty(b, dtype=np.intp)
    cost = np.empty(b)
    status = _select_kernel.get_kernel()(
        np.ascontiguousarray(q),
        EMPTY_CHANGE if change is None else np.ascontiguousarray(change),
        EMPTY_GRADIENT if grad is None else np.ascontiguousarray(grad),
        grad is not None,
        np.ascontiguousarray(r),
        np.ascontiguousarray(mask),
        np.ascontiguousarray(np.zeros(b) if zv is None else zv),
        np.ascontiguousarray(calm_c, dtype=np.float64),
        layout.n_neighbours,
        layout.n_targets,
        wp,
        index,
        cost,
    )
    if status != 0:
        raise ValueError(INF_CHANGE)
    return index, cost
