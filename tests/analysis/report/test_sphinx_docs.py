"""The documentation website (``python -m analysis api --out DIR --html``)."""

from __future__ import annotations

import importlib
import types
from pathlib import Path

import pytest

from analysis.report import sphinx_docs
from analysis.report.api_docs import public_modules

sphinx = pytest.importorskip("sphinx")


def _toy_package(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pkg = tmp_path / "toypkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text(
        '"""Toy."""\nfrom toypkg.sub.core import f\nfrom toypkg import _impl\n'
        'g = _impl.g\n__all__ = ["f", "g"]\n')
    (pkg / "_impl.py").write_text('def g():\n    """G."""\n')
    (pkg / "sub" / "__init__.py").write_text(
        '"""Sub."""\nfrom toypkg._impl import g\nfrom toypkg.sub.core import f\n'
        '__all__ = ["f", "g"]\n')
    (pkg / "sub" / "core.py").write_text(
        '"""Core."""\ndef f():\n    """F."""\nh = f\n__all__ = ["f", "h"]\n')
    monkeypatch.syspath_prepend(str(tmp_path))


def test_each_object_has_one_home_the_most_specific_public_module(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _toy_package(tmp_path, monkeypatch)
    mods = ["toypkg", "toypkg.sub", "toypkg.sub.core"]
    home = sphinx_docs.homes(mods)
    # f is defined in toypkg.sub.core: documented there, linked from the others
    assert {home[(m, "f")].module for m in mods} == {"toypkg.sub.core"}
    # g is defined in a private module: its most specific public exporter is its home
    assert home[("toypkg", "g")].module == home[("toypkg.sub", "g")].module == "toypkg.sub"
    # a second name of f in its own module points at f's entry
    assert home[("toypkg.sub.core", "h")] == sphinx_docs.Home("toypkg.sub.core", "f", "function")
    page = sphinx_docs._module_page("toypkg.sub.core", home)
    assert page.count(".. autofunction::") == 1
    assert "``h``: another name of :py:func:`toypkg.sub.core.f`" in page
    assert ".. autofunction::" not in sphinx_docs._module_page("toypkg", home)


def test_bars_are_escaped_outside_backticks_only() -> None:
    lines = ["|x - p| <= r", "``a|b`` and :math:`|v|`", "| a line block", "+---+---+"]
    sphinx_docs.escape_bars(None, "function", "f", None, None, lines)
    assert lines == ["\\|x - p\\| <= r", "``a|b`` and :math:`|v|`", "| a line block",
                     "+---+---+"]


def test_type_aliases_are_data_not_functions() -> None:
    from ephemeral.predictors.base import FloatArray

    assert sphinx_docs._kind(FloatArray) == "data"
    assert sphinx_docs._is_alias(FloatArray)
    assert sphinx_docs._kind(len) == "function"


def test_a_readme_without_the_sections_is_a_clear_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(sphinx_docs, "_readme", lambda: "# Title\n\n## Other\n\ntext\n")
    with pytest.raises(sphinx_docs.DocsBuildError, match="no '## Quick start' section"):
        sphinx_docs.sphinx_sources()


def test_a_warning_fails_the_build_and_leaves_the_folder_as_it_was(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = sphinx_docs.sphinx_sources

    def broken(packages: object = None) -> dict[str, str]:
        pages = {k: v for k, v in real(["dynamics"]).items()
                 if not k.startswith("api/") and k != "dynamics.md"}
        pages["index.md"] = "# Broken\n\n```{toctree}\nno-such-page\n```\n"
        return pages

    monkeypatch.setattr(sphinx_docs, "sphinx_sources", broken)
    out = tmp_path / "docs"
    with pytest.raises(sphinx_docs.DocsBuildError, match="no-such-page"):
        sphinx_docs.write_site(out)
    assert not (out / "html").exists() and not (out / "sphinx").exists()


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from analysis.cli import main

    out = tmp_path_factory.mktemp("site")
    assert main(["api", "--out", str(out), "--html"]) == 0
    return out


@pytest.mark.slow
def test_every_public_function_and_class_has_an_entry_in_the_built_site(site: Path) -> None:
    from sphinx.util.inventory import InventoryFile

    with (site / "html" / "objects.inv").open("rb") as fh:
        inventory = InventoryFile.load(fh, "", lambda base, uri: uri)
    documented = set(inventory.get("py:function", {})) | set(inventory.get("py:class", {}))
    documented |= set(inventory.get("py:method", {}))
    modules = public_modules()
    missing = []
    for home in set(sphinx_docs.homes(modules).values()):
        if home.kind in ("class", "function"):
            if f"{home.module}.{home.name}" not in documented:
                missing.append(f"{home.module}.{home.name}")
    assert not missing, f"{len(missing)} public names without an entry, e.g. {missing[:5]}"
    assert set(inventory.get("py:module", {})) >= set(modules)


@pytest.mark.slow
def test_the_site_has_the_guide_pages_and_renders_the_examples(site: Path) -> None:
    html = site / "html"
    for page in ("index", "getting-started", "equations", "examples", "ephemeral",
                 "dynamics", "analysis"):
        assert (html / f"{page}.html").is_file(), page
    examples = (html / "examples.html").read_text(encoding="utf-8")
    from analysis import examples as ex

    for path in Path(ex.__file__).parent.glob("[!_]*.py"):
        mod: types.ModuleType = importlib.import_module(f"analysis.examples.{path.stem}")
        assert path.stem in examples and mod.__doc__ is not None
    equations = (html / "equations.html").read_text(encoding="utf-8")
    assert "ephemeral.estimator.predict" in equations
