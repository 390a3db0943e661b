"""Model input and output transforms, numpy only: training builds its tensors with these, and the
onboard runtime builds the ONNX inputs with the same functions (no torch on the vehicle).

Frames: the obstacle frame has its origin at the obstacle's current position, x along its current
heading and y to its left (core.features.history.to_obstacle_frame).
"""

from __future__ import annotations

import numpy as np

HISTORY_CHANNELS = ("rel_x", "rel_y", "cos_rel_heading", "sin_rel_heading", "speed", "valid")
POSITION_SCALE_M = 10.0  # networks see metres / 10 and m/s / 10: unit-scale inputs train better
SPEED_SCALE_MPS = 10.0


def history_inputs(history: dict[str, np.ndarray]) -> np.ndarray:
    """(N, H, 6) float32 from the `history` sub-key's columns, oldest first; invalid steps are zero."""
    valid = history["history_valid"].astype(np.float32)
    rel = history["history_rel_xy"].astype(np.float32) / POSITION_SCALE_M
    h = history["history_rel_heading"].astype(np.float32)
    speed = history["history_speed"].astype(np.float32) / SPEED_SCALE_MPS
    out = np.stack([rel[..., 0], rel[..., 1], np.cos(h), np.sin(h), speed, valid], axis=-1)
    return out * valid[..., None]


def current_pose(history: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Current positions (N, 2) and headings (N,) in the map frame."""
    return history["history_xy"][:, -1].astype(np.float64), history["heading"].astype(np.float64)


def to_obstacle_points(points: np.ndarray, origin_xy: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Map-frame points (N, T, 2) into each row's obstacle frame."""
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    d = points - origin_xy[:, None, :]
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def to_map_points(points: np.ndarray, origin_xy: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Obstacle-frame points (N, T, 2) back into the map frame."""
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    x, y = points[..., 0], points[..., 1]
    return np.stack([c * x - s * y, s * x + c * y], axis=-1) + origin_xy[:, None, :]


def to_map_covariances(cov: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Obstacle-frame covariances (N, T, 2, 2) rotated into the map frame: R C R^T."""
    c, s = np.cos(heading), np.sin(heading)
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)[:, None]  # (N, 1, 2, 2)
    return rot @ cov @ np.swapaxes(rot, -1, -2)


def gaussian_covariances(sigma: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """(…, 2) standard deviations and (…,) correlations → (…, 2, 2) covariance matrices."""
    sx, sy = sigma[..., 0], sigma[..., 1]
    off = rho * sx * sy
    return np.stack([np.stack([sx * sx, off], -1), np.stack([off, sy * sy], -1)], -2)


def raster_inputs(images_bgr: np.ndarray) -> np.ndarray:
    """(N, S, S, 3) uint8 BGR rasters → (N, 3, S, S) float32 in [0, 1], the CNN's input layout."""
    return np.ascontiguousarray(images_bgr.transpose(0, 3, 1, 2), dtype=np.float32) / 255.0
