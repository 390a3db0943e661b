"""The lane-sequence (cruise) model: a probability per candidate lane sequence of an obstacle on a lane,
as Apollo's cruise model gives one per lane sequence.

Each candidate is its centreline points ahead (docs/annotation.md, `lane_sequence` sub-key) and the
obstacle's offset from it, encoded by an MLP shared across candidates and scored together with the
obstacle's history encoding; a masked softmax over the K candidate slots (candidates.CandidateNet).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.labels.config import LabelConfig
from core.models.inputs import POSITION_SCALE_M
from core.models.neural.candidates import CandidateModel, CandidateModelConfig
from core.pipeline.checks import number

POINT_CHANNELS = ("forward", "left", "cos_heading_diff", "sin_heading_diff", "curvature", "valid")
OFFSET_CHANNELS = ("lateral", "cos_heading_diff", "sin_heading_diff")
LATERAL_SCALE_M = 2.0  # the offset that tells lanes apart is a fraction of a 3.5 m lane: keep it near unit
CURVATURE_SCALE_M = 10.0  # 1/m → a 10 m radius reads as 1, a straight road as 0


@dataclass(frozen=True)
class LaneSequenceConfig(CandidateModelConfig):
    lane_points: int = 10  # centreline points per candidate the MLP sees (10 × 4 m by default)

    def __post_init__(self) -> None:
        CandidateModelConfig.__post_init__(self)
        number("models.lane_sequence", "lane_points", self.lane_points, 1, 200, integer=True)


def lane_sequence_inputs(lane_sequence: dict[str, np.ndarray], points: int) -> tuple[np.ndarray, np.ndarray]:
    """(candidates (N, K, points·6 + 3) float32, mask (N, K) bool) from the `lane_sequence` sub-key: per
    slot the first `points` centreline points as POINT_CHANNELS (invalid or padded points are zero),
    then the obstacle's offset as OFFSET_CHANNELS; unused slots are all zero."""
    pts = lane_sequence["lane_seq_points"].astype(np.float32)
    valid = lane_sequence["lane_seq_points_valid"].astype(bool)
    mask = lane_sequence["lane_seq_mask"].astype(bool)
    offset = lane_sequence["lane_seq_offset"].astype(np.float32)
    n, k, have = valid.shape
    if have < points:
        pts = np.concatenate([pts, np.zeros((n, k, points - have, 4), np.float32)], axis=2)
        valid = np.concatenate([valid, np.zeros((n, k, points - have), bool)], axis=2)
    pts, valid = pts[:, :, :points], valid[:, :, :points] & mask[..., None]
    h = pts[..., 2]
    point_feats = np.stack([pts[..., 0] / POSITION_SCALE_M, pts[..., 1] / POSITION_SCALE_M, np.cos(h), np.sin(h),
                            pts[..., 3] * CURVATURE_SCALE_M, np.ones_like(h)], axis=-1) * valid[..., None]
    d = offset[..., 1]
    offset_feats = np.stack([offset[..., 0] / LATERAL_SCALE_M, np.cos(d), np.sin(d)], axis=-1) * mask[..., None]
    out = np.concatenate([point_feats.reshape(n, k, -1), offset_feats], axis=-1)
    return np.ascontiguousarray(out, dtype=np.float32), mask


def lane_sequence_channels(points: int) -> list[str]:
    return [f"point{i}_{c}" for i in range(points) for c in POINT_CHANNELS] + [f"offset_{c}" for c in OFFSET_CHANNELS]


class LaneSequenceModel(CandidateModel):
    name = "lane_sequence"
    consumes = ("history", "lane_sequence")
    Config = LaneSequenceConfig
    label_column = "lane_sequence_label"
    # K is the annotation's max_candidates; a fit records the data's K, which the export then uses.
    default_slots = LabelConfig().max_candidates
    input_builder = "lane_sequence_inputs"

    def candidate_channels(self) -> list[str]:
        return lane_sequence_channels(self.config.lane_points)

    def candidate_inputs(self, features: dict[str, dict[str, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
        return lane_sequence_inputs(features["lane_sequence"], self.config.lane_points)
