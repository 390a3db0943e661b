"""Spatial queries on a lane graph: map matching, neighbourhoods, junctions and routes ahead.

Built once per map (STRtrees over centerlines and junction polygons, cumulative arclengths per lane) and
then shared by feature extraction in training and by the onboard runtime, so both match the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely import STRtree
from shapely.geometry import LineString, Point, Polygon

from core.errors import FleetcastError
from core.maps.geometry import cumulative_arclength, drop_repeated_points
from core.maps.model import LaneGraph


class UnknownLaneError(FleetcastError, KeyError):
    """A query named a lane id that the map does not have."""

    kind = "unknown_lane"


@dataclass(frozen=True, slots=True)
class LaneMatch:
    lane_id: str
    distance_m: float  # from the query point to the centerline
    s_m: float  # arclength along the centerline of the closest point
    lateral_m: float  # signed offset from the centerline, left of the driving direction positive
    heading_diff_rad: float | None  # query heading minus lane heading in (-pi, pi]; None without heading


@dataclass(frozen=True, slots=True)
class _LaneGeometry:
    points: np.ndarray  # (N, 2) centerline without repeated points
    s: np.ndarray  # (N,) cumulative arclength
    headings: np.ndarray  # (N-1,) heading of each segment, rad

    @property
    def length_m(self) -> float:
        return float(self.s[-1])

    def segment_at(self, s_m: float) -> int:
        i = int(np.searchsorted(self.s, s_m, side="right")) - 1
        return min(max(i, 0), len(self.headings) - 1)


def wrap_angle(angle_rad: float) -> float:
    """The same angle in (-pi, pi]."""
    wrapped = math.remainder(angle_rad, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


class MapIndex:
    """Indexed queries on a validated lane graph (map frame, metres, radians counter-clockwise from +x)."""

    def __init__(self, graph: LaneGraph) -> None:
        self.graph = graph
        self._lane_ids = list(graph.lanes)
        self._geometry: dict[str, _LaneGeometry] = {}
        lines = []
        for lane_id, lane in graph.lanes.items():
            points = drop_repeated_points(np.asarray(lane.centerline, dtype=np.float64))
            d = np.diff(points, axis=0)
            self._geometry[lane_id] = _LaneGeometry(
                points=points, s=cumulative_arclength(points), headings=np.arctan2(d[:, 1], d[:, 0])
            )
            lines.append(LineString(points))
        self._lines = np.array(lines, dtype=object)
        self._lane_tree = STRtree(self._lines)
        self._junction_ids = list(graph.junctions)
        self._junction_polygons = np.array(
            [Polygon(j.polygon) for j in graph.junctions.values()], dtype=object
        )
        self._junction_tree = STRtree(self._junction_polygons)

    def _lane(self, lane_id: str) -> _LaneGeometry:
        try:
            return self._geometry[lane_id]
        except KeyError:
            raise UnknownLaneError("lane not in map", lane=lane_id) from None

    def lane_length(self, lane_id: str) -> float:
        return self._lane(lane_id).length_m

    def lane_point_at(self, lane_id: str, s_m: float) -> tuple[float, float]:
        """Centerline point at arclength `s_m`, clamped to the lane's ends."""
        geom = self._lane(lane_id)
        s_m = min(max(s_m, 0.0), geom.length_m)
        i = geom.segment_at(s_m)
        t = (s_m - geom.s[i]) / (geom.s[i + 1] - geom.s[i])
        x, y = geom.points[i] + t * (geom.points[i + 1] - geom.points[i])
        return float(x), float(y)

    def lane_heading_at(self, lane_id: str, s_m: float) -> float:
        """Heading (rad) of the centerline segment at `s_m`; at a vertex, of the segment that starts there."""
        geom = self._lane(lane_id)
        return float(geom.headings[geom.segment_at(min(max(s_m, 0.0), geom.length_m))])

    def nearest_lanes(
        self,
        x: float,
        y: float,
        heading: float | None = None,
        max_distance_m: float = 5.0,
        max_heading_diff_rad: float = math.pi / 4,
        k: int = 3,
    ) -> list[LaneMatch]:
        """Up to `k` lanes whose centerline is within `max_distance_m`, nearest first.

        With a `heading` (rad), lanes whose direction at the projection differs by more than
        `max_heading_diff_rad` are dropped, which is what keeps a car off the oncoming lane.
        """
        point = Point(x, y)
        candidates = self._lane_tree.query(point, predicate="dwithin", distance=max_distance_m)
        if len(candidates) == 0:
            return []
        lines = self._lines[candidates]
        along = shapely.line_locate_point(lines, point)
        distances = shapely.distance(lines, point)
        matches = []
        for idx, s_m, distance_m in zip(candidates, along, distances, strict=True):
            lane_id = self._lane_ids[idx]
            geom = self._geometry[lane_id]
            i = geom.segment_at(float(s_m))
            lane_heading = float(geom.headings[i])
            px, py = self.lane_point_at(lane_id, float(s_m))
            lateral_m = math.cos(lane_heading) * (y - py) - math.sin(lane_heading) * (x - px)
            diff = None if heading is None else wrap_angle(heading - lane_heading)
            if diff is not None and abs(diff) > max_heading_diff_rad:
                continue
            matches.append(LaneMatch(lane_id, float(distance_m), float(s_m), lateral_m, diff))
        matches.sort(key=lambda m: (m.distance_m, m.lane_id))
        return matches[:k]

    def lanes_within(self, x: float, y: float, radius_m: float) -> list[str]:
        """Ids of lanes whose centerline passes within `radius_m`, nearest first."""
        point = Point(x, y)
        candidates = self._lane_tree.query(point, predicate="dwithin", distance=radius_m)
        distances = shapely.distance(self._lines[candidates], point)
        ranked = sorted(zip(distances, (self._lane_ids[i] for i in candidates), strict=True))
        return [lane_id for _, lane_id in ranked]

    def junction_at(self, x: float, y: float) -> str | None:
        """The junction whose polygon contains the point (its edge included); the smallest if several."""
        hits = self._junction_tree.query(Point(x, y), predicate="intersects")
        if len(hits) == 0:
            return None
        return min((self._junction_polygons[i].area, self._junction_ids[i]) for i in hits)[1]

    def lane_sequences_ahead(
        self, lane_id: str, s_m: float, length_m: float, max_sequences: int = 32
    ) -> list[list[str]]:
        """Routes of lane ids starting at `lane_id` that cover `length_m` ahead of `s_m`.

        Depth-first over successors in their listed order. A route ends once it covers the length, where
        a lane has no successors, or before it would enter a lane it already contains (a loop).
        At most `max_sequences` routes are returned, the first ones found.
        """
        geom = self._lane(lane_id)
        remaining_m = length_m - (geom.length_m - min(max(s_m, 0.0), geom.length_m))
        sequences: list[list[str]] = []
        # Explicit stack instead of recursion: a long route over short lanes must not hit Python's
        # recursion limit. Successors are pushed reversed so they are explored in listed order.
        stack: list[tuple[list[str], float]] = [([lane_id], remaining_m)]
        while stack and len(sequences) < max_sequences:
            route, remaining_m = stack.pop()
            successors = [] if remaining_m <= 0.0 else self.graph.lanes[route[-1]].successors
            onward = [nxt for nxt in successors if nxt not in route]
            if not onward:
                sequences.append(route)
                continue
            for nxt in reversed(onward):
                stack.append((route + [nxt], remaining_m - self._geometry[nxt].length_m))
        return sequences
