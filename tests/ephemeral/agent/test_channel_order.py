"""The neighbour channel order of the channel layout, which the shield's give-way relies on:
channel c of agent i carries agent ``c + (c >= i)`` (the others by flock index)."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.engine.world import others_index, true_ranges
from ephemeral.decision import ChannelLayout
from ephemeral.shield import gives_way_to


@pytest.mark.parametrize("n", [1, 2, 3, 7])
def test_channel_c_of_agent_i_carries_the_others_in_flock_index_order(n: int) -> None:
    got = ChannelLayout(n - 1).neighbour_index(np.arange(n))
    want = [[j for j in range(n) if j != i] for i in range(n)]  # by hand: the others, sorted
    assert got.tolist() == want
    assert got.shape == (n, n - 1) and got.dtype == np.intp


def test_the_simulation_feeds_the_channels_in_that_order() -> None:
    """The closed loop's ranges (``others_index``, ``true_ranges``): channel c of drone i is
    the distance to drone ``neighbour_index[i, c]``."""
    n = 5
    rng = np.random.default_rng(4)
    pos = rng.normal(size=(1, n, 3))
    layout = ChannelLayout(n - 1)
    assert others_index(n).tolist() == layout.neighbour_index(np.arange(n)).tolist()
    ranges = true_ranges(pos, np.zeros(3), others_index(n))[0]
    carried = layout.neighbour_index(np.arange(n))
    for i in range(n):
        for c in range(n - 1):
            j = carried[i, c]
            assert ranges[i, c] == pytest.approx(np.linalg.norm(pos[0, j] - pos[0, i]), rel=1e-12)


def test_give_way_yields_to_the_channels_of_lower_flock_index() -> None:
    """The shield's ``ahead`` is, channel by channel, "the agent this channel carries has a
    lower flock index" under the documented order."""
    n = 6
    index = np.tile(np.arange(n), 2)  # two flocks, run-major
    carried = ChannelLayout(n - 1).neighbour_index(index)
    np.testing.assert_array_equal(gives_way_to(index, n - 1), carried < index[:, None])
