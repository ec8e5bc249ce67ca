"""The API reference: every public name documented, signatures as inspect gives them."""

from __future__ import annotations

import importlib
import inspect
import re
from pathlib import Path

import pytest

import ephemeral
from analysis.cli import main
from analysis.engine.io import OutputConflictError
from analysis.report import api_docs


@pytest.fixture(scope="module")
def pages(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("api")
    assert main(["api", "--out", str(out)]) == 0
    return out


def _section(page: str, name: str) -> str:
    match = re.search(rf"^### `{re.escape(name)}` \((\w+)\)\n(.*?)(?=^### |\Z)", page, re.M | re.S)
    assert match is not None, f"no section for {name}"
    return match.group(2)


def test_every_public_name_of_ephemeral_is_on_its_page(pages: Path) -> None:
    page = (pages / "ephemeral.md").read_text(encoding="utf-8")
    for name in ephemeral.__all__:
        _section(page, name)
    headed = re.findall(r"^### `([\w]+)`", page, re.M)
    assert headed == sorted(ephemeral.__all__)


def test_a_signature_on_the_page_is_inspect_signature(pages: Path) -> None:
    page = (pages / "ephemeral.md").read_text(encoding="utf-8")
    for name in ("agent_step", "init_agent_state", "make_predictor"):
        body = _section(page, name)
        block = re.search(r"```python\n(.*?)\n```", body, re.S)
        assert block is not None
        assert block.group(1) == name + str(inspect.signature(getattr(ephemeral, name)))


def test_first_paragraph_of_the_docstring_is_on_the_page(pages: Path) -> None:
    page = (pages / "dynamics.rollout.md").read_text(encoding="utf-8")
    from dynamics.rollout import rollout

    doc = rollout.__doc__
    assert doc is not None
    first = " ".join(inspect.cleandoc(doc).split("\n\n")[0].split())
    assert first in _section(page, "rollout")


def test_index_links_every_page_and_every_public_module(pages: Path) -> None:
    index = (pages / "index.md").read_text(encoding="utf-8")
    linked = sorted(re.findall(r"\]\(([\w.]+)\.md\)", index))
    written = sorted(p.stem for p in pages.glob("*.md") if p.name != "index.md")
    assert linked == written
    # independent walk: a module with __all__ and no private part gets a page
    for name in ("ephemeral.estimator.basis", "dynamics.llc", "analysis.engine.io"):
        module = importlib.import_module(name)
        assert hasattr(module, "__all__") and name in written
    assert "ephemeral.estimator._kernels" not in written


def test_same_code_same_pages(pages: Path, tmp_path: Path) -> None:
    api_docs.write_api(tmp_path)
    for page in pages.glob("*.md"):
        assert (tmp_path / page.name).read_bytes() == page.read_bytes(), page.name


def test_signature_text_drops_memory_addresses() -> None:
    sentinel = object()

    def f(x: object = sentinel) -> None:
        del x

    assert " at 0x" in str(inspect.signature(f))
    assert api_docs.signature_text(f) == "(x: 'object' = <object object>) -> 'None'"


def test_a_users_file_at_a_page_path_is_refused(tmp_path: Path) -> None:
    (tmp_path / "index.md").write_text("mine", encoding="utf-8")
    with pytest.raises(OutputConflictError, match="did not write"):
        api_docs.write_api(tmp_path)
    assert (tmp_path / "index.md").read_text(encoding="utf-8") == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["index.md"]
