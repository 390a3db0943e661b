"""Inputs of the scene model, numpy only: training builds its tensors with these functions and the
onboard runtime builds the ONNX inputs with the same ones (no torch on the vehicle).

Everything is in the target's frame at the current time (core.models.inputs: origin at its position,
x along its heading, y to its left), positions in metres / POSITION_SCALE_M:
- the target's history: core.models.inputs.history_inputs;
- its N nearest neighbours of the same frame within a radius, each with its own history
  (AGENT_CHANNELS); the rows are the `history` sub-key's, so no extra feature is stored;
- the M polylines of the area map nearest to it within a radius: lane centrelines cut into pieces of
  equal length, and crosswalk outlines. Each piece's shape is in the piece's own frame (PIECE_CHANNELS,
  built once per map), so a frame's pieces are encoded once for all of its targets however many read
  them (HiVT's and QCNet's split). What is each target's own is the piece's pose in the target's frame
  and how its lane relates to the target's lane: the same, a successor, a predecessor, a neighbour
  (POSE_CHANNELS, per target and slot);
- masks, 1 where a slot holds something.
Selecting (which rows, which polylines) is split from building the channels, so that training can keep
the small index arrays of every sample and build the large channel arrays per batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.logs.contract import TYPE_CODES
from core.maps.geometry import cumulative_arclength, drop_repeated_points
from core.maps.model import LaneGraph
from core.models.inputs import POSITION_SCALE_M, SPEED_SCALE_MPS, current_pose, history_inputs

_TYPE_NAMES = [name for name, _ in sorted(TYPE_CODES.items(), key=lambda kv: kv[1])]
AGENT_CHANNELS = ("rel_x", "rel_y", "cos_rel_heading", "sin_rel_heading", "speed", "valid",
                  *(f"is_{name}" for name in _TYPE_NAMES))
RELATIONS = ("same", "successor", "predecessor", "left", "right")  # of a lane to the target's lane
# A piece's points in its own frame: origin at its centroid, x along its chord (first to last point).
PIECE_CHANNELS = ("x", "y", "dir_x", "dir_y", "junction", "crosswalk")
# The piece's frame seen from the target's, and its lane's relation to the target's lane.
POSE_CHANNELS = ("rel_x", "rel_y", "cos_rel_heading", "sin_rel_heading", *RELATIONS)
# The network's inputs, in the ONNX graph's order. `pieces` are the distinct pieces some row reads;
# `lane_index` (n, M) points each slot at one of them.
FEED_NAMES = ("history", "agents", "agent_mask", "pieces", "lane_index", "lane_pose", "lane_mask")
NONE = -1  # an empty slot in an index array
OWN_LANE_MAX_M = 2.5  # the target is on a lane whose centreline is this close
OWN_LANE_MAX_HEADING = np.pi / 4  # and that points its way
_CHUNK = 256  # rows per distance computation: bounds memory at (256, pieces, points)


@dataclass(frozen=True, slots=True)
class MapPolylines:
    """An area map as polylines of `points` points each, built once per map (training and onboard)."""

    points: np.ndarray  # (S, P, 2) map frame
    directions: np.ndarray  # (S, P, 2) unit tangents, zero where a piece has no length
    lane: np.ndarray  # (S,) int64 index into lane_ids, NONE for a crosswalk
    junction: np.ndarray  # (S,) bool: the lane is part of a junction
    crosswalk: np.ndarray  # (S,) bool
    relation: np.ndarray  # (L, L) int8: 1 + RELATIONS index of lane b seen from lane a, 0 for none
    lane_ids: tuple[str, ...]
    shape: np.ndarray  # (S, P, PIECE_CHANNELS) float32: each piece in its own frame (piece_shapes)
    centre: np.ndarray  # (S, 2) map frame: the origin of each piece's frame
    axis: np.ndarray  # (S,) radians, map frame: the x axis of each piece's frame

    def __len__(self) -> int:
        return len(self.points)


def map_polylines(graph: LaneGraph, piece_m: float, points: int) -> MapPolylines:
    lane_ids = tuple(sorted(graph.lanes))
    index = {lane_id: i for i, lane_id in enumerate(lane_ids)}
    pts, lane, junction, crosswalk = [], [], [], []
    for lane_id in lane_ids:
        line = drop_repeated_points(np.asarray(graph.lanes[lane_id].centerline, np.float64))
        length = float(cumulative_arclength(line)[-1]) if len(line) > 1 else 0.0
        pieces = max(1, int(np.ceil(length / piece_m - 1e-9)))
        for k in range(pieces):
            s = np.linspace(k * length / pieces, (k + 1) * length / pieces, points)
            pts.append(_at_arclength(line, s))
            lane.append(index[lane_id])
            junction.append(graph.lanes[lane_id].junction_id is not None)
            crosswalk.append(False)
    for cw_id in sorted(graph.crosswalks):
        ring = np.asarray(graph.crosswalks[cw_id].polygon, np.float64)
        ring = drop_repeated_points(np.vstack([ring, ring[:1]]))
        total = float(cumulative_arclength(ring)[-1]) if len(ring) > 1 else 0.0
        pts.append(_at_arclength(ring, np.linspace(0.0, total, points)))
        lane.append(NONE)
        junction.append(False)
        crosswalk.append(True)
    arr = np.zeros((0, points, 2)) if not pts else np.stack(pts)
    tangents, junction_arr, crosswalk_arr = _tangents(arr), np.array(junction, bool), np.array(crosswalk, bool)
    shape, centre, axis = piece_shapes(arr, tangents, junction_arr, crosswalk_arr)
    return MapPolylines(arr, tangents, np.array(lane, np.int64), junction_arr, crosswalk_arr,
                        _relations(graph, lane_ids, index), lane_ids, shape, centre, axis)


def piece_shapes(points: np.ndarray, tangents: np.ndarray, junction: np.ndarray, crosswalk: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each piece in its own frame: (S, P, PIECE_CHANNELS) float32, and that frame's origin (S, 2) and
    x axis (S,) in the map frame. The origin is the centroid; the axis runs from the first point to the
    last, or to the middle one where they meet (a crosswalk's closed ring), or along map x where the
    piece has no length."""
    s, p = points.shape[:2]
    out = np.zeros((s, p, len(PIECE_CHANNELS)), np.float32)
    if s == 0:
        return out, np.zeros((0, 2)), np.zeros(0)
    centre = points.mean(axis=1)
    chord = points[:, -1] - points[:, 0]
    ring = np.linalg.norm(chord, axis=-1) < 1e-6
    chord[ring] = points[ring, p // 2] - points[ring, 0]
    flat = np.linalg.norm(chord, axis=-1) < 1e-6
    chord[flat] = (1.0, 0.0)
    axis = np.arctan2(chord[:, 1], chord[:, 0])
    c, sn = np.cos(axis)[:, None], np.sin(axis)[:, None]
    d = points - centre[:, None]
    out[..., 0] = (c * d[..., 0] + sn * d[..., 1]) / POSITION_SCALE_M
    out[..., 1] = (-sn * d[..., 0] + c * d[..., 1]) / POSITION_SCALE_M
    out[..., 2] = c * tangents[..., 0] + sn * tangents[..., 1]
    out[..., 3] = -sn * tangents[..., 0] + c * tangents[..., 1]
    out[..., 4] = junction[:, None]
    out[..., 5] = crosswalk[:, None]
    return out, centre, axis


def _at_arclength(line: np.ndarray, s: np.ndarray) -> np.ndarray:
    if len(line) < 2:
        return np.repeat(line[:1], len(s), axis=0)
    own = cumulative_arclength(line)
    return np.column_stack([np.interp(s, own, line[:, 0]), np.interp(s, own, line[:, 1])])


def _tangents(points: np.ndarray) -> np.ndarray:
    if points.shape[1] < 2:
        return np.zeros_like(points)
    d = np.diff(points, axis=1)
    d = np.concatenate([d, d[:, -1:]], axis=1)
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    return np.divide(d, norm, out=np.zeros_like(d), where=norm > 1e-9)


def _relations(graph: LaneGraph, lane_ids: tuple[str, ...], index: dict[str, int]) -> np.ndarray:
    rel = np.zeros((len(lane_ids), len(lane_ids)), np.int8)
    code = {name: i + 1 for i, name in enumerate(RELATIONS)}
    for a, lane_id in enumerate(lane_ids):
        lane = graph.lanes[lane_id]
        related = ([(s, "successor") for s in lane.successors] + [(p, "predecessor") for p in lane.predecessors]
                   + [(lane.left_neighbor, "left"), (lane.right_neighbor, "right")])
        for other, name in related:
            if other in index:
                rel[a, index[other]] = code[name]
        rel[a, a] = code["same"]
    return rel


def select_lanes(poly: MapPolylines | None, origin: np.ndarray, heading: np.ndarray, m: int, radius_m: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(n, m) polyline indices nearest first (NONE beyond the radius or the map), and (n,) the lane the
    target is on (NONE where it is on none), from targets' map-frame positions (n, 2) and headings (n,)."""
    n = len(origin)
    picked = np.full((n, m), NONE, np.int64)
    own = np.full(n, NONE, np.int64)
    if poly is None or len(poly) == 0 or n == 0:
        return picked, own
    take = min(m, len(poly))
    # Points first, (P, S): the nearest point of every piece is then a reduction over P whole arrays,
    # and squared distances spare a square root per point (about half of the selection's time).
    px, py = poly.points[..., 0].T, poly.points[..., 1].T
    pieces = np.arange(len(poly))
    cos_max = np.cos(OWN_LANE_MAX_HEADING)
    for a in range(0, n, _CHUNK):
        b = min(a + _CHUNK, n)
        dx = px[:, None, :] - origin[None, a:b, 0, None]  # (P, c, S)
        dy = py[:, None, :] - origin[None, a:b, 1, None]
        d2 = dx * dx
        d2 += dy * dy
        nearest_point = d2.argmin(axis=0)  # (c, S)
        d = np.sqrt(d2.min(axis=0))
        order = np.argsort(d, axis=1, kind="stable")[:, :take]
        close = np.take_along_axis(d, order, axis=1) <= radius_m
        picked[a:b, :take] = np.where(close, order, NONE)
        # The lane the target is on: the nearest lane piece that is close and points its way.
        tangent = poly.directions[pieces[None], nearest_point]  # (c, S, 2)
        along = tangent[..., 0] * np.cos(heading[a:b, None]) + tangent[..., 1] * np.sin(heading[a:b, None])
        ok = (poly.lane[None] >= 0) & (d <= OWN_LANE_MAX_M) & (along >= cos_max)
        best = np.where(ok, d, np.inf).argmin(axis=1)
        found = ok[np.arange(b - a), best]
        own[a:b] = np.where(found, poly.lane[best], NONE)
    return picked, own


def lane_features(poly: MapPolylines | None, picked: np.ndarray, own: np.ndarray, origin: np.ndarray,
                  heading: np.ndarray, points: int) -> dict[str, np.ndarray]:
    """The selected polylines of n targets: `pieces` (U, P, PIECE_CHANNELS), the U distinct pieces any
    target reads (at least one, zeros where none does, so no input is ever empty); `lane_index` (n, m)
    int64 into them; `lane_pose` (n, m, POSE_CHANNELS) float32; and `lane_mask` (n, m) float32. Empty
    slots point at piece 0 with a zero pose and mask."""
    n, m = picked.shape
    present = picked >= 0
    pose = np.zeros((n, m, len(POSE_CHANNELS)), np.float32)
    if poly is None or not present.any():
        return {"pieces": np.zeros((1, points, len(PIECE_CHANNELS)), np.float32),
                "lane_index": np.zeros((n, m), np.int64), "lane_pose": pose, "lane_mask": present.astype(np.float32)}
    used, inverse = np.unique(picked[present], return_inverse=True)
    index = np.zeros((n, m), np.int64)
    index[present] = inverse
    safe = np.where(present, picked, 0)
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    d = poly.centre[safe] - origin[:, None, :]
    rel_heading = poly.axis[safe] - heading[:, None]
    lane = poly.lane[safe]
    relation = np.where((own[:, None] >= 0) & (lane >= 0),
                        poly.relation[np.maximum(own, 0)[:, None], np.maximum(lane, 0)], 0)
    pose[..., 0] = (c * d[..., 0] + s * d[..., 1]) / POSITION_SCALE_M
    pose[..., 1] = (-s * d[..., 0] + c * d[..., 1]) / POSITION_SCALE_M
    pose[..., 2] = np.cos(rel_heading)
    pose[..., 3] = np.sin(rel_heading)
    pose[..., 4:] = relation[..., None] == np.arange(1, len(RELATIONS) + 1)
    pose *= present[..., None]
    return {"pieces": poly.shape[used], "lane_index": index, "lane_pose": pose,
            "lane_mask": present.astype(np.float32)}


def select_agents(xy: np.ndarray, frame: np.ndarray, targets: np.ndarray, n_agents: int, radius_m: float
                  ) -> np.ndarray:
    """(len(targets), n_agents) rows of each target's nearest other rows of the same frame within the
    radius, nearest first, NONE for empty slots; ties go to the lower row. `xy` (F, 2) are the current
    positions of all rows and `frame` (F,) the frame each belongs to."""
    out = np.full((len(targets), n_agents), NONE, np.int64)
    if len(targets) == 0:
        return out
    order = np.argsort(frame, kind="stable")
    starts = np.flatnonzero(np.r_[True, frame[order][1:] != frame[order][:-1]])
    bounds = dict(zip(frame[order][starts].tolist(), zip(starts.tolist(), np.r_[starts[1:], len(order)].tolist(),
                                                           strict=True), strict=True))
    by_frame = np.argsort(frame[targets], kind="stable")
    t_sorted = targets[by_frame]
    t_frames = frame[t_sorted]
    t_starts = np.flatnonzero(np.r_[True, t_frames[1:] != t_frames[:-1]])
    for lo, hi in zip(t_starts.tolist(), np.r_[t_starts[1:], len(t_sorted)].tolist(), strict=True):
        a, b = bounds[int(t_frames[lo])]
        rows = order[a:b]
        mine = t_sorted[lo:hi]
        gap = xy[mine][:, None, :] - xy[rows][None, :, :]
        dist = np.hypot(gap[..., 0], gap[..., 1])
        dist[mine[:, None] == rows[None, :]] = np.inf
        dist[dist > radius_m] = np.inf
        take = min(n_agents, len(rows))
        nearest = np.argsort(dist, axis=1, kind="stable")[:, :take]
        found = np.isfinite(np.take_along_axis(dist, nearest, axis=1))
        out[by_frame[lo:hi], :take] = np.where(found, rows[nearest], NONE)
    return out


def agent_features(history: dict[str, np.ndarray], picked: np.ndarray, origin: np.ndarray, heading: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The picked rows' histories (the `history` sub-key's columns) in each target's frame:
    (n, N, H, AGENT_CHANNELS) float32 and a (n, N) float32 mask; zeros where invalid or empty."""
    n, k = picked.shape
    h = history["history_valid"].shape[1]
    present = picked >= 0
    if not present.any():
        return np.zeros((n, k, h, len(AGENT_CHANNELS)), np.float32), np.zeros((n, k), np.float32)
    safe = np.where(present, picked, 0)
    valid = history["history_valid"][safe] & present[..., None]
    c, s = np.cos(heading)[:, None, None], np.sin(heading)[:, None, None]
    d = history["history_xy"][safe] - origin[:, None, None, :]
    rel_heading = history["history_rel_heading"][safe] + (history["heading"][safe] - heading[:, None])[..., None]
    types = history["type"][safe].astype(np.int64)
    onehot = (types[..., None] == np.arange(len(_TYPE_NAMES))).astype(np.float32)
    out = np.empty((n, k, h, len(AGENT_CHANNELS)), np.float32)
    out[..., 0] = (c * d[..., 0] + s * d[..., 1]) / POSITION_SCALE_M
    out[..., 1] = (-s * d[..., 0] + c * d[..., 1]) / POSITION_SCALE_M
    out[..., 2] = np.cos(rel_heading)
    out[..., 3] = np.sin(rel_heading)
    out[..., 4] = history["history_speed"][safe] / SPEED_SCALE_MPS
    out[..., 5] = 1.0
    out[..., 6:] = onehot[:, :, None, :]
    out *= valid[..., None]
    return out, (valid.any(axis=-1)).astype(np.float32)


@dataclass(frozen=True, slots=True)
class SceneRows:
    """What selection found for n targets, kept small: the ONNX inputs of any subset are built from it
    by `feeds`. `agent_table` holds the `history` columns of the rows that `agents` index."""

    history: np.ndarray  # (n, H, HISTORY_CHANNELS) float32, core.models.inputs.history_inputs
    origin: np.ndarray  # (n, 2) map frame
    heading: np.ndarray  # (n,)
    agents: np.ndarray  # (n, N) rows of agent_table, NONE for empty slots
    agent_table: dict[str, np.ndarray]
    lanes: np.ndarray  # (n, M) polylines of `poly`, NONE for empty slots
    own_lane: np.ndarray  # (n,)
    poly: MapPolylines | None
    lane_points: int

    def __len__(self) -> int:
        return len(self.history)

    def take(self, rows: np.ndarray) -> SceneRows:
        return SceneRows(self.history[rows], self.origin[rows], self.heading[rows], self.agents[rows],
                         self.agent_table, self.lanes[rows], self.own_lane[rows], self.poly, self.lane_points)

    def feeds(self, rows: np.ndarray | slice = slice(None)) -> dict[str, np.ndarray]:
        """The network's inputs for `rows`, by the ONNX input names."""
        origin, heading = self.origin[rows], self.heading[rows]
        agents, agent_mask = agent_features(self.agent_table, self.agents[rows], origin, heading)
        lanes = lane_features(self.poly, self.lanes[rows], self.own_lane[rows], origin, heading, self.lane_points)
        return {"history": self.history[rows], "agents": agents, "agent_mask": agent_mask, **lanes}


def scene_rows(history: dict[str, np.ndarray], targets: np.ndarray, frame: np.ndarray, poly: MapPolylines | None,
               n_agents: int, agent_radius_m: float, n_lanes: int, lane_radius_m: float,
               lane_points: int) -> SceneRows:
    """Select the context of rows `targets` of a `history` table whose rows belong to frames `frame`
    (training: every sample of a log, by timestamp; onboard: one frame). Only the rows some target
    picks are kept for the agent channels."""
    target_cols = {k: v[targets] for k, v in history.items()}
    origin, heading = current_pose(target_cols)
    picked = select_agents(history["history_xy"][:, -1], frame, targets, n_agents, agent_radius_m)
    used, local = np.unique(picked[picked >= 0], return_inverse=True)
    agents = np.full(picked.shape, NONE, np.int64)
    agents[picked >= 0] = local
    names = ("history_xy", "history_valid", "history_rel_heading", "heading", "history_speed", "type")
    table = {k: history[k][used] for k in names}
    lanes, own = select_lanes(poly, origin, heading, n_lanes, lane_radius_m)
    return SceneRows(history_inputs(target_cols), origin, heading, agents, table, lanes, own, poly, lane_points)


def concat_scene_rows(parts: list[SceneRows]) -> SceneRows:
    """Several SceneRows (logs, frames) as one. Parts on different maps (a job over several areas) get
    one polyline set, the maps' end to end, with each part's indices shifted onto it."""
    offsets = np.cumsum([0] + [len(p.agent_table["type"]) for p in parts[:-1]])
    agents = np.concatenate([np.where(p.agents >= 0, p.agents + o, NONE) for p, o in zip(parts, offsets, strict=True)])
    table = {k: np.concatenate([p.agent_table[k] for p in parts]) for k in parts[0].agent_table}
    poly, shifts = merge_polylines([p.poly for p in parts])
    lanes = np.concatenate([np.where(p.lanes >= 0, p.lanes + piece, NONE) for p, (piece, _) in zip(parts, shifts,
                                                                                                  strict=True)])
    own = np.concatenate([np.where(p.own_lane >= 0, p.own_lane + lane, NONE) for p, (_, lane) in zip(parts, shifts,
                                                                                                     strict=True)])
    return SceneRows(np.concatenate([p.history for p in parts]), np.concatenate([p.origin for p in parts]),
                     np.concatenate([p.heading for p in parts]), agents, table, lanes, own, poly,
                     parts[0].lane_points)


def merge_polylines(polys: list[MapPolylines | None]) -> tuple[MapPolylines | None, list[tuple[int, int]]]:
    """One MapPolylines for several (the same object counts once), and per entry the (piece, lane)
    index shift onto it. Lanes of different maps are unrelated (the relation matrix is block diagonal)."""
    distinct: list[MapPolylines] = []
    for p in polys:
        if p is not None and not any(p is d for d in distinct):
            distinct.append(p)
    if len(distinct) <= 1:
        return (distinct[0] if distinct else None), [(0, 0)] * len(polys)
    pieces = np.cumsum([0] + [len(d) for d in distinct])
    lanes = np.cumsum([0] + [len(d.lane_ids) for d in distinct])
    relation = np.zeros((lanes[-1], lanes[-1]), np.int8)
    for d, a in zip(distinct, lanes[:-1].tolist(), strict=True):
        relation[a:a + len(d.lane_ids), a:a + len(d.lane_ids)] = d.relation
    merged = MapPolylines(
        np.concatenate([d.points for d in distinct]), np.concatenate([d.directions for d in distinct]),
        np.concatenate([np.where(d.lane >= 0, d.lane + a, NONE) for d, a in zip(distinct, lanes[:-1].tolist(),
                                                                                 strict=True)]),
        np.concatenate([d.junction for d in distinct]), np.concatenate([d.crosswalk for d in distinct]), relation,
        tuple(f"{i}:{lane_id}" for i, d in enumerate(distinct) for lane_id in d.lane_ids),
        np.concatenate([d.shape for d in distinct]), np.concatenate([d.centre for d in distinct]),
        np.concatenate([d.axis for d in distinct]))
    shift = {id(d): (int(pieces[i]), int(lanes[i])) for i, d in enumerate(distinct)}
    return merged, [shift[id(p)] if p is not None else (0, 0) for p in polys]
