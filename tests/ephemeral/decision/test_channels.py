"""Neighbour channels that change over time: :func:`ephemeral.decision.assign_channels`."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ephemeral.decision import assign_channels
from ephemeral.errors import ShapeError


@st.composite
def _rows(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    """(current, heard) for a few agents out of a flock of up to 12 identities."""
    b = draw(st.integers(1, 4))
    c = draw(st.integers(1, 6))
    m = draw(st.integers(0, c))
    ids = st.lists(st.integers(0, 11), unique=True, max_size=c)
    cur, heard = [], []
    for _ in range(b):
        held = draw(ids)
        slots = held + [-1] * (c - len(held))
        cur.append(draw(st.permutations(slots)))
        now = draw(st.lists(st.integers(0, 11), unique=True, max_size=m))
        heard.append(now + [-1] * (m - len(now)))
    return np.array(cur, dtype=np.intp).reshape(b, c), np.array(heard, dtype=np.intp).reshape(b, m)


@given(_rows())
def test_slots_hold_exactly_the_heard_and_keep_known_neighbours(rows) -> None:
    cur, heard = rows
    slots, changed = assign_channels(cur, heard)
    assert slots.shape == cur.shape
    np.testing.assert_array_equal(changed, slots != cur)
    for i in range(cur.shape[0]):
        now = set(heard[i][heard[i] >= 0].tolist())
        held = slots[i][slots[i] >= 0].tolist()
        assert sorted(held) == sorted(now)  # every heard neighbour in one slot, nothing else
        for s, who in enumerate(cur[i]):
            if who >= 0 and who in now:
                assert slots[i, s] == who  # a neighbour still heard keeps its slot


def test_joining_neighbours_fill_free_slots_in_order_of_preference() -> None:
    slots, changed = assign_channels([[4, -1, 9, -1]], [[8, 9, 2, -1]])
    # 9 stays in slot 2; 8 (nearer) takes the first free slot, 2 the next; 4 left
    assert slots.tolist() == [[8, 2, 9, -1]]
    assert changed.tolist() == [[True, True, False, False]]


def test_bad_input_is_rejected() -> None:
    with pytest.raises(ShapeError):
        assign_channels([[1, 2]], [[1, 2, 3]])  # more heard than slots
    with pytest.raises(ShapeError):
        assign_channels([[1, 2]], [[1], [2]])  # batch sizes differ
    with pytest.raises(ValueError, match="twice"):
        assign_channels([[-1, -1]], [[3, 3]])
    with pytest.raises(ValueError, match="integer"):
        assign_channels([[0.5, -1]], [[1, 2]])
    with pytest.raises(ValueError, match=">= 0 or -1"):
        assign_channels([[-2, -1]], [[1, 2]])
