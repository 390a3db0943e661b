"""The `history` feature sub-key: the obstacle's recent past and current state at each timestamp.
Training, evaluation and the onboard runtime all build model inputs with this one function."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from core.features.annotate import type_code
from core.features.sampling import sample_track
from core.features.table import FeatureTable, per_track_table
from core.pipeline.checks import number


@dataclass(frozen=True, slots=True)
class HistoryConfig:
    step_s: float = 0.1
    history_steps: int = 20  # 2 s, as Apollo's semantic-map LSTM
    max_gap_s: float = 0.25

    def __post_init__(self) -> None:
        number("history", "step_s", self.step_s, 0.0, 1.0, open_lo=True)
        number("history", "history_steps", self.history_steps, 2, 200, integer=True)
        number("history", "max_gap_s", self.max_gap_s, 0.0, 10.0)


def extract_history(
    road_test_id: str, tracks: Mapping[str, object], config: HistoryConfig = HistoryConfig()
) -> FeatureTable:
    """Columns: history_xy (N, H, 2) float64 map frame, oldest first and the current position last;
    history_valid (N, H); velocity (N, 2); heading (N,); size (N, 2) length, width; type (N,); and the
    same history relative to the current pose (the models' input): history_rel_xy (N, H, 2) in the
    obstacle frame (x forward, y left), history_rel_heading (N, H) rad, history_speed (N, H) m/s."""
    offsets = -np.arange(config.history_steps - 1, -1, -1) * config.step_s

    def columns(track, t_s: np.ndarray, xy: np.ndarray) -> dict[str, np.ndarray]:  # noqa: ANN001
        n = len(t_s)
        query = t_s[:, None] + offsets[None, :]
        history, valid = sample_track(t_s, xy, query, config.max_gap_s)
        heading = np.asarray(track.heading, dtype=np.float64)
        # Headings are resampled as unit vectors so that interpolation never crosses the ±π seam.
        unit, _ = sample_track(t_s, np.stack([np.cos(heading), np.sin(heading)], axis=1), query, config.max_gap_s)
        vel, _ = sample_track(t_s, np.stack([track.vx, track.vy], axis=1), query, config.max_gap_s)
        rel_xy, rel_heading = to_obstacle_frame(history, np.arctan2(unit[..., 1], unit[..., 0]),
                                                xy, heading, valid)
        return {
            "history_xy": history,
            "history_valid": valid,
            "history_rel_xy": rel_xy,
            "history_rel_heading": rel_heading,
            "history_speed": np.where(valid, np.linalg.norm(vel, axis=-1), 0.0),
            "velocity": np.stack([track.vx, track.vy], axis=1).astype(np.float64),
            "heading": np.asarray(track.heading, dtype=np.float64),
            "size": np.stack([np.broadcast_to(track.length, (n,)), np.broadcast_to(track.width, (n,))],
                             axis=1).astype(np.float64),
            "type": np.full(n, type_code(track), dtype=np.int8),
        }

    h = config.history_steps
    empty = {"history_xy": np.zeros((0, h, 2)), "history_valid": np.zeros((0, h), bool),
             "history_rel_xy": np.zeros((0, h, 2)), "history_rel_heading": np.zeros((0, h)),
             "history_speed": np.zeros((0, h)),
             "velocity": np.zeros((0, 2)), "heading": np.zeros((0,)), "size": np.zeros((0, 2)),
             "type": np.zeros((0,), np.int8)}
    return per_track_table(road_test_id, tracks, columns, empty)


def to_obstacle_frame(points: np.ndarray, headings: np.ndarray, origin_xy: np.ndarray, origin_heading: np.ndarray,
                      valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, H, 2) and headings (N, H) relative to each row's pose (x forward, y left); invalid
    steps are zero. The one frame transform training and onboard share."""
    c, s = np.cos(origin_heading)[:, None], np.sin(origin_heading)[:, None]
    d = points - origin_xy[:, None, :]
    rel = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)
    rel_heading = np.angle(np.exp(1j * (headings - origin_heading[:, None])))
    return np.where(valid[..., None], rel, 0.0), np.where(valid, rel_heading, 0.0)
