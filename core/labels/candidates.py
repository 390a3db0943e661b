"""Candidate lane sequences of every obstacle sample: the routes ahead on its current lane and on its
same-direction neighbours (a lane change), truncated to what it can reach within the horizon.

The reach is v * T + a * T^2 / 2 + margin (T the horizon, a LabelConfig.sequence_reach_accel_mps2), so
routes that split only beyond it are one candidate: within the horizon nobody can tell them apart.
Samples on one lane whose arclength and reach fall in the same buckets share one candidate set, computed
once per map with MapIndex.lane_sequences_ahead and memoised on the LaneGeometry (a map's lanes and
buckets are few; its samples are many).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.labels.classes import Relation
from core.labels.config import LabelConfig
from core.labels.lane_geometry import LaneGeometry

Candidate = tuple[tuple[int, ...], int]  # (lane codes of the route, Relation)


@dataclass(slots=True)
class Candidates:
    """Per sample up to K candidates; ids index `sequences` (lane-code tuples), -1 pads."""

    sequences: list[tuple[int, ...]]
    ids: np.ndarray  # (N, K) int32
    relation: np.ndarray  # (N, K) int8 Relation, 0 where padded
    set_of: np.ndarray  # (N,) int32 index of the sample's candidate set (-1 without a lane)
    member: np.ndarray  # (n_sequences + 1, n_lanes) bool: lane in sequence; the last row (id -1) is empty
    group_lanes: np.ndarray  # (n_sets + 1, 3, n_lanes) bool: lanes of the current / left / right routes


def reach_m(speed_mps: np.ndarray, config: LabelConfig) -> np.ndarray:
    t = config.horizon_s
    return speed_mps * t + 0.5 * config.sequence_reach_accel_mps2 * t * t + config.sequence_reach_margin_m


def build_candidates(
    geom: LaneGeometry, lane: np.ndarray, s_m: np.ndarray, speed_mps: np.ndarray, config: LabelConfig
) -> Candidates:
    n, k_max, n_lanes = len(lane), config.max_candidates, len(geom.lane_ids)
    has = lane >= 0
    bucket = config.sequence_bucket_m
    s_bucket = np.floor(np.maximum(s_m, 0.0) / bucket).astype(np.int64)
    r_bucket = np.ceil(reach_m(speed_mps, config) / bucket).astype(np.int64)
    keys = np.stack([np.where(has, lane, -1), np.where(has, s_bucket, 0), np.where(has, r_bucket, 0)], axis=1)
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    sequences: list[tuple[int, ...]] = []
    seq_id: dict[tuple[int, ...], int] = {}
    set_rows = []
    for lane_code, sb, rb in unique.tolist():
        if lane_code < 0:
            set_rows.append([])
            continue
        row = []
        for route, rel in candidate_set(geom, lane_code, sb, rb, config)[:k_max]:
            sid = seq_id.setdefault(route, len(sequences))
            if sid == len(sequences):
                sequences.append(route)
            row.append((sid, rel))
        set_rows.append(row)
    table_ids = np.full((len(unique), k_max), -1, np.int32)
    table_rel = np.zeros((len(unique), k_max), np.int8)
    group_lanes = np.zeros((len(unique) + 1, 3, n_lanes), bool)
    member = np.zeros((len(sequences) + 1, n_lanes), bool)
    for sid, route in enumerate(sequences):
        member[sid, list(route)] = True
    for u, row in enumerate(set_rows):
        for j, (sid, rel) in enumerate(row):
            table_ids[u, j], table_rel[u, j] = sid, rel
            group_lanes[u, _GROUP[rel]] |= member[sid]
    set_of = np.where(has, inverse, -1).astype(np.int32)
    ids = np.where(has[:, None], table_ids[inverse], -1).astype(np.int32)
    relation = np.where(has[:, None], table_rel[inverse], 0).astype(np.int8)
    return Candidates(sequences, ids, relation, set_of, member, group_lanes)


# Index of a relation in Candidates.group_lanes.
_GROUP = {int(Relation.CURRENT): 0, int(Relation.LEFT): 1, int(Relation.RIGHT): 2}


def candidate_set(geom: LaneGeometry, lane_code: int, s_bucket: int, r_bucket: int, config: LabelConfig) -> list[
    Candidate
]:
    """Routes from the lane, then from its left and right same-direction neighbours, for samples with
    s in [s_bucket, s_bucket + 1) buckets and reach up to r_bucket buckets. Memoised per map."""
    memo = geom.memo.setdefault("candidates", {})
    key = (lane_code, s_bucket, r_bucket, config.sequence_bucket_m)
    hit = memo.get(key)
    if hit is not None:
        return hit
    bucket = config.sequence_bucket_m
    s0 = min(s_bucket * bucket, float(geom.length_m[lane_code]))
    # The farthest any sample of the key can need: from the start of its s bucket, one bucket of s plus
    # its reach rounded up.
    length = (r_bucket + 1) * bucket
    out: list[Candidate] = [(r, int(Relation.CURRENT)) for r in _routes(geom, lane_code, s0, length)]
    x, y = geom.index.lane_point_at(geom.lane_ids[lane_code], s0)
    for neighbour, rel in ((geom.left[lane_code], Relation.LEFT), (geom.right[lane_code], Relation.RIGHT)):
        if neighbour < 0:
            continue
        s_n = _projected_s(geom, int(neighbour), x, y)
        out += [(r, int(rel)) for r in _routes(geom, int(neighbour), s_n, length)]
    memo[key] = out
    return out


def _routes(geom: LaneGeometry, lane_code: int, s_m: float, length_m: float) -> list[tuple[int, ...]]:
    routes = geom.index.lane_sequences_ahead(geom.lane_ids[lane_code], s_m, length_m)
    return [tuple(geom.code[lane_id] for lane_id in r) for r in routes]


def _projected_s(geom: LaneGeometry, lane_code: int, x: float, y: float) -> float:
    pts, s = geom.lane_polyline(lane_code)
    a, b = pts[:-1], pts[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", np.array([x, y]) - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    q = a + t[:, None] * ab
    i = int(np.argmin(np.hypot(q[:, 0] - x, q[:, 1] - y)))
    return float(s[i] + t[i] * math.hypot(*ab[i]))
