"""Resampling tracks at arbitrary times. Annotation (futures), feature extraction (histories) and the
onboard runtime all use this one implementation, so labels and inputs can never disagree about where an
obstacle was. `sample_tracks` resamples many tracks in one pass (the onboard frame's 50 obstacles cost one
set of array operations, not 50); `sample_track` is the same function for one track."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

_EPS_S = 1e-6  # sample times closer than this are one time


def sample_track(
    times_s: np.ndarray, xy: np.ndarray, query_s: np.ndarray, max_gap_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Linearly interpolate positions `xy` (T, 2) observed at `times_s` (T,) at `query_s` (any shape);
    any (T, D) columns sampled together come out as each column would alone.

    A query is valid only inside the observed span and where the two samples around it are at most
    `max_gap_s` apart: a track that vanished for a second has no position in between, it is not
    bridged by a straight line. Returns (positions query.shape + (D,), valid query.shape).
    """
    q = np.asarray(query_s, dtype=np.float64)
    out, valid = sample_tracks(np.asarray(times_s, np.float64), np.asarray(xy), np.array([0, len(times_s)]),
                               q.reshape(1, -1), np.zeros(1, np.int64), max_gap_s)
    return out.reshape(q.shape + (out.shape[-1],)), valid.reshape(q.shape)


def sample_tracks(
    times_s: np.ndarray, values: np.ndarray, offsets: np.ndarray, query_s: np.ndarray, query_track: np.ndarray,
    max_gap_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Many tracks at once. Track k's samples are rows offsets[k]:offsets[k + 1] of `times_s` (N,)
    (increasing within a track) and `values` (N, D); row r of `query_s` (R, Q) samples track
    `query_track[r]`. Returns (R, Q, D) and (R, Q), the numbers sample_track gives track by track."""
    flat = np.asarray(query_s, dtype=np.float64)
    track = np.asarray(query_track, dtype=np.int64)
    first = np.asarray(offsets[:-1], np.int64)[track][:, None]  # (R, 1)
    count = (np.asarray(offsets[1:], np.int64)[track] - first[:, 0])[:, None]
    idx = np.empty(flat.shape, np.int64)
    for k, rows in _groups(track):  # one search per track: the rest is one pass over every row
        a, b = int(offsets[k]), int(offsets[k + 1])
        idx[rows] = np.searchsorted(times_s[a:b], flat[rows] - _EPS_S, side="left")
    start, end = times_s[first], times_s[first + count - 1]
    inside = (flat >= start - _EPS_S) & (flat <= end + _EPS_S)
    hi = np.minimum(np.maximum(idx, 1), count - 1)  # 0 for a one-sample track
    lo = np.maximum(hi - 1, 0)
    hi, lo = hi + first, lo + first
    gap = times_s[hi] - times_s[lo]
    exact = np.abs(times_s[first + np.minimum(idx, count - 1)] - flat) <= _EPS_S
    valid = inside & ((gap <= max_gap_s + _EPS_S) | exact)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(gap > 0, (flat - times_s[lo]) / np.where(gap > 0, gap, 1.0), 0.0)
    w = np.clip(w, 0.0, 1.0)[..., None]
    out = values[lo] * (1.0 - w) + values[hi] * w
    out[~valid] = 0.0
    return out, valid


def _groups(track: np.ndarray) -> Sequence[tuple[int, np.ndarray]]:
    """(track, its query rows) for each track the queries name."""
    if len(track) == 0:
        return []
    order = np.argsort(track, kind="stable")
    starts = np.flatnonzero(np.r_[True, track[order][1:] != track[order][:-1]])
    ends = np.r_[starts[1:], len(order)]
    return [(int(track[order[a]]), order[a:b]) for a, b in zip(starts.tolist(), ends.tolist(), strict=True)]
