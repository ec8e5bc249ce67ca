"""An API reference in Markdown, built from the packages' ``__all__`` and docstrings.

``python -m analysis api --out DIR`` writes one page per public module and an index. A
*public module* is one of :mod:`ephemeral`, :mod:`dynamics`, :mod:`analysis` or a module
below them whose dotted name has no part starting with ``_`` and that defines ``__all__``;
the names of its ``__all__`` are its public names. Each page holds the module docstring,
then per name (sorted) its kind, its signature (:func:`inspect.signature`, for classes that
of the constructor) and the first paragraph of its docstring. Output is deterministic: the
same code gives the same bytes (memory addresses in default values are removed).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
import types
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from analysis.engine.io import OutputDir, output_dir

__all__ = [
    "PACKAGES",
    "ApiEntry",
    "api_entries",
    "first_paragraph",
    "module_page",
    "public_modules",
    "signature_text",
    "write_api",
]

#: The top-level packages the reference covers.
PACKAGES = ("ephemeral", "dynamics", "analysis")

_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")


@dataclass(frozen=True)
class ApiEntry:
    """One public name of a module.

    Attributes
    ----------
    name : str
        The name as listed in the module's ``__all__``.
    kind : str
        ``"class"``, ``"function"``, ``"module"`` or ``"data"``.
    signature : str or None
        :func:`signature_text` of the object; None for data, modules and objects without one.
    summary : str
        First paragraph of the object's own docstring ("" when it has none; data gets none).
    """

    name: str
    kind: str
    signature: str | None
    summary: str


def public_modules(packages: Iterable[str] = PACKAGES) -> list[str]:
    """Dotted names of the public modules (see the module docstring), sorted.

    Raises
    ------
    ImportError
        A package or module cannot be imported.
    """
    names: set[str] = set()
    for pkg in packages:
        root = importlib.import_module(pkg)
        candidates = [pkg]
        if hasattr(root, "__path__"):
            candidates += [m.name for m in pkgutil.walk_packages(root.__path__, f"{pkg}.")]
        for name in candidates:
            if any(part.startswith("_") for part in name.split(".")):
                continue
            if hasattr(importlib.import_module(name), "__all__"):
                names.add(name)
    return sorted(names)


def first_paragraph(doc: str | None) -> str:
    """The first paragraph of a docstring (cleaned, lines joined by spaces); "" for None."""
    if not doc:
        return ""
    text = inspect.cleandoc(doc).strip()
    return " ".join(text.split("\n\n", 1)[0].split())


def signature_text(obj: Any) -> str | None:
    """``str(inspect.signature(obj))`` without memory addresses; None when there is none."""
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return None
    return _ADDRESS.sub("", str(sig))


def _kind(obj: Any) -> str:
    if isinstance(obj, types.ModuleType):
        return "module"
    if inspect.isclass(obj):
        return "class"
    if callable(obj):
        return "function"
    return "data"


def api_entries(module: types.ModuleType) -> list[ApiEntry]:
    """The :class:`ApiEntry` of every name of ``module.__all__``, sorted by name."""
    entries = []
    for name in sorted(module.__all__):
        obj = getattr(module, name)
        kind = _kind(obj)
        callable_kind = kind in ("class", "function")
        own_doc = obj.__doc__ if kind != "data" else None
        entries.append(ApiEntry(
            name=name,
            kind=kind,
            signature=signature_text(obj) if callable_kind else None,
            summary=first_paragraph(own_doc),
        ))
    return entries


def module_page(name: str) -> str:
    """The Markdown page of the module ``name``."""
    module = importlib.import_module(name)
    lines = [f"# `{name}`", "", (inspect.getdoc(module) or "(no module docstring)").strip(), "",
             "## Public names", ""]
    for entry in api_entries(module):
        lines.append(f"### `{entry.name}` ({entry.kind})")
        lines.append("")
        if entry.kind == "module":
            lines.append(f"See [`{module.__name__}.{entry.name}`]"
                         f"({getattr(module, entry.name).__name__}.md).")
            lines.append("")
        if entry.signature is not None:
            lines += ["```python", f"{entry.name}{entry.signature}", "```", ""]
        if entry.summary:
            lines += [entry.summary, ""]
    return "\n".join(lines).rstrip() + "\n"


def _index(modules: list[str]) -> str:
    lines = ["# API reference", "",
             "One page per public module (a module with `__all__` and no `_` in its dotted "
             "name), generated by `python -m analysis api` from the docstrings.", ""]
    for pkg in PACKAGES:
        mine = [m for m in modules if m == pkg or m.startswith(f"{pkg}.")]
        if not mine:
            continue
        lines += [f"## `{pkg}`", ""]
        for m in mine:
            summary = first_paragraph(importlib.import_module(m).__doc__)
            lines.append(f"- [`{m}`]({m}.md): {summary}" if summary else f"- [`{m}`]({m}.md)")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def write_api(
    out: str | Path | OutputDir, *, force: bool = False, packages: Iterable[str] = PACKAGES
) -> list[Path]:
    """Write ``index.md`` and one ``<module>.md`` per public module into ``out``.

    All pages are built in memory first, then written through one
    :meth:`~analysis.engine.io.OutputDir.staging` folder, so a failure or an interrupt
    leaves the folder's previous pages as they were.

    Parameters
    ----------
    out : str, Path or OutputDir
        The output folder (``--out``).
    force : bool
        Overwrite files at the pages' paths that this toolkit did not write.
    packages : iterable of str
        Top-level packages to document (default :data:`PACKAGES`).

    Returns
    -------
    list of Path
        The written pages, index first, then the modules in sorted order.

    Raises
    ------
    OutputConflictError
        A page's path holds a file this toolkit did not write (and ``force`` is False).
    """
    modules = public_modules(packages)
    pages = {"index.md": _index(modules)}
    pages.update({f"{m}.md": module_page(m) for m in modules})
    target = output_dir(out, command="api", force=force, planned=list(pages))
    with target.staging() as stage:
        for rel, text in pages.items():
            (stage / rel).write_text(text, encoding="utf-8")
    return [target.path(rel) for rel in pages]
