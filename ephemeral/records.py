"""Parameter records: each field's documentation, read from its class's numpydoc docstring.

The toolkit's parameters are frozen dataclasses, validated in ``__post_init__``, each field
documented once in the class's ``Attributes`` section with its unit. :func:`field_docs` reads
that section back, so that a list of parameters (the predictors' in
:data:`ephemeral.predictors.REGISTRY`, the keys of a scenario file) shows the same name,
default, unit and meaning as the class, without a second copy.

Examples
--------
>>> from ephemeral.estimator import EstimatorParams
>>> doc = field_docs(EstimatorParams)["s_thr"]
>>> doc.default, doc.text.split(":")[0]
(0.35, 'Movement threshold (m), > 0')
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from dataclasses import dataclass
from typing import Any, Final

__all__ = ["FieldDoc", "field_docs"]

_ENTRY: Final = re.compile(r"^(?P<names>[A-Za-z_][\w, ]*?)\s*:\s*(?P<kind>.+)$")
_NO_DEFAULT: Final = "(required)"


@dataclass(frozen=True)
class FieldDoc:
    """One field of a parameter record.

    Attributes
    ----------
    name : str
        The field's name.
    kind : str
        Its type as the docstring states it (with the choices where there are some).
    text : str
        Its meaning, unit and constraint, as one line of prose.
    default : object
        Its default (the string ``"(required)"`` for a field without one).
    """

    name: str
    kind: str
    text: str
    default: Any


def _attribute_lines(doc: str) -> list[str]:
    """The lines of the ``Attributes`` section of a numpydoc docstring (dedented)."""
    lines = inspect.cleandoc(doc).splitlines()
    out: list[str] = []
    inside = False
    for i, line in enumerate(lines):
        underline = i + 1 < len(lines) and set(lines[i + 1].strip()) == {"-"}
        if underline:
            inside = line.strip() == "Attributes"
            continue
        if inside and set(line.strip()) == {"-"}:
            continue
        if inside:
            out.append(line)
    return out


def field_docs(cls: type) -> dict[str, FieldDoc]:
    """The documented fields of the dataclass ``cls``, in field order.

    A numpydoc entry may name several fields (``n_agents, n_channels : int``); a field that
    the docstring does not document gets an empty text.

    Parameters
    ----------
    cls : type
        A dataclass.

    Returns
    -------
    dict
        Field name -> :class:`FieldDoc`.

    Raises
    ------
    TypeError
        If ``cls`` is not a dataclass.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"field_docs needs a dataclass, got {cls!r}")
    texts: dict[str, tuple[str, list[str]]] = {}
    current: list[str] = []
    for line in _attribute_lines(cls.__doc__ or ""):
        m = _ENTRY.match(line) if line and not line.startswith(" ") else None
        if m is not None:
            current = []
            for name in (n.strip() for n in m.group("names").split(",")):
                texts[name] = (m.group("kind").strip(), current)
        elif line.strip():
            current.append(line.strip())
    out: dict[str, FieldDoc] = {}
    for f in dataclasses.fields(cls):
        kind, body = texts.get(f.name, ("", []))
        if f.default is not dataclasses.MISSING:
            default: Any = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = _NO_DEFAULT
        out[f.name] = FieldDoc(f.name, kind, " ".join(body), default)
    return out
