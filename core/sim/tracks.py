"""Ground-truth agent tracks on the simulation's step grid, and the check that keeps them apart.

The simulator does no interactive collision avoidance: agents are scheduled one after another, and a
candidate whose footprint (inflated by a safety margin) overlaps an accepted agent's at any common
step is rejected and rescheduled (later, or waiting longer at the stop line or the curb).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.logs.contract import ObstacleType


@dataclass(slots=True)
class Track:
    """Noise-free state of one agent from `start_step` (step k is at time k * DT_S; may be negative)."""

    track_id: str
    type: ObstacleType
    length_m: float
    width_m: float
    start_step: int
    xy: np.ndarray  # (N, 2)
    heading: np.ndarray  # (N,)
    speed: np.ndarray  # (N,) along the heading
    margin_m: float  # safety margin added on every side for the overlap check

    @property
    def end_step(self) -> int:
        """One past the last step."""
        return self.start_step + len(self.xy)


def tracks_overlap(a: Track, b: Track) -> bool:
    """Whether the inflated footprints intersect at any common step (separating-axis test)."""
    lo, hi = max(a.start_step, b.start_step), min(a.end_step, b.end_step)
    if lo >= hi:
        return False
    ia = slice(lo - a.start_step, hi - a.start_step)
    ib = slice(lo - b.start_step, hi - b.start_step)
    d = b.xy[ib] - a.xy[ia]
    # Cheap reject: farther apart than the sum of the circumscribed radii at every step.
    reach = _radius(a) + _radius(b)
    near = np.einsum("ij,ij->i", d, d) < reach * reach
    if not near.any():
        return False
    d = d[near]
    ha, hb = a.heading[ia][near], b.heading[ib][near]
    ua = np.column_stack([np.cos(ha), np.sin(ha)])
    ub = np.column_stack([np.cos(hb), np.sin(hb)])
    la, wa = 0.5 * a.length_m + a.margin_m, 0.5 * a.width_m + a.margin_m
    lb, wb = 0.5 * b.length_m + b.margin_m, 0.5 * b.width_m + b.margin_m
    separated = np.zeros(len(d), dtype=bool)
    for axis in (ua, _perp(ua), ub, _perp(ub)):
        ra = la * np.abs(_dot(ua, axis)) + wa * np.abs(_dot(_perp(ua), axis))
        rb = lb * np.abs(_dot(ub, axis)) + wb * np.abs(_dot(_perp(ub), axis))
        separated |= np.abs(_dot(d, axis)) > ra + rb
    return bool((~separated).any())


def _radius(t: Track) -> float:
    return float(np.hypot(0.5 * t.length_m + t.margin_m, 0.5 * t.width_m + t.margin_m))


def _perp(u: np.ndarray) -> np.ndarray:
    return np.column_stack([-u[:, 1], u[:, 0]])


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)
