"""The API documentation as a website: Sphinx pages built from the numpydoc docstrings.

``python -m analysis api --out DIR --html`` writes, beside the Markdown reference of
:mod:`analysis.report.api_docs`, a Sphinx source tree (``DIR/sphinx``) and builds it with
warnings as errors into ``DIR/html`` (open ``DIR/html/index.html``). The site has

- a getting-started page: the README's Quick start and library sections;
- the equation map of the seed (each equation and the function that implements it);
- the examples of :mod:`analysis.examples`, each with its source;
- one page per package (:mod:`ephemeral`, :mod:`dynamics`, :mod:`analysis`) listing its
  public modules, and one page per public module (the modules of
  :func:`analysis.report.api_docs.public_modules`).

Each public name is documented once, on the page of its *home*: the public module that
defines it, or, when it is defined in a private module, the most specific public module that
exports it. Every other module that exports the name links to that home. The docstrings'
examples are doctests that the test suite runs (``pytest --doctest-modules``); the site shows
them as written.

Sphinx, numpydoc and myst-parser come with the ``docs`` extra (``pip install -e ".[docs]"``;
the ``dev`` extra includes them). Building needs a source checkout: the equation map lives in
``papers/README.md``.
"""

from __future__ import annotations

import importlib
import inspect
import re
import tempfile
import types
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from analysis.engine.io import OutputDir, output_dir
from analysis.report.api_docs import PACKAGES, public_modules

__all__ = [
    "DocsBuildError",
    "Home",
    "build_html",
    "escape_bars",
    "homes",
    "sphinx_sources",
    "write_site",
]

#: The repository root of a source checkout (the equation map and the examples live there).
_ROOT = Path(__file__).resolve().parents[2]
_DIST = "ephemeral-flocking"
_SECTIONS = ("Quick start", "Library example", "Testing your own predictor or policy")


class DocsBuildError(RuntimeError):
    """The documentation cannot be built: Sphinx is missing, a source file is missing, or
    Sphinx reported a warning (warnings are errors); the message says which."""


@dataclass(frozen=True)
class Home:
    """Where one public object is documented.

    Attributes
    ----------
    module : str
        The dotted name of the public module whose page documents the object.
    name : str
        The object's name in that module.
    kind : str
        ``"class"``, ``"function"``, ``"data"`` or ``"module"``.
    """

    module: str
    name: str
    kind: str


def _kind(obj: Any) -> str:
    """A type alias (``FloatArray``) is data, though it can be called."""
    if isinstance(obj, types.ModuleType):
        return "module"
    if inspect.isclass(obj):
        return "class"
    if inspect.isroutine(obj):
        return "function"
    return "data"


def homes(modules: Iterable[str]) -> dict[tuple[str, str], Home]:
    """The :class:`Home` of every public name, keyed by (exporting module, name).

    Parameters
    ----------
    modules : iterable of str
        Dotted names of the public modules (each has ``__all__``).

    Returns
    -------
    dict
        ``(module, name) -> Home`` for every name of every module's ``__all__``. Objects
        that are not classes, functions or modules (constants) are homed where they are
        exported, since identity says nothing about where a number was defined.
    """
    mods = {m: importlib.import_module(m) for m in modules}
    exporters: dict[int, list[tuple[str, str]]] = {}
    for m, mod in mods.items():
        for name in dict.fromkeys(mod.__all__):
            obj = getattr(mod, name)
            if _kind(obj) in ("class", "function"):
                exporters.setdefault(id(obj), []).append((m, name))
    out: dict[tuple[str, str], Home] = {}
    for m, mod in mods.items():
        for name in dict.fromkeys(mod.__all__):
            obj = getattr(mod, name)
            kind = _kind(obj)
            if kind not in ("class", "function"):
                out[(m, name)] = Home(m, name, kind)
                continue
            cands = exporters[id(obj)]
            defined = [c for c in cands if c[0] == getattr(obj, "__module__", None)]
            best = defined[0] if defined else max(cands, key=lambda c: (c[0].count("."), c[0]))
            out[(m, name)] = Home(best[0], best[1], kind)
    return out


def _section(markdown: str, title: str) -> str:
    """The level-2 section ``## title`` of a Markdown text (without its heading)."""
    match = re.search(rf"^## {re.escape(title)}\s*$(.*?)(?=^## |\Z)", markdown, re.S | re.M)
    if match is None:
        raise DocsBuildError(f"the README has no '## {title}' section")
    return match.group(1).strip()


def _readme() -> str:
    path = _ROOT / "README.md"
    if path.is_file():
        return path.read_text(encoding="utf-8")
    description = metadata.metadata(_DIST).json.get("description")
    if not description:
        raise DocsBuildError("no README.md beside the packages and none in the package metadata")
    return str(description)


def _getting_started() -> str:
    readme = _readme()
    parts = ["# Getting started", ""]
    for title in _SECTIONS:
        parts += [f"## {title}", "", _section(readme, title), ""]
    return "\n".join(parts)


def _equations() -> str:
    path = _ROOT / "papers" / "README.md"
    if not path.is_file():
        raise DocsBuildError(f"the equation map needs a source checkout: {path} is missing")
    body = _section(path.read_text(encoding="utf-8"), "Equation map")
    return "# Equation map\n\n" + body + "\n"


def _example_files() -> list[Path]:
    from analysis import examples

    return sorted(Path(examples.__file__).parent.glob("[!_]*.py"))


def _examples() -> str:
    lines = ["# Examples", "",
             "Each example runs as `python -m analysis.examples.<name>` (the test suite runs "
             "them all).", ""]
    for path in _example_files():
        mod = importlib.import_module(f"analysis.examples.{path.stem}")
        lines += [f"## `{path.stem}`", "", inspect.getdoc(mod) or "", "",
                  f"```{{literalinclude}} examples/{path.name}", ":language: python", "```", ""]
    return "\n".join(lines)


def _package_page(pkg: str, modules: list[str]) -> str:
    mine = [m for m in modules if m == pkg or m.startswith(f"{pkg}.")]
    lines = [f"# `{pkg}`", "", "```{toctree}", ":maxdepth: 1", ""]
    lines += [f"api/{m}" for m in mine]
    lines += ["```", ""]
    return "\n".join(lines)


_TICKED = re.compile(r"(`+)(?:.+?)\1")


def _escape_line(line: str) -> str:
    if line.lstrip().startswith(("| ", "+-", "+=")) or line.strip() == "|":
        return line  # a line block or a grid table: the bars are markup
    out, last = [], 0
    for match in _TICKED.finditer(line):
        out.append(line[last:match.start()].replace("|", "\\|"))
        out.append(match.group(0))
        last = match.end()
    out.append(line[last:].replace("|", "\\|"))
    return "".join(out)


def escape_bars(app: Any, what: str, name: str, obj: Any, options: Any,
                lines: list[str]) -> None:
    """Sphinx hook: read a bar outside backticks as a bar, not a substitution.

    The docstrings write absolute values and norms as ``|x - p|``; reStructuredText reads
    ``|...|`` as a substitution reference. Bars inside literals and roles (between
    backticks) and the lines of line blocks and grid tables are left as they are.
    ``lines`` is edited in place (the ``autodoc-process-docstring`` protocol).

    Examples
    --------
    >>> lines = ["the norm |x - p| and ``|q|``"]
    >>> escape_bars(None, "function", "f", None, None, lines)
    >>> lines[0]
    'the norm \\\\|x - p\\\\| and ``|q|``'
    """
    del app, what, name, obj, options
    lines[:] = [_escape_line(line) for line in lines]


_DIRECTIVE = {"class": "autoclass", "function": "autofunction", "data": "autodata"}


def _is_alias(value: Any) -> bool:
    """A type alias: a subscripted generic (``NDArray[np.float64]``, ``Literal[...]``)."""
    return isinstance(value, types.GenericAlias) or type(value).__module__ == "typing"


def _alias_block(module: str, name: str, value: Any) -> list[str]:
    """A ``py:data`` entry for a type alias, with its ``#:`` comment (autodoc would document
    the aliased class instead)."""
    try:
        from sphinx.pycode import ModuleAnalyzer

        docs = ModuleAnalyzer.for_module(module).find_attr_docs()
        comment = list(docs.get(("", name), []))
    except Exception:  # no source to read: the entry is shown without its comment
        comment = []
    shown = re.sub(r"\s+", " ", repr(value)).replace("`", "'")
    lines = [f".. py:data:: {module}.{name}", "", f"   Type alias: ``{shown}``.", ""]
    lines += [f"   {line}" for line in comment if line.strip()]
    return [*lines, ""]


def _module_page(name: str, home_of: Mapping[tuple[str, str], Home]) -> str:
    module = importlib.import_module(name)
    title = f"``{name}``"
    lines = [title, "=" * len(title), "", f".. automodule:: {name}", "   :no-members:", ""]
    own: list[Home] = []
    elsewhere: list[tuple[str, Home]] = []
    for entry in sorted(set(module.__all__)):
        home = home_of[(name, entry)]
        if home.module == name and home.kind != "module" and home not in own:
            own.append(home)
        elif home.module == name and home.kind != "module":
            elsewhere.append((entry, home))  # a second name of the same object
        else:
            elsewhere.append((entry, home))
    for home in own:
        value = getattr(module, home.name)
        if home.kind == "data" and _is_alias(value):
            lines += _alias_block(name, home.name, value)
            continue
        lines += [f".. {_DIRECTIVE[home.kind]}:: {name}.{home.name}"]
        if home.kind == "class":
            lines += ["   :members:"]
        lines += [""]
    if elsewhere:
        lines += ["Also exported here", "-" * 18, ""]
        for entry, home in elsewhere:
            if home.kind == "module":
                target = getattr(module, entry).__name__
                lines += [f"- ``{entry}``: the module :py:mod:`{target}`"]
            else:
                role = "class" if home.kind == "class" else "func"
                how = "another name of" if home.module == name else ""
                lines += [f"- ``{entry}``: {how} :py:{role}:`{home.module}.{home.name}`"]
        lines += [""]
    return "\n".join(lines)


_CONF = '''\
# Sphinx configuration, written by `python -m analysis api --html` (do not edit).
project = "ephemeral-flocking"
release = {version!r}
extensions = ["sphinx.ext.autodoc", "numpydoc", "myst_parser"]
source_suffix = {{".rst": "restructuredtext", ".md": "markdown"}}
myst_heading_anchors = 3
autodoc_member_order = "bysource"
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = True
numpydoc_xref_param_type = False
suppress_warnings = ["myst.xref_missing"]
html_theme = "alabaster"
html_title = "ephemeral-flocking " + release
exclude_patterns = ["_build"]


def setup(app):
    from analysis.report.sphinx_docs import escape_bars

    app.connect("autodoc-process-docstring", escape_bars, priority=400)
'''

_INDEX = """\
# ephemeral-flocking {version}

Range-only drone flocking by ephemeral environment learning: the estimator, the Crazyflie
model, the closed-loop simulation and the analysis commands. Every page below is built from
the packages' docstrings.

```{{toctree}}
:maxdepth: 2

getting-started
equations
examples
ephemeral
dynamics
analysis
```
"""


def sphinx_sources(packages: Iterable[str] = PACKAGES) -> dict[str, str]:
    """The Sphinx source tree of the site, as ``relative path -> text``.

    Raises
    ------
    DocsBuildError
        A page's source (the README's sections, the equation map) is missing.
    ImportError
        A package or module cannot be imported.
    """
    import ephemeral

    pages = {
        "conf.py": _CONF.format(version=ephemeral.__version__),
        "index.md": _INDEX.format(version=ephemeral.__version__),
        "getting-started.md": _getting_started(),
        "equations.md": _equations(),
        "examples.md": _examples(),
    }
    pkgs = list(packages)
    modules = public_modules(pkgs)
    home_of = homes(modules)
    for path in _example_files():
        pages[f"examples/{path.name}"] = path.read_text(encoding="utf-8")
    for pkg in pkgs:
        pages[f"{pkg}.md"] = _package_page(pkg, modules)
    for m in modules:
        pages[f"api/{m}.rst"] = _module_page(m, home_of)
    return pages


def build_html(source: Path, html: Path) -> None:
    """Build the site from ``source`` into ``html`` with Sphinx, warnings as errors.

    Raises
    ------
    DocsBuildError
        Sphinx is not installed, or the build reported a warning or an error (the message
        holds Sphinx's first lines of complaint).
    """
    try:
        from sphinx.cmd.build import build_main
    except ImportError as exc:
        raise DocsBuildError(
            "building the site needs Sphinx: pip install -e \".[docs]\"") from exc
    with tempfile.TemporaryDirectory(prefix="sphinx-") as scratch:
        log = Path(scratch) / "warnings.log"
        code = build_main(["-W", "--keep-going", "-q", "-b", "html", "-w", str(log),
                           "-d", str(Path(scratch) / "doctrees"), str(source), str(html)])
        text = log.read_text(encoding="utf-8") if log.is_file() else ""
    if code != 0:
        head = "\n".join(text.strip().splitlines()[:20])
        raise DocsBuildError(f"the documentation build failed (Sphinx code {code}):\n{head}")


def write_site(
    out: str | Path | OutputDir, *, force: bool = False, packages: Iterable[str] = PACKAGES
) -> Path:
    """Write the Sphinx sources into ``out/sphinx`` and build the site into ``out/html``.

    Both are built in a staging folder and moved into place only when the build succeeded
    (warnings are errors), so a failed build leaves ``out`` as it was.

    Parameters
    ----------
    out : str, Path or OutputDir
        The output folder (``--out``).
    force : bool
        Overwrite files at the sources' paths that this toolkit did not write.
    packages : iterable of str
        Top-level packages to document (default :data:`~analysis.report.api_docs.PACKAGES`).

    Returns
    -------
    Path
        The site's ``index.html``.

    Raises
    ------
    DocsBuildError
        See :func:`build_html` and :func:`sphinx_sources`.
    OutputConflictError
        A source's path holds a file this toolkit did not write (and ``force`` is False).
    """
    pages = sphinx_sources(packages)
    target = output_dir(out, command="api", force=force,
                        planned=[f"sphinx/{rel}" for rel in pages] + ["html/index.html"])
    with target.staging() as stage:
        for rel, text in pages.items():
            path = stage / "sphinx" / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
        build_html(stage / "sphinx", stage / "html")
    return target.path("html/index.html")
