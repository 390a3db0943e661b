"""The `history` feature sub-key: the obstacle's recent past and current state at each timestamp.
Training, evaluation and the onboard runtime all build model inputs with this one function."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from core.checks import number
from core.features.annotate import type_code
from core.features.sampling import sample_tracks
from core.features.table import FeatureTable, per_track_table
from core.logs.tracks import concat_field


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
    without recomputing the rows of every buffered sample. All tracks go through the one function in one
    pass (a frame's 50 obstacles are one set of array operations)."""
    ordered = [tr for _, tr in sorted(tracks.items())]
    if not ordered:
        return FeatureTable(road_test_id, np.zeros((0,), str), np.zeros((0,), np.int64), _empty(config))
    t_s = [(tr.timestamps_ns - tr.timestamps_ns[0]) / 1e9 for tr in ordered]
    stacked = _Stacked.of(ordered, t_s, [np.stack([tr.x, tr.y], axis=1) for tr in ordered])
    cols = _columns(stacked, stacked.offsets[1:] - 1, np.arange(len(ordered)), config)
    return FeatureTable(road_test_id, np.array(sorted(tracks)),
                        np.array([int(tr.timestamps_ns[-1]) for tr in ordered], dtype=np.int64), cols)


def history_columns(track, t_s: np.ndarray, xy: np.ndarray, rows: np.ndarray,  # noqa: ANN001 - a Track
                    config: HistoryConfig) -> dict[str, np.ndarray]:
    """The history columns of the track's samples `rows` (indices into its samples)."""
    stacked = _Stacked.of([track], [t_s], [xy])
    return _columns(stacked, np.asarray(rows, np.int64), np.zeros(len(rows), np.int64), config)


@dataclass(frozen=True, slots=True)
class _Stacked:
    """Tracks' samples end to end: track k is rows offsets[k]:offsets[k + 1]."""

    offsets: np.ndarray  # (T + 1,)
    t_s: np.ndarray  # (N,) each track's time since its first sample
    xy: np.ndarray  # (N, 2)
    heading: np.ndarray  # (N,)
    velocity: np.ndarray  # (N, 2)
    size: np.ndarray  # (N, 2) length, width
    type: np.ndarray  # (N,) int8

    @classmethod
    def of(cls, tracks: list, t_s: list[np.ndarray], xy: list[np.ndarray]) -> _Stacked:
        counts = [len(t) for t in t_s]

        def pair(a: str, b: str) -> np.ndarray:
            return np.stack([concat_field(tracks, a), concat_field(tracks, b)], axis=1)

        return cls(np.concatenate([[0], np.cumsum(counts)]).astype(np.int64), np.concatenate(t_s),
                   np.concatenate(xy).astype(np.float64), concat_field(tracks, "heading"), pair("vx", "vy"),
                   pair("length", "width"), np.repeat(np.array([type_code(tr) for tr in tracks], np.int8), counts))


def _columns(s: _Stacked, rows: np.ndarray, row_track: np.ndarray, config: HistoryConfig) -> dict[str, np.ndarray]:
    """The history columns of stacked samples `rows` (global indices), each of track `row_track`."""
    offsets = -np.arange(config.history_steps - 1, -1, -1) * config.step_s
    query = s.t_s[rows, None] + offsets[None, :]
    # Headings are resampled as unit vectors so that interpolation never crosses the ±π seam. Position,
    # heading and velocity in one call: the same numbers as three.
    columns = np.column_stack([s.xy, np.cos(s.heading), np.sin(s.heading), s.velocity])
    sampled, valid = sample_tracks(s.t_s, columns, s.offsets, query, row_track, config.max_gap_s)
    history, unit, vel = sampled[..., 0:2], sampled[..., 2:4], sampled[..., 4:6]
    heading = s.heading[rows]
    rel_xy, rel_heading = to_obstacle_frame(history, np.arctan2(unit[..., 1], unit[..., 0]), s.xy[rows], heading,
                                            valid)
    return {
        "history_xy": history,
        "history_valid": valid,
        "history_rel_xy": rel_xy,
        "history_rel_heading": rel_heading,
        "history_speed": np.where(valid, np.linalg.norm(vel, axis=-1), 0.0),
        "velocity": s.velocity[rows],
        "heading": heading,
        "size": s.size[rows],
        "type": s.type[rows],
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
