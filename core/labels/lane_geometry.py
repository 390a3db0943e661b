"""Per-lane geometry of a map as flat arrays, and map matching of many points at once.

MapIndex answers one point per call; annotating a log asks for ~10^5 points, and a Python call per point
would cost more than all the labels together. `LaneGeometry` is built once per MapIndex (cached by
identity) from the same centrelines (repeated points dropped, as MapIndex does) and matches a whole
batch of points with one STRtree query over lane segments and numpy projections. Its matches are those
of MapIndex.nearest_lanes: the closest point of each lane within the radius, the heading of the segment
there (at a vertex, of the segment that starts there), the same heading filter, and ranking by distance
then lane id; tests/core/labels/test_lane_geometry.py checks the two agree.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np
import shapely
from shapely import STRtree

from core.maps.geometry import cumulative_arclength, drop_repeated_points
from core.maps.index import MapIndex

_CACHE: weakref.WeakKeyDictionary[MapIndex, LaneGeometry] = weakref.WeakKeyDictionary()


def lane_geometry(index: MapIndex) -> LaneGeometry:
    """The geometry arrays of `index`'s map, built on first use and kept as long as the index lives."""
    geom = _CACHE.get(index)
    if geom is None:
        geom = LaneGeometry(index)
        _CACHE[index] = geom
    return geom


@dataclass(slots=True)
class Matches:
    """Up to k lanes per point, nearest first; lane code -1 pads. All arrays (N, k)."""

    lane: np.ndarray  # int32 lane code (LaneGeometry.lane_ids)
    distance_m: np.ndarray
    s_m: np.ndarray
    lateral_m: np.ndarray  # left of the lane direction positive
    heading_diff_rad: np.ndarray  # point heading minus lane heading, (-pi, pi]
    valid: np.ndarray  # bool: within half the lane width + the margin of the centreline


class LaneGeometry:
    """Flat arrays over the lanes of one map. Lane codes index `lane_ids`, which is sorted, so ranking by
    code is ranking by id (MapIndex's tie-break)."""

    def __init__(self, index: MapIndex) -> None:
        graph = index.graph
        self.index = index
        self.lane_ids = sorted(graph.lanes)
        self.code = {lane_id: i for i, lane_id in enumerate(self.lane_ids)}
        n = len(self.lane_ids)
        self.points: list[np.ndarray] = []
        self.arclength: list[np.ndarray] = []
        a, b, seg_lane, seg_s0, seg_last = [], [], [], [], []
        for i, lane_id in enumerate(self.lane_ids):
            pts = drop_repeated_points(np.asarray(graph.lanes[lane_id].centerline, dtype=np.float64))
            s = cumulative_arclength(pts)
            self.points.append(pts)
            self.arclength.append(s)
            m = len(pts) - 1
            a.append(pts[:-1])
            b.append(pts[1:])
            seg_lane.append(np.full(m, i, dtype=np.int32))
            seg_s0.append(s[:-1])
            seg_last.append(np.arange(m) == m - 1)
        self.seg_a = np.concatenate(a) if a else np.zeros((0, 2))
        self.seg_b = np.concatenate(b) if b else np.zeros((0, 2))
        self.seg_lane = np.concatenate(seg_lane) if seg_lane else np.zeros(0, np.int32)
        self.seg_s0 = np.concatenate(seg_s0) if seg_s0 else np.zeros(0)
        self.seg_last = np.concatenate(seg_last) if seg_last else np.zeros(0, bool)
        self.seg_count = np.array([len(p) - 1 for p in self.points], np.int64)
        self.seg_start = np.concatenate([[0], np.cumsum(self.seg_count)[:-1]]).astype(np.int64)
        d = self.seg_b - self.seg_a
        self.seg_len = np.hypot(d[:, 0], d[:, 1])
        self.seg_heading = np.arctan2(d[:, 1], d[:, 0])
        self._tree = STRtree(shapely.linestrings(np.stack([self.seg_a, self.seg_b], axis=1))) if n else None

        lanes = [graph.lanes[lane_id] for lane_id in self.lane_ids]
        self.width_m = np.array([lane.width_m for lane in lanes], dtype=np.float64)
        self.length_m = np.array([s[-1] for s in self.arclength], dtype=np.float64)
        self.start_xy = np.array([p[0] for p in self.points]).reshape(n, 2)
        self.start_heading = np.array([math.atan2(*(p[1] - p[0])[::-1]) for p in self.points])
        self.junction_ids = sorted(graph.junctions)
        jcode = {j: i for i, j in enumerate(self.junction_ids)}
        self.junction = np.array([jcode.get(lane.junction_id, -1) for lane in lanes], dtype=np.int32)

        def same_direction(neighbour: str | None, same: bool) -> int:
            return self.code.get(neighbour, -1) if neighbour is not None and same else -1

        self.left = np.array([same_direction(x.left_neighbor, x.left_same_direction) for x in lanes], np.int32)
        self.right = np.array([same_direction(x.right_neighbor, x.right_same_direction) for x in lanes], np.int32)
        self.successors = [[self.code[s] for s in lane.successors if s in self.code] for lane in lanes]
        # Results derived from the map alone (candidate sets, junction exits), shared by every log of it.
        self.memo: dict[str, dict] = {}

    def match(
        self,
        x: np.ndarray,
        y: np.ndarray,
        heading: np.ndarray,
        radius_m: float,
        max_heading_diff_rad: float,
        k: int,
        valid_margin_m: float,
    ) -> Matches:
        """The k nearest lanes of every point, with MapIndex.nearest_lanes semantics (see the module)."""
        n = len(x)
        out = Matches(
            np.full((n, k), -1, np.int32), *(np.zeros((n, k)) for _ in range(4)), np.zeros((n, k), bool)
        )
        if n == 0 or self._tree is None:
            return out
        pi, si = self._tree.query(shapely.points(x, y), predicate="dwithin", distance=radius_m)
        p = np.stack([x[pi], y[pi]], axis=1)
        a, ab, seg_len = self.seg_a[si], self.seg_b[si] - self.seg_a[si], self.seg_len[si]
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / (seg_len * seg_len), 0.0, 1.0)
        # A projection onto a segment's end is the next segment's start: keep that one, as MapIndex takes
        # the heading of the segment that starts at a vertex (the next segment is in range too).
        keep = (t < 1.0) | self.seg_last[si]
        pi, si, p, a, ab, t = pi[keep], si[keep], p[keep], a[keep], ab[keep], t[keep]
        q = a + t[:, None] * ab
        dist = np.hypot(p[:, 0] - q[:, 0], p[:, 1] - q[:, 1])
        lane = self.seg_lane[si]
        # The closest segment of each (point, lane): sort by point, lane, distance and take the first.
        order = np.lexsort((dist, lane, pi))
        pi, si, lane, dist, q, t, p = pi[order], si[order], lane[order], dist[order], q[order], t[order], p[order]
        first = np.ones(len(pi), bool)
        first[1:] = (pi[1:] != pi[:-1]) | (lane[1:] != lane[:-1])
        pi, si, lane, dist, q, t, p = pi[first], si[first], lane[first], dist[first], q[first], t[first], p[first]
        h = self.seg_heading[si]
        diff = wrap(heading[pi] - h)
        ok = np.abs(diff) <= max_heading_diff_rad
        pi, si, lane, dist, q, t, p, h, diff = (v[ok] for v in (pi, si, lane, dist, q, t, p, h, diff))
        s = self.seg_s0[si] + t * self.seg_len[si]
        lateral = np.cos(h) * (p[:, 1] - q[:, 1]) - np.sin(h) * (p[:, 0] - q[:, 0])
        # Rank per point by distance, then lane id (= code), and keep the first k.
        order = np.lexsort((lane, dist, pi))
        pi, lane, dist, s, lateral, diff = (v[order] for v in (pi, lane, dist, s, lateral, diff))
        starts = np.searchsorted(pi, np.arange(n))
        rank = np.arange(len(pi)) - starts[pi]
        top = rank < k
        rows, cols = pi[top], rank[top]
        out.lane[rows, cols] = lane[top]
        out.distance_m[rows, cols] = dist[top]
        out.s_m[rows, cols] = s[top]
        out.lateral_m[rows, cols] = lateral[top]
        out.heading_diff_rad[rows, cols] = diff[top]
        # Distance, not lateral offset: past a lane's end the offset is small but the point is off the lane.
        out.valid[rows, cols] = dist[top] <= 0.5 * self.width_m[lane[top]] + valid_margin_m
        return out

    def lane_polyline(self, code: int) -> tuple[np.ndarray, np.ndarray]:
        return self.points[code], self.arclength[code]

    def project(self, x: np.ndarray, y: np.ndarray, lanes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, lateral, lane heading) of each point on the paired lane's centreline, wherever it is.

        For pairs that map matching did not produce (a neighbour lane beyond the search radius); every
        segment of the lane is tried, so it is for few pairs, not for whole logs.
        """
        counts = self.seg_count[lanes]
        pair = np.repeat(np.arange(len(lanes)), counts)
        seg = np.repeat(self.seg_start[lanes], counts) + np.arange(counts.sum()) - np.repeat(
            np.cumsum(counts) - counts, counts
        )
        p = np.stack([x[pair], y[pair]], axis=1)
        a, ab = self.seg_a[seg], self.seg_b[seg] - self.seg_a[seg]
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / (self.seg_len[seg] ** 2), 0.0, 1.0)
        q = a + t[:, None] * ab
        d = np.hypot(p[:, 0] - q[:, 0], p[:, 1] - q[:, 1])
        d[(t >= 1.0) & ~self.seg_last[seg]] = np.inf  # at a vertex, the segment that starts there (match)
        order = np.lexsort((d, pair))
        best = order[np.searchsorted(pair[order], np.arange(len(lanes)))]
        sb, qb, pb = seg[best], q[best], p[best]
        h = self.seg_heading[sb]
        lateral = np.cos(h) * (pb[:, 1] - qb[:, 1]) - np.sin(h) * (pb[:, 0] - qb[:, 0])
        return self.seg_s0[sb] + t[best] * self.seg_len[sb], lateral, h


def wrap(angle: np.ndarray) -> np.ndarray:
    """Angles in (-pi, pi], as core.maps.index.wrap_angle does for one."""
    wrapped = np.remainder(np.asarray(angle) + np.pi, 2.0 * np.pi) - np.pi
    return np.where(wrapped == -np.pi, np.pi, wrapped)
