"""Connected components of named things (a generic helper below every core package: the importers group
overlapping scenarios with it, the maps group conflicting lanes into junctions)."""

from __future__ import annotations


def connected_groups(names: list[str], edges: list[tuple[str, str]]) -> list[list[str]]:
    """Connected components; each sorted, and the groups sorted by their first member."""
    parent = {n: n for n in names}

    def root(n: str) -> str:
        while parent[n] != n:
            parent[n] = parent[parent[n]]
            n = parent[n]
        return n

    for x, y in edges:
        rx, ry = root(x), root(y)
        if rx != ry:
            parent[max(rx, ry)] = min(rx, ry)
    groups: dict[str, list[str]] = {}
    for n in names:
        groups.setdefault(root(n), []).append(n)
    return sorted((sorted(g) for g in groups.values()), key=lambda g: g[0])
