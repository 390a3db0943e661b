"""The lane-sequence label: which candidate lane sequence (core.labels.candidates) the obstacle followed
over the horizon, or a special value (core.labels.classes.Special), as Apollo labels its lane-sequence
model. Rules (docs/annotation.md):

- NO_LANE without a valid lane now; NOT_ENOUGH_FUTURE where the track does not cover the horizon.
- JITTERING where the obstacle crosses lane boundaries back and forth: the group of its nearest lane
  (current-lane routes / left-neighbour routes / right-neighbour routes) changes twice or more.
- At the horizon the obstacle is on a candidate when one of its matched lanes is in the candidate and
  it is within half that lane's width of its centreline (current-lane candidates: it stayed in lane), or
  within `lane_change_finish_fraction` of the width (neighbour candidates: the lane change is finished).
- One such candidate is the label. Several (they share their lanes so far, e.g. it stopped before a
  fork) are told apart by the lanes it drives on after the horizon, up to `disambiguation_s` more.
  None, or a tie that stays, is AMBIGUOUS (a lane change in progress, a turn into no mapped lane).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.labels.batch import TrackBatch
from core.labels.candidates import Candidates
from core.labels.classes import Relation, Special
from core.labels.config import LabelConfig
from core.labels.lane_assignment import Assignment
from core.labels.lane_geometry import LaneGeometry, Matches

GROUP_NONE, GROUP_CURRENT, GROUP_LEFT, GROUP_RIGHT = -1, 0, 1, 2


@dataclass(slots=True)
class SequenceLabels:
    label: np.ndarray  # (N,) int8: candidate index, or Special
    group_end: np.ndarray  # (N,) int8 group of the nearest lane at the horizon (GROUP_*)
    jittering: np.ndarray  # (N,) bool


def horizon_rows(batch: TrackBatch, config: LabelConfig) -> np.ndarray:
    """(N, H + 1) row of each sample's track at t, t + step, ..., t + horizon (-1 where none)."""
    rows = np.arange(len(batch))
    return np.stack([batch.index_after(rows, k * config.step_s) for k in range(config.horizon_steps + 1)], axis=1)


def label_lane_sequences(
    batch: TrackBatch,
    geom: LaneGeometry,
    assignment: Assignment,
    cands: Candidates,
    steps: np.ndarray,
    config: LabelConfig,
) -> SequenceLabels:
    n = len(batch)
    m = assignment.matches
    has_lane = assignment.lane >= 0
    end = steps[:, -1]
    enough = batch.enough_future & (end >= 0) & has_lane

    # Group of the nearest lane at every step of the horizon.
    lane_k = np.where(steps >= 0, assignment.lane[np.maximum(steps, 0)], -1)
    on = lane_k >= 0
    set_k = cands.set_of[:, None]
    safe = np.maximum(lane_k, 0)
    in_group = [cands.group_lanes[set_k, g, safe] & on for g in range(3)]
    group = np.where(in_group[0], GROUP_CURRENT,
                     np.where(in_group[1], GROUP_LEFT, np.where(in_group[2], GROUP_RIGHT, GROUP_NONE)))
    # Carry the last known group over steps where the nearest lane is in no group, so an unmatched
    # sample in between is not counted as a crossing.
    idx = np.where(group >= 0, np.arange(group.shape[1])[None, :], 0)
    np.maximum.accumulate(idx, axis=1, out=idx)
    filled = np.take_along_axis(group, idx, axis=1)
    known = np.take_along_axis(group >= 0, idx, axis=1)
    switches = np.sum((filled[:, 1:] != filled[:, :-1]) & known[:, 1:] & known[:, :-1], axis=1)
    jittering = enough & (switches >= 2)

    # Candidates the obstacle is on at the horizon.
    e = np.maximum(end, 0)
    ok = _on_candidates(geom, cands, m.lane[e], m.distance_m[e], m.valid[e], config,
                        finish=config.lane_change_finish_fraction)
    ok &= enough[:, None]
    count = ok.sum(axis=1)
    ties = np.flatnonzero(enough & (count > 1) & ~jittering)
    if len(ties):
        ok[ties] = _disambiguate(batch, geom, cands, m, ties, ok[ties], config)
        count[ties] = ok[ties].sum(axis=1)

    label = np.full(n, int(Special.AMBIGUOUS), np.int8)
    single = count == 1
    label[single] = np.argmax(ok[single], axis=1)
    label[jittering] = int(Special.JITTERING)
    label[~(batch.enough_future & (end >= 0))] = int(Special.NOT_ENOUGH_FUTURE)
    label[~has_lane] = int(Special.NO_LANE)
    group_end = np.where(enough, group[:, -1], GROUP_NONE).astype(np.int8)
    return SequenceLabels(label, group_end, jittering)


def _on_candidates(
    geom: LaneGeometry,
    cands: Candidates,
    lanes: np.ndarray,
    distance: np.ndarray,
    valid: np.ndarray,
    config: LabelConfig,
    finish: float | None,
    rows: np.ndarray | None = None,
) -> np.ndarray:
    """(n, K) whether a matched lane (n, k) lies in each candidate within its tolerance: half the width,
    or `finish` of it for neighbour candidates (None: half the width for all)."""
    ids = cands.ids if rows is None else cands.ids[rows]
    rel = cands.relation if rows is None else cands.relation[rows]
    safe = np.maximum(lanes, 0)
    member = cands.member[ids[:, :, None], safe[:, None, :]] & valid[:, None, :] & (lanes >= 0)[:, None, :]
    frac = np.full(rel.shape, 0.5) if finish is None else np.where(rel == int(Relation.CURRENT), 0.5, finish)
    tol = frac[:, :, None] * geom.width_m[safe][:, None, :]
    return np.any(member & (distance[:, None, :] <= tol), axis=2) & (ids >= 0)


def _disambiguate(
    batch: TrackBatch,
    geom: LaneGeometry,
    cands: Candidates,
    m: Matches,
    rows: np.ndarray,
    ok: np.ndarray,
    config: LabelConfig,
) -> np.ndarray:
    """Narrow ties with the lanes driven after the horizon; stop once one candidate is left, the track
    ends, or the obstacle is on none of the tied candidates any more (then the tie stays)."""
    ok = ok.copy()
    active = np.ones(len(rows), bool)
    extra = int(round(config.disambiguation_s / config.step_s))
    for j in range(1, extra + 1):
        live = np.flatnonzero(active)
        if len(live) == 0:
            break
        r = batch.index_after(rows[live], config.horizon_s + j * config.step_s)
        gone = r < 0
        rs = np.maximum(r, 0)
        on = _on_candidates(geom, cands, m.lane[rs], m.distance_m[rs], m.valid[rs], config, None, rows[live])
        narrowed = ok[live] & on
        keeps = narrowed.any(axis=1) & ~gone
        ok[live[keeps]] = narrowed[keeps]
        done = gone | ~keeps | (narrowed.sum(axis=1) == 1)
        active[live[done]] = False
    return ok
