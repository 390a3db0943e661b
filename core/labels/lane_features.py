"""Vector features for the lane-sequence and intersection-exit models (docs/annotation.md, "Features").

Lane sequences (Apollo's cruise model reads the same quantities): for each candidate of a sample,
`lane_feature_points` centreline points every `lane_feature_spacing_m` ahead of the obstacle's
projection onto the sequence, each as (forward_m, left_m) in the obstacle's frame, the lane heading
minus the obstacle heading, and the curvature (heading change over `curvature_window_m`, 1/m, left
positive); plus the obstacle's own lateral offset and heading difference at its projection; plus the
next stop line ahead on the sequence within its length (a map regulation: traffic light, stop, yield,
priority, all-way stop) as its distance and its rule.

Junction exits (Apollo's junction model): per sector slot, the exit lane's start point in the
obstacle's frame, its distance and the exit heading minus the obstacle heading, with the mask.
"""

from __future__ import annotations

import numpy as np

from core.labels.batch import TrackBatch
from core.labels.candidates import Candidates
from core.labels.classes import N_SECTORS
from core.labels.config import LabelConfig
from core.labels.junction_exit import ExitLabels
from core.labels.lane_assignment import Assignment
from core.labels.lane_geometry import LaneGeometry, wrap
from core.maps.model import REGULATION_KINDS

# A stop line this far behind the obstacle's projection is the one it is stopped at, not one passed.
STOP_BEHIND_M = 1.0


def lane_sequence_features(
    batch: TrackBatch, geom: LaneGeometry, a: Assignment, cands: Candidates, config: LabelConfig
) -> dict[str, np.ndarray]:
    """lane_seq_points (N, K, P, 4) float32, lane_seq_points_valid (N, K, P) bool (the point lies on
    the sequence, not past its end), lane_seq_offset (N, K, 2) float32 (lateral_m, heading_diff_rad),
    lane_seq_mask (N, K) bool, lane_seq_stop_m (N, K) float32 (metres along the sequence to the next
    stop line; 0 where there is none) and lane_seq_stop_rule (N, K) int8 (0: none, else 1 + the rule's
    index in REGULATION_KINDS)."""
    n, k = cands.ids.shape
    p = config.lane_feature_points
    points = np.zeros((n, k, p, 4), np.float32)
    points_valid = np.zeros((n, k, p), bool)
    offset = np.zeros((n, k, 2), np.float32)
    stop_m = np.zeros((n, k), np.float32)
    stop_rule = np.zeros((n, k), np.int8)
    mask = cands.ids >= 0
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return {"lane_seq_points": points, "lane_seq_points_valid": points_valid, "lane_seq_offset": offset,
                "lane_seq_mask": mask, "lane_seq_stop_m": stop_m, "lane_seq_stop_rule": stop_rule}
    seq = cands.ids[rows, cols]
    poly = _Polylines(geom, cands.sequences)
    start_lane = poly.first_lane[seq]
    s0, lateral, lane_heading = _start_on_sequence(batch, geom, a, rows, start_lane)
    h_obs = batch.heading[rows]
    offset[rows, cols, 0] = lateral
    offset[rows, cols, 1] = wrap(h_obs - lane_heading)

    station = s0[:, None] + np.arange(p)[None, :] * config.lane_feature_spacing_m
    length = poly.length[seq][:, None]
    points_valid[rows, cols] = station <= length + 1e-6
    q = poly.base[seq][:, None] + np.clip(station, 0.0, length)
    x, y = np.interp(q, poly.s, poly.x), np.interp(q, poly.s, poly.y)
    dx, dy = x - batch.x[rows, None], y - batch.y[rows, None]
    c, s = np.cos(h_obs)[:, None], np.sin(h_obs)[:, None]
    heading = poly.heading_at(q, seq)
    w = config.curvature_window_m
    lo, hi = poly.heading_at(q - 0.5 * w, seq), poly.heading_at(q + 0.5 * w, seq)
    points[rows, cols, :, 0] = dx * c + dy * s
    points[rows, cols, :, 1] = -dx * s + dy * c
    points[rows, cols, :, 2] = wrap(heading - h_obs[:, None])
    points[rows, cols, :, 3] = wrap(hi - lo) / w
    for code in np.unique(seq).tolist():
        stations, rules = _route_stops(geom, cands.sequences[code])
        if not len(stations):
            continue
        at = np.flatnonzero(seq == code)
        nxt = np.searchsorted(stations, s0[at] - STOP_BEHIND_M)
        ahead = nxt < len(stations)
        hit = at[ahead]
        stop_m[rows[hit], cols[hit]] = np.maximum(stations[nxt[ahead]] - s0[hit], 0.0)
        stop_rule[rows[hit], cols[hit]] = rules[nxt[ahead]]
    return {"lane_seq_points": points, "lane_seq_points_valid": points_valid, "lane_seq_offset": offset,
            "lane_seq_mask": mask, "lane_seq_stop_m": stop_m, "lane_seq_stop_rule": stop_rule}


def _route_stops(geom: LaneGeometry, route: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(stations along the route, rule codes) of the regulations on its lanes, by station; memoised."""
    memo = geom.memo.setdefault("route_stops", {})
    hit = memo.get(route)
    if hit is None:
        lanes = geom.index.graph.lanes
        base, stations, rules = 0.0, [], []
        for lc in route:
            for r in lanes[geom.lane_ids[lc]].regulations:
                stations.append(base + r.s_m)
                rules.append(1 + REGULATION_KINDS.index(r.kind))
            base += float(geom.arclength[lc][-1])
        order = np.argsort(stations, kind="stable")
        hit = memo[route] = (np.asarray(stations, np.float64)[order], np.asarray(rules, np.int8)[order])
    return hit


def junction_exit_features(batch: TrackBatch, geom: LaneGeometry, exits: ExitLabels) -> dict[str, np.ndarray]:
    """exit_points (N, 12, 4) float32 (forward_m, left_m, distance_m, heading_diff_rad), exit_mask (N, 12)."""
    n = len(batch)
    out = np.zeros((n, N_SECTORS, 4), np.float32)
    rows, cols = np.nonzero(exits.slots >= 0)
    lane = exits.slots[rows, cols]
    dx, dy = geom.start_xy[lane, 0] - batch.x[rows], geom.start_xy[lane, 1] - batch.y[rows]
    h = batch.heading[rows]
    out[rows, cols, 0] = dx * np.cos(h) + dy * np.sin(h)
    out[rows, cols, 1] = -dx * np.sin(h) + dy * np.cos(h)
    out[rows, cols, 2] = np.hypot(dx, dy)
    out[rows, cols, 3] = wrap(geom.start_heading[lane] - h)
    return {"exit_points": out, "exit_mask": exits.slots >= 0}


def _start_on_sequence(
    batch: TrackBatch, geom: LaneGeometry, a: Assignment, rows: np.ndarray, start_lane: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The obstacle's (s, lateral, lane heading) on each candidate's first lane: its map match of that
    lane where there is one (always for the assigned lane), else a direct projection."""
    m = a.matches
    hit = m.lane[rows] == start_lane[:, None]
    found = hit.any(axis=1)
    col = np.argmax(hit, axis=1)
    s = m.s_m[rows, col]
    lateral = m.lateral_m[rows, col]
    heading = wrap(batch.heading[rows] - m.heading_diff_rad[rows, col])
    rest = np.flatnonzero(~found)
    if len(rest):
        r = rows[rest]
        s[rest], lateral[rest], heading[rest] = geom.project(batch.x[r], batch.y[r], start_lane[rest])
    return s, lateral, heading


class _Polylines:
    """Every candidate sequence's centreline concatenated into one array, each on its own stretch of a
    global arclength axis, so one np.interp serves all (sample, candidate) pairs."""

    def __init__(self, geom: LaneGeometry, sequences: list[tuple[int, ...]]) -> None:
        parts = [_route_polyline(geom, route) for route in sequences]
        lengths = np.array([s[-1] for _, s, _ in parts])
        # A 1 m gap keeps sequences apart on the global axis; queries are clamped into their own stretch.
        self.base = np.concatenate([[0.0], np.cumsum(lengths + 1.0)[:-1]])
        self.length = lengths
        counts = np.array([len(s) for _, s, _ in parts], np.int64)
        self.first_seg = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        self.last_seg = self.first_seg + counts - 2
        line = np.concatenate([pts for pts, _, _ in parts])
        self.x, self.y = line[:, 0], line[:, 1]
        self.s = np.concatenate([b + s for b, (_, s, _) in zip(self.base, parts, strict=True)])
        self.h = np.concatenate([h for _, _, h in parts])
        self.first_lane = np.asarray([r[0] for r in sequences], np.int64)

    def heading_at(self, q: np.ndarray, seq: np.ndarray) -> np.ndarray:
        """Heading of the segment holding global arclength q (clamped into the pair's own sequence)."""
        i = np.searchsorted(self.s, q, side="right") - 1
        i = np.clip(i, self.first_seg[seq][:, None], self.last_seg[seq][:, None])
        return self.h[i]


def _route_polyline(geom: LaneGeometry, route: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points, arclength, heading of the segment starting at each point) of a route's centreline,
    memoised per map: the same routes recur in every log of an area."""
    memo = geom.memo.setdefault("route_polylines", {})
    hit = memo.get(route)
    if hit is not None:
        return hit
    pts = [geom.points[route[0]]]
    for lc in route[1:]:
        nxt = geom.points[lc]
        # Successive lanes share their joint; drop the repeat so no segment has zero length.
        pts.append(nxt[1:] if np.allclose(nxt[0], pts[-1][-1]) else nxt)
    line = np.concatenate(pts)
    d = np.diff(line, axis=0)
    line = line[np.concatenate([[True], np.hypot(d[:, 0], d[:, 1]) > 1e-9])]
    d = np.diff(line, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])
    h = np.arctan2(d[:, 1], d[:, 0])
    memo[route] = (line, s, np.append(h, h[-1]))
    return memo[route]
