"""Driving paths for simulated agents: polylines parametrised by arclength, built from lane sequences.

A route is a list of lane ids where each next lane is a successor of the previous one, or its
same-direction neighbour; the latter is a lane change, blended laterally with a quintic smoothstep
(zero lateral velocity and acceleration at both ends) over the given distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.errors import ConfigError
from core.maps.model import LaneGraph

RESAMPLE_M = 0.5


@dataclass(frozen=True, slots=True)
class LaneChange:
    start_s_m: float  # arclength on the lane being left where the change begins
    length_m: float


@dataclass(slots=True)
class Path:
    points: np.ndarray  # (N, 2), evenly spaced by about RESAMPLE_M
    s: np.ndarray  # (N,) arclength
    heading: np.ndarray  # (N,) unwrapped, so interpolation between samples never jumps by 2 pi
    curvature: np.ndarray  # (N,) 1/m, signed (left turns positive)
    # Arclength at which each lane of the route is entered, in route order.
    lane_entry_s: list[tuple[str, float]]

    @property
    def length_m(self) -> float:
        return float(self.s[-1])

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (K, 2) and headings (K,) wrapped to (-pi, pi], at arclengths s (clamped)."""
        s = np.clip(s, 0.0, self.s[-1])
        xy = np.column_stack([np.interp(s, self.s, self.points[:, 0]), np.interp(s, self.s, self.points[:, 1])])
        h = np.interp(s, self.s, self.heading)
        return xy, np.arctan2(np.sin(h), np.cos(h))

    def entry_s(self, lane_id: str) -> float:
        for lane, s in self.lane_entry_s:
            if lane == lane_id:
                return s
        raise KeyError(lane_id)


def polyline_path(points: np.ndarray, lane_entry_s: list[tuple[str, float]] | None = None) -> Path:
    pts = _drop_duplicates(np.asarray(points, dtype=float))
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s_raw = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(2, int(np.ceil(s_raw[-1] / RESAMPLE_M)) + 1)
    s = np.linspace(0.0, s_raw[-1], n)
    xy = np.column_stack([np.interp(s, s_raw, pts[:, 0]), np.interp(s, s_raw, pts[:, 1])])
    d = np.gradient(xy, s, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    # Smooth over ~3 m: polyline corners would otherwise read as curvature spikes.
    kernel = np.ones(7) / 7.0
    curvature = np.convolve(np.gradient(heading, s), kernel, mode="same")
    return Path(xy, s, heading, curvature, lane_entry_s or [])


def route_path(graph: LaneGraph, route: list[str], changes: dict[int, LaneChange] | None = None) -> Path:
    """The path along `route`; `changes[k]` says how to change from route[k] to route[k + 1]."""
    changes = changes or {}
    pieces: list[np.ndarray] = []
    entries: list[tuple[str, float]] = [(route[0], 0.0)]
    done_m = 0.0
    line = graph.lanes[route[0]].centerline
    start_s = 0.0
    for k in range(len(route) - 1):
        cur, nxt = graph.lanes[route[k]], graph.lanes[route[k + 1]]
        if nxt.id in cur.successors:
            piece = _slice(line, start_s, None)
            pieces.append(piece)
            done_m += _length(piece)
            line, start_s = nxt.centerline, 0.0
        elif nxt.id in (cur.left_neighbor, cur.right_neighbor) and k in changes:
            ch = changes[k]
            before = _slice(line, start_s, ch.start_s_m)
            blend = _blend(line, nxt.centerline, ch.start_s_m, ch.length_m)
            pieces += [before, blend]
            done_m += _length(before) + _length(blend)
            line, start_s = nxt.centerline, _project_s(nxt.centerline, blend[-1])
        else:
            raise ConfigError(
                "route step is neither a successor nor a planned lane change", lane=cur.id, next_lane=nxt.id
            )
        entries.append((nxt.id, done_m))
    pieces.append(_slice(line, start_s, None))
    return polyline_path(np.concatenate(pieces), entries)


def _blend(src: np.ndarray, dst: np.ndarray, start_s: float, length: float) -> np.ndarray:
    s = start_s + np.linspace(0.0, length, max(3, int(length / RESAMPLE_M) + 1))
    a = _points_at(src, s)
    b = np.array([_project_point(dst, p) for p in a])
    u = (s - start_s) / length
    w = (10 * u**3 - 15 * u**4 + 6 * u**5)[:, None]
    return (1 - w) * a + w * b


def _arclength(line: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])


def _length(line: np.ndarray) -> float:
    return float(_arclength(line)[-1])


def _points_at(line: np.ndarray, s: np.ndarray) -> np.ndarray:
    sl = _arclength(line)
    return np.column_stack([np.interp(s, sl, line[:, 0]), np.interp(s, sl, line[:, 1])])


def _slice(line: np.ndarray, s0: float, s1: float | None) -> np.ndarray:
    sl = _arclength(line)
    s1 = sl[-1] if s1 is None else s1
    inner = line[(sl > s0) & (sl < s1)]
    return np.vstack([_points_at(line, np.array([s0])), inner, _points_at(line, np.array([s1]))])


def _project_s(line: np.ndarray, p: np.ndarray) -> float:
    sl = _arclength(line)
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    q = a + t[:, None] * ab
    i = int(np.argmin(np.linalg.norm(q - p, axis=1)))
    return float(sl[i] + t[i] * np.linalg.norm(ab[i]))


def _project_point(line: np.ndarray, p: np.ndarray) -> np.ndarray:
    return _points_at(line, np.array([_project_s(line, p)]))[0]


def _drop_duplicates(pts: np.ndarray) -> np.ndarray:
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6
    return pts[keep]
