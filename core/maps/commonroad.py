"""CommonRoad 2020a lanelet networks as lane graphs (docs/map-format.md, "CommonRoad").

Read: lanelet bounds, predecessor/successor, adjacentLeft/Right with drivingDir, laneletType crosswalk,
speed-limit traffic signs, and intersections (the lanelets reached through successorsRight/Straight/Left
form the junction). Everything else in a scenario (obstacles, planning problems, lights) is ignored.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import shapely
from shapely.geometry import Polygon

from core.errors import MapImportError
from core.maps.geometry import midline_and_width
from core.maps.model import Crosswalk, Junction, Lane, LaneGraph
from core.maps.validate import validate_lane_graph
from core.maps.xml_input import GZIP_MAGIC, gunzip_bounded, local_name, parse_xml, required_float

# trafficSignIDs whose additionalValue is a maximum speed in m/s: Germany (also used by the ZAM
# synthetic maps) and the US MUTCD "Speed Limit" sign that the NGSIM scenarios carry.
SPEED_LIMIT_SIGN_IDS = frozenset({"274", "R2-1"})
_JUNCTION_ROLES = ("successorsRight", "successorsStraight", "successorsLeft")


def parse_commonroad_map(xml: bytes) -> LaneGraph:
    """The lane graph of a CommonRoad scenario, gzipped or plain. Lane ids are the lanelet ids.

    The scenario's <location> is not used as the map origin: NGSIM scenarios of one map are each
    translated by their own offset, so the GPS point does not pin down the frame.
    """
    data = gunzip_bounded(xml) if xml[:2] == GZIP_MAGIC else xml
    root = parse_xml(data, "CommonRoad")
    if local_name(root.tag) != "commonRoad":
        raise MapImportError(
            "CommonRoad map must have a <commonRoad> root element", root=local_name(root.tag)
        )
    speed_by_sign = _speed_limit_signs(root)
    lanes: dict[str, Lane] = {}
    crosswalks: dict[str, Crosswalk] = {}
    for element in root.findall("lanelet"):
        lanelet_id = _attr(element, "id", "lanelet")
        if lanelet_id in lanes or lanelet_id in crosswalks:
            raise MapImportError("duplicate lanelet id", lanelet=lanelet_id)
        left = _bound(element, "leftBound", lanelet_id)
        right = _bound(element, "rightBound", lanelet_id)
        types = {(t.text or "").strip() for t in element.findall("laneletType")}
        if "crosswalk" in types:
            crosswalks[lanelet_id] = Crosswalk(id=lanelet_id, polygon=_lanelet_ring(left, right))
        else:
            lanes[lanelet_id] = _lane(element, lanelet_id, left, right, speed_by_sign)
    _drop_references_to(crosswalks, lanes)
    graph = LaneGraph(lanes=lanes, crosswalks=crosswalks)
    graph.junctions = _junctions(root, graph)
    validate_lane_graph(graph)
    return graph


def _attr(element: ET.Element, name: str, kind: str) -> str:
    value = element.get(name)
    if not value:
        raise MapImportError(f"<{kind}> has no {name} attribute")
    return value


def _bound(element: ET.Element, name: str, lanelet_id: str) -> np.ndarray:
    bound = element.find(name)
    if bound is None:
        raise MapImportError(f"lanelet has no <{name}>", lanelet=lanelet_id)
    points = [
        (
            required_float(p, "x", lanelet=lanelet_id, bound=name, point=i),
            required_float(p, "y", lanelet=lanelet_id, bound=name, point=i),
        )
        for i, p in enumerate(bound.findall("point"))
    ]
    if len(points) < 2:
        raise MapImportError(
            "bound has fewer than 2 points", lanelet=lanelet_id, bound=name, points=len(points)
        )
    return np.asarray(points, dtype=np.float64)


def _lanelet_ring(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    return np.vstack([left, right[::-1]])


def _refs(element: ET.Element, tag: str, lanelet_id: str) -> list[str]:
    refs = []
    for ref_element in element.findall(tag):
        ref = ref_element.get("ref")
        if not ref:
            raise MapImportError(f"<{tag}> has no ref", lanelet=lanelet_id)
        if ref not in refs:
            refs.append(ref)
    return refs


def _adjacent(element: ET.Element, tag: str, lanelet_id: str) -> tuple[str | None, bool]:
    adjacent = element.find(tag)
    if adjacent is None:
        return None, True
    ref = adjacent.get("ref")
    direction = adjacent.get("drivingDir")
    if not ref:
        raise MapImportError(f"<{tag}> has no ref", lanelet=lanelet_id)
    if direction not in ("same", "opposite"):
        raise MapImportError(
            f'<{tag}> drivingDir must be "same" or "opposite"', lanelet=lanelet_id, drivingDir=direction
        )
    return ref, direction == "same"


def _lane(
    element: ET.Element,
    lanelet_id: str,
    left: np.ndarray,
    right: np.ndarray,
    speed_by_sign: dict[str, float],
) -> Lane:
    # CommonRoad pairs the i-th points of both bounds (its center vertices are their midpoints).
    centerline, width_m = midline_and_width(left, right, pointwise=True)
    left_id, left_same = _adjacent(element, "adjacentLeft", lanelet_id)
    right_id, right_same = _adjacent(element, "adjacentRight", lanelet_id)
    limits = [speed_by_sign[r] for r in _refs(element, "trafficSignRef", lanelet_id) if r in speed_by_sign]
    return Lane(
        id=lanelet_id,
        centerline=centerline,
        width_m=width_m,
        predecessors=_refs(element, "predecessor", lanelet_id),
        successors=_refs(element, "successor", lanelet_id),
        left_neighbor=left_id,
        left_same_direction=left_same,
        right_neighbor=right_id,
        right_same_direction=right_same,
        left_boundary=left,
        right_boundary=right,
        speed_limit_mps=min(limits) if limits else None,
    )


def _speed_limit_signs(root: ET.Element) -> dict[str, float]:
    """traffic sign id -> the lowest maximum speed (m/s) among its speed-limit elements."""
    out: dict[str, float] = {}
    for sign in root.findall("trafficSign"):
        sign_id = sign.get("id")
        for sign_element in sign.findall("trafficSignElement"):
            kind = (sign_element.findtext("trafficSignID") or "").strip()
            if sign_id and kind in SPEED_LIMIT_SIGN_IDS:
                speed = required_float(sign_element, "additionalValue", traffic_sign=sign_id)
                out[sign_id] = min(speed, out.get(sign_id, speed))
    return out


def _drop_references_to(crosswalks: dict[str, Crosswalk], lanes: dict[str, Lane]) -> None:
    """Crosswalk lanelets are not lanes, so a lane's links to them point at nothing in the graph."""
    if not crosswalks:
        return
    for lane in lanes.values():
        lane.predecessors = [r for r in lane.predecessors if r not in crosswalks]
        lane.successors = [r for r in lane.successors if r not in crosswalks]
        if lane.left_neighbor in crosswalks:
            lane.left_neighbor, lane.left_same_direction = None, True
        if lane.right_neighbor in crosswalks:
            lane.right_neighbor, lane.right_same_direction = None, True


def _junctions(root: ET.Element, graph: LaneGraph) -> dict[str, Junction]:
    """One junction per <intersection>: the lanelets its incomings lead into, and their convex hull.

    The hull rather than the union: the turning lanelets of a signalised intersection leave gaps
    between them (the union is a MultiPolygon on Lankershim), and a vehicle in a gap is still inside.
    """
    junctions: dict[str, Junction] = {}
    for intersection in root.findall("intersection"):
        junction_id = _attr(intersection, "id", "intersection")
        if junction_id in junctions:
            raise MapImportError("duplicate intersection id", intersection=junction_id)
        members: list[str] = []
        for incoming in intersection.findall("incoming"):
            for role in _JUNCTION_ROLES:
                for ref_element in incoming.findall(role):
                    ref = ref_element.get("ref")
                    if ref in graph.crosswalks:
                        continue
                    if ref not in graph.lanes:
                        raise MapImportError(
                            "intersection refers to unknown lanelet", intersection=junction_id, lanelet=ref
                        )
                    if ref not in members:
                        members.append(ref)
        if not members:
            # An intersection without connecting lanelets has no area; nothing can lie inside it.
            continue
        for ref in members:
            lane = graph.lanes[ref]
            if lane.junction_id not in (None, junction_id):
                raise MapImportError(
                    "lanelet belongs to two intersections",
                    lanelet=ref,
                    intersection=junction_id,
                    other_intersection=lane.junction_id,
                )
            lane.junction_id = junction_id
        junctions[junction_id] = Junction(id=junction_id, polygon=_hull(graph, members))
    return junctions


def _hull(graph: LaneGraph, members: list[str]) -> np.ndarray:
    bounds = [
        bound
        for ref in members
        for bound in (graph.lanes[ref].left_boundary, graph.lanes[ref].right_boundary)
        if bound is not None
    ]
    hull = shapely.MultiPoint(np.vstack(bounds)).convex_hull
    if not isinstance(hull, Polygon):
        raise MapImportError("intersection lanelets span no area", lanelets=",".join(members))
    return np.asarray(hull.exterior.coords, dtype=np.float64)[:-1]
