"""The package layout: data flows one way (``analysis`` -> ``dynamics`` -> ``ephemeral``; the
method knows nothing of quadrotors or simulation) and no import cycle, at any depth."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("ephemeral", "dynamics", "analysis")


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(path: Path, name: str, known: set[str]) -> set[str]:
    """Project modules imported by ``path`` at run time (anywhere in the file)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            skip.update(id(n) for b in node.body for n in ast.walk(b))
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] in PACKAGES)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".") if is_pkg else name.split(".")[:-1]
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            if base.split(".")[0] not in PACKAGES:
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                out.add(sub if sub in known else base)
    out.discard(name)
    return {m for m in out if m in known}


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {name: _imports(path, name, known) for name, path in mods.items()}


def test_data_flows_one_way() -> None:
    graph = _graph()
    for mod, deps in graph.items():
        top = mod.split(".")[0]
        tops = {d.split(".")[0] for d in deps}
        if top == "ephemeral":
            assert tops <= {"ephemeral"}, (mod, deps)
        if top == "dynamics":  # the physical world may use ephemeral's error helpers
            assert "analysis" not in tops, (mod, deps)


def test_no_import_cycles() -> None:
    graph = _graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert cycles == [], f"import cycles: {cycles}"


def test_the_graph_sees_real_imports() -> None:
    """The checker itself: it finds edges that exist (a checker that finds none passes all)."""
    graph = _graph()
    assert "ephemeral.estimator.state" in graph["ephemeral.estimator.observe"]
    assert "analysis.engine.loop" in graph["analysis.studies.reproduce"]
    assert "ephemeral.decision._select_kernel" in graph["ephemeral.decision._selection"]


def _functions() -> list[tuple[str, ast.FunctionDef | ast.AsyncFunctionDef]]:
    out = []
    for name, path in sorted(_modules().items()):
        if name.rsplit(".", 1)[-1].endswith("_kernel"):
            continue  # numba kernels: one compiled pass each, long by design
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if node.name.endswith("_py"):  # a kernel's Python source, compiled by numba
                    continue
                out.append((f"{name}.{node.name}", node))
    return out


def _code_lines(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Lines of the body after the docstring (numpydoc docstrings are long by design)."""
    body = node.body
    first = body[0]
    has_doc = (
        isinstance(first, ast.Expr)
        and isinstance(first.value, ast.Constant)
        and isinstance(first.value.value, str)
    )
    start = (first.end_lineno or first.lineno) + 1 if has_doc else node.lineno
    return (node.end_lineno or node.lineno) - start + 1


def test_functions_stay_small() -> None:
    """No function (numba kernels aside) has more than 80 lines of code or 10 parameters."""
    too_long = [(n, _code_lines(f)) for n, f in _functions() if _code_lines(f) > 80]
    args = [
        (n, len(f.args.args) + len(f.args.kwonlyargs) + len(f.args.posonlyargs))
        for n, f in _functions()
    ]
    too_many = [(n, k) for n, k in args if k > 10]
    assert too_long == [] and too_many == [], (too_long, too_many)


def test_tests_mirror_the_packages() -> None:
    """Every folder of tests/ (data aside) names a package or subpackage of the project."""
    tests = ROOT / "tests"
    for folder in sorted(p for p in tests.rglob("*") if p.is_dir()):
        rel = folder.relative_to(tests)
        if rel.parts[0] in ("data", "__pycache__") or "__pycache__" in rel.parts:
            continue
        assert (ROOT / rel / "__init__.py").is_file(), f"tests/{rel} mirrors no package"
    assert any((tests / "ephemeral").rglob("test_*.py"))


ISSUE_CITATION = re.compile(r"\bissue[- ]?#?\d|\bthe issue's\b", re.IGNORECASE)


def test_no_source_file_cites_an_issue() -> None:
    """Docstrings and comments name the seed, the code and the notes, never a tracker entry."""
    found = []
    for package in ("ephemeral", "dynamics", "analysis"):
        for path in sorted((ROOT / package).rglob("*.py")):
            for no, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                if ISSUE_CITATION.search(line):
                    found.append(f"{path.relative_to(ROOT)}:{no}: {line.strip()}")
    assert not found, "\n".join(found)
