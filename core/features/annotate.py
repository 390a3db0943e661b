"""Automatic annotation: the future-trajectory label of every obstacle at every timestamp, taken from
the log itself. No human labels anything (the paper's central claim)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from core.checks import number
from core.features.sampling import sample_track
from core.features.table import FeatureTable, per_track_table
from core.logs.contract import TYPE_CODES


@dataclass(frozen=True, slots=True)
class AnnotateConfig:
    step_s: float = 0.1
    horizon_s: float = 8.0  # label up to 8 s where the log reaches that far
    max_gap_s: float = 0.25  # a track missing for longer than this has no label across the gap

    def __post_init__(self) -> None:
        number("annotate", "step_s", self.step_s, 0.0, 1.0, open_lo=True)
        number("annotate", "horizon_s", self.horizon_s, 0.0, 10.0, open_lo=True)
        number("annotate", "max_gap_s", self.max_gap_s, 0.0, 10.0)

    @property
    def steps(self) -> int:
        return int(round(self.horizon_s / self.step_s))


def type_code(track) -> int:  # noqa: ANN001 - core.logs.tracks.Track
    return TYPE_CODES.get(str(getattr(track.type, "value", track.type)), TYPE_CODES["unknown"])


def annotate_tracks(
    road_test_id: str, tracks: Mapping[str, object], config: AnnotateConfig = AnnotateConfig()
) -> FeatureTable:
    """Future positions at `step_s` up to `horizon_s`, with a validity mask, for every track sample.

    Columns: future_xy (N, T, 2) float64 in the map frame (float32 loses precision far from the origin),
    future_valid (N, T) bool, type (N,) int8.
    """
    offsets = np.arange(1, config.steps + 1) * config.step_s

    def columns(track, t_s: np.ndarray, xy: np.ndarray) -> dict[str, np.ndarray]:  # noqa: ANN001
        future, valid = sample_track(t_s, xy, t_s[:, None] + offsets[None, :], config.max_gap_s)
        return {"future_xy": future, "future_valid": valid,
                "type": np.full(len(t_s), type_code(track), dtype=np.int8)}

    empty = {"future_xy": np.zeros((0, config.steps, 2)), "future_valid": np.zeros((0, config.steps), bool),
             "type": np.zeros((0,), np.int8)}
    return per_track_table(road_test_id, tracks, columns, empty)
