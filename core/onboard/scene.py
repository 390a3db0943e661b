"""The map-based features of a frame's obstacles, from their buffered tracks, with the annotation's own
functions: lane assignment, candidate lane sequences, junction exits and the `lane_sequence` and
`junction` sub-keys (core/labels), and each obstacle's priority against the ego's pose and plan
(core/labels/priority.py). Each depends only on an obstacle's current sample, the map and the ego, so a
frame gives the rows the log-wide annotation gives at that time."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from core.labels.batch import build_batch
from core.labels.candidates import build_candidates
from core.labels.config import LabelConfig
from core.labels.junction_exit import label_exits
from core.labels.lane_assignment import assign_lanes
from core.labels.lane_features import junction_exit_features, lane_sequence_features
from core.labels.lane_geometry import LaneGeometry
from core.labels.priority import label_priority
from core.logs.contract import DriveLog, EgoPose, PlannedTrajectory
from core.logs.tracks import Track


@dataclass(slots=True)
class FrameScene:
    features: dict[str, dict[str, np.ndarray]]  # "lane_sequence" and "junction" sub-keys, one row per track
    labels: dict[str, np.ndarray]  # the scene columns the generator reads (lane_index, scenario, ...)
    sequences: list[tuple[int, ...]]  # lane codes of the candidate ids in labels["lane_sequence_candidates"]


def frame_scene(tracks: Mapping[str, Track], geom: LaneGeometry, config: LabelConfig,
                ego: EgoPose | None = None, plan: PlannedTrajectory | None = None, full: bool = True) -> FrameScene:
    """Rows in track-id order (as core.features.history.current_history), each at its track's last sample.
    Without an ego pose (or one further than pose_max_gap_s from the frame) every obstacle is NORMAL, as in
    the annotation of a log without one.

    With `full=False` only the priority: what dispatch reads. The lanes, candidate sequences and exits
    are for generation and its intention models, and cost most of a frame's scene where nothing reads them."""
    batch = build_batch(tracks, config, futures=False)
    last = batch.offsets[1:] - 1
    ego_log = DriveLog([], ego_poses=[ego] if ego is not None else [], plans=[plan] if plan is not None else [])
    priority, _ = label_priority(batch, ego_log, geom, config)
    if not full:
        return FrameScene({}, {"priority": priority[last]}, [])
    a = assign_lanes(batch, geom, config)
    cands = build_candidates(geom, a, batch.speed, config)
    exits = label_exits(batch, geom, a, config)
    lane_f = lane_sequence_features(batch, geom, a, cands, config)
    exit_f = junction_exit_features(batch, geom, exits)
    labels = {"lane_index": a.lane, "scenario": exits.scenario, "exit_slot_lanes": exits.slots,
              "lane_sequence_candidates": cands.ids, "priority": priority}
    return FrameScene({"lane_sequence": {k: v[last] for k, v in lane_f.items()},
                       "junction": {k: v[last] for k, v in exit_f.items()}},
                      {k: v[last] for k, v in labels.items()}, list(cands.sequences))
