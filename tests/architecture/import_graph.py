"""The project's module import graph, read from the source with ast (every import statement, top-level
or inside a function, counts), and the layer rules it must keep (docs/architecture.md):

- layers point down: core ← storage ← workers ← api; core imports nothing above it, storage nothing
  from workers or api, workers nothing from api;
- no import cycle between files, a package's __init__ included: `from pkg import sub` depends on both
  `pkg` and `pkg.sub`, so an __init__ that imports a submodule which imports the package back is a cycle;
- no cycle between core's subpackages (core.models may use core.features, never both ways).
"""

from __future__ import annotations

import ast
from collections import defaultdict
from functools import cache
from pathlib import Path

LAYERS = ("core", "storage", "workers", "api")


def modules(root: Path) -> dict[str, Path]:
    out = {}
    for top in LAYERS:
        for path in (root / top).rglob("*.py"):
            rel = path.relative_to(root).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            out[".".join(parts)] = path
    return out


def import_graph(root: Path) -> dict[str, set[str]]:
    mods = modules(root)

    def resolve(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    edges: dict[str, set[str]] = defaultdict(set)
    for name, path in mods.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*parts, base] if base else parts)
                targets = [base, *(f"{base}.{a.name}" for a in node.names)]
            else:
                continue
            for target in targets:
                found = resolve(target)
                if found is not None and found != name:
                    edges[name].add(found)
        edges.setdefault(name, set())
    return dict(edges)


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one member (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for start in edges:
        if start in index:
            continue
        work = [(start, iter(sorted(edges.get(start, ()))))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def upward_imports(edges: dict[str, set[str]]) -> list[str]:
    rank = {top: i for i, top in enumerate(LAYERS)}
    return sorted(f"{a} -> {b}" for a, targets in edges.items() for b in targets
                  if rank[b.split(".")[0]] > rank[a.split(".")[0]])


def core_subpackage_graph(edges: dict[str, set[str]]) -> dict[str, set[str]]:
    sub: dict[str, set[str]] = defaultdict(set)
    for a, targets in edges.items():
        if not a.startswith("core."):
            continue
        for b in targets:
            if b.startswith("core.") and a.split(".")[1] != b.split(".")[1]:
                sub[a.split(".")[1]].add(b.split(".")[1])
    return dict(sub)


def violations(root: Path) -> list[str]:
    edges = import_graph(root)
    return ([f"upward: {u}" for u in upward_imports(edges)]
            + [f"file cycle: {' <-> '.join(c)}" for c in cycles(edges)]
            + [f"core subpackage cycle: {' <-> '.join(c)}" for c in cycles(core_subpackage_graph(edges))])


def longest_chain(edges: dict[str, set[str]]) -> list[str]:
    """The longest import chain, in modules (the graph must be acyclic)."""

    @cache
    def from_(node: str) -> tuple[str, ...]:
        best: tuple[str, ...] = ()
        for child in edges.get(node, ()):
            path = from_(child)
            if len(path) > len(best):
                best = path
        return (node, *best)

    return list(max((from_(n) for n in sorted(edges)), key=len, default=()))

