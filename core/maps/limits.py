"""How large a map may be (docs/map-format.md, "Limits"). Each bound is far past any real area's map
and keeps what one upload can make a parser build in memory in proportion to it. The service also parses
under a memory and time cap (workers/map_parse.py), which these limits keep a valid map well inside."""

from __future__ import annotations

from core.errors import MapImportError
from core.maps.model import LaneGraph

MAX_MAP_BYTES = 256 * 1024 * 1024  # the upload as sent
MAX_DECOMPRESSED_BYTES = 256 * 1024 * 1024  # a gzipped CommonRoad map, once decompressed
# Every element of an XML map: a Lanelet2 node with two tags is three. A city-sized Lanelet2 map (600k
# nodes) is about 1.5 million.
MAX_XML_ELEMENTS = 2_000_000
MAX_LANES = 100_000
MAX_JUNCTIONS = 20_000
MAX_CROSSWALKS = 20_000
MAX_POLYLINE_POINTS = 10_000  # per centerline, boundary or polygon


def check_counts(graph: LaneGraph) -> None:
    """MapImportError naming the first count over its limit."""
    for kind, count, limit in (("lanes", len(graph.lanes), MAX_LANES),
                               ("junctions", len(graph.junctions), MAX_JUNCTIONS),
                               ("crosswalks", len(graph.crosswalks), MAX_CROSSWALKS)):
        if count > limit:
            raise MapImportError(f"map has more {kind} than the limit", count=count, limit=limit)


def check_points(points_count: int, name: str, **where: object) -> None:
    if points_count > MAX_POLYLINE_POINTS:
        raise MapImportError(f"{name} has more points than the limit", points=points_count,
                             limit=MAX_POLYLINE_POINTS, **where)
