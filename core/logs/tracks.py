"""Per-obstacle time series from a drive log: the input of annotation, features and evaluation."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import groupby

import numpy as np

from core.logs.columnar.store import OBSTACLE_TYPES, ObstacleColumns, unbuilt_source
from core.logs.contract import TYPE_CODES, DriveLog, ObstacleType, PerceptionFrame


@dataclass(frozen=True, slots=True)
class Track:
    """One obstacle's samples, sorted by time (strictly increasing, since a track appears at most
    once per frame and frames are strictly increasing). All arrays have shape (N,)."""

    track_id: str
    # Perception may flicker between classes; a track gets the type it has in most of its samples
    # (ties go to the earlier ObstacleType member), because models are chosen per track.
    type: ObstacleType
    timestamps_ns: np.ndarray  # int64
    x: np.ndarray  # float64, m, map frame
    y: np.ndarray
    heading: np.ndarray  # rad
    vx: np.ndarray  # m/s
    vy: np.ndarray
    length: np.ndarray  # m, per sample: extents change as perception sees more of the obstacle
    width: np.ndarray

    def __len__(self) -> int:
        return len(self.timestamps_ns)


@dataclass(frozen=True, slots=True)
class _Samples:
    """Every obstacle sample of a list of frames, in frame order."""

    track_ids: Sequence[str]
    type_codes: np.ndarray  # (N,) index into OBSTACLE_TYPES
    values: np.ndarray  # (7, N) x, y, heading, vx, vy, length, width
    timestamps_ns: np.ndarray  # (N,) int64


def _samples(frames: Sequence[PerceptionFrame]) -> _Samples:
    """Frames the reader returned and nobody has opened are read from its arrays, a run at a time;
    any other frame (opened, changed, or made in memory) from its Obstacle objects."""
    sources = [unbuilt_source(f) for f in frames]
    parts = []
    runs = groupby(zip(frames, sources, strict=True), key=lambda pair: pair[1][0] if pair[1] else None)
    for columns, run in runs:
        pairs = list(run)
        if columns is None:
            parts.append(_from_objects([frame for frame, _ in pairs]))
        else:
            parts.append(_from_columns(columns, [s[1] for _, s in pairs], [f.timestamp_ns for f, _ in pairs]))
    if len(parts) == 1:
        return parts[0]
    if not parts:
        return _from_objects([])
    return _Samples(
        [track_id for p in parts for track_id in p.track_ids],
        np.concatenate([p.type_codes for p in parts]),
        np.concatenate([p.values for p in parts], axis=1),
        np.concatenate([p.timestamps_ns for p in parts]),
    )


def _from_columns(columns: ObstacleColumns, indices: list[int], stamps: list[int]) -> _Samples:
    index = np.asarray(indices, dtype=np.int64)
    lo, counts = columns.starts[index], np.diff(columns.starts)[index]
    timestamps_ns = np.repeat(np.asarray(stamps, dtype=np.int64), counts)
    if len(index) == len(columns.starts) - 1 and (index == np.arange(len(index))).all():
        return _Samples(columns.track_ids, columns.type_codes, columns.values, timestamps_ns)
    rows = np.repeat(lo - (np.cumsum(counts) - counts), counts) + np.arange(int(counts.sum()))
    ids = columns.track_ids
    return _Samples([ids[r] for r in rows.tolist()], columns.type_codes[rows], columns.values[:, rows],
                    timestamps_ns)


def _from_objects(frames: Sequence[PerceptionFrame]) -> _Samples:
    obstacles = [o for f in frames for o in f.obstacles]
    values = np.array([(o.x, o.y, o.heading, o.vx, o.vy, o.length, o.width) for o in obstacles],
                      dtype=np.float64).reshape(len(obstacles), 7).T
    return _Samples(
        [o.track_id for o in obstacles],
        np.array([TYPE_CODES[o.type] for o in obstacles], dtype=np.int64),
        values,
        np.repeat(np.array([f.timestamp_ns for f in frames], dtype=np.int64), [len(f.obstacles) for f in frames]),
    )


def _codes(samples: _Samples) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Track ids in order of first appearance, and per obstacle sample its track code and type code."""
    index: dict[str, int] = {}
    track_codes = np.fromiter((index.setdefault(t, len(index)) for t in samples.track_ids), dtype=np.int64,
                              count=len(samples.track_ids))
    return list(index), track_codes, samples.type_codes.astype(np.int64)


def _majority(track_codes: np.ndarray, type_codes: np.ndarray, n_tracks: int) -> list[ObstacleType]:
    n_types = len(OBSTACLE_TYPES)
    counts = np.bincount(track_codes * n_types + type_codes, minlength=n_tracks * n_types)
    winners = counts.reshape(n_tracks, n_types).argmax(axis=1)  # argmax: first of equal maxima
    return [OBSTACLE_TYPES[w] for w in winners]


def track_types(log: DriveLog) -> dict[str, ObstacleType]:
    """Each track's type as Track.type defines it, without building the arrays."""
    ids, track_codes, type_codes = _codes(_samples(log.frames))
    return dict(zip(ids, _majority(track_codes, type_codes, len(ids)), strict=True))


def samples_by_type(log: DriveLog) -> dict[ObstacleType, int]:
    """Obstacle samples (one per obstacle per frame) of each type, by each sample's own type."""
    counts = np.bincount(_samples(log.frames).type_codes.astype(np.int64), minlength=len(OBSTACLE_TYPES))
    return {OBSTACLE_TYPES[i]: int(c) for i, c in enumerate(counts)}


def tracks_from_log(log: DriveLog) -> dict[str, Track]:
    """Every track of the log, keyed by track id, in order of first appearance."""
    samples = _samples(log.frames)
    ids, track_codes, type_codes = _codes(samples)
    if not ids:
        return {}
    # A stable sort by track keeps each track's samples in frame order, which is time order.
    order = np.argsort(track_codes, kind="stable")
    bounds = np.cumsum(np.bincount(track_codes, minlength=len(ids)))[:-1]
    stamps_by_track = np.split(samples.timestamps_ns[order], bounds)
    values_by_track = np.split(samples.values[:, order], bounds, axis=1)
    types = _majority(track_codes, type_codes, len(ids))
    tracks = {}
    for track_id, obstacle_type, ts, v in zip(ids, types, stamps_by_track, values_by_track, strict=True):
        tracks[track_id] = Track(track_id, obstacle_type, ts, *v)
    return tracks


def concat_field(tracks: Sequence[Track], name: str, dtype: type = np.float64) -> np.ndarray:
    """One field of many tracks end to end (a scalar field counts once per sample): the stacked form that
    the batched transforms (core.labels.batch, core.features.history) read."""
    if not tracks:
        return np.zeros(0, dtype)

    def field_of(t: Track) -> np.ndarray:
        v = getattr(t, name)
        return v if np.ndim(v) else np.full(len(t.timestamps_ns), v)

    return np.concatenate([field_of(t) for t in tracks]).astype(dtype, copy=False)
