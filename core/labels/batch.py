"""Every obstacle sample of a log as flat arrays, in FeatureTable row order (tracks by id, then time).

Label families work on the whole log at once instead of per sample: one map-matching query, one
membership gather. Futures come from core.features.sampling.sample_tracks (the one resampler), and the
"sample at time t + d" of a track is found by a search on (track, time) keys, never across a track or a
gap in it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from core.errors import ConfigError
from core.features.annotate import type_code
from core.features.sampling import sample_tracks
from core.labels.config import LabelConfig
from core.logs.contract import ObstacleType
from core.logs.tracks import Track, concat_field

_RANK_SHIFT = 44  # 2^44 ns is about 4.9 hours: time within a track fits below the track's rank


@dataclass(slots=True)
class TrackBatch:
    track_ids: list[str]  # sorted, as core.features.table.per_track_table orders them
    offsets: np.ndarray  # (T + 1,) first row of each track
    track: np.ndarray  # (N,) int64 rank of the row's track
    t_ns: np.ndarray  # (N,) int64
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    length: np.ndarray
    width: np.ndarray
    type_code: np.ndarray  # (N,) int8, core.logs.contract.TYPE_CODES
    pedestrian: np.ndarray  # (N,) bool
    segment: np.ndarray  # (N,) int64: rows of one track with no gap over max_gap_s between them
    future_xy: np.ndarray  # (N, H + 1, 2) positions at t, t + step, ..., t + horizon
    future_heading: np.ndarray  # (N, H + 1)
    future_valid: np.ndarray  # (N, H + 1) bool
    enough_future: np.ndarray  # (N,) bool: the whole horizon is observed without a gap
    _keys: np.ndarray  # (N,) int64 sorted (track rank, time) keys
    _step_ns: int

    def __len__(self) -> int:
        return len(self.t_ns)

    @property
    def speed(self) -> np.ndarray:
        return np.hypot(self.vx, self.vy)

    def index_after(self, rows: np.ndarray, dt_s: float) -> np.ndarray:
        """Row of the same track at time t + dt (within half a step), or -1 where the track does not
        reach that time or has a gap on the way."""
        rows = np.asarray(rows, dtype=np.int64)
        n = len(self._keys)
        best = np.full(len(rows), -1, np.int64)
        if n == 0 or len(rows) == 0:
            return best
        target = self._keys[rows] + int(round(dt_s * 1e9))
        half = self._step_ns // 2

        def take(cand: np.ndarray, where: np.ndarray) -> None:
            c = np.clip(cand, 0, n - 1)
            hit = where & (np.abs(self._keys[c] - target) <= half) & (self.segment[c] == self.segment[rows])
            best[hit] = c[hit]

        # Logs sampled at the label step (the usual case) have the row a fixed number of rows ahead; only
        # the others need a search.
        take(rows + int(round(dt_s / (self._step_ns / 1e9))), np.ones(len(rows), bool))
        missing = best < 0
        if missing.any():
            j = np.searchsorted(self._keys, target)
            take(j - 1, missing)
            take(j, best < 0)
        return best


def build_batch(tracks: Mapping[str, Track], config: LabelConfig, futures: bool = True) -> TrackBatch:
    """Every sample of every track; with `futures=False` the future columns stay empty (all invalid):
    the onboard scene reads none of them, and a frame's one-sample tracks have no future anyway."""
    ids = sorted(tracks)
    ordered = [tracks[i] for i in ids]
    counts = np.array([len(t) for t in ordered], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    rank = np.repeat(np.arange(len(ids), dtype=np.int64), counts)

    def cat(name: str, dtype: type = np.float64) -> np.ndarray:
        return concat_field(ordered, name, dtype)

    t_ns = cat("timestamps_ns", np.int64)
    h = config.horizon_steps
    n = len(t_ns)
    first_t = np.repeat(np.array([t.timestamps_ns[0] for t in ordered], dtype=np.int64), counts) if ids else t_ns
    t_s = (t_ns - first_t) / 1e9  # each track's time since its first sample
    x, y, heading = cat("x"), cat("y"), cat("heading")
    if futures and n:
        # Headings resample as unit vectors: interpolating angles would jump at +-pi. Every track in one
        # pass of the one resampler.
        query = t_s[:, None] + (np.arange(h + 1) * config.step_s)[None, :]
        both, fut_valid = sample_tracks(t_s, np.column_stack([x, y, np.cos(heading), np.sin(heading)]), offsets,
                                        query, rank, config.max_gap_s)
        fut_xy, uv = both[..., :2], both[..., 2:]
        fut_h = np.arctan2(uv[..., 1], uv[..., 0])
    else:
        fut_xy, fut_h, fut_valid = np.zeros((n, h + 1, 2)), np.zeros((n, h + 1)), np.zeros((n, h + 1), bool)
    # A new segment starts at each track's first row and after each gap longer than max_gap_s.
    starts = np.zeros(n, bool)
    starts[offsets[:-1][counts > 0]] = True
    gaps = np.r_[False, np.diff(t_s) > config.max_gap_s + 1e-6] if n else starts
    segment = np.cumsum(starts | gaps) - 1
    since_start = t_ns - first_t
    if len(since_start) and since_start.max() >= 1 << _RANK_SHIFT:
        k = int(rank[np.argmax(since_start)])
        raise ConfigError("a track spans more time than labels support (about 4.9 h)", track=ids[k])
    keys = (rank << _RANK_SHIFT) + since_start
    type_codes = np.repeat(np.array([type_code(t) for t in ordered], dtype=np.int8), counts)
    pedestrian = np.repeat(np.array([t.type is ObstacleType.PEDESTRIAN for t in ordered], bool), counts)
    return TrackBatch(
        track_ids=ids,
        offsets=offsets,
        track=rank,
        t_ns=t_ns,
        x=x,
        y=y,
        heading=heading,
        vx=cat("vx"),
        vy=cat("vy"),
        length=cat("length"),
        width=cat("width"),
        type_code=type_codes,
        pedestrian=pedestrian,
        segment=segment,
        future_xy=fut_xy,
        future_heading=fut_h,
        future_valid=fut_valid,
        enough_future=fut_valid.all(axis=1),
        _keys=keys,
        _step_ns=int(round(config.step_s * 1e9)),
    )
