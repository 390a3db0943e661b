"""Fleetcast's own JSON lane-graph format (docs/map-format.md, schemas/lane_graph.schema.json).

`dump_lane_graph_json` writes every field explicitly, so `parse(dump(g))` rebuilds `g` exactly: floats
go through Python's shortest round-tripping repr, and lanes, junctions and crosswalks keep their order.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from functools import cache
from importlib import resources
from typing import Any

import fastjsonschema
import numpy as np

from core.errors import MapImportError
from core.maps.geometry import midline_and_width
from core.maps.model import Crosswalk, Junction, Lane, LaneGraph, Regulation
from core.maps.validate import validate_lane_graph

FORMAT_VERSION = 1
SCHEMA_RESOURCE = "schemas/lane_graph.schema.json"


def lane_graph_schema() -> dict[str, Any]:
    """The JSON Schema (draft-07) of the format, as published to map authors."""
    text = resources.files("core.maps").joinpath(SCHEMA_RESOURCE).read_text(encoding="utf-8")
    return json.loads(text)


@cache
def _validator() -> Any:
    return fastjsonschema.compile(lane_graph_schema())


def parse_lane_graph_json(data: bytes) -> LaneGraph:
    """Parse and validate a Fleetcast JSON map; MapImportError names the offending element."""
    doc = _load_json(data)
    try:
        _validator()(doc)
    except fastjsonschema.JsonSchemaValueException as exc:
        where = _element_named_by(doc, exc.path)
        message = exc.message
        if exc.rule == "anyOf" and len(exc.path) == 3 and "lane" in where:
            # The only anyOf on a lane: the generic "cannot be validated by any definition" says nothing.
            message = f"{exc.name} needs a centerline or both left_boundary and right_boundary"
        raise MapImportError(
            f"map does not match the lane-graph schema: {message}", field=exc.name, **where
        ) from exc
    graph = LaneGraph(lanes=_unique(doc["lanes"], "lane", _lane_from_json))
    graph.junctions = _unique(doc.get("junctions", []), "junction", _junction_from_json)
    graph.crosswalks = _unique(doc.get("crosswalks", []), "crosswalk", _crosswalk_from_json)
    origin = doc.get("origin")
    if origin is not None:
        graph.origin_lat_lon = (float(origin["lat"]), float(origin["lon"]))
    validate_lane_graph(graph)
    return graph


def dump_lane_graph_json(graph: LaneGraph) -> bytes:
    """Serialise a lane graph; refuses one that would not load back (validation runs first)."""
    validate_lane_graph(graph)
    doc: dict[str, Any] = {"format_version": FORMAT_VERSION}
    if graph.origin_lat_lon is not None:
        lat, lon = graph.origin_lat_lon
        doc["origin"] = {"lat": float(lat), "lon": float(lon)}
    doc["lanes"] = [_lane_to_json(lane) for lane in graph.lanes.values()]
    doc["junctions"] = [{"id": j.id, "polygon": _points_to_json(j.polygon)} for j in graph.junctions.values()]
    doc["crosswalks"] = [
        {"id": c.id, "polygon": _points_to_json(c.polygon)} for c in graph.crosswalks.values()
    ]
    return (json.dumps(doc, allow_nan=False, separators=(",", ":")) + "\n").encode("utf-8")


MAX_INT_CHARS = 32  # far beyond any coordinate's digits


def _int_or_inf(literal: str) -> int | float:
    """A JSON integer; one of hundreds of digits becomes inf, which validation refuses with the element
    it is in (as it does NaN and 1e400), where float() of it would fail deep inside the parse."""
    return int(literal) if len(literal) <= MAX_INT_CHARS else math.inf


def _load_json(data: bytes) -> dict[str, Any]:
    try:
        # utf-8-sig: editors on Windows prepend a byte-order mark that json.loads rejects.
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MapImportError("map is not UTF-8 text", byte_offset=exc.start) from exc
    try:
        doc = json.loads(text, parse_int=_int_or_inf)
    except json.JSONDecodeError as exc:
        raise MapImportError(f"map is not valid JSON: {exc.msg}", line=exc.lineno, column=exc.colno) from exc
    except RecursionError:
        raise MapImportError("map JSON is nested too deeply to be a map") from None
    if not isinstance(doc, dict):
        raise MapImportError("map JSON must be an object at the top level", found=type(doc).__name__)
    return doc


def _element_named_by(doc: dict[str, Any], path: list[Any]) -> dict[str, str]:
    """{'lane': id} for an error under lanes[i], so the message names the element and not an index."""
    # fastjsonschema gives the path as ["data", "lanes", "3", ...], indices as strings.
    if len(path) < 3 or path[1] not in ("lanes", "junctions", "crosswalks") or not str(path[2]).isdigit():
        return {}
    kind, index = path[1][:-1], int(path[2])
    element = doc[path[1]][index]
    element_id = element.get("id") if isinstance(element, dict) else None
    return {kind: element_id if isinstance(element_id, str) else f"#{index}"}


def _unique(items: list[dict[str, Any]], kind: str, build: Callable[[dict[str, Any]], Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        if item["id"] in out:
            raise MapImportError(f"duplicate {kind} id", **{kind: item["id"]})
        out[item["id"]] = build(item)
    return out


def _points(value: list[list[float]]) -> np.ndarray:
    return np.asarray(value, dtype=np.float64).reshape(-1, 2)


def _lane_from_json(item: dict[str, Any]) -> Lane:
    left = right = None
    if "left_boundary" in item:
        left, right = _points(item["left_boundary"]), _points(item["right_boundary"])
        derived_centerline, derived_width_m = midline_and_width(left, right)
        centerline = _points(item["centerline"]) if "centerline" in item else derived_centerline
        width_m = derived_width_m if item.get("width_m") is None else item["width_m"]
    else:
        # Without bounds the schema has already required both the centerline and width_m.
        centerline, width_m = _points(item["centerline"]), item["width_m"]
    left_neighbor = item.get("left_neighbor")
    right_neighbor = item.get("right_neighbor")
    speed = item.get("speed_limit_mps")
    return Lane(
        id=item["id"],
        centerline=centerline,
        width_m=float(width_m),
        predecessors=list(item.get("predecessors", [])),
        successors=list(item.get("successors", [])),
        left_neighbor=left_neighbor["id"] if left_neighbor else None,
        left_same_direction=left_neighbor["same_direction"] if left_neighbor else True,
        right_neighbor=right_neighbor["id"] if right_neighbor else None,
        right_same_direction=right_neighbor["same_direction"] if right_neighbor else True,
        junction_id=item.get("junction_id"),
        left_boundary=left,
        right_boundary=right,
        speed_limit_mps=None if speed is None else float(speed),
        regulations=[Regulation(r["id"], r["kind"], float(r["s_m"])) for r in item.get("regulations", [])],
    )


def _junction_from_json(item: dict[str, Any]) -> Junction:
    return Junction(id=item["id"], polygon=_points(item["polygon"]))


def _crosswalk_from_json(item: dict[str, Any]) -> Crosswalk:
    return Crosswalk(id=item["id"], polygon=_points(item["polygon"]))


def _points_to_json(points: np.ndarray) -> list[list[float]]:
    return np.asarray(points, dtype=np.float64).tolist()


def _neighbor_to_json(lane_id: str | None, same_direction: bool) -> dict[str, Any] | None:
    return None if lane_id is None else {"id": lane_id, "same_direction": bool(same_direction)}


def _lane_to_json(lane: Lane) -> dict[str, Any]:
    out: dict[str, Any] = {"id": lane.id, "centerline": _points_to_json(lane.centerline)}
    if lane.left_boundary is not None and lane.right_boundary is not None:
        out["left_boundary"] = _points_to_json(lane.left_boundary)
        out["right_boundary"] = _points_to_json(lane.right_boundary)
    out["width_m"] = float(lane.width_m)
    out["predecessors"] = list(lane.predecessors)
    out["successors"] = list(lane.successors)
    out["left_neighbor"] = _neighbor_to_json(lane.left_neighbor, lane.left_same_direction)
    out["right_neighbor"] = _neighbor_to_json(lane.right_neighbor, lane.right_same_direction)
    out["junction_id"] = lane.junction_id
    out["speed_limit_mps"] = None if lane.speed_limit_mps is None else float(lane.speed_limit_mps)
    if lane.regulations:
        out["regulations"] = [{"id": r.id, "kind": r.kind, "s_m": float(r.s_m)} for r in lane.regulations]
    return out
