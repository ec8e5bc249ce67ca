"""The compiled basis inverse (ephemeral.estimator._predict_kernel) against the array form."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ephemeral.estimator import _predict_kernel, init_state
from ephemeral.estimator._fastpath import basis_inverse as _basis_inverse
from ephemeral.estimator._fastpath import basis_inverse_numpy as _basis_inverse_numpy
from ephemeral.estimator.state import EstimatorState

pytest.importorskip("numba")


def _state(M: np.ndarray, ready: np.ndarray) -> EstimatorState:
    """A state whose basis is ``M`` (B, 3, 3) with readiness ``ready`` (B,)."""
    base = init_state(M.shape[0], 1)
    arrays = {name: getattr(base, name) for name in base.__dataclass_fields__}
    arrays.update(M=M, ready=ready)
    return EstimatorState(**arrays)


@given(
    seed=st.integers(0, 2**32 - 1),
    b=st.sampled_from([2, 3, 5, 15, 64, 960]),
    scale=st.floats(-4.0, 4.0),
)
def test_compiled_inverse_has_the_array_forms_bits(seed: int, b: int, scale: float) -> None:
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(b, 3, 3)) * 10.0**scale
    M[rng.random(b) < 0.1] = 0.0  # det exactly 0
    twin = rng.random(b) < 0.1
    M[twin, 2] = M[twin, 0]  # two equal rows: det 0 or a rounding residue
    ready = rng.random(b) < 0.8
    state = _state(M, ready)
    inv, usable = _basis_inverse(state)
    ref_inv, ref_usable = _basis_inverse_numpy(state)
    np.testing.assert_array_equal(usable, ref_usable)
    np.testing.assert_array_equal(inv, ref_inv)  # NaN where unusable, in both


def test_inverse_is_the_inverse() -> None:
    # an independent check of the formula: M M^-1 = I where usable, NaN elsewhere
    rng = np.random.default_rng(4)
    M = rng.normal(size=(50, 3, 3))
    M[7] = 0.0
    ready = np.ones(50, dtype=bool)
    ready[3] = False
    out = np.empty((50, 3, 3))
    usable = np.empty(50, dtype=bool)
    _predict_kernel.get_kernel()(M, ready, out, usable)
    assert usable.tolist() == [i not in (3, 7) for i in range(50)]
    np.testing.assert_allclose(M[usable] @ out[usable], np.broadcast_to(np.eye(3), (48, 3, 3)),
                               atol=1e-9)  # fmt: skip
    assert np.isnan(out[~usable]).all()


def test_one_agent_keeps_the_array_form() -> None:
    # numpy.einsum sums det M in another order for a single matrix: that case is not compiled
    # (about a third of random matrices show the difference, hence several)
    rng = np.random.default_rng(5)
    for _ in range(30):
        state = _state(rng.normal(size=(1, 3, 3)), np.ones(1, dtype=bool))
        for got, want in zip(_basis_inverse(state), _basis_inverse_numpy(state), strict=True):
            np.testing.assert_array_equal(got, want)


def test_pure_python_kernel_is_the_compiled_one() -> None:
    rng = np.random.default_rng(6)
    M = rng.normal(size=(9, 3, 3))
    ready = rng.random(9) < 0.7
    a, ua = np.empty((9, 3, 3)), np.empty(9, dtype=bool)
    b, ub = np.empty((9, 3, 3)), np.empty(9, dtype=bool)
    _predict_kernel.inverse_py(M, ready, a, ua)
    _predict_kernel.get_kernel()(M, ready, b, ub)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ua, ub)
