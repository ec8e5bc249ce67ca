"""Numbers in the notes, read from the results files that hold them.

A note (``papers/*.md``, the top ``README.md``) quotes a measured figure as a markdown
reference link whose target is a results file and a key inside it::

    the EKF reaches a median radius_ok of [0.699][ekf] ...

    [ekf]: figures/predictors/study.json#cells/predictor=ekf,sigma=0.1/radius_ok_fraction_median

Rendered, the number is a link to its source; in the raw markdown the prose stays readable and
the sources are listed at the end of the note. :func:`render_text` rewrites the text of every
such link from its source, so a note never holds a figure its file does not;
``python -m analysis notes`` lists the notes whose numbers differ from their sources and
``--write`` renders them in place. ``tests/analysis/report/test_notes.py`` fails when a
committed note is out of date or a reference does not resolve.

Only links whose target is a ``.json``, ``.jsonl``, ``.csv``, ``.toml`` or ``.py`` file with a
``#key`` are number references; every other link is left alone (a ``.toml`` file, such as a
shipped scenario, is how a note quotes a parameter from the file that sets it). The file is
relative to the note's folder. A target holds no space: a key that has one writes it ``%20``
(the key is URL-decoded).

Cited constants
---------------
A number that is not a result (a parameter of the seed, a datasheet figure, a shipped
default) is cited from the code that declares it, with its source in that declaration's
docstring: the target is the module's file and the key a path of attribute names, e.g.
``[1.35][chi]`` with ``[chi]: ../ephemeral/decision/costs.py#CostWeights/chi_sep``. The module
is imported (it must be the file named, so a note is checked against its own checkout); on a
dataclass, a field's name gives its default, so a default is quoted from its one
declaration; an integer indexes a tuple (``AUTHORS/chi_sep/0``). Such a number is counted
as quoted, like a result; the rendered link opens the declaration.

The key
-------
A path of segments separated by ``/``, read from the file's content (a CSV file is its list of
rows, each a dict of column -> value, numbers parsed; a ``.jsonl`` file its list of lines):

``name``
    the value of a mapping's key (``summary``, ``radius_ok_fraction``);
``3``
    a list's item by index;
``k=v,k2=v2``
    the one item of a list of mappings whose fields match (numbers compare as numbers; a
    match that is not unique is an error);
``?k=v,k2>v2``
    every item that matches (``=``, ``!=``, ``<``, ``<=``, ``>``, ``>=``): a list;
``*``
    every item of a list (or value of a mapping): a list, to which the next segments apply
    item by item;
``min``, ``max``, ``mean``, ``median``, ``sum``, ``len``
    on a list, its reduction (a mapping with that key is read as a key).

Generated blocks
----------------
``<!-- table: NAME -->`` ... ``<!-- end table -->`` is rewritten from :data:`TABLES` (the tables
of :mod:`analysis.report.note_tables`, read from results files). The block ``numbers`` is the
note's own count (:func:`number_counts`): how many numbers it quotes from results files and
how many plain decimal numbers it still holds.

The format
----------
The definition's optional title is a format: a Python format spec (``".3f"``, ``"+.2f"``,
``"d"``), optionally after a scale (``"*100 .0f"`` for a share written in per cent). Without
a title the link's current text sets it: as many decimals as it shows, a ``+`` if it has one.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib
import json
import math
import re
import statistics
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import unquote

__all__ = [
    "TABLES",
    "NoteReference",
    "NoteReferenceError",
    "check_notes",
    "code_constant",
    "note_files",
    "number_counts",
    "references",
    "register_table",
    "render_text",
    "resolve",
]

_SOURCE_SUFFIXES = (".json", ".jsonl", ".csv", ".toml", ".py")
#: ``[label]: target "title"`` at the start of a line (CommonMark link reference definition).
_DEFINITION = re.compile(
    r'^ {0,3}\[(?P<label>[^\]]+)\]:[ \t]+(?P<target>\S+)(?:[ \t]+"(?P<title>[^"]*)")?[ \t]*$',
    re.MULTILINE,
)
#: A line that starts like a definition of a number reference (to check that it is one).
_LOOSE_DEFINITION = re.compile(
    r"^ {0,3}\[[^\]]+\]:[ \t]+\S*\.(?:json|jsonl|csv|toml|py)#.*$", re.MULTILINE
)
#: ``[text][label]`` (a full reference link) or ``[text](target "title")`` (an inline link).
_LINK = re.compile(
    r"\[(?P<text>[^\[\]\n]*)\]"
    r'(?:\[(?P<label>[^\[\]\n]+)\]|\((?P<target>[^()\s]+)(?:[ \t]+"(?P<title>[^"]*)")?\))'
)
_NUMBER_TEXT = re.compile(r"^(?P<sign>[+-]?)\d+(?:\.(?P<decimals>\d+))?$")
_REDUCERS: dict[str, Callable[[list[float]], float]] = {
    "min": min, "max": max, "sum": sum, "len": len,
    "mean": statistics.fmean, "median": statistics.median,
}  # fmt: skip
_OPS: tuple[tuple[str, Callable[[Any, Any], bool]], ...] = (
    ("!=", lambda a, b: not _equal(a, b)),
    (">=", lambda a, b: _number(a) >= _number(b)),
    ("<=", lambda a, b: _number(a) <= _number(b)),
    ("=", lambda a, b: _equal(a, b)),
    (">", lambda a, b: _number(a) > _number(b)),
    ("<", lambda a, b: _number(a) < _number(b)),
)
#: Generated blocks: ``<!-- table: NAME -->`` ... ``<!-- end table -->``, NAME a key of
#: :data:`TABLES` (filled by :mod:`analysis.report.note_tables`).
_BLOCK = re.compile(
    r"(?P<open><!-- table: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(?P<close><!-- end table -->)",
    re.DOTALL,
)
#: name -> function(folder of the note) -> the block's markdown lines.
TABLES: dict[str, Callable[[Path], list[str]]] = {}
_TableFn = Callable[[Path], list[str]]


def register_table(name: str) -> Callable[[_TableFn], _TableFn]:
    """Register a function ``fn(folder) -> lines`` as the generated table ``name`` of
    :data:`TABLES` (the modules of tables use it; they import nothing else of the report)."""

    def register(fn: _TableFn) -> _TableFn:
        TABLES[name] = fn
        return fn

    return register


#: The block that counts the note's numbers (filled from the note itself, not from a file).
NUMBERS_BLOCK = "numbers"
#: A decimal number in prose (``0.699``, ``12.5``); not part of a version or a name.
_DECIMAL = re.compile(r"(?<![\w.])\d+\.\d+(?!\w|\.\d)")
_FENCE = re.compile(r"^```.*?^```", re.MULTILINE | re.DOTALL)
_CODE_SPAN = re.compile(r"`[^`\n]*`")


class NoteReferenceError(ValueError):
    """A number reference of a note that does not resolve (file, key or format)."""


@dataclass(frozen=True)
class NoteReference:
    """One number reference of a note.

    Attributes
    ----------
    text : str
        The link's text as written (the number shown).
    source : str
        The results file, relative to the note's folder.
    key : str
        The key inside it (see the module docstring).
    fmt : str or None
        The definition's format, or None (taken from ``text``).
    line : int
        1-based line of the link in the note.
    """

    text: str
    source: str
    key: str
    fmt: str | None
    line: int


def _is_source(target: str) -> bool:
    path, sep, _ = target.partition("#")
    return bool(sep) and path.endswith(_SOURCE_SUFFIXES)


def _definitions(text: str) -> dict[str, tuple[str, str | None]]:
    return {m["label"].lower(): (m["target"], m["title"]) for m in _DEFINITION.finditer(text)}


def references(text: str) -> list[tuple[re.Match[str], NoteReference]]:
    """Every number reference of a note's text, with the match of its link text."""
    defs = _definitions(text)
    out = []
    for m in _LINK.finditer(text):
        if m["label"] is not None:
            if m["label"].lower() not in defs:
                continue
            target, title = defs[m["label"].lower()]
        else:
            target, title = m["target"], m["title"]
        if not _is_source(target):
            continue
        source, _, key = target.partition("#")
        key = unquote(key)
        line = text.count("\n", 0, m.start()) + 1
        out.append((m, NoteReference(m["text"], source, key, title, line)))
    return out


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise NoteReferenceError(f"{value!r} is not a number")
    return float(value)


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return str(a).lower() == str(b).lower()
    if isinstance(a, int | float) and isinstance(b, int | float):
        return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=1e-12)
    return str(a) == str(b)


def _parse(text: str) -> Any:
    """A CSV cell or a key's value: int, float, bool or the string itself."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def _conditions(segment: str) -> list[tuple[str, Callable[[Any, Any], bool], Any]]:
    out = []
    for part in segment.split(","):
        for sym, op in _OPS:
            name, found, value = part.partition(sym)
            if found:
                out.append((name, op, _parse(value)))
                break
        else:
            raise NoteReferenceError(f"selector part {part!r} has no comparison")
    return out


def _matches(item: Any, conds: list[tuple[str, Callable[[Any, Any], bool], Any]]) -> bool:
    if not isinstance(item, Mapping):
        return False
    return all(name in item and op(item[name], value) for name, op, value in conds)


def _step(value: Any, segment: str) -> Any:
    """One segment applied to one value (not a mapped list)."""
    if isinstance(value, Mapping):
        if segment in value:
            return value[segment]
        if not any(sym in segment for sym, _ in _OPS):
            raise NoteReferenceError(f"no key {segment!r} (keys: {', '.join(map(str, value))})")
    if isinstance(value, list):
        if re.fullmatch(r"-?\d+", segment):
            try:
                return value[int(segment)]
            except IndexError:
                raise NoteReferenceError(f"index {segment} outside {len(value)} items") from None
        found = [v for v in value if _matches(v, _conditions(segment))]
        if len(found) != 1:
            raise NoteReferenceError(f"selector {segment!r} matches {len(found)} items, not one")
        return found[0]
    raise NoteReferenceError(f"cannot apply {segment!r} to {type(value).__name__}")


def resolve(data: Any, key: str) -> Any:
    """The value at ``key`` in ``data`` (see the module docstring for the key's segments).

    Examples
    --------
    >>> rows = [{"n": 5, "r": 0.9}, {"n": 9, "r": 0.7}, {"n": 15, "r": 0.2}]
    >>> resolve({"rows": rows}, "rows/n=9/r"), resolve({"rows": rows}, "rows/*/r/min")
    (0.7, 0.2)
    >>> resolve({"rows": rows}, "rows/?n>5/len")
    2
    """
    value, mapped = data, False
    for segment in (s for s in key.split("/") if s):
        keyed = (
            mapped and bool(value) and all(isinstance(v, Mapping) and segment in v for v in value)
        )
        if mapped and not keyed:
            if segment == "len":
                value, mapped = len(value), False
                continue
            if segment in _REDUCERS:
                try:
                    value = _REDUCERS[segment]([_number(v) for v in value])
                except (ValueError, statistics.StatisticsError) as exc:
                    raise NoteReferenceError(f"{segment} of {value!r}: {exc}") from None
                mapped = False
                continue
            if segment == "*":
                value = [w for v in value for w in (v.values() if isinstance(v, Mapping) else v)]
                continue
            if segment.startswith("?"):
                conds = _conditions(segment[1:])
                value = [v for v in value if _matches(v, conds)]
                continue
        if mapped:
            value = [_step(v, segment) for v in value]
            continue
        if segment == "*":
            value, mapped = list(value.values() if isinstance(value, Mapping) else value), True
        elif segment.startswith("?"):
            if not isinstance(value, list):
                raise NoteReferenceError(f"filter {segment!r} on a {type(value).__name__}")
            conds = _conditions(segment[1:])
            value, mapped = [v for v in value if _matches(v, conds)], True
        else:
            value = _step(value, segment)
    if mapped:
        raise NoteReferenceError(f"key {key!r} ends on a list; end it with a reduction")
    return value


def _module_of(path: Path) -> str:
    """The dotted name of the module at ``path`` (its package folders hold ``__init__.py``)."""
    parts = [path.stem]
    folder = path.parent
    while (folder / "__init__.py").is_file():
        parts.insert(0, folder.name)
        folder = folder.parent
    return ".".join(parts)


def code_constant(path: Path, key: str) -> Any:
    """The value at ``key`` (attribute names separated by ``/``) of the module at ``path``.

    A field name on a dataclass gives the field's default (or its default factory's value);
    on a tuple or list an integer segment is an index, on a mapping a segment is a key.

    Raises
    ------
    NoteReferenceError
        No such file, a module imported from another file (another checkout), or a name that
        is not there.

    Examples
    --------
    >>> import ephemeral.decision.costs as costs
    >>> code_constant(Path(costs.__file__), "CostWeights/chi_sep")
    1.35
    """
    if not path.is_file():
        raise NoteReferenceError(f"no source file {path}")
    name = _module_of(path.resolve())
    try:
        value: Any = importlib.import_module(name)
    except ImportError as exc:
        raise NoteReferenceError(f"cannot import {name}: {exc}") from None
    if Path(value.__file__ or "").resolve() != path.resolve():
        raise NoteReferenceError(f"{name} imports from {value.__file__}, not {path}")
    for segment in (s for s in key.split("/") if s):
        is_record = isinstance(value, type) and dataclasses.is_dataclass(value)
        fields = {f.name: f for f in dataclasses.fields(value)} if is_record else {}
        if segment in fields:
            f = fields[segment]
            if f.default is not dataclasses.MISSING:
                value = f.default
            elif f.default_factory is not dataclasses.MISSING:
                value = f.default_factory()
            else:
                raise NoteReferenceError(f"field {segment!r} of {value.__name__} has no default")
        elif hasattr(value, segment):
            value = getattr(value, segment)
        elif isinstance(value, list | tuple) and re.fullmatch(r"-?\d+", segment):
            try:
                value = value[int(segment)]
            except IndexError:
                raise NoteReferenceError(f"index {segment} outside {len(value)} items") from None
        elif isinstance(value, Mapping) and segment in value:
            value = value[segment]
        else:
            raise NoteReferenceError(f"{name}: no name {segment!r} on {value!r}")
    return value


def _load(path: Path, cache: dict[Path, Any]) -> Any:
    if path not in cache:
        if not path.is_file():
            raise NoteReferenceError(f"no results file {path}")
        text = path.read_text(encoding="utf-8")
        if path.suffix == ".csv":
            cache[path] = [{k: _parse(v) for k, v in row.items()}
                           for row in csv.DictReader(text.splitlines())]  # fmt: skip
        elif path.suffix == ".jsonl":
            cache[path] = [json.loads(line) for line in text.splitlines() if line.strip()]
        elif path.suffix == ".toml":
            cache[path] = tomllib.loads(text)
        else:
            cache[path] = json.loads(text)
    return cache[path]


def format_value(value: Any, fmt: str | None, text: str) -> str:
    """``value`` written as ``fmt``, or as the number ``text`` shows it (decimals, sign).

    Examples
    --------
    >>> format_value(0.69912, None, "0.7"), format_value(-0.0171, None, "+0.02")
    ('0.7', '-0.02')
    >>> format_value(0.83, "*100 .0f", "")
    '83'
    """
    scale = 1.0
    if fmt is not None and fmt.startswith("*"):
        factor, _, fmt = fmt[1:].partition(" ")
        scale = float(factor)
    if isinstance(value, str) and fmt is None:
        return value
    number = _number(value) * scale
    if fmt is None:
        m = _NUMBER_TEXT.match(text.strip())
        if m is None:
            raise NoteReferenceError(f"link text {text!r} is not a number; give a format")
        decimals = len(m["decimals"] or "")
        fmt = f"{'+' if m['sign'] == '+' else ''}.{decimals}f"
    if fmt.endswith("d"):
        if not float(number).is_integer():
            raise NoteReferenceError(f"{number!r} is not an integer (format {fmt!r})")
        return format(int(number), fmt)
    try:
        return format(number, fmt)
    except ValueError as exc:
        raise NoteReferenceError(f"bad format {fmt!r}: {exc}") from None


def render_text(text: str, folder: Path) -> str:
    """``text`` (a note in ``folder``) with every number reference and generated table filled
    from its source.

    Raises
    ------
    NoteReferenceError
        A reference whose file, key or format does not resolve, or an unknown table; the
        message names the line.
    """
    for m in _LOOSE_DEFINITION.finditer(text):
        if not _DEFINITION.fullmatch(m[0]):
            line = text.count("\n", 0, m.start()) + 1
            raise NoteReferenceError(f"line {line}: {m[0]!r} is no definition (a space in the "
                                     "target?)")  # fmt: skip
    cache: dict[Path, Any] = {}
    parts: list[str] = []
    last = 0
    for m, ref in references(text):
        try:
            if ref.source.endswith(".py"):
                value = code_constant(folder / ref.source, ref.key)
            else:
                value = resolve(_load(folder / ref.source, cache), ref.key)
            shown = format_value(value, ref.fmt, ref.text)
        except NoteReferenceError as exc:
            where = f"line {ref.line}: [{ref.text}] {ref.source}#{ref.key}"
            raise NoteReferenceError(f"{where}: {exc}") from None
        start, end = m.span("text")
        parts += [text[last:start], shown]
        last = end
    parts.append(text[last:])
    return _render_tables("".join(parts), folder)


def number_counts(text: str) -> tuple[int, int]:
    """How many numbers of a note come from results files, and how many are plain.

    Quoted: the number references (:func:`references`) and the decimal numbers of the
    generated tables. Plain: every other decimal number of the prose (``0.699``, not ``6``),
    outside code (fenced blocks and code spans) and the link definitions. The ``numbers``
    block itself is not counted.

    Examples
    --------
    >>> note = "[0.70](f.json#a) and 0.25 m, `0.5` in code.\\n\\n"
    >>> number_counts(note + "<!-- table: t -->\\n| 1.5 | 2.5 |\\n<!-- end table -->\\n")
    (3, 1)
    """
    refs = references(text)
    quoted = len(refs)
    spans = [m.span("text") for m, _ in refs]
    spans += [m.span() for m in _DEFINITION.finditer(text)]
    spans += [m.span() for m in _FENCE.finditer(text)]
    spans += [m.span() for m in _CODE_SPAN.finditer(text)]
    for m in _BLOCK.finditer(text):
        spans.append(m.span())
        if m["name"] != NUMBERS_BLOCK:
            quoted += len(_DECIMAL.findall(_CODE_SPAN.sub(" ", m["body"])))
    chars = list(text)
    for start, end in spans:
        chars[start:end] = " " * (end - start)
    return quoted, len(_DECIMAL.findall("".join(chars)))


def _numbers_line(text: str) -> str:
    quoted, plain = number_counts(text)
    return (f"Numbers in this note: {quoted} quoted from results files (a link to the file and "
            f"key, or a generated table; `python -m analysis notes` checks them), {plain} plain "
            "decimal numbers not yet linked to a results file.")  # fmt: skip


def _render_tables(text: str, folder: Path) -> str:
    def fill(m: re.Match[str]) -> str:
        name = m["name"]
        if name == NUMBERS_BLOCK:
            return m[0]
        if name not in TABLES:
            known = ", ".join(TABLES)
            raise NoteReferenceError(f"unknown generated table {name!r} (known: {known})")
        body = "\n".join(TABLES[name](folder))
        return f"{m['open']}{body}\n{m['close']}"

    if "<!-- table:" in text:
        importlib.import_module("analysis.report.note_tables")  # registers the tables

    text = _BLOCK.sub(fill, text)

    def count(m: re.Match[str]) -> str:
        if m["name"] != NUMBERS_BLOCK:
            return m[0]
        return f"{m['open']}{_numbers_line(text)}\n{m['close']}"

    return _BLOCK.sub(count, text)


def note_files(root: Path) -> list[Path]:
    """The notes whose numbers are checked: ``README.md`` and every ``papers/*.md``."""
    return [root / "README.md", *sorted((root / "papers").glob("*.md"))]


def check_notes(paths: Iterable[Path]) -> dict[Path, str]:
    """Notes that are not up to date: path -> the rendered text (or the error)."""
    stale: dict[Path, str] = {}
    for path in paths:
        text = path.read_text(encoding="utf-8")
        try:
            rendered = render_text(text, path.parent)
        except NoteReferenceError as exc:
            stale[path] = f"error: {exc}"
            continue
        if rendered != text:
            stale[path] = rendered
    return stale
