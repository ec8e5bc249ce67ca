"""Tests of ephemeral.records.field_docs: a parameter record's fields read from its docstring."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from ephemeral.records import field_docs


@dataclass(frozen=True)
class _Record:
    """A record.

    Parameters
    ----------
    ignored : int
        Not an attribute.

    Attributes
    ----------
    a, b : float
        Two lengths, m,
        each >= 0.
    mode : {"x", "y"}
        Which one.

    Raises
    ------
    ValueError
        Never.
    """

    need: int
    a: float = 1.0
    b: float = 2.0
    mode: str = "x"
    items: tuple[int, ...] = field(default_factory=lambda: (1, 2))


def test_field_docs_reads_the_attributes_section_only() -> None:
    docs = field_docs(_Record)
    assert list(docs) == ["need", "a", "b", "mode", "items"]
    assert (docs["a"].kind, docs["a"].text, docs["a"].default) == (
        "float", "Two lengths, m, each >= 0.", 1.0,
    )  # fmt: skip
    assert docs["b"].text == docs["a"].text and docs["b"].default == 2.0
    assert (docs["mode"].kind, docs["mode"].text) == ('{"x", "y"}', "Which one.")
    assert docs["need"].default == "(required)" and docs["need"].text == ""
    assert docs["items"].default == (1, 2) and docs["items"].text == ""
    assert "ignored" not in docs


def test_field_docs_needs_a_dataclass() -> None:
    with pytest.raises(TypeError, match="dataclass"):
        field_docs(int)
