"""Obstacle priority per sample, as Apollo's prioritiser assigns it onboard (docs/annotation.md, "Priority").

With the ego's pose (and plan) at the frame:
- IGNORE: behind the ego (its centre more than half an ego length behind the ego's centre, along the
  ego's heading) and moving away from it (positive range rate);
- CAUTION: within `caution_range_m` and either its footprint or its constant-velocity path over
  `caution_cv_horizon_s` comes within the ego's half width (+ its own, + a margin) of the ego's planned
  path, or it is inside the junction the ego is in or whose polygon its plan reaches within
  `ego_junction_lookahead_m`; at most `caution_max` per frame, the nearest (the rest are NORMAL);
- NORMAL otherwise.
The frame's plan is the latest one not newer than the frame and at most `plan_max_age_s` old, from the
frame's time on; without one the ego's constant-velocity path over `ego_cv_path_s` stands in.

Fallback without an ego (no pose within `pose_max_gap_s` of the frame, e.g. every NGSIM log): every
obstacle is NORMAL, and `priority_has_ego` is False. Without an ego there is no path to be cautious
about; "nearest to another agent" would mark most of a dense highway caution and mean nothing.
"""

from __future__ import annotations

import numpy as np
import shapely

from core.labels.batch import TrackBatch
from core.labels.classes import Priority
from core.labels.config import LabelConfig
from core.labels.junction_exit import junction_polygons
from core.labels.lane_geometry import LaneGeometry
from core.logs.contract import DriveLog


def label_priority(
    batch: TrackBatch, log: DriveLog, geom: LaneGeometry, config: LabelConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(priority (N,) int8, has_ego (N,) bool)."""
    n = len(batch)
    priority = np.full(n, int(Priority.NORMAL), np.int8)
    has_ego = np.zeros(n, bool)
    if n == 0 or not log.ego_poses:
        return priority, has_ego
    frames, frame_of = np.unique(batch.t_ns, return_inverse=True)
    frame_of = frame_of.reshape(-1)
    pose = _poses_at(log, frames, config)
    ok_frame = ~np.isnan(pose[:, 0])
    has_ego = ok_frame[frame_of]
    rows = np.flatnonzero(has_ego)
    if len(rows) == 0:
        return priority, has_ego
    paths = _ego_paths(log, frames, pose, ok_frame, config)
    entering = _ego_junction(geom, paths, pose, ok_frame, config)

    f = frame_of[rows]
    ex, ey, eh, evx, evy = (pose[f, i] for i in range(5))
    dx, dy = batch.x[rows] - ex, batch.y[rows] - ey
    dist = np.hypot(dx, dy)
    along = dx * np.cos(eh) + dy * np.sin(eh)
    range_rate = dx * (batch.vx[rows] - evx) + dy * (batch.vy[rows] - evy)
    ignore = (along < -0.5 * config.ego_length_m) & (range_rate > 0.0)

    near = np.flatnonzero((dist <= config.caution_range_m) & ~ignore)
    r = rows[near]
    half_ego = 0.5 * config.ego_width_m + config.caution_path_margin_m
    boxes = _footprints(batch, r)
    t = config.caution_cv_horizon_s
    ends = np.stack([batch.x[r] + batch.vx[r] * t, batch.y[r] + batch.vy[r] * t], axis=1)
    starts = np.stack([batch.x[r], batch.y[r]], axis=1)
    cv = shapely.linestrings(np.stack([starts, ends + 1e-6], axis=1))
    lines = paths[f[near]]
    on_path = (shapely.distance(lines, boxes) <= half_ego) | (
        shapely.distance(lines, cv) <= half_ego + 0.5 * batch.width[r]
    )
    in_junction = np.zeros(len(r), bool)
    jr = entering[f[near]]
    for j in np.unique(jr[jr >= 0]).tolist():
        sel = jr == j
        in_junction[sel] = shapely.intersects_xy(junction_polygons(geom)[j], batch.x[r[sel]], batch.y[r[sel]])
    caution = near[on_path | in_junction]
    priority[rows[ignore]] = Priority.IGNORE
    # At most caution_max per frame, the nearest: rank caution rows by (frame, distance).
    order = caution[np.lexsort((dist[caution], f[caution]))]
    fo = f[order]
    first = np.searchsorted(fo, fo)
    keep = order[np.arange(len(order)) - first < config.caution_max]
    priority[rows[keep]] = Priority.CAUTION
    return priority, has_ego


def _poses_at(log: DriveLog, frames: np.ndarray, config: LabelConfig) -> np.ndarray:
    """(F, 5) x, y, heading, vx, vy of the pose nearest each frame time; NaN where none is close."""
    poses = sorted(log.ego_poses, key=lambda p: p.timestamp_ns)
    ts = np.array([p.timestamp_ns for p in poses], np.int64)
    values = np.array([(p.x, p.y, p.heading, p.vx, p.vy) for p in poses], np.float64)
    j = np.clip(np.searchsorted(ts, frames), 1, len(ts) - 1) if len(ts) > 1 else np.zeros(len(frames), np.int64)
    i = np.where(np.abs(ts[j - 1] - frames) < np.abs(ts[j] - frames), j - 1, j) if len(ts) > 1 else j
    out = values[i].copy()
    out[np.abs(ts[i] - frames) > config.pose_max_gap_s * 1e9] = np.nan
    return out


def _ego_paths(
    log: DriveLog, frames: np.ndarray, pose: np.ndarray, ok: np.ndarray, config: LabelConfig
) -> np.ndarray:
    """(F,) the ego's path at each frame as a LineString (None where there is no pose)."""
    plans = sorted(log.plans, key=lambda p: p.timestamp_ns)
    plan_ts = np.array([p.timestamp_ns for p in plans], np.int64)
    k = np.searchsorted(plan_ts, frames, side="right") - 1
    coords = []
    for fi, t in enumerate(frames.tolist()):
        if not ok[fi]:
            coords.append(None)
            continue
        pts = None
        if k[fi] >= 0 and t - plan_ts[k[fi]] <= config.plan_max_age_s * 1e9:
            plan = plans[k[fi]]
            age_s = (t - plan.timestamp_ns) / 1e9
            pts = [(p.x, p.y) for p in plan.points if p.relative_time_s >= age_s - 1e-6]
        if not pts or len(pts) < 2:
            x, y, _, vx, vy = pose[fi]
            pts = [(x, y), (x + vx * config.ego_cv_path_s + 1e-6, y + vy * config.ego_cv_path_s)]
        coords.append(np.asarray(pts, np.float64))
    lines = np.empty(len(frames), dtype=object)
    for fi, c in enumerate(coords):
        lines[fi] = None if c is None else shapely.linestrings(c)
    return lines


def _ego_junction(
    geom: LaneGeometry, paths: np.ndarray, pose: np.ndarray, ok: np.ndarray, config: LabelConfig
) -> np.ndarray:
    """(F,) junction code the ego is in or whose polygon its path reaches within the lookahead; -1."""
    out = np.full(len(paths), -1, np.int64)
    if not geom.junction_ids:
        return out
    for fi in np.flatnonzero(ok).tolist():
        head = shapely.line_interpolate_point(paths[fi], np.linspace(0.0, config.ego_junction_lookahead_m, 16))
        head = np.concatenate([[shapely.points(pose[fi, 0], pose[fi, 1])], head])
        for j in range(len(geom.junction_ids)):
            if shapely.intersects(junction_polygons(geom)[j], head).any():
                out[fi] = j
                break
    return out


def _footprints(batch: TrackBatch, rows: np.ndarray) -> np.ndarray:
    c, s = np.cos(batch.heading[rows]), np.sin(batch.heading[rows])
    hl, hw = 0.5 * batch.length[rows], 0.5 * batch.width[rows]
    corners = []
    for sl, sw in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        x = batch.x[rows] + sl * hl * c - sw * hw * s
        corners.append(np.stack([x, batch.y[rows] + sl * hl * s + sw * hw * c], axis=1))
    return shapely.polygons(np.stack(corners, axis=1))
