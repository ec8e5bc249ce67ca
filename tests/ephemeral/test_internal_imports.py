"""No module takes another module's private name: what several modules share has an internal
home (a ``_``-module such as ``ephemeral/estimator/_kernels.py`` or ``dynamics/_kernels.py``)
whose names are public.

A private name (``_name``, not a dunder) may be used only in the module that defines it. A
private *module* (``from ephemeral.decision import _select_kernel``) is an internal home and may
be imported within the toolkit; its own private names may not.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("ephemeral", "dynamics", "analysis")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _known_modules() -> set[str]:
    return {_module_name(p) for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_imports(source: str, module: str, is_package: bool, known: set[str]) -> list[str]:
    """Every use in ``source`` of another project module's private name, as ``"line: text"``.

    Two forms: ``from M import _name`` where ``M._name`` is not a module, and ``m._name``
    where ``m`` is bound to a project module ``M`` by an import of this file (``"m._name of
    M"``).
    """
    tree = ast.parse(source)
    found: list[str] = []
    aliases: dict[str, str] = {}  # local name -> project module it is bound to
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in PACKAGES:
                    aliases[a.asname or a.name.split(".")[0]] = (
                        a.name if a.asname else a.name.split(".")[0]
                    )
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = module.split(".") if is_package else module.split(".")[:-1]
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            if base.split(".")[0] not in PACKAGES:
                continue
            for a in node.names:
                target = f"{base}.{a.name}"
                if target in known:
                    aliases[a.asname or a.name] = target
                elif _is_private(a.name) and base != module:
                    found.append(f"{node.lineno}: from {base} import {a.name}")
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in aliases
            and _is_private(node.attr)
            and f"{aliases[node.value.id]}.{node.attr}" not in known
            and aliases[node.value.id] != module
        ):
            found.append(f"{node.lineno}: {node.value.id}.{node.attr} of {aliases[node.value.id]}")
    return sorted(found)


def _scan(package: str, known: set[str]) -> dict[str, list[str]]:
    out = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        name = _module_name(path)
        hits = private_imports(path.read_text(encoding="utf-8"), name,
                               path.name == "__init__.py", known)
        if hits:
            out[name] = hits
    return out


def test_no_module_of_the_toolkit_takes_another_modules_private_name() -> None:
    assert _scan("ephemeral", _known_modules()) == {}


def test_no_module_of_the_vehicle_model_takes_another_modules_private_name() -> None:
    """The model's pre-checked cores are shared through ``dynamics/_kernels.py``."""
    assert _scan("dynamics", _known_modules()) == {}


def test_no_study_or_model_takes_a_private_name_of_the_toolkit() -> None:
    known = _known_modules()
    outside = {**_scan("analysis", known), **_scan("dynamics", known)}
    into_ephemeral = {m: [h for h in hits if " ephemeral" in h] for m, hits in outside.items()}
    assert {m: h for m, h in into_ephemeral.items() if h} == {}


def test_the_scan_finds_each_form_and_allows_internal_modules() -> None:
    """The checker itself, on hand-written sources (a checker that finds nothing passes all)."""
    known = {"ephemeral", "ephemeral.decision", "ephemeral.decision.costs",
             "ephemeral.decision._kernels", "ephemeral.estimator", "ephemeral.estimator.predict"}
    source = (
        "from ephemeral.decision.costs import CostModel, _barrier\n"
        "from ephemeral.decision import _kernels, costs\n"
        "import ephemeral.estimator.predict as pr\n"
        "from . import _helper\n"
        "x = costs._mask(1) + _kernels.sum_channels(2) + pr._candidates + costs.__name__\n"
        "y = _kernels._hidden\n"
    )
    hits = private_imports(source, "ephemeral.decision.candidates", False, known)
    assert sorted(hits) == [
        "1: from ephemeral.decision.costs import _barrier",
        "4: from ephemeral.decision import _helper",
        "5: costs._mask of ephemeral.decision.costs",
        "5: pr._candidates of ephemeral.estimator.predict",
        "6: _kernels._hidden of ephemeral.decision._kernels",
    ]
    # the same names inside the module that defines them are its own
    own = "from ephemeral.decision.costs import _barrier\n"
    assert private_imports(own, "ephemeral.decision.costs", False, known) == []
