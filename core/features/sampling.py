"""Resampling a track at arbitrary times. Annotation (futures) and feature extraction (histories) both
use this one function, so labels and inputs can never disagree about where an obstacle was."""

from __future__ import annotations

import numpy as np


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
    flat = q.reshape(-1)
    eps = 1e-6
    idx = np.searchsorted(times_s, flat - eps, side="left")
    inside = (flat >= times_s[0] - eps) & (flat <= times_s[-1] + eps)
    hi = np.clip(idx, 1, len(times_s) - 1) if len(times_s) > 1 else np.zeros_like(idx)
    lo = np.maximum(hi - 1, 0)
    gap = times_s[hi] - times_s[lo]
    exact = np.abs(times_s[np.clip(idx, 0, len(times_s) - 1)] - flat) <= eps
    valid = inside & ((gap <= max_gap_s + eps) | exact)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(gap > 0, (flat - times_s[lo]) / np.where(gap > 0, gap, 1.0), 0.0)
    w = np.clip(w, 0.0, 1.0)[:, None]
    out = xy[lo] * (1.0 - w) + xy[hi] * w
    out[~valid] = 0.0
    return out.reshape(q.shape + (xy.shape[1],)), valid.reshape(q.shape)
