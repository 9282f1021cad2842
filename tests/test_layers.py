"""The import graph of the repository's packages: no circle between modules anywhere, and
no arrow back up (the leaderboard is the ground floor; the run layer and the plugin API
import nothing of the experiments wing). Read from the source (every ``import``, at module
level or inside a function), so a lazy import counts as an arrow too."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("harness", "leaderboard", "plugins", "tasks")


def _name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _graph() -> dict[str, set[str]]:
    modules = {_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}

    def known(name: str | None) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for name, path in modules.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        arrows = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                arrows |= {known(a.name) for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(package[:len(package) - node.level + 1]
                                    + ([node.module] if node.module else []))
                # `from pkg import module` is an arrow to the module, else to pkg
                arrows |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else known(base)
                           for a in node.names}
        graph[name] = {a for a in arrows if a and a != name}
    return graph


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan's algorithm)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_graph_is_read_from_the_source():
    graph = _graph()
    assert "harness.experiments.sweep" in graph["harness.cli"]
    assert "harness.run.lifecycle" in graph["harness.run"]
    assert "leaderboard.store" in graph["leaderboard.page"]
    # a circle is found where there is one
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_module_imports_itself_back_through_others():
    assert _circles(_graph()) == []


def test_no_arrow_back_up():
    graph = _graph()
    up = {m: sorted(d for d in deps if d.startswith("harness"))
          for m, deps in graph.items() if m.startswith("leaderboard")}
    assert {m: d for m, d in up.items() if d} == {}, "leaderboard/ imports the harness"
    wing = "harness.experiments"
    below = [m for m in graph if m.startswith(("harness.run", "harness.sim", "leaderboard",
                                               "plugins", "tasks"))
             or m in ("harness.api", "harness.config", "harness.registry", "harness.hookspecs",
                      "harness.plugins")]
    assert {m: sorted(d for d in graph[m] if d.startswith(wing)) for m in below
            if any(d.startswith(wing) for d in graph[m])} == {}
