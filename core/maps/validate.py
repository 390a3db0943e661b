"""Structural checks every imported lane graph must pass before anything uses it (docs/map-format.md)."""

from __future__ import annotations

import math

import numpy as np

from core.errors import MapImportError
from core.maps.geometry import cumulative_arclength
from core.maps.limits import check_counts, check_points
from core.maps.model import MAX_REGULATIONS_PER_LANE, REGULATION_KINDS, Lane, LaneGraph


def validate_lane_graph(graph: LaneGraph) -> None:
    """Raise MapImportError naming the first offending element; return None for a usable graph."""
    if not graph.lanes:
        raise MapImportError("map has no lanes")
    check_counts(graph)
    if graph.origin_lat_lon is not None:
        _check_origin(graph.origin_lat_lon)
    for key, lane in graph.lanes.items():
        _check_lane(key, lane, graph)
    for key, junction in graph.junctions.items():
        _check_id(key, junction.id, "junction")
        _check_polygon(junction.polygon, junction=key)
    for key, crosswalk in graph.crosswalks.items():
        _check_id(key, crosswalk.id, "crosswalk")
        _check_polygon(crosswalk.polygon, crosswalk=key)


def _check_origin(origin: tuple[float, float]) -> None:
    lat, lon = origin
    if not (math.isfinite(lat) and math.isfinite(lon) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise MapImportError("origin is not a WGS84 latitude/longitude", lat=lat, lon=lon)


def _check_id(key: str, element_id: str, kind: str) -> None:
    if not isinstance(element_id, str) or not element_id:
        raise MapImportError(f"{kind} id must be a non-empty string", **{kind: repr(element_id)})
    if key != element_id:
        raise MapImportError(f"{kind} is stored under a different id", **{kind: element_id, "key": key})


def _check_lane(key: str, lane: Lane, graph: LaneGraph) -> None:
    _check_id(key, lane.id, "lane")
    if (lane.left_boundary is None) != (lane.right_boundary is None):
        raise MapImportError("lane has only one boundary; give both or neither", lane=key)
    for name in ("left_boundary", "right_boundary"):
        bound = getattr(lane, name)
        if bound is not None:
            _check_polyline(bound, name, lane=key)
    _check_polyline(lane.centerline, "centerline", lane=key)
    if cumulative_arclength(lane.centerline)[-1] <= 0.0:
        raise MapImportError("centerline has zero length", lane=key)
    if not _is_positive(lane.width_m):
        raise MapImportError("width_m must be a positive number", lane=key, width_m=lane.width_m)
    if lane.speed_limit_mps is not None and not _is_positive(lane.speed_limit_mps):
        raise MapImportError(
            "speed_limit_mps must be a positive number", lane=key, speed_limit_mps=lane.speed_limit_mps
        )
    for relation in ("successors", "predecessors"):
        for other in getattr(lane, relation):
            field = relation[:-1]
            if other == key:
                raise MapImportError(f"lane is its own {field}", lane=key)
            if other not in graph.lanes:
                raise MapImportError(f"{field} refers to unknown lane", lane=key, **{field: other})
    for side in ("left_neighbor", "right_neighbor"):
        other = getattr(lane, side)
        if other is None:
            continue
        if other == key:
            raise MapImportError(f"lane is its own {side}", lane=key)
        if other not in graph.lanes:
            raise MapImportError(f"{side} refers to unknown lane", lane=key, **{side: other})
    if lane.junction_id is not None and lane.junction_id not in graph.junctions:
        raise MapImportError("junction_id refers to unknown junction", lane=key, junction_id=lane.junction_id)
    _check_regulations(key, lane)


def _check_regulations(key: str, lane: Lane) -> None:
    if len(lane.regulations) > MAX_REGULATIONS_PER_LANE:
        raise MapImportError("lane has more regulations than the limit", lane=key,
                             regulations=len(lane.regulations), limit=MAX_REGULATIONS_PER_LANE)
    length_m = float(cumulative_arclength(lane.centerline)[-1])
    for r in lane.regulations:
        if r.kind not in REGULATION_KINDS:
            raise MapImportError("regulation kind is not one of " + ", ".join(REGULATION_KINDS), lane=key,
                                 regulation=r.id, kind=r.kind)
        if not (isinstance(r.s_m, int | float) and math.isfinite(r.s_m) and -1e-6 <= r.s_m <= length_m + 1e-6):
            raise MapImportError("regulation s_m must lie on the lane's centerline", lane=key, regulation=r.id,
                                 s_m=r.s_m, length_m=round(length_m, 3))


def _is_positive(value: object) -> bool:
    return (
        isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value) and value > 0
    )


def _is_xy_array(points: object) -> bool:
    return (
        isinstance(points, np.ndarray)
        and points.dtype.kind in "fiu"
        and points.ndim == 2
        and points.shape[1] == 2
    )


def _check_polyline(points: np.ndarray, name: str, **where: str) -> None:
    if not _is_xy_array(points):
        shape = getattr(points, "shape", None)
        raise MapImportError(f"{name} must be an (N, 2) array of x, y", field=name, shape=shape, **where)
    if len(points) < 2:
        raise MapImportError(f"{name} has fewer than 2 points", field=name, points=len(points), **where)
    check_points(len(points), name, **where)
    _check_finite(points, name, **where)


def _check_polygon(points: np.ndarray, **where: str) -> None:
    if not _is_xy_array(points):
        raise MapImportError("polygon must be an (N, 2) array of x, y", field="polygon", **where)
    if len(points) < 3:
        raise MapImportError("polygon has fewer than 3 points", field="polygon", points=len(points), **where)
    check_points(len(points), "polygon", **where)
    _check_finite(points, "polygon", **where)


def _check_finite(points: np.ndarray, name: str, **where: str) -> None:
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise MapImportError(
            f"{name} has a non-finite coordinate", field=name, point=int(np.argmax(bad)), **where
        )
