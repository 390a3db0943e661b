"""Junction scenario and the intersection-exit label (docs/annotation.md, "Junction exit").

An obstacle is in junction J when its lane belongs to J, or when it has no lane and stands inside J's
polygon; it is approaching J when its lane leads into J and it is within `junction_approach_m` of J's
polygon. Its available exits are the lanes leaving J that its lane reaches through J (all of J's exits
for an obstacle without a lane). The label is the exit lane it is first matched to after entering J,
searched up to `exit_search_s` ahead, encoded as Apollo does: the exit's start point seen from the
obstacle, as one of 12 sectors of 30 degrees (sector 0 straight ahead, counter-clockwise), with a
12-long mask of the sectors that hold an available exit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely import STRtree

from core.labels.batch import TrackBatch
from core.labels.classes import N_SECTORS, Scenario, Special
from core.labels.config import LabelConfig
from core.labels.lane_assignment import Assignment
from core.labels.lane_geometry import LaneGeometry, wrap


@dataclass(slots=True)
class ExitLabels:
    junction: np.ndarray  # (N,) int16 junction code (LaneGeometry.junction_ids), -1 none
    scenario: np.ndarray  # (N,) int8 Scenario
    slots: np.ndarray  # (N, 12) int32 lane code of the available exit in each sector (the nearest), -1
    exit_lane: np.ndarray  # (N,) int32 lane code of the exit taken, -1 where not found
    label: np.ndarray  # (N,) int8 sector of the exit taken, or Special

    @property
    def mask(self) -> np.ndarray:
        return self.slots >= 0

    @property
    def onehot(self) -> np.ndarray:
        hot = np.zeros(self.slots.shape, bool)
        rows = np.flatnonzero(self.label >= 0)
        hot[rows, self.label[rows]] = True
        return hot


def sector_of(dx: np.ndarray, dy: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Apollo's sector of a point at (dx, dy) from an obstacle with `heading`: sector k is centred on
    k * 30 degrees counter-clockwise from straight ahead (0 ahead, 3 left, 6 behind, 9 right)."""
    angle = wrap(np.arctan2(dy, dx) - heading)
    return np.floor(angle / (2.0 * math.pi) * N_SECTORS + 0.5).astype(np.int64) % N_SECTORS


def label_exits(batch: TrackBatch, geom: LaneGeometry, a: Assignment, config: LabelConfig) -> ExitLabels:
    n = len(batch)
    junction = np.full(n, -1, np.int64)
    slots = np.full((n, N_SECTORS), -1, np.int32)
    exit_lane = np.full(n, -1, np.int32)
    label = np.full(n, int(Special.NOT_APPLICABLE), np.int8)
    scenario = np.full(n, int(Scenario.REGULAR_ROAD), np.int8)
    if not geom.junction_ids or n == 0:
        return ExitLabels(junction.astype(np.int16), scenario, slots, exit_lane, label)
    polygons = junction_polygons(geom)
    points = shapely.points(batch.x, batch.y)
    pi, pj = _tree(geom).query(points, predicate="dwithin", distance=config.junction_approach_m)
    dist = shapely.distance(polygons[pj], points[pi])
    lane = a.lane
    vehicle = ~batch.pedestrian
    safe = np.maximum(lane, 0)

    # In a junction through the lane; else approaching (or inside) the nearest junction the lane leads into.
    in_lane_j = np.where((lane >= 0) & vehicle, geom.junction[safe], -1)
    junction[in_lane_j >= 0] = in_lane_j[in_lane_j >= 0]
    leads = _leads_into(geom, config)[safe[pi], pj] & (lane[pi] >= 0) & vehicle[pi]
    inside_no_lane = (dist <= 0.0) & (lane[pi] < 0) & vehicle[pi]
    use = (leads | inside_no_lane) & (junction[pi] < 0)
    order = np.lexsort((dist[use], pi[use]))
    first = np.unique(pi[use][order], return_index=True)[1]
    junction[pi[use][order][first]] = pj[use][order][first]
    scenario[junction >= 0] = Scenario.JUNCTION
    # Pedestrians have no exits, but near a junction they are in the junction scenario all the same.
    scenario[np.unique(pi[batch.pedestrian[pi]])] = Scenario.JUNCTION

    rows = np.flatnonzero(junction >= 0)
    if len(rows) == 0:
        return ExitLabels(junction.astype(np.int16), scenario, slots, exit_lane, label)
    key_lane = np.where(lane[rows] >= 0, lane[rows], -1)
    keys, inverse = np.unique(np.stack([key_lane, junction[rows]], axis=1), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    exit_sets = [_exits(geom, int(lc), int(j), config) for lc, j in keys.tolist()]
    sizes = np.array([len(e) for e in exit_sets], np.int64)
    flat = np.array([x for e in exit_sets for x in e], np.int64)
    # Every (sample, available exit) pair: the sample's key's run of `flat`, repeated per sample.
    counts = sizes[inverse]
    pair_row = np.repeat(rows, counts)
    starts = np.repeat((np.cumsum(sizes) - sizes)[inverse], counts)
    pair_exit = flat[starts + np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)]
    dx = geom.start_xy[pair_exit, 0] - batch.x[pair_row]
    dy = geom.start_xy[pair_exit, 1] - batch.y[pair_row]
    sector = sector_of(dx, dy, batch.heading[pair_row])
    # One exit per sector and sample: the nearest, as a fixed-size input has one slot per sector.
    order = np.lexsort((np.hypot(dx, dy), sector, pair_row))
    pr, ps, pe = pair_row[order], sector[order], pair_exit[order]
    first = np.ones(len(pr), bool)
    first[1:] = (pr[1:] != pr[:-1]) | (ps[1:] != ps[:-1])
    slots[pr[first], ps[first]] = pe[first]

    taken = _exit_taken(batch, geom, a, junction, rows, config)
    found = taken >= 0
    exit_lane[rows[found]] = lane[taken[found]]
    label[rows] = int(Special.NOT_ENOUGH_FUTURE)
    # An exit its lane does not lead to (a turn the map has no lane for) cannot be a class of the mask.
    available = np.zeros(len(rows), bool)
    match = pair_exit == np.repeat(np.where(found, exit_lane[rows], -2), counts)
    available[np.repeat(np.arange(len(rows)), counts)[match]] = True
    label[rows[found & ~available]] = int(Special.AMBIGUOUS)
    hit = rows[found & available]
    e = exit_lane[hit]
    label[hit] = sector_of(geom.start_xy[e, 0] - batch.x[hit], geom.start_xy[e, 1] - batch.y[hit], batch.heading[hit])
    return ExitLabels(junction.astype(np.int16), scenario, slots, exit_lane, label)


def _exit_taken(
    batch: TrackBatch, geom: LaneGeometry, a: Assignment, junction: np.ndarray, rows: np.ndarray, config: LabelConfig
) -> np.ndarray:
    """Row at which each sample of `rows` is first on an exit lane of its junction after entering it,
    within exit_search_s and without a gap in the track; -1 where none."""
    n = len(batch)
    out = np.full(len(rows), -1, np.int64)
    lane = a.lane
    safe = np.maximum(lane, 0)
    polygons = junction_polygons(geom)
    horizon_ns = int(round(config.exit_search_s * 1e9))
    for j in np.unique(junction[rows]).tolist():
        sel = np.flatnonzero(junction[rows] == j)
        r = rows[sel]
        inside = ((lane >= 0) & (geom.junction[safe] == j)) | shapely.intersects_xy(polygons[j], batch.x, batch.y)
        exits = np.zeros(len(geom.lane_ids), bool)
        exits[list(_all_exits(geom, j))] = True
        on_exit = (lane >= 0) & exits[safe]
        entry = _next_true(inside)[r]
        ok = entry < n
        ok[ok] &= batch.segment[entry[ok]] == batch.segment[r[ok]]
        leave = np.full(len(r), n)
        leave[ok] = _next_true(on_exit)[entry[ok]]
        ok &= leave < n
        ok[ok] &= batch.segment[leave[ok]] == batch.segment[r[ok]]
        ok[ok] &= batch.t_ns[leave[ok]] - batch.t_ns[r[ok]] <= horizon_ns
        out[sel[ok]] = leave[ok]
    return out


def _next_true(flag: np.ndarray) -> np.ndarray:
    """For each index i the smallest k >= i with flag[k], or len(flag)."""
    n = len(flag)
    idx = np.where(flag, np.arange(n), n)
    return np.minimum.accumulate(idx[::-1])[::-1]


def junction_polygons(geom: LaneGeometry) -> np.ndarray:
    """(J,) shapely polygons of the map's junctions in code order."""
    memo = geom.memo.setdefault("junction_polygons", {})
    if "polygons" not in memo:
        graph = geom.index.graph
        polygons = np.empty(len(geom.junction_ids), dtype=object)
        for i, j in enumerate(geom.junction_ids):
            polygons[i] = shapely.Polygon(graph.junctions[j].polygon)
        memo["polygons"] = polygons
    return memo["polygons"]


def _tree(geom: LaneGeometry) -> STRtree:
    memo = geom.memo.setdefault("junction_polygons", {})
    if "tree" not in memo:
        memo["tree"] = STRtree(junction_polygons(geom))
    return memo["tree"]


def _leads_into(geom: LaneGeometry, config: LabelConfig) -> np.ndarray:
    """(n_lanes, n_junctions) whether a lane (outside the junction) reaches the junction's exits."""
    memo = geom.memo.setdefault("leads_into", {})
    key = config.junction_approach_m
    if key not in memo:
        table = np.zeros((len(geom.lane_ids), len(geom.junction_ids)), bool)
        for j in range(len(geom.junction_ids)):
            for lc in range(len(geom.lane_ids)):
                table[lc, j] = geom.junction[lc] != j and bool(_exits(geom, lc, j, config))
        memo[key] = table
    return memo[key]


def _all_exits(geom: LaneGeometry, j: int) -> tuple[int, ...]:
    """Lanes that leave junction j: successors of its lanes outside it."""
    inside = np.flatnonzero(geom.junction == j)
    return tuple(sorted({s for lc in inside.tolist() for s in geom.successors[lc] if geom.junction[s] != j}))


def _exits(geom: LaneGeometry, lane: int, j: int, config: LabelConfig) -> tuple[int, ...]:
    """Exit lanes of junction j reachable from `lane` through j (lane -1: every exit of j). Before the
    junction, lanes are followed at most junction_approach_m past the end of `lane`. Memoised."""
    memo = geom.memo.setdefault("exits", {})
    key = (lane, j, config.junction_approach_m)
    if key in memo:
        return memo[key]
    if lane < 0:
        memo[key] = _all_exits(geom, j)
        return memo[key]
    out: set[int] = set()
    seen = {lane}
    # (lane, distance from the end of the start lane to this lane's start)
    stack = [(lane, -float(geom.length_m[lane]))]
    while stack:
        lc, d = stack.pop()
        inside = geom.junction[lc] == j
        if not inside and d > config.junction_approach_m:
            continue
        for s in geom.successors[lc]:
            if inside and geom.junction[s] != j:
                out.add(s)
            elif s not in seen:
                seen.add(s)
                stack.append((s, d + float(geom.length_m[lc])))
    memo[key] = tuple(sorted(out))
    return memo[key]
