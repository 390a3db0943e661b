"""Entry points: every label family (and the models' vector features) for one log, one row per obstacle
sample in FeatureTable order, so the tables align with core.features' annotation and history tables."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.errors import ConfigError
from core.features.table import FeatureTable, per_track_table
from core.labels.batch import TrackBatch, build_batch
from core.labels.behaviour import label_behaviour
from core.labels.candidates import build_candidates
from core.labels.config import LabelConfig
from core.labels.junction_exit import label_exits
from core.labels.lane_assignment import assign_lanes, assignment_columns
from core.labels.lane_features import junction_exit_features, lane_sequence_features
from core.labels.lane_geometry import lane_geometry
from core.labels.lane_sequence import horizon_rows, label_lane_sequences
from core.labels.priority import label_priority
from core.labels.table import LabelTable, SideTable
from core.logs.contract import DriveLog
from core.logs.tracks import tracks_from_log
from core.maps.index import MapIndex
from core.maps.model import LaneGraph

DEFAULT_CONFIG = LabelConfig()  # frozen, so one shared default is safe
# The feature-store sub-keys that exist only where an area has a map: one annotate_with_features pass
# makes all three (Annotation.labels, .lane_features, .exit_features; docs/feature-store.md).
MAP_SUB_KEYS = ("scene", "lane_sequence", "junction")


@dataclass(slots=True)
class Annotation:
    labels: LabelTable
    lane_features: FeatureTable  # sub-key "lane_sequence"
    exit_features: FeatureTable  # sub-key "junction"


def annotate_labels(
    road_test_id: str, log: DriveLog, graph: LaneGraph, index: MapIndex, config: LabelConfig = DEFAULT_CONFIG
) -> LabelTable:
    """Lane assignment, behaviour, lane-sequence, junction-exit, scenario and priority labels
    (columns listed in docs/annotation.md)."""
    return _annotate(road_test_id, log, graph, index, config, features=False).labels


def annotate_with_features(
    road_test_id: str, log: DriveLog, graph: LaneGraph, index: MapIndex, config: LabelConfig = DEFAULT_CONFIG
) -> Annotation:
    """The labels and, from the same candidates and exits, the lane-sequence and junction-exit features."""
    return _annotate(road_test_id, log, graph, index, config, features=True)


def _annotate(
    road_test_id: str, log: DriveLog, graph: LaneGraph, index: MapIndex, config: LabelConfig, features: bool
) -> Annotation:
    if index.graph is not graph:
        raise ConfigError("the map index was built for another lane graph", road_test_id=road_test_id)
    tracks = tracks_from_log(log)
    batch = build_batch(tracks, config)
    geom = lane_geometry(index)
    assignment = assign_lanes(batch, geom, config)
    cands = build_candidates(geom, assignment, batch.speed, config)
    steps = horizon_rows(batch, config)
    seq = label_lane_sequences(batch, geom, assignment, cands, steps, config)
    exits = label_exits(batch, geom, assignment, config)
    priority, has_ego = label_priority(batch, log, geom, config)
    labels = {
        "type": batch.type_code,
        "speed_mps": batch.speed.astype(np.float32),
        **assignment_columns(assignment),
        "behaviour": label_behaviour(batch, seq, config),
        "lane_sequence_candidates": cands.ids,
        "lane_sequence_relation": cands.relation,
        "lane_sequence_label": seq.label,
        "scenario": exits.scenario,
        "junction_index": exits.junction,
        "exit_lane_index": exits.exit_lane,
        "exit_label": exits.label,
        "exit_onehot": exits.onehot,
        "exit_mask": exits.mask,
        "exit_slot_lanes": exits.slots,
        "priority": priority,
        "priority_has_ego": has_ego,
    }
    side = SideTable(list(geom.lane_ids), list(geom.junction_ids), [list(s) for s in cands.sequences])
    table = _table(road_test_id, tracks, batch, labels)
    label_table = LabelTable(table.road_test_id, table.obstacle_ids, table.timestamps_ns, table.columns, side)
    if not features:
        return Annotation(label_table, FeatureTable(road_test_id, table.obstacle_ids, table.timestamps_ns),
                          FeatureTable(road_test_id, table.obstacle_ids, table.timestamps_ns))
    lane_f = _table(road_test_id, tracks, batch, lane_sequence_features(batch, geom, assignment, cands, config))
    exit_f = _table(road_test_id, tracks, batch, junction_exit_features(batch, geom, exits))
    return Annotation(label_table, lane_f, exit_f)


def _table(road_test_id: str, tracks: dict, batch: TrackBatch, columns: dict[str, np.ndarray]) -> FeatureTable:
    """Rows through core.features.table.per_track_table, so keys and order are exactly its own."""
    rank = {track_id: i for i, track_id in enumerate(batch.track_ids)}

    def slice_of(track, t_s: np.ndarray, xy: np.ndarray) -> dict[str, np.ndarray]:  # noqa: ANN001
        i = rank[track.track_id]
        lo, hi = batch.offsets[i], batch.offsets[i + 1]
        return {name: col[lo:hi] for name, col in columns.items()}

    empty = {name: col[:0] for name, col in columns.items()}
    return per_track_table(road_test_id, tracks, slice_of, empty)
