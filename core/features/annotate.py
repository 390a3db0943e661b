"""Automatic annotation: the future-trajectory label of every obstacle at every timestamp, taken from
the log itself. No human labels anything (the paper's central claim)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from core.features.sampling import sample_track
from core.features.table import FeatureTable

TYPE_CODES = {"vehicle": 0, "pedestrian": 1, "bicycle": 2, "unknown": 3}


@dataclass(frozen=True, slots=True)
class AnnotateConfig:
    step_s: float = 0.1
    horizon_s: float = 8.0  # label up to 8 s where the log reaches that far
    max_gap_s: float = 0.25  # a track missing for longer than this has no label across the gap

    @property
    def steps(self) -> int:
        return int(round(self.horizon_s / self.step_s))


def _type_code(track) -> int:  # noqa: ANN001 - core.logs.tracks.Track
    return TYPE_CODES.get(str(getattr(track.type, "value", track.type)), TYPE_CODES["unknown"])


def annotate_tracks(
    road_test_id: str,
    tracks: Mapping[str, object],
    config: AnnotateConfig = AnnotateConfig(),
    progress: Callable[[int, int], None] | None = None,
) -> FeatureTable:
    """Future positions at `step_s` up to `horizon_s`, with a validity mask, for every track sample.

    Columns: future_xy (N, T, 2) float64 in the map frame (float32 loses precision far from the origin),
    future_valid (N, T) bool, type (N,) int8.
    """
    offsets = np.arange(1, config.steps + 1) * config.step_s
    ids, stamps, futures, valids, types = [], [], [], [], []
    items = sorted(tracks.items())
    for n, (track_id, tr) in enumerate(items):
        t_s = (tr.timestamps_ns - tr.timestamps_ns[0]) / 1e9
        xy = np.stack([tr.x, tr.y], axis=1)
        fut, ok = sample_track(t_s, xy, t_s[:, None] + offsets[None, :], config.max_gap_s)
        ids.append(np.full(len(t_s), track_id))
        stamps.append(tr.timestamps_ns)
        futures.append(fut)
        valids.append(ok)
        types.append(np.full(len(t_s), _type_code(tr), dtype=np.int8))
        if progress:
            progress(n + 1, len(items))
    if not items:
        empty = np.zeros((0,), dtype=np.int64)
        return FeatureTable(road_test_id, np.zeros((0,), dtype=str), empty, {
            "future_xy": np.zeros((0, config.steps, 2)),
            "future_valid": np.zeros((0, config.steps), bool),
            "type": np.zeros((0,), np.int8),
        })
    return FeatureTable(
        road_test_id,
        np.concatenate(ids),
        np.concatenate(stamps).astype(np.int64),
        {
            "future_xy": np.concatenate(futures),
            "future_valid": np.concatenate(valids),
            "type": np.concatenate(types),
        },
    )
