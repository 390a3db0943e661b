"""Per-obstacle time series from a drive log: the input of annotation, features and evaluation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.logs.contract import DriveLog, ObstacleType

_TYPES = tuple(ObstacleType)
_TYPE_CODE = {t: i for i, t in enumerate(_TYPES)}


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


def _codes(log: DriveLog) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Track ids in order of first appearance, and per obstacle sample its track code and type code."""
    index: dict[str, int] = {}
    track_codes = [index.setdefault(o.track_id, len(index)) for f in log.frames for o in f.obstacles]
    type_codes = [_TYPE_CODE[o.type] for f in log.frames for o in f.obstacles]
    return list(index), np.asarray(track_codes, dtype=np.int64), np.asarray(type_codes, dtype=np.int64)


def _majority(track_codes: np.ndarray, type_codes: np.ndarray, n_tracks: int) -> list[ObstacleType]:
    counts = np.bincount(track_codes * len(_TYPES) + type_codes, minlength=n_tracks * len(_TYPES))
    winners = counts.reshape(n_tracks, len(_TYPES)).argmax(axis=1)  # argmax: first of equal maxima
    return [_TYPES[w] for w in winners]


def track_types(log: DriveLog) -> dict[str, ObstacleType]:
    """Each track's type as Track.type defines it, without building the arrays."""
    ids, track_codes, type_codes = _codes(log)
    return dict(zip(ids, _majority(track_codes, type_codes, len(ids)), strict=True))


def tracks_from_log(log: DriveLog) -> dict[str, Track]:
    """Every track of the log, keyed by track id, in order of first appearance."""
    ids, track_codes, type_codes = _codes(log)
    if not ids:
        return {}
    values = np.array(
        [(o.x, o.y, o.heading, o.vx, o.vy, o.length, o.width) for f in log.frames for o in f.obstacles],
        dtype=np.float64,
    )
    stamps = np.repeat(
        np.array([f.timestamp_ns for f in log.frames], dtype=np.int64),
        [len(f.obstacles) for f in log.frames],
    )
    # A stable sort by track keeps each track's samples in frame order, which is time order.
    order = np.argsort(track_codes, kind="stable")
    bounds = np.cumsum(np.bincount(track_codes, minlength=len(ids)))[:-1]
    stamps_by_track = np.split(stamps[order], bounds)
    values_by_track = np.split(values[order], bounds)
    types = _majority(track_codes, type_codes, len(ids))
    tracks = {}
    for track_id, obstacle_type, ts, v in zip(ids, types, stamps_by_track, values_by_track, strict=True):
        columns = np.ascontiguousarray(v.T)
        tracks[track_id] = Track(track_id, obstacle_type, ts, *columns)
    return tracks
