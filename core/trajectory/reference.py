"""Reference paths: a lane route's centre line as one polyline, extended by a straight line past the
lane graph, with positions, headings and the Frenet projection of a point.

Paths are built from LaneGeometry's centre lines (the ones map matching uses) and memoised on it per
route, so an area's few routes are concatenated once however many obstacles follow them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.labels.lane_geometry import LaneGeometry
from core.maps.geometry import cumulative_arclength, drop_repeated_points

BACK_EXTENSION_M = 30.0


@dataclass(slots=True)
class ReferencePath:
    points: np.ndarray  # (N, 2)
    s: np.ndarray  # (N,) arclength
    heading: np.ndarray  # (N,) unwrapped; vertex i carries the heading of the segment that starts there
    route: tuple[int, ...]  # lane codes; () for a straight path without a lane

    @property
    def length_m(self) -> float:
        return float(self.s[-1])

    def at(self, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (..., 2) and headings (...) at arclengths `s_m` (clamped to the path)."""
        q = np.clip(s_m, 0.0, self.s[-1])
        xy = np.stack([np.interp(q, self.s, self.points[:, 0]), np.interp(q, self.s, self.points[:, 1])], axis=-1)
        return xy, np.interp(q, self.s, self.heading)

    def project(self, x: float, y: float) -> tuple[float, float, float]:
        """(s, lateral offset left positive, path heading) of the point in the path's Frenet frame."""
        s, lat, h = self.project_many(np.array([x], float), np.array([y], float))
        return float(s[0]), float(lat[0]), float(h[0])

    def project_many(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, lateral offset left positive, path heading) (M,) of M points in the path's Frenet frame.

        The nearest segment gives a first s; a few Newton steps then make the offset perpendicular to the
        interpolated heading `at` uses, so that ref(s) + l * normal(s) is the point again. On the
        segment's own heading instead, a lane-change candidate 3.5 m to the side would start metres
        away from the obstacle wherever the path bends at a vertex."""
        a, b = self.points[:-1], self.points[1:]
        ab = b - a
        px, py = np.asarray(x, float)[:, None], np.asarray(y, float)[:, None]
        seg2 = np.einsum("ij,ij->i", ab, ab)
        t = np.clip(((px - a[:, 0]) * ab[:, 0] + (py - a[:, 1]) * ab[:, 1]) / seg2, 0.0, 1.0)  # (M, S)
        qx, qy = a[:, 0] + t * ab[:, 0], a[:, 1] + t * ab[:, 1]
        i = np.argmin(np.hypot(px - qx, py - qy), axis=1)
        m = np.arange(len(i))
        s = self.s[i] + t[m, i] * np.sqrt(seg2[i])
        px, py = px[:, 0], py[:, 0]
        for _ in range(3):
            ref, h = self.at(s)
            s = np.clip(s + ((px - ref[:, 0]) * np.cos(h) + (py - ref[:, 1]) * np.sin(h)), 0.0, self.s[-1])
        ref, h = self.at(s)
        return s, -(px - ref[:, 0]) * np.sin(h) + (py - ref[:, 1]) * np.cos(h), h


def polyline_reference(points: np.ndarray, extension_m: float, route: tuple[int, ...] = ()) -> ReferencePath:
    pts = drop_repeated_points(np.asarray(points, dtype=np.float64))
    if len(pts) < 2:
        raise ValueError("a reference path needs two distinct points")
    d_last = pts[-1] - pts[-2]
    if extension_m > 0:
        pts = np.vstack([pts, pts[-1] + d_last / np.linalg.norm(d_last) * extension_m])
    # And a little behind the start: a candidate route may begin just ahead of the obstacle (a
    # neighbour lane that starts there, a successor of overlapping lanes), and a projection clamped
    # to the start would put the candidate's first point beside the obstacle instead of on it.
    d_first = pts[1] - pts[0]
    pts = np.vstack([pts[0] - d_first / np.linalg.norm(d_first) * BACK_EXTENSION_M, pts])
    d = np.diff(pts, axis=0)
    seg_heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return ReferencePath(pts, cumulative_arclength(pts), np.append(seg_heading, seg_heading[-1]), route)


def straight_reference(x: float, y: float, heading: float, length_m: float) -> ReferencePath:
    """The path of an obstacle without a lane: straight ahead along its heading."""
    end = np.array([x + np.cos(heading) * length_m, y + np.sin(heading) * length_m])
    return polyline_reference(np.array([[x, y], end]), 0.0)


def route_reference(geom: LaneGeometry, route: tuple[int, ...], min_length_m: float,
                    extension_m: float) -> ReferencePath:
    """The route's centre line, continued along first successors until it covers `min_length_m` (a
    candidate ends where nobody can tell its continuations apart within the label horizon; a longer
    prediction horizon needs more road), then extended straight. Memoised per route and length."""
    memo = geom.memo.setdefault("reference_paths", {})
    # Rounded up to 10 m, and the path built for the rounded length: what a route's path is must not
    # depend on which obstacle asked for it first.
    need_m = float(np.ceil(min_length_m / 10.0) * 10.0)
    key = (route, need_m, extension_m)
    hit = memo.get(key)
    if hit is not None:
        return hit
    lanes = list(route)
    length = float(sum(geom.length_m[c] for c in lanes))
    while length < need_m:
        onward = [c for c in geom.successors[lanes[-1]] if c not in lanes]
        if not onward:
            break
        lanes.append(onward[0])
        length += float(geom.length_m[onward[0]])
    points = np.concatenate([geom.points[c] for c in lanes])
    path = polyline_reference(points, extension_m, tuple(route))
    memo[key] = path
    return path


def route_to_exit(geom: LaneGeometry, lane: int, exit_lane: int, max_lanes: int = 12) -> tuple[int, ...] | None:
    """The shortest successor route (in lanes) from `lane` that ends on `exit_lane`; None if none
    within `max_lanes`. Memoised per pair."""
    memo = geom.memo.setdefault("exit_routes", {})
    key = (lane, exit_lane)
    if key in memo:
        return memo[key]
    frontier: list[tuple[int, ...]] = [(lane,)]
    seen = {lane}
    found = None
    while frontier and found is None:
        nxt_frontier = []
        for route in frontier:
            if route[-1] == exit_lane:
                found = route
                break
            if len(route) >= max_lanes:
                continue
            for s in geom.successors[route[-1]]:
                if s not in seen:
                    seen.add(s)
                    nxt_frontier.append(route + (s,))
        frontier = nxt_frontier
    memo[key] = found
    return found
