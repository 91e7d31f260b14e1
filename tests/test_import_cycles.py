"""The package's import graph: no cycle, and the bake never imports the tools.

Every import counts, at module level, inside functions and under TYPE_CHECKING: an import
deferred into a function is still a dependency of design (issue 16: output.py and
pipeline.py imported each other, one of them inside functions). ``from . import x`` of a
submodule x depends on x alone; of a name (``__version__``) it depends on the package
root, which imports the API.
"""

from __future__ import annotations

import ast
from pathlib import Path

import bakecli

PACKAGE = Path(bakecli.__file__).parent
#: Modules that use the bake and must never be used by it.
TOOLS = ("bakecli.cli", "bakecli.preview", "bakecli.convert", "bakecli.batch",
         "bakecli.compare", "bakecli.displace", "bakecli.heightmap", "bakecli.warmup",
         "bakecli.info")


def module_files() -> dict[str, Path]:
    files = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        files[name] = path
    return files


def import_graph() -> dict[str, set[str]]:
    """Module -> the bakecli modules it imports anywhere in its source."""
    files = module_files()
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                deps.update(a.name for a in node.names if a.name in files)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[:len(package.split(".")) - node.level + 1]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                subs = [f"{module}.{a.name}" for a in node.names]
                deps.update(s for s in subs if s in files)
                if module in files and not all(s in files for s in subs):
                    deps.add(module)
        deps.discard(name)
        graph[name] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for w in graph[todo.pop()] - seen:
            seen.add(w)
            todo.append(w)
    return seen


def test_the_graph_is_read():
    graph = import_graph()
    # known edges, so that a resolver that finds nothing cannot pass the tests below
    assert "bakecli.tiles" in graph["bakecli.pipeline"]
    assert "bakecli.embree" in graph["bakecli.tilepass"]  # from . import embree
    assert "bakecli._version" in graph["bakecli.mesh.glb"]
    assert "bakecli.pipeline" in graph["bakecli"]  # inside bake()


def test_no_import_cycle():
    assert cycles(import_graph()) == []


def test_a_cycle_is_found():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_bake_never_imports_a_tool():
    graph = import_graph()
    used = reachable(graph, "bakecli.pipeline")
    assert "bakecli.frames" in used and "bakecli.output" in used
    assert sorted(m for m in used if m.startswith(TOOLS)) == []
