"""Channels that change source: :func:`ephemeral.estimator.forget_channels`.

The property: forgetting a channel when it starts to carry another neighbour leaves the
estimator exactly where an estimator would be that never heard the previous neighbour on that
channel (the channel missing, NaN, until the change). That twin is computed independently by
:func:`observe` alone, so every per-channel field after the change (P column, window weights,
variance, snapshot range, least-squares sums) is checked against it, on both backends.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ephemeral.errors import ShapeError
from ephemeral.estimator import EstimatorParams, forget_channels, init_state, observe
from ephemeral.estimator._observe_kernel import NUMBA_AVAILABLE

B, K = 3, 4
PER_CHANNEL = ("P", "w_start", "w_end", "w_var", "d0", "ref", "acc_n", "acc_s", "acc_s2",
               "acc_y", "acc_sy")  # fmt: skip
BACKENDS = ["numpy", "numba"] if NUMBA_AVAILABLE else ["numpy"]


def _flight(seed: int, n_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Own moves (T, B, 3) and ranges of two sources per channel (T, B, K) each, m."""
    rng = np.random.default_rng(seed)
    du = rng.normal(0.0, 0.12, (n_steps, B, 3))
    own = np.cumsum(du, axis=0)
    src_a = rng.uniform(-6, 6, (B, K, 3))
    src_b = rng.uniform(-6, 6, (B, K, 3))
    r_a = np.linalg.norm(own[:, :, None, :] - src_a[None], axis=-1)
    r_b = np.linalg.norm(own[:, :, None, :] - src_b[None], axis=-1)
    return du, r_a, r_b, own


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
@given(
    seed=st.integers(0, 2**16),
    change_at=st.integers(1, 40),
    mask_bits=st.integers(1, 2 ** (B * K) - 1),
    slope=st.sampled_from(["difference", "lsq", "lsq-index"]),
    replacement=st.sampled_from(["paper", "weighted", "pair", "fresh"]),
)
def test_forgetting_equals_never_having_heard_the_old_source(
    backend: str, seed: int, change_at: int, mask_bits: int, slope: str, replacement: str
) -> None:
    n_steps = 60
    du, r_a, r_b, _ = _flight(seed, n_steps)
    changed = ((mask_bits >> np.arange(B * K)) & 1).astype(bool).reshape(B, K)
    params = EstimatorParams(s_thr=0.3, t_thr=2.0, slope=slope, replacement=replacement)
    forgetting, twin = init_state(B, K), init_state(B, K)
    for i in range(n_steps):
        t = 0.1 * i
        after = i >= change_at
        if i == change_at:
            forgetting = forget_channels(forgetting, changed)
        heard = np.where(changed, r_b[i], r_a[i]) if after else r_a[i]
        missing = heard if after else np.where(changed, np.nan, r_a[i])
        forgetting, w1 = observe(forgetting, params, t, heard, du[i], backend=backend)
        twin, w2 = observe(twin, params, t, missing, du[i], backend=backend)
        assert np.array_equal(w1, w2)
        if after:
            for name in PER_CHANNEL:
                a, b = getattr(forgetting, name), getattr(twin, name)
                sel = changed[:, None, :] if a.ndim == 3 else changed
                sel = np.broadcast_to(sel, a.shape)
                np.testing.assert_array_equal(a[sel], b[sel], err_msg=f"{name} at step {i}")
    # the basis itself never depended on the forgotten ranges
    np.testing.assert_array_equal(forgetting.M, twin.M)
    np.testing.assert_array_equal(forgetting.ready, twin.ready)


def test_forget_leaves_other_channels_and_returns_same_state_for_empty_mask() -> None:
    du, r_a, _, _ = _flight(3, 30)
    params = EstimatorParams(s_thr=0.3, t_thr=2.0, slope="lsq")
    s = init_state(B, K)
    for i in range(30):
        s, _ = observe(s, params, 0.1 * i, r_a[i], du[i])
    assert np.isfinite(s.P).any()
    assert forget_channels(s, np.zeros((B, K), dtype=bool)) is s
    mask = np.zeros((B, K), dtype=bool)
    mask[1, 2] = True
    f = forget_channels(s, mask)
    assert np.isnan(f.P[1, :, 2]).all() and np.isnan(f.d0[1, 2]) and f.acc_n[1, 2] == 0.0
    keep = ~np.broadcast_to(mask[:, None, :], s.P.shape)
    np.testing.assert_array_equal(f.P[keep], s.P[keep])
    np.testing.assert_array_equal(f.M, s.M)
    np.testing.assert_array_equal(f.ready, s.ready)


def test_forget_channels_rejects_bad_masks() -> None:
    s = init_state(B, K)
    with pytest.raises(ShapeError):
        forget_channels(s, np.zeros((B, K + 1), dtype=bool))
    with pytest.raises(ValueError, match="boolean"):
        forget_channels(s, np.zeros((B, K)))
