"""Loading an uploaded map in any supported format, and summarising it (docs/map-format.md)."""

from __future__ import annotations

from typing import Any

import numpy as np

from core.errors import MapImportError
from core.maps.commonroad import parse_commonroad_map
from core.maps.geometry import cumulative_arclength
from core.maps.import_options import ImportReport, MapImportOptions
from core.maps.json_format import parse_lane_graph_json
from core.maps.lanelet2 import parse_lanelet2_osm
from core.maps.model import LaneGraph
from core.maps.validate import validate_lane_graph
from core.maps.xml_input import GZIP_MAGIC, gunzip_head, root_element_name

FORMATS = ("fleetcast-json", "commonroad", "lanelet2")
_ROOT_TO_FORMAT = {"commonRoad": "commonroad", "osm": "lanelet2"}

__all__ = ["FORMATS", "ImportReport", "MapImportOptions", "detect_format", "load_map", "map_summary",
           "validate_lane_graph"]


def load_map(data: bytes, fmt: str | None = None, options: MapImportOptions | None = None,
             report: ImportReport | None = None) -> LaneGraph:
    """Parse and validate a map; `fmt` is one of FORMATS, or None to detect it from the content. The
    options and the report concern what a source can get wrong: today Lanelet2's (the other formats
    are read strictly, and a projection applies to lat/lon nodes only)."""
    if fmt is None:
        fmt = detect_format(data)
    if fmt == "fleetcast-json":
        return parse_lane_graph_json(data)
    if fmt == "commonroad":
        return parse_commonroad_map(data)
    if fmt == "lanelet2":
        return parse_lanelet2_osm(data, options=options, report=report)
    raise MapImportError("unknown map format", format=fmt, supported=", ".join(FORMATS))


def detect_format(data: bytes) -> str:
    """The format of a map from its first bytes: a JSON object, or the XML root element."""
    if data[:2] == GZIP_MAGIC:
        root = root_element_name(gunzip_head(data))
        if root == "commonRoad":
            return "commonroad"
        raise MapImportError("gzip-compressed maps are accepted only for CommonRoad", root=root or "not XML")
    head = data[:4096].lstrip(b"\xef\xbb\xbf \t\r\n")
    if head[:1] in (b"{", b"["):
        return "fleetcast-json"
    if head[:1] == b"<":
        root = root_element_name(data[:65536])
        if root in _ROOT_TO_FORMAT:
            return _ROOT_TO_FORMAT[root]
        raise MapImportError(
            "XML map root element is neither <commonRoad> nor <osm>", root=root or "unreadable"
        )
    if not head:
        raise MapImportError("map is empty")
    raise MapImportError(
        "map format not recognised: expected a JSON object, CommonRoad XML or Lanelet2 OSM",
        first_bytes=head[:16].decode("latin-1"),
    )


def map_summary(graph: LaneGraph) -> dict[str, Any]:
    """Counts, total centerline length and bounding box (map frame, metres; None without geometry),
    JSON-serialisable."""
    total_length_m = sum(float(cumulative_arclength(lane.centerline)[-1]) for lane in graph.lanes.values())
    arrays = [lane.centerline for lane in graph.lanes.values()]
    arrays += [
        b for lane in graph.lanes.values() for b in (lane.left_boundary, lane.right_boundary) if b is not None
    ]
    arrays += [j.polygon for j in graph.junctions.values()] + [c.polygon for c in graph.crosswalks.values()]
    bbox = None
    if arrays:
        points = np.vstack(arrays)
        lo, hi = points.min(axis=0), points.max(axis=0)
        bbox = {"min_x": float(lo[0]), "min_y": float(lo[1]), "max_x": float(hi[0]), "max_y": float(hi[1])}
    origin = graph.origin_lat_lon
    return {
        "lanes": len(graph.lanes),
        "junctions": len(graph.junctions),
        "crosswalks": len(graph.crosswalks),
        "regulations": sum(len(lane.regulations) for lane in graph.lanes.values()),
        "total_lane_length_m": total_length_m,
        "bbox": bbox,
        "origin": None if origin is None else {"lat": origin[0], "lon": origin[1]},
    }
