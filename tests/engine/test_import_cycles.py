"""No import cycles inside the ``airspace`` package, lazy (function-level) imports included.

Every ``import airspace.x`` / ``from airspace.x import y`` in every module is an edge (``y``
counts as the module ``airspace.x.y`` when that is a module); imports under
``if TYPE_CHECKING:`` are not. The root package's ``__getattr__`` is the public facade
(``airspace.run``, ``airspace.Simulation``) above every module, so its lazy re-exports are not
edges; modules may still read ``airspace.__version__``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import airspace

ROOT = Path(airspace.__file__).resolve().parent


def _modules() -> dict[str, Path]:
    out = {}
    for p in ROOT.rglob("*.py"):
        parts = ("airspace", *p.relative_to(ROOT).with_suffix("").parts)
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


def _edges(mods: dict[str, Path]) -> dict[str, set[str]]:
    def resolve(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, path in mods.items():
        tree = ast.parse(path.read_text())
        skip: set[int] = set()
        for node in ast.walk(tree):
            typing_only = isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
            facade = m == "airspace" and isinstance(node, ast.FunctionDef) and (
                node.name == "__getattr__")  # fmt: skip
            if typing_only or facade:
                skip |= {id(n) for n in ast.walk(node)}
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [f"{node.module}.{a.name}" for a in node.names]
            else:
                continue
            for t in targets:
                if t == "airspace" or t.startswith("airspace."):
                    r = resolve(t)
                    if r is not None and r != m:
                        graph[m].add(r)
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (a path that returns to its start), or None."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for d in sorted(graph[n]):
            if state.get(d) == 1:
                return [*stack[stack.index(d) :], d]
            if d not in state and (found := visit(d)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_the_package_has_no_import_cycle():
    graph = _edges(_modules())
    assert "airspace.systems.traffic" in graph["airspace.features"]  # the edges are found
    cycle = _cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)
