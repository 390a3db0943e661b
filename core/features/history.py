"""The `history` feature sub-key: the obstacle's recent past and current state at each timestamp.
Training, evaluation and the onboard runtime all build model inputs with this one function."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from core.features.annotate import _type_code
from core.features.sampling import sample_track
from core.features.table import FeatureTable


@dataclass(frozen=True, slots=True)
class HistoryConfig:
    step_s: float = 0.1
    history_steps: int = 20  # 2 s, as Apollo's semantic-map LSTM
    max_gap_s: float = 0.25


def extract_history(
    road_test_id: str, tracks: Mapping[str, object], config: HistoryConfig = HistoryConfig()
) -> FeatureTable:
    """Columns: history_xy (N, H, 2) float64 map frame, oldest first and the current position last;
    history_valid (N, H); velocity (N, 2); heading (N,); size (N, 2) length, width; type (N,)."""
    offsets = -np.arange(config.history_steps - 1, -1, -1) * config.step_s
    ids, stamps, hist, valid, vel, head, size, types = [], [], [], [], [], [], [], []
    for track_id, tr in sorted(tracks.items()):
        t_s = (tr.timestamps_ns - tr.timestamps_ns[0]) / 1e9
        xy = np.stack([tr.x, tr.y], axis=1)
        h, ok = sample_track(t_s, xy, t_s[:, None] + offsets[None, :], config.max_gap_s)
        n = len(t_s)
        ids.append(np.full(n, track_id))
        stamps.append(tr.timestamps_ns)
        hist.append(h)
        valid.append(ok)
        vel.append(np.stack([tr.vx, tr.vy], axis=1))
        head.append(np.asarray(tr.heading, dtype=np.float64))
        size.append(np.stack([np.broadcast_to(tr.length, (n,)), np.broadcast_to(tr.width, (n,))], axis=1))
        types.append(np.full(n, _type_code(tr), dtype=np.int8))
    h_steps = config.history_steps
    if not ids:
        return FeatureTable(road_test_id, np.zeros((0,), str), np.zeros((0,), np.int64), {
            "history_xy": np.zeros((0, h_steps, 2)), "history_valid": np.zeros((0, h_steps), bool),
            "velocity": np.zeros((0, 2)), "heading": np.zeros((0,)), "size": np.zeros((0, 2)),
            "type": np.zeros((0,), np.int8),
        })
    return FeatureTable(
        road_test_id,
        np.concatenate(ids),
        np.concatenate(stamps).astype(np.int64),
        {
            "history_xy": np.concatenate(hist),
            "history_valid": np.concatenate(valid),
            "velocity": np.concatenate(vel).astype(np.float64),
            "heading": np.concatenate(head),
            "size": np.concatenate(size).astype(np.float64),
            "type": np.concatenate(types),
        },
    )
