"""Find vehicles that two aligned scenarios share, and group scenarios that share any.

Scenarios of one CommonRoad map id are windows cut from one recording, and windows overlap: the same
vehicle appears, sample for sample, in several files. A train/evaluation split that puts two such
files on different sides leaks, so the importer reports connected groups to keep on one side.

Two tracks are "the same vehicle" when, at one integer time shift, every common time step lies within
`tolerance_m` and the matched stretch moves at least `min_motion_m`. The motion requirement matters:
parked or queued cars match at any shift, and one car parked through the whole recording would
otherwise chain every scenario of the area into one group although their time windows are disjoint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class OverlapConfig:
    tolerance_m: float = 0.1
    min_common_steps: int = 5  # 0.5 s at 10 Hz: too short a stretch for a coincidence to fake
    min_motion_m: float = 1.0
    min_speed_mps: float = 0.5  # states slower than this cannot pin a time shift and are not indexed


DEFAULT_OVERLAP = OverlapConfig()


@dataclass(frozen=True, slots=True)
class AlignedTrack:
    id: str
    steps: np.ndarray  # (N,) int64, strictly increasing
    xy: np.ndarray  # (N, 2) float64, area frame


@dataclass(frozen=True, slots=True)
class SharedVehicle:
    track_a: str
    track_b: str
    step_shift: int  # a state at step k in scenario A is at step k + step_shift in scenario B
    n_common_steps: int


def shared_vehicles(
    a: list[AlignedTrack], b: list[AlignedTrack], time_step_s: float, cfg: OverlapConfig = DEFAULT_OVERLAP
) -> list[SharedVehicle]:
    """Pairs (track of a, track of b) that are the same vehicle, sorted by track ids."""
    ia_track, ia_step, ia_xy = _moving_states(a, time_step_s, cfg)
    ib_track, ib_step, ib_xy = _moving_states(b, time_step_s, cfg)
    if len(ia_xy) == 0 or len(ib_xy) == 0:
        return []
    pa, pb = _close_state_pairs(ia_xy, ib_xy, cfg.tolerance_m)
    shifts = ib_step[pb] - ia_step[pa]
    triples = np.stack([ia_track[pa], ib_track[pb], shifts], axis=1)
    cand, counts = np.unique(triples, axis=0, return_counts=True)
    best: dict[tuple[int, int], SharedVehicle] = {}
    for (ta, tb, shift), n in zip(cand.tolist(), counts.tolist(), strict=True):
        if n < cfg.min_common_steps:
            continue
        n_common = _verify(a[ta], b[tb], shift, cfg)
        if n_common and ((ta, tb) not in best or best[(ta, tb)].n_common_steps < n_common):
            best[(ta, tb)] = SharedVehicle(a[ta].id, b[tb].id, int(shift), n_common)
    return sorted(best.values(), key=lambda s: (s.track_a, s.track_b))



def _moving_states(
    tracks: list[AlignedTrack], time_step_s: float, cfg: OverlapConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    idx, steps, xy = [], [], []
    for i, t in enumerate(tracks):
        if len(t.steps) < 2:
            continue
        step_speed = np.linalg.norm(np.diff(t.xy, axis=0), axis=1) / (np.diff(t.steps) * time_step_s)
        # A state moves if the segment after it does; the last state takes its incoming segment.
        speed = np.append(step_speed, step_speed[-1])
        keep = speed >= cfg.min_speed_mps
        idx.append(np.full(int(keep.sum()), i, dtype=np.int64))
        steps.append(t.steps[keep])
        xy.append(t.xy[keep])
    if not xy:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2))
    return np.concatenate(idx), np.concatenate(steps).astype(np.int64), np.concatenate(xy)


def _close_state_pairs(xy_a: np.ndarray, xy_b: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j) with |xy_a[i] - xy_b[j]| < tol, via a grid of cell size tol (3x3 lookups)."""
    cells_b = np.floor(xy_b / tol).astype(np.int64)
    keys_b = _cell_key(cells_b)
    order = np.argsort(keys_b, kind="stable")
    sorted_keys = keys_b[order]
    cells_a = np.floor(xy_a / tol).astype(np.int64)
    out_a, out_b = [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            q = _cell_key(cells_a + np.array([dx, dy]))
            lo = np.searchsorted(sorted_keys, q, side="left")
            n = np.searchsorted(sorted_keys, q, side="right") - lo
            total = int(n.sum())
            if total == 0:
                continue
            ia = np.repeat(np.arange(len(q)), n)
            within = np.arange(total) - np.repeat(np.cumsum(n) - n, n)
            jb = order[np.repeat(lo, n) + within]
            out_a.append(ia)
            out_b.append(jb)
    if not out_a:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    ia, jb = np.concatenate(out_a), np.concatenate(out_b)
    close = np.linalg.norm(xy_a[ia] - xy_b[jb], axis=1) < tol
    return ia[close], jb[close]


def _cell_key(cells: np.ndarray) -> np.ndarray:
    # 2**31 bias keeps both halves non-negative for any coordinate a map can have (±2e8 m at 0.1 m).
    return ((cells[:, 0] + 2**31) << 32) | (cells[:, 1] + 2**31)


def _verify(ta: AlignedTrack, tb: AlignedTrack, shift: int, cfg: OverlapConfig) -> int:
    """Number of common steps when every one matches and the stretch moves enough, else 0."""
    common, ia, ib = np.intersect1d(ta.steps + shift, tb.steps, assume_unique=True, return_indices=True)
    if len(common) < cfg.min_common_steps:
        return 0
    pa, pb = ta.xy[ia], tb.xy[ib]
    if np.any(np.linalg.norm(pa - pb, axis=1) >= cfg.tolerance_m):
        return 0
    if np.max(np.linalg.norm(pa - pa[0], axis=1)) < cfg.min_motion_m:
        return 0
    return len(common)
