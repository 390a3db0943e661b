"""Junctions derived from lane geometry, for map formats that have none (Lanelet2).

A junction is where lanes of different routes overlap or cross: two lanes conflict when their
polygons (left bound, then the right bound back) share more than MIN_OVERLAP_M2 and neither follows
the other nor is the other's neighbour or own reverse. Conflicting lanes are grouped transitively, and
each group is one junction: its polygon is the union of the members' polygons (the exterior, so a
vehicle in a gap between turning lanes is still inside), and the members get its id. Lanes a source
tags as turning (Lanelet2's `turn_direction`) are junction lanes even where they cross nothing: they
join the junction they touch, or form one of their own.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.strtree import STRtree

from core.grouping import connected_groups
from core.maps.model import Junction, Lane, LaneGraph

MIN_OVERLAP_M2 = 0.5  # below this, two lane polygons only touch (shared bounds, rounding of the geometry)
JUNCTION_PREFIX = "junction-"


def derive_junctions(graph: LaneGraph, turning: set[str] = frozenset(), reverse_suffix: str = ":reverse") -> None:
    """Fill `graph.junctions` and the lanes' `junction_id` from the geometry; a graph that already has
    junctions is left as it is."""
    if graph.junctions:
        return
    ids = [k for k, lane in graph.lanes.items() if lane.left_boundary is not None and lane.right_boundary is not None]
    if not ids:
        return
    polygons = np.array([_polygon(graph.lanes[k]) for k in ids], dtype=object)
    members: set[str] = set()
    edges: list[tuple[str, str]] = []
    tree = STRtree(polygons)
    left, right = tree.query(polygons, predicate="intersects")
    for i, j in zip(left.tolist(), right.tolist(), strict=True):
        if i >= j:
            continue
        a, b = ids[i], ids[j]
        if _related(graph.lanes[a], graph.lanes[b], reverse_suffix):
            continue
        if shapely.area(shapely.intersection(polygons[i], polygons[j])) <= MIN_OVERLAP_M2:
            continue
        members.update((a, b))
        edges.append((a, b))
    index = {k: i for i, k in enumerate(ids)}
    for k in sorted(turning & set(ids)):
        members.add(k)
        for j in tree.query(polygons[index[k]], predicate="intersects").tolist():
            if ids[j] in members and ids[j] != k and not _related(graph.lanes[k], graph.lanes[ids[j]], reverse_suffix):
                edges.append((k, ids[j]))
    for group in connected_groups(sorted(members), edges):
        junction_id = JUNCTION_PREFIX + group[0]
        union = shapely.union_all([polygons[index[k]] for k in group])
        outline = union if union.geom_type == "Polygon" else union.convex_hull
        graph.junctions[junction_id] = Junction(id=junction_id, polygon=np.asarray(outline.exterior.coords)[:-1])
        for k in group:
            graph.lanes[k].junction_id = junction_id


def _polygon(lane: Lane) -> Polygon:
    ring = np.vstack([lane.left_boundary, lane.right_boundary[::-1]])
    polygon = Polygon(ring)
    # A bowtie (bounds drawn crossing each other) is made valid rather than trusted: its area is real.
    return polygon if polygon.is_valid else shapely.make_valid(polygon).buffer(0)


def _related(a: Lane, b: Lane, reverse_suffix: str) -> bool:
    """Lanes that share an edge by construction, not by crossing: consecutive, side by side, or one
    lane driven both ways."""
    return (b.id in a.successors or a.id in b.successors or b.id in (a.left_neighbor, a.right_neighbor)
            or a.id in (b.left_neighbor, b.right_neighbor)
            or a.id == b.id + reverse_suffix or b.id == a.id + reverse_suffix)
