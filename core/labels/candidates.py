"""Candidate lane sequences of every obstacle sample: the routes ahead on its current lane and on its
same-direction neighbours (a lane change), truncated to what it can reach within the horizon.

The reach is v * T + a * T^2 / 2 + margin (T the horizon, a LabelConfig.sequence_reach_accel_mps2), so
routes that split only beyond it are one candidate: within the horizon nobody can tell them apart.
Samples on one lane whose arclength and reach fall in the same buckets share one candidate set, computed
once per map with MapIndex.lane_sequences_ahead and memoised on the LaneGeometry (a map's lanes and
buckets are few; its samples are many).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.labels.classes import Relation
from core.labels.config import LabelConfig
from core.labels.lane_assignment import Assignment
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


def current_lanes(a: Assignment, config: LabelConfig) -> np.ndarray:
    """(N, k) lane codes the obstacle is on now: its assigned lane first, then any other valid match
    whose centreline passes within `fork_tolerance_m` of the assigned lane's there (-1 pads). Where lanes
    fork or merge they overlap for metres, and which one is nearest is decided by centimetres of noise.
    Centreline separation is the difference of the signed lateral offsets: an obstacle on the boundary
    of two side-by-side lanes is 1.75 m from both, but their centrelines are a lane width apart."""
    m = a.matches
    has = a.lane >= 0
    separation = np.abs(m.lateral_m - a.lateral_m[:, None])
    close = m.valid & (separation <= config.fork_tolerance_m) & (m.lane != a.lane[:, None]) & has[:, None]
    others = np.sort(np.where(close, m.lane, np.iinfo(np.int32).max), axis=1)
    others = np.where(others == np.iinfo(np.int32).max, -1, others)
    return np.concatenate([a.lane[:, None], others[:, :-1]], axis=1).astype(np.int32)


def build_candidates(geom: LaneGeometry, a: Assignment, speed_mps: np.ndarray, config: LabelConfig) -> Candidates:
    lanes = current_lanes(a, config)
    k_max, n_lanes = config.max_candidates, len(geom.lane_ids)
    has = lanes[:, 0] >= 0
    bucket = config.sequence_bucket_m
    s_bucket = np.floor(np.maximum(a.s_m, 0.0) / bucket).astype(np.int64)
    r_bucket = np.ceil(reach_m(speed_mps, config) / bucket).astype(np.int64)
    keys = np.concatenate(
        [np.where(has[:, None], lanes, -1), np.stack([np.where(has, s_bucket, 0), np.where(has, r_bucket, 0)], 1)],
        axis=1,
    )
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    sequences: list[tuple[int, ...]] = []
    seq_id: dict[tuple[int, ...], int] = {}
    set_rows: list[list[tuple[int, int]]] = []
    group_rows: list[list[set[int]]] = []
    for key in unique.tolist():
        *key_lanes, sb, rb = key
        if key_lanes[0] < 0:
            set_rows.append([])
            group_rows.append([set(), set(), set()])
            continue
        current = [lc for lc in key_lanes if lc >= 0]
        found: list[Candidate] = []
        for lane_code in current:
            found += candidate_set(geom, lane_code, rb, config, anchor=(key_lanes[0], sb))
        on_now = {
            int(Relation.CURRENT): set(current),
            int(Relation.LEFT): {int(geom.left[lc]) for lc in current},
            int(Relation.RIGHT): {int(geom.right[lc]) for lc in current},
        }
        row, seen, lanes_of = [], set(), [set(), set(), set()]
        # Current-lane routes of every current lane first, then the neighbours', each without repeats.
        for route, rel in sorted(found, key=lambda c: _GROUP[c[1]]):
            lanes_of[_GROUP[rel]].update(route)
            # Overlapping current lanes give one path several routes ([in, fork_a], [fork_a, out], and at a
            # merge [a, out], [b, out], [out]); drop leading lanes whose successor the obstacle is on too.
            while len(route) > 1 and route[1] in on_now[rel]:
                route = route[1:]
            # Routes that differ only in which of the overlapping lanes they start on are one path.
            signature = (rel, route[1:]) if len(route) > 1 and route[0] in on_now[rel] else (rel, route)
            if signature in seen:
                continue
            seen.add(signature)
            sid = seq_id.setdefault(route, len(sequences))
            if sid == len(sequences):
                sequences.append(route)
            row.append((sid, rel))
        set_rows.append(row[:k_max])
        group_rows.append(lanes_of)
    table_ids = np.full((len(unique), k_max), -1, np.int32)
    table_rel = np.zeros((len(unique), k_max), np.int8)
    group_lanes = np.zeros((len(unique) + 1, 3, n_lanes), bool)
    member = np.zeros((len(sequences) + 1, n_lanes), bool)
    for sid, route in enumerate(sequences):
        member[sid, list(route)] = True
    for u, row in enumerate(set_rows):
        for j, (sid, rel) in enumerate(row):
            table_ids[u, j], table_rel[u, j] = sid, rel
        # Groups keep the dropped leading lanes: the obstacle may still be matched to them.
        for g, lanes_g in enumerate(group_rows[u]):
            group_lanes[u, g, sorted(lanes_g)] = True
    set_of = np.where(has, inverse, -1).astype(np.int32)
    ids = np.where(has[:, None], table_ids[inverse], -1).astype(np.int32)
    relation = np.where(has[:, None], table_rel[inverse], 0).astype(np.int8)
    return Candidates(sequences, ids, relation, set_of, member, group_lanes)


# Index of a relation in Candidates.group_lanes, which is also the order candidates are listed in.
_GROUP = {int(Relation.CURRENT): 0, int(Relation.LEFT): 1, int(Relation.RIGHT): 2}


def candidate_set(
    geom: LaneGeometry, lane_code: int, r_bucket: int, config: LabelConfig, anchor: tuple[int, int]
) -> list[Candidate]:
    """Routes from `lane_code`, then from its left and right same-direction neighbours, for samples
    whose assigned lane and s bucket are `anchor` and whose reach is up to r_bucket buckets. The start
    on any other lane is the projection of the anchor point. Memoised per map."""
    memo = geom.memo.setdefault("candidates", {})
    key = (lane_code, anchor, r_bucket, config.sequence_bucket_m)
    hit = memo.get(key)
    if hit is not None:
        return hit
    bucket = config.sequence_bucket_m
    anchor_lane, anchor_bucket = anchor
    s_anchor = min(anchor_bucket * bucket, float(geom.length_m[anchor_lane]))
    # The farthest any sample of the key can need: from the start of its s bucket, one bucket of s plus
    # its reach rounded up.
    length = (r_bucket + 1) * bucket
    x, y = geom.index.lane_point_at(geom.lane_ids[anchor_lane], s_anchor)
    s0 = s_anchor if lane_code == anchor_lane else _projected_s(geom, lane_code, x, y)
    out: list[Candidate] = [(r, int(Relation.CURRENT)) for r in _routes(geom, lane_code, s0, length)]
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
    s, _, _ = geom.project(np.array([x]), np.array([y]), np.array([lane_code]))
    return float(s[0])
