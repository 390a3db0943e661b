"""The `history` feature sub-key: the obstacle's recent past and current state at each timestamp.
Training, evaluation and the onboard runtime all build model inputs with this one function."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from core.checks import number
from core.features.annotate import type_code
from core.features.sampling import sample_track
from core.features.table import FeatureTable, per_track_table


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

    def columns(track, t_s: np.ndarray, xy: np.ndarray) -> dict[str, np.ndarray]:  # noqa: ANN001
        return history_columns(track, t_s, xy, np.arange(len(t_s)), config)

    return per_track_table(road_test_id, tracks, columns, _empty(config))


def current_history(road_test_id: str, tracks: Mapping[str, object], config: HistoryConfig = HistoryConfig()
                    ) -> FeatureTable:
    """The same columns for each track's last sample only: what the onboard runtime needs every frame,
    without recomputing the rows of every buffered sample (the same function computes them)."""
    ids, stamps, parts = [], [], []
    for track_id, tr in sorted(tracks.items()):
        t_s = (tr.timestamps_ns - tr.timestamps_ns[0]) / 1e9
        parts.append(history_columns(tr, t_s, np.stack([tr.x, tr.y], axis=1), np.array([len(t_s) - 1]), config))
        ids.append(track_id)
        stamps.append(int(tr.timestamps_ns[-1]))
    if not parts:
        return FeatureTable(road_test_id, np.zeros((0,), str), np.zeros((0,), np.int64), _empty(config))
    cols = {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}
    return FeatureTable(road_test_id, np.array(ids), np.array(stamps, dtype=np.int64), cols)


def history_columns(track, t_s: np.ndarray, xy: np.ndarray, rows: np.ndarray,  # noqa: ANN001 - a Track
                    config: HistoryConfig) -> dict[str, np.ndarray]:
    """The history columns of the track's samples `rows` (indices into its samples)."""
    offsets = -np.arange(config.history_steps - 1, -1, -1) * config.step_s
    n = len(rows)
    query = t_s[rows, None] + offsets[None, :]
    heading_all = np.asarray(track.heading, dtype=np.float64)
    # Headings are resampled as unit vectors so that interpolation never crosses the ±π seam. Position,
    # heading and velocity in one call: the same numbers as three.
    columns = np.column_stack([xy, np.cos(heading_all), np.sin(heading_all), track.vx, track.vy])
    sampled, valid = sample_track(t_s, columns, query, config.max_gap_s)
    history, unit, vel = sampled[..., 0:2], sampled[..., 2:4], sampled[..., 4:6]
    heading = heading_all[rows]
    rel_xy, rel_heading = to_obstacle_frame(history, np.arctan2(unit[..., 1], unit[..., 0]), xy[rows], heading, valid)
    return {
        "history_xy": history,
        "history_valid": valid,
        "history_rel_xy": rel_xy,
        "history_rel_heading": rel_heading,
        "history_speed": np.where(valid, np.linalg.norm(vel, axis=-1), 0.0),
        "velocity": np.stack([np.asarray(track.vx)[rows], np.asarray(track.vy)[rows]], axis=1).astype(np.float64),
        "heading": heading,
        "size": np.stack([np.broadcast_to(track.length, (len(t_s),))[rows],
                          np.broadcast_to(track.width, (len(t_s),))[rows]], axis=1).astype(np.float64),
        "type": np.full(n, type_code(track), dtype=np.int8),
    }


def _empty(config: HistoryConfig) -> dict[str, np.ndarray]:
    h = config.history_steps
    return {"history_xy": np.zeros((0, h, 2)), "history_valid": np.zeros((0, h), bool),
            "history_rel_xy": np.zeros((0, h, 2)), "history_rel_heading": np.zeros((0, h)),
            "history_speed": np.zeros((0, h)),
            "velocity": np.zeros((0, 2)), "heading": np.zeros((0,)), "size": np.zeros((0, 2)),
            "type": np.zeros((0,), np.int8)}


def to_obstacle_frame(points: np.ndarray, headings: np.ndarray, origin_xy: np.ndarray, origin_heading: np.ndarray,
                      valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, H, 2) and headings (N, H) relative to each row's pose (x forward, y left); invalid
    steps are zero. The one frame transform training and onboard share."""
    c, s = np.cos(origin_heading)[:, None], np.sin(origin_heading)[:, None]
    d = points - origin_xy[:, None, :]
    rel = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)
    rel_heading = np.angle(np.exp(1j * (headings - origin_heading[:, None])))
    return np.where(valid[..., None], rel, 0.0), np.where(valid, rel_heading, 0.0)
