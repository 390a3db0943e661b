"""Inputs of the candidate (class) models, numpy only: training builds its tensors with these, and the
onboard runtime builds the ONNX inputs with the same functions (no torch on the vehicle)."""

from __future__ import annotations

import numpy as np

from core.models.inputs import POSITION_SCALE_M, history_inputs
from core.models.intentions.config import LaneSequenceConfig

POINT_CHANNELS = ("forward", "left", "cos_heading_diff", "sin_heading_diff", "curvature", "valid")
OFFSET_CHANNELS = ("lateral", "cos_heading_diff", "sin_heading_diff")
LATERAL_SCALE_M = 2.0  # the offset that tells lanes apart is a fraction of a 3.5 m lane: keep it near unit
CURVATURE_SCALE_M = 10.0  # 1/m → a 10 m radius reads as 1, a straight road as 0
EXIT_CHANNELS = ("forward", "left", "distance", "cos_heading_diff", "sin_heading_diff")


def history_window(history: dict[str, np.ndarray], steps: int) -> np.ndarray:
    """(N, steps, 6) float32: the last `steps` of history_inputs, zero-padded in front (invalid) when the
    sub-key holds fewer, so the flattened MLP input has a fixed size whatever the extraction config."""
    x = history_inputs(history)
    if x.shape[1] >= steps:
        return np.ascontiguousarray(x[:, x.shape[1] - steps:])
    pad = np.zeros((x.shape[0], steps - x.shape[1], x.shape[2]), np.float32)
    return np.concatenate([pad, x], axis=1)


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


def exit_inputs(junction: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(candidates (N, 12, 5) float32 as EXIT_CHANNELS, mask (N, 12) bool) from the `junction` sub-key.
    Positions in units of 10 m like the history; the heading difference as cos/sin so ±π is one angle."""
    p = junction["exit_points"].astype(np.float32)
    mask = junction["exit_mask"].astype(bool)
    h = p[..., 3]
    out = np.stack([p[..., 0] / POSITION_SCALE_M, p[..., 1] / POSITION_SCALE_M, p[..., 2] / POSITION_SCALE_M,
                    np.cos(h), np.sin(h)], axis=-1)
    return out * mask[..., None], mask


# The intention families' candidate builders, named by the registry (core/models/registry.py): both take
# a row batch's features by sub-key and the model's config document, so the onboard runtime calls any
# intention family the same way.
def exit_candidates(features: dict[str, dict[str, np.ndarray]], config: dict) -> tuple[np.ndarray, np.ndarray]:
    return exit_inputs(features["junction"])


def lane_sequence_candidates(features: dict[str, dict[str, np.ndarray]],
                             config: dict) -> tuple[np.ndarray, np.ndarray]:
    points = int(config.get("lane_points", LaneSequenceConfig.lane_points))
    return lane_sequence_inputs(features["lane_sequence"], points)
