"""Lane assignment: each obstacle sample's current lane (the nearest lane with heading agreement, as
MapIndex.nearest_lanes), its arclength and lateral offset there, and whether the assignment is valid.

Pedestrians get no lane: sidewalks and crosswalks are not lanes, and a pedestrian near a lane is not
driving on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.labels.batch import TrackBatch
from core.labels.config import LabelConfig
from core.labels.lane_geometry import LaneGeometry, Matches


@dataclass(slots=True)
class Assignment:
    matches: Matches  # up to LabelConfig.lane_matches lanes per sample, nearest first
    lane: np.ndarray  # (N,) int32 lane code of the first valid match, -1 where none
    s_m: np.ndarray
    lateral_m: np.ndarray
    heading_diff_rad: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        return self.lane >= 0


def assign_lanes(batch: TrackBatch, geom: LaneGeometry, config: LabelConfig) -> Assignment:
    return assign_points(geom, batch.x, batch.y, batch.heading, batch.pedestrian, config)


def assign_points(geom: LaneGeometry, x: np.ndarray, y: np.ndarray, heading: np.ndarray, pedestrian: np.ndarray,
                  config: LabelConfig) -> Assignment:
    """The assignment of any set of poses: the samples of a log, or the obstacles of one onboard frame."""
    m = geom.match(x, y, heading, config.lane_search_radius_m,
                   config.lane_max_heading_diff_rad, config.lane_matches, config.lane_valid_margin_m)
    m.valid &= ~np.asarray(pedestrian, bool)[:, None]
    n = len(x)
    col = np.argmax(m.valid, axis=1)  # the first valid match in rank order
    rows = np.arange(n)
    has = m.valid[rows, col]
    lane = np.where(has, m.lane[rows, col], -1).astype(np.int32)

    def pick(values: np.ndarray) -> np.ndarray:
        return np.where(has, values[rows, col], 0.0)

    return Assignment(m, lane, pick(m.s_m), pick(m.lateral_m), pick(m.heading_diff_rad))


def assignment_columns(a: Assignment) -> dict[str, np.ndarray]:
    """lane_index into the side table's lanes (-1 none), lane_s_m, lane_lateral_m, lane_heading_diff_rad,
    lane_valid."""
    return {
        "lane_index": a.lane.astype(np.int32),
        "lane_s_m": a.s_m.astype(np.float32),
        "lane_lateral_m": a.lateral_m.astype(np.float32),
        "lane_heading_diff_rad": a.heading_diff_rad.astype(np.float32),
        "lane_valid": a.valid,
    }
