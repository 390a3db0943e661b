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
    history_valid (N, H); velocity (N, 2); heading (N,); size (N, 2) length, width; type (N,)."""
    offsets = -np.arange(config.history_steps - 1, -1, -1) * config.step_s

    def columns(track, t_s: np.ndarray, xy: np.ndarray) -> dict[str, np.ndarray]:  # noqa: ANN001
        n = len(t_s)
        history, valid = sample_track(t_s, xy, t_s[:, None] + offsets[None, :], config.max_gap_s)
        return {
            "history_xy": history,
            "history_valid": valid,
            "velocity": np.stack([track.vx, track.vy], axis=1).astype(np.float64),
            "heading": np.asarray(track.heading, dtype=np.float64),
            "size": np.stack([np.broadcast_to(track.length, (n,)), np.broadcast_to(track.width, (n,))],
                             axis=1).astype(np.float64),
            "type": np.full(n, type_code(track), dtype=np.int8),
        }

    h = config.history_steps
    empty = {"history_xy": np.zeros((0, h, 2)), "history_valid": np.zeros((0, h), bool),
             "velocity": np.zeros((0, 2)), "heading": np.zeros((0,)), "size": np.zeros((0, 2)),
             "type": np.zeros((0,), np.int8)}
    return per_track_table(road_test_id, tracks, columns, empty)
