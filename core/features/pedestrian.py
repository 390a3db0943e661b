"""The `pedestrian` feature sub-key: who is around a pedestrian, and how they moved.

For every pedestrian sample, the nearest K other agents present in the same frame (any type, other
pedestrians included), each with its recent history, expressed in the pedestrian's own frame: origin at
the pedestrian's current position, x along its current heading, y to its left. A pedestrian's next
step depends on what approaches it from where it is looking, not on map coordinates, which is why the
frame is the pedestrian's (as in Apollo's pedestrian interaction model). Rows of other obstacle types
carry the same columns, all marked invalid, so the table aligns row for row with the other sub-keys.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.checks import number
from core.features.annotate import type_code
from core.features.sampling import sample_tracks
from core.features.table import FeatureTable, per_track_table
from core.logs.contract import TYPE_CODES
from core.logs.tracks import concat_field

NO_NEIGHBOUR = -1  # neighbour_type where a slot holds nobody


@dataclass(frozen=True, slots=True)
class PedestrianNeighbourhoodConfig:
    step_s: float = 0.1
    history_steps: int = 20  # 2 s at 0.1 s, as the history sub-key
    neighbours: int = 8  # K
    max_gap_s: float = 0.25  # a neighbour missing for longer has no history across the gap

    def __post_init__(self) -> None:
        number("pedestrian", "step_s", self.step_s, 0.0, 1.0, open_lo=True)
        number("pedestrian", "history_steps", self.history_steps, 1, 200, integer=True)
        number("pedestrian", "neighbours", self.neighbours, 1, 64, integer=True)
        number("pedestrian", "max_gap_s", self.max_gap_s, 0.0, 10.0)


def extract_pedestrian_neighbourhood(
    road_test_id: str, tracks: Mapping[str, Any],
    config: PedestrianNeighbourhoodConfig = PedestrianNeighbourhoodConfig(),
) -> FeatureTable:
    """One row per track sample, in core.features.table.per_track_table order.

    Columns, with K = config.neighbours and H = config.history_steps:
    - neighbour_xy (N, K, H, 2) float32: neighbours nearest first, each one's positions oldest first
      with the current one last, in metres in the target's frame (x ahead, y left). Relative positions
      stay within a few hundred metres, where float32 is exact to well under a millimetre;
    - neighbour_valid (N, K, H) bool: where a position exists (zeros elsewhere);
    - neighbour_type (N, K) int8: core.logs.contract.TYPE_CODES, NO_NEIGHBOUR for an empty slot.
    Distance ties go to the smaller track id.
    """
    k, h = config.neighbours, config.history_steps
    ordered = sorted(tracks.items())
    if not ordered:
        empty = {"neighbour_xy": np.zeros((0, k, h, 2), np.float32),
                 "neighbour_valid": np.zeros((0, k, h), bool), "neighbour_type": np.zeros((0, k), np.int8)}
        return per_track_table(road_test_id, tracks, lambda *_: {}, empty)
    samples = _Samples.of([track for _, track in ordered], config)
    neighbours = _nearest(samples, k)
    columns = _relative(samples, neighbours)
    bounds = np.cumsum([len(track.timestamps_ns) for _, track in ordered])[:-1]
    parts = iter(zip((track for _, track in ordered),
                     zip(*(np.split(col, bounds) for col in columns.values()), strict=True), strict=True))

    def columns_of(track: Any, t_s: np.ndarray, xy: np.ndarray) -> dict[str, np.ndarray]:
        # per_track_table visits tracks in sorted id order, as `ordered` does; check rather than trust.
        expected, part = next(parts)
        if track is not expected or len(t_s) != len(part[0]):
            raise AssertionError("per_track_table visited tracks in an unexpected order")
        return dict(zip(columns, part, strict=True))

    return per_track_table(road_test_id, tracks, columns_of, {})


def current_pedestrian_neighbourhood(
    tracks: Mapping[str, Any], config: PedestrianNeighbourhoodConfig = PedestrianNeighbourhoodConfig(),
) -> dict[str, np.ndarray]:
    """The columns of extract_pedestrian_neighbourhood at each track's last sample only, for tracks that
    all end in the current frame (the onboard buffers): rows in sorted track id order, as
    core.features.history.current_history. Same neighbours, same frames, one row per track."""
    k, h = config.neighbours, config.history_steps
    ordered = [track for _, track in sorted(tracks.items())]
    if not ordered:
        return {"neighbour_xy": np.zeros((0, k, h, 2), np.float32), "neighbour_valid": np.zeros((0, k, h), bool),
                "neighbour_type": np.zeros((0, k), np.int8)}
    samples = _Samples.of(ordered, config, last_only=True)
    return _relative(samples, _nearest(samples, k))


@dataclass(frozen=True, slots=True)
class _Samples:
    """Every track sample, rows in output order: positions, headings, types, and each sample's own
    history (the same for every pedestrian that has this agent as a neighbour)."""

    timestamps_ns: np.ndarray  # (N,)
    xy: np.ndarray  # (N, 2) map frame
    heading: np.ndarray  # (N,)
    type_code: np.ndarray  # (N,) int8
    history: np.ndarray  # (N, H, 2) map frame
    history_valid: np.ndarray  # (N, H)

    @classmethod
    def of(cls, tracks: list[Any], config: PedestrianNeighbourhoodConfig, last_only: bool = False) -> _Samples:
        """Every sample of every track, or with `last_only` each track's last sample."""
        offsets = -np.arange(config.history_steps - 1, -1, -1) * config.step_s
        counts = np.array([len(track.timestamps_ns) for track in tracks], np.int64)
        bounds = np.concatenate([[0], np.cumsum(counts)])
        at = bounds[1:] - 1 if last_only else np.arange(bounds[-1])  # the output rows, as stacked samples
        t_s = np.concatenate([(track.timestamps_ns - track.timestamps_ns[0]) / 1e9 for track in tracks])
        xy = np.concatenate([np.stack([track.x, track.y], axis=1).astype(np.float64) for track in tracks])
        # Every track's histories in one pass of the one resampler (core.features.sampling).
        track_of = np.repeat(np.arange(len(tracks)), counts)[at]
        history, valid = sample_tracks(t_s, xy, bounds, t_s[at][:, None] + offsets[None, :], track_of,
                                       config.max_gap_s)

        def cat(name: str, dtype: type) -> np.ndarray:
            return concat_field(tracks, name, dtype)[at]

        types = np.array([type_code(t) for t in tracks], np.int8)[track_of]
        return cls(cat("timestamps_ns", np.int64), xy[at], cat("heading", np.float64), types, history, valid)


def _nearest(samples: _Samples, k: int) -> np.ndarray:
    """(N, k) rows of each pedestrian sample's nearest other agents in its frame, nearest first;
    -1 for empty slots and for every row that is not a pedestrian's."""
    n = len(samples.timestamps_ns)
    out = np.full((n, k), -1, dtype=np.int64)
    is_pedestrian = samples.type_code == TYPE_CODES["pedestrian"]
    # Rows of one frame are the samples with its timestamp; a stable sort keeps them in row order,
    # which is track id order, so a stable sort by distance breaks ties by track id.
    order = np.argsort(samples.timestamps_ns, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(samples.timestamps_ns[order]) != 0])
    ends = np.r_[starts[1:], n]
    with_pedestrian = np.add.reduceat(is_pedestrian[order], starts) > 0
    for lo, hi in zip(starts[with_pedestrian].tolist(), ends[with_pedestrian].tolist(), strict=True):
        frame = order[lo:hi]
        if len(frame) < 2:
            continue
        targets = frame[is_pedestrian[frame]]
        xy = samples.xy[frame]
        gap = samples.xy[targets][:, None, :] - xy[None, :, :]
        distance = np.hypot(gap[..., 0], gap[..., 1])
        distance[targets[:, None] == frame[None, :]] = np.inf  # not one's own neighbour
        taken = min(k, len(frame) - 1)
        nearest = np.argsort(distance, axis=1, kind="stable")[:, :taken]
        out[targets, :taken] = frame[nearest]
    return out


def _relative(samples: _Samples, neighbours: np.ndarray) -> dict[str, np.ndarray]:
    n, k = neighbours.shape
    h = samples.history.shape[1]
    xy = np.zeros((n, k, h, 2), dtype=np.float32)
    valid = np.zeros((n, k, h), dtype=bool)
    types = np.full((n, k), NO_NEIGHBOUR, dtype=np.int8)
    rows = np.flatnonzero((neighbours >= 0).any(axis=1))
    nb = neighbours[rows]
    present = nb >= 0
    safe = np.where(present, nb, 0)
    # Into the target's frame: subtract its current position, rotate by minus its heading.
    offset = samples.history[safe] - samples.xy[rows][:, None, None, :]
    cos = np.cos(samples.heading[rows])[:, None, None]
    sin = np.sin(samples.heading[rows])[:, None, None]
    ahead = cos * offset[..., 0] + sin * offset[..., 1]
    left = -sin * offset[..., 0] + cos * offset[..., 1]
    ok = samples.history_valid[safe] & present[..., None]
    xy[rows] = np.where(ok[..., None], np.stack([ahead, left], axis=-1), 0.0)
    valid[rows] = ok
    types[rows] = np.where(present, samples.type_code[safe], NO_NEIGHBOUR)
    return {"neighbour_xy": xy, "neighbour_valid": valid, "neighbour_type": types}
