"""Lanelet2 OSM maps as lane graphs (docs/map-format.md, "Lanelet2").

Read: nodes (lat/lon, or local_x/local_y tags), ways, relations of type=lanelet (left/right bound ways,
optional centerline way, subtype, one_way, speed_limit) and type=multipolygon with subtype=crosswalk.
Topology follows Lanelet2's own rules: B follows A where A's bounds end at the nodes where B's begin;
lanelets sharing a bound way are neighbours. Lanelet2 has no junction element: junctions are derived
where lanelets of different routes overlap or cross, and from `turn_direction` tags (core/maps/junctions.py).
Regulatory elements (traffic lights, stop and yield signs, right of way, all-way stops) become lane
regulations at their stop lines (core/maps/lanelet2_rules.py).

Real maps are imperfect, so the import is tolerant unless `MapImportOptions.strict`: a bound split over
several ways that chain end to end is joined, a lanelet that cannot be repaired is skipped, and both
are listed in the ImportReport with the element and the reason. Strict mode rejects the map instead.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pyproj

from core.errors import MapImportError
from core.maps.geometry import midline_and_width, signed_side
from core.maps.import_options import ImportReport, MapImportOptions
from core.maps.junctions import derive_junctions
from core.maps.lanelet2_rules import read_regulations
from core.maps.model import Crosswalk, Lane, LaneGraph
from core.maps.osm import node_coords, osm_tags
from core.maps.validate import validate_lane_graph
from core.maps.xml_input import local_name, parse_float, parse_xml

# Suffix of the lane that drives a one_way=no lanelet against its bound direction.
REVERSE_SUFFIX = ":reverse"
_KMH_TO_MPS = 1000.0 / 3600.0
_SPEED_UNITS = {
    "": _KMH_TO_MPS,
    "km/h": _KMH_TO_MPS,
    "kmh": _KMH_TO_MPS,
    "mph": 0.44704,
    "m/s": 1.0,
    "mps": 1.0,
}
_SPEED_RE = re.compile(r"^\s*([0-9]*\.?[0-9]+)\s*([a-z/]*)\s*$")
_LAT0_RE = re.compile(r"\+lat_0=(-?[0-9.]+)")
_LON0_RE = re.compile(r"\+lon_0=(-?[0-9.]+)")


@dataclass(slots=True)
class _Bound:
    """A bound way as one lanelet sees it: node ids in the lanelet's direction."""

    way_id: str
    nodes: list[str]
    inverted: bool


@dataclass(slots=True)
class _Lanelet:
    lane: Lane
    left: _Bound
    right: _Bound


class _Unusable(MapImportError):
    """An element the tolerant import skips (and the strict one rejects the map for)."""


def parse_lanelet2_osm(xml: bytes, origin: tuple[float, float] | None = None,
                       options: MapImportOptions | None = None, report: ImportReport | None = None) -> LaneGraph:
    """The lane graph of a Lanelet2 OSM map. Lane ids are the lanelet relation ids.

    lat/lon nodes are projected with `options.projection` where given, else with a transverse Mercator
    centred on `origin` (lat, lon), else with the map's <geoReference>, else with a transverse Mercator
    on the first node. Nodes that all carry local_x/local_y tags are used as they are (metres); `origin`
    then only records where that frame sits on the globe. What a tolerant import repaired or skipped
    goes into `report`.
    """
    options = options or MapImportOptions()
    report = report if report is not None else ImportReport()
    root = parse_xml(xml, "Lanelet2")
    if local_name(root.tag) != "osm":
        raise MapImportError("Lanelet2 map must have an <osm> root element", root=local_name(root.tag))
    xy, origin = _node_positions(root, origin, options, report)
    ways = _ways(root, xy, options.strict, report)
    lanelets: dict[str, _Lanelet] = {}
    crosswalks: dict[str, Crosswalk] = {}
    turning: set[str] = set()
    referring: dict[str, list[str]] = {}  # regulatory element id → the lanelets that list it
    for relation in root.findall("relation"):
        tags = osm_tags(relation)
        relation_id = relation.get("id", "")
        if relation_id in lanelets or relation_id in crosswalks:
            raise MapImportError("duplicate relation id", relation=relation_id)
        if tags.get("type") == "lanelet":
            try:
                left, right, center = _lanelet_members(relation, relation_id, ways, options.strict, report)
            except _Unusable as e:
                if options.strict:
                    raise
                report.skip("lanelet", relation_id, str(e))
                continue
            left, right = _align(left, right, xy)
            if tags.get("subtype") == "crosswalk":
                ring = np.vstack([node_coords(left.nodes, xy), node_coords(right.nodes, xy)[::-1]])
                crosswalks[relation_id] = Crosswalk(id=relation_id, polygon=ring)
                continue
            speed = _speed_limit(tags.get("speed_limit"), relation_id, options.strict, report)
            forward = _Lanelet(_lane(relation_id, left, right, center, xy, speed), left, right)
            lanelets[relation_id] = forward
            if tags.get("turn_direction") in ("left", "right", "straight"):
                turning.add(relation_id)
            for member in relation.findall("member"):
                if member.get("role") == "regulatory_element" and member.get("type") == "relation":
                    referring.setdefault(member.get("ref", ""), []).append(relation_id)
            if tags.get("one_way") == "no":
                lanelets[relation_id + REVERSE_SUFFIX] = _reversed(forward, xy, speed)
        elif tags.get("type") == "multipolygon" and tags.get("subtype") == "crosswalk":
            crosswalks[relation_id] = Crosswalk(
                id=relation_id, polygon=_outer_ring(relation, relation_id, ways, xy)
            )
    _link_successors(lanelets)
    _link_neighbors(lanelets)
    graph = LaneGraph(
        lanes={k: ll.lane for k, ll in lanelets.items()}, crosswalks=crosswalks, origin_lat_lon=origin
    )
    read_regulations(root, graph.lanes, referring, ways, xy, options.strict, report)
    derive_junctions(graph, turning, REVERSE_SUFFIX)
    validate_lane_graph(graph)
    return graph



def _georeference_origin(text: str) -> tuple[float, float] | None:
    """(lat, lon) from a <geoReference> proj string's +lat_0/+lon_0, as JOSM-based Lanelet2 tools write it."""
    lat, lon = _LAT0_RE.search(text), _LON0_RE.search(text)
    if lat is None or lon is None:
        return None
    return float(lat.group(1)), float(lon.group(1))


_Projector = tuple[pyproj.Transformer | None, tuple[float, float], tuple[float, float] | None]


def _projector(root: ET.Element, origin: tuple[float, float] | None, options: MapImportOptions,
               report: ImportReport) -> _Projector:
    """(lon/lat → CRS metres, the offset subtracted from them, the map frame's origin), in order of
    precedence: the upload's projection, a given origin, the file's <geoReference>. None: no rule
    applies, and the first node becomes the origin of a transverse Mercator."""
    if options.projection is not None:
        return _crs_projector(options.projection, "projection"), (options.offset_x, options.offset_y), None
    if origin is not None:
        return _projection(origin), (0.0, 0.0), origin
    text = (root.findtext("geoReference") or "").strip()
    if not text:
        return None, (0.0, 0.0), None
    at = _georeference_origin(text)
    try:
        return _crs_projector(text, "geoReference"), (0.0, 0.0), at
    except MapImportError as e:
        if at is None:
            report.repair("geoReference", "map", f"not a projection pyproj reads ({e.message}); projected "
                          "on a transverse Mercator at the first node instead")
            return None, (0.0, 0.0), None
        report.repair("geoReference", "map", f"not a projection pyproj reads ({e.message}); projected on a "
                      "transverse Mercator at its +lat_0/+lon_0 instead")
        return _projection(at), (0.0, 0.0), at


def _crs_projector(text: str, option: str) -> pyproj.Transformer:
    try:
        crs = pyproj.CRS.from_user_input(text)
    except pyproj.exceptions.CRSError as e:
        raise MapImportError(f"{option} is not a coordinate reference system", option=option,
                             detail=str(e)[:200]) from None
    if not crs.is_projected:
        raise MapImportError(f"{option} is not a projected coordinate reference system (metres)", option=option)
    return pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)


def _node_positions(
    root: ET.Element, origin: tuple[float, float] | None, options: MapImportOptions, report: ImportReport
) -> tuple[dict[str, np.ndarray], tuple[float, float] | None]:
    nodes = root.findall("node")
    if not nodes:
        raise MapImportError("Lanelet2 map has no nodes")
    ids = [n.get("id", "") for n in nodes]
    tags = [osm_tags(n) for n in nodes]
    if all("local_x" in t and "local_y" in t for t in tags):
        local = [
            (parse_float(t["local_x"], "local_x", node=i), parse_float(t["local_y"], "local_y", node=i))
            for i, t in zip(ids, tags, strict=True)
        ]
        return dict(zip(ids, np.asarray(local, dtype=np.float64), strict=True)), origin
    projector, offset, origin = _projector(root, origin, options, report)
    lat_lon = []
    for node_id, node in zip(ids, nodes, strict=True):
        lat, lon = node.get("lat"), node.get("lon")
        if lat is None or lon is None:
            raise MapImportError("node has neither lat/lon nor local_x/local_y", node=node_id)
        lat_lon.append((parse_float(lat, "lat", node=node_id), parse_float(lon, "lon", node=node_id)))
    lat_lon_arr = np.asarray(lat_lon, dtype=np.float64)
    if projector is None:
        origin = (float(lat_lon_arr[0, 0]), float(lat_lon_arr[0, 1]))
        projector = _projection(origin)
    x, y = projector.transform(lat_lon_arr[:, 1], lat_lon_arr[:, 0])
    if origin is None:  # where the map frame's (0, 0) lies on the globe
        lon0, lat0 = projector.transform(offset[0], offset[1], direction="INVERSE")
        origin = (float(lat0), float(lon0))
    xy = np.column_stack([np.asarray(x) - offset[0], np.asarray(y) - offset[1]])
    if not np.isfinite(xy).all():
        raise MapImportError("nodes fall outside the projection's domain", projection=options.projection or "")
    return dict(zip(ids, xy, strict=True)), origin


def _projection(origin: tuple[float, float]) -> pyproj.Transformer:
    """WGS84 -> metres east/north of `origin`; transverse Mercator keeps scale error < 1e-5 within 30 km."""
    lat, lon = origin
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise MapImportError("origin is not a WGS84 latitude/longitude", lat=lat, lon=lon)
    tmerc = pyproj.CRS.from_proj4(
        f"+proj=tmerc +lat_0={lat!r} +lon_0={lon!r} +k=1 +x_0=0 +y_0=0 +ellps=WGS84"
    )
    return pyproj.Transformer.from_crs("EPSG:4326", tmerc, always_xy=True)


def _ways(root: ET.Element, xy: dict[str, np.ndarray], strict: bool, report: ImportReport) -> dict[str, list[str]]:
    ways: dict[str, list[str]] = {}
    for way in root.findall("way"):
        way_id = way.get("id", "")
        refs = [nd.get("ref", "") for nd in way.findall("nd")]
        missing = next((ref for ref in refs if ref not in xy), None)
        if missing is not None:
            if strict:
                raise MapImportError("way refers to unknown node", way=way_id, node=missing)
            # Left out: the lanelets that use it are skipped in turn, each with its own reason.
            report.skip("way", way_id, f"refers to unknown node {missing}")
            continue
        ways[way_id] = refs
    return ways


def _lanelet_members(
    relation: ET.Element, relation_id: str, ways: dict[str, list[str]], strict: bool, report: ImportReport
) -> tuple[_Bound, _Bound, list[str] | None]:
    found: dict[str, list[str]] = {"left": [], "right": [], "centerline": []}
    for member in relation.findall("member"):
        role = member.get("role", "")
        if role in found and member.get("type") == "way":
            found[role].append(member.get("ref", ""))
    for role in ("left", "right", "centerline"):
        for way_id in found[role]:
            if way_id not in ways:
                raise _Unusable(f"{role} member refers to unknown way", lanelet=relation_id, way=way_id)
            if len(ways[way_id]) < 2:
                raise _Unusable(f"{role} way has fewer than 2 nodes", lanelet=relation_id, way=way_id)
    bounds = []
    for role in ("left", "right"):
        ids = found[role]
        if len(ids) == 1:
            bounds.append(_Bound(ids[0], list(ways[ids[0]]), False))
            continue
        if strict or not ids:
            raise _Unusable(f"lanelet must have exactly one {role} bound way", lanelet=relation_id, found=len(ids))
        nodes = _chain([ways[w] for w in ids])
        if nodes is None:
            raise _Unusable(f"the {role} bound's ways do not chain end to end", lanelet=relation_id,
                            ways=", ".join(ids))
        report.repair("lanelet", relation_id, f"{role} bound joined from ways {', '.join(ids)}")
        # The joined bound is one way for the neighbour rule: lanelets that share all of it are neighbours.
        bounds.append(_Bound("+".join(sorted(ids)), nodes, False))
    center = None
    if len(found["centerline"]) == 1:
        center = list(ways[found["centerline"][0]])
    elif found["centerline"]:
        if strict:
            raise _Unusable("lanelet has more than one centerline way", lanelet=relation_id)
        report.repair("lanelet", relation_id, "several centerline ways: the centerline is derived from the bounds")
    return bounds[0], bounds[1], center


def _chain(pieces: list[list[str]]) -> list[str] | None:
    """One node sequence from ways that meet end to end, each drawn in either direction and listed in
    any order; None when they do not form one open chain."""
    pending = [list(p) for p in pieces]
    chain = pending.pop(0)
    while pending:
        for i, way in enumerate(pending):
            if way[0] == chain[-1] or way[-1] == chain[-1]:
                chain += (way if way[0] == chain[-1] else way[::-1])[1:]
            elif way[-1] == chain[0] or way[0] == chain[0]:
                chain = (way if way[-1] == chain[0] else way[::-1])[:-1] + chain
            else:
                continue
            pending.pop(i)
            break
        else:
            return None
    return chain if len(set(chain)) == len(chain) else None



def _middle(points: np.ndarray) -> np.ndarray:
    return points[len(points) // 2] if len(points) > 2 else 0.5 * (points[0] + points[-1])


def _flip(bound: _Bound) -> _Bound:
    return _Bound(bound.way_id, bound.nodes[::-1], not bound.inverted)


def _align(left: _Bound, right: _Bound, xy: dict[str, np.ndarray]) -> tuple[_Bound, _Bound]:
    """Orient both bounds in the driving direction, as Lanelet2 does: a shared way keeps one direction in
    the file, so the lanelet that drives against it sees it inverted."""
    left_pts, right_pts = node_coords(left.nodes, xy), node_coords(right.nodes, xy)
    if signed_side(left_pts, _middle(right_pts)) >= 0.0:
        left = _flip(left)
    if signed_side(right_pts, _middle(left_pts)) <= 0.0:
        right = _flip(right)
    return left, right


def _lane(
    lane_id: str,
    left: _Bound,
    right: _Bound,
    center: list[str] | None,
    xy: dict[str, np.ndarray],
    speed: float | None,
) -> Lane:
    left_pts, right_pts = node_coords(left.nodes, xy), node_coords(right.nodes, xy)
    centerline, width_m = midline_and_width(left_pts, right_pts)
    if center is not None:
        given = node_coords(center, xy)
        # A centerline way is drawn in either direction; it runs the way the bounds run.
        starts_at_end = np.linalg.norm(given[0] - centerline[-1]) < np.linalg.norm(given[0] - centerline[0])
        centerline = given[::-1] if starts_at_end else given
    return Lane(
        id=lane_id,
        centerline=centerline,
        width_m=width_m,
        left_boundary=left_pts,
        right_boundary=right_pts,
        speed_limit_mps=speed,
    )


def _reversed(forward: _Lanelet, xy: dict[str, np.ndarray], speed: float | None) -> _Lanelet:
    """The lane of a two-way lanelet driven the other way: its left bound is the forward right one."""
    left, right = _flip(forward.right), _flip(forward.left)
    lane = _lane(forward.lane.id + REVERSE_SUFFIX, left, right, None, xy, speed)
    lane.centerline = forward.lane.centerline[::-1].copy()
    return _Lanelet(lane, left, right)


def _speed_limit(text: str | None, lanelet_id: str, strict: bool, report: ImportReport) -> float | None:
    """Lanelet2 speed_limit tag in m/s; Lanelet2's default unit is km/h."""
    if text is None:
        return None
    match = _SPEED_RE.match(text.lower())
    if match is None or match.group(2) not in _SPEED_UNITS:
        if strict:
            raise MapImportError("speed_limit is not a speed", lanelet=lanelet_id, speed_limit=text)
        report.repair("lanelet", lanelet_id, f"speed_limit {text[:40]!r} is not a speed: left out")
        return None
    return float(match.group(1)) * _SPEED_UNITS[match.group(2)]


def _link_successors(lanelets: dict[str, _Lanelet]) -> None:
    starting_at: dict[tuple[str, str], list[str]] = {}
    for lane_id, ll in lanelets.items():
        starting_at.setdefault((ll.left.nodes[0], ll.right.nodes[0]), []).append(lane_id)
    for lane_id, ll in lanelets.items():
        for successor in starting_at.get((ll.left.nodes[-1], ll.right.nodes[-1]), []):
            # A closed lanelet becomes its own successor here, which validation then reports.
            ll.lane.successors.append(successor)
            lanelets[successor].lane.predecessors.append(lane_id)


def _link_neighbors(lanelets: dict[str, _Lanelet]) -> None:
    """Neighbours share a bound way. My left way is your right way: you are on my left, driving my way.
    Both see it as their left bound: you drive the other way (and the way is inverted for one of us)."""
    by_way: dict[str, list[tuple[str, str, bool]]] = {}
    for lane_id, ll in sorted(lanelets.items()):
        by_way.setdefault(ll.left.way_id, []).append((lane_id, "left", ll.left.inverted))
        by_way.setdefault(ll.right.way_id, []).append((lane_id, "right", ll.right.inverted))
    for lane_id, ll in lanelets.items():
        for side, bound in (("left", ll.left), ("right", ll.right)):
            for other_id, other_side, other_inverted in by_way[bound.way_id]:
                if other_id == lane_id or _is_own_reverse(lane_id, other_id):
                    continue
                same_direction = other_side != side and other_inverted == bound.inverted
                if side == "left" and ll.lane.left_neighbor is None:
                    ll.lane.left_neighbor, ll.lane.left_same_direction = other_id, same_direction
                if side == "right" and ll.lane.right_neighbor is None:
                    ll.lane.right_neighbor, ll.lane.right_same_direction = other_id, same_direction


def _is_own_reverse(a: str, b: str) -> bool:
    return a == b + REVERSE_SUFFIX or b == a + REVERSE_SUFFIX


def _outer_ring(
    relation: ET.Element, relation_id: str, ways: dict[str, list[str]], xy: dict[str, np.ndarray]
) -> np.ndarray:
    """Chain the outer ways of a multipolygon into one ring (each way may run either direction)."""
    pending = []
    for member in relation.findall("member"):
        if member.get("role") == "outer" and member.get("type") == "way":
            way_id = member.get("ref", "")
            if way_id not in ways:
                raise MapImportError("outer member refers to unknown way", area=relation_id, way=way_id)
            pending.append(list(ways[way_id]))
    if not pending:
        raise MapImportError("multipolygon has no outer way", area=relation_id)
    ring = pending.pop(0)
    while pending:
        for i, way in enumerate(pending):
            if way[0] == ring[-1] or way[-1] == ring[-1]:
                ring += (way if way[0] == ring[-1] else way[::-1])[1:]
                pending.pop(i)
                break
        else:
            raise MapImportError("outer ways of the multipolygon do not form a ring", area=relation_id)
    if ring[0] == ring[-1]:
        ring = ring[:-1]
    return node_coords(ring, xy)
