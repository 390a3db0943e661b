"""Smooth longitudinal motion along a path: arclength s(t) sampled at the simulation step.

The speed over arclength is the highest that respects the cruise speed (per path sample, so it can be
lower in a junction), a lateral-acceleration bound in curves, and acceleration/deceleration bounds
(a backward then a forward pass over the path). Converted to time, it is smoothed with a moving average
of `smoothing_s`, which bounds the jerk by (accel + decel) / smoothing_s while keeping the distance
travelled. A profile that stops is split into the approach and the departure so that the scheduler
can insert any waiting time between them without recomputing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.sim.paths import Path

DT_S = 0.1


@dataclass(frozen=True, slots=True)
class MotionLimits:
    accel_mps2: float = 1.5
    decel_mps2: float = 2.0
    lateral_accel_mps2: float = 2.0
    smoothing_s: float = 1.0


@dataclass(slots=True)
class Motion:
    """s(t) and v(t) from the agent's first step. `wait_index` is where a hold may be inserted."""

    s: np.ndarray
    v: np.ndarray
    wait_index: int | None = None

    def with_wait(self, wait_s: float) -> Motion:
        if self.wait_index is None or wait_s <= 0:
            return self
        n = int(round(wait_s / DT_S))
        i = self.wait_index
        s = np.concatenate([self.s[: i + 1], np.full(n, self.s[i]), self.s[i + 1 :]])
        v = np.concatenate([self.v[: i + 1], np.zeros(n), self.v[i + 1 :]])
        return Motion(s, v, None)


def speed_limit_along(path: Path, cruise_mps: float | np.ndarray, limits: MotionLimits) -> np.ndarray:
    """Speed bound at each path sample from the cruise speed(s) and the curvature there."""
    curve = np.sqrt(limits.lateral_accel_mps2 / np.maximum(np.abs(path.curvature), 1e-6))
    return np.minimum(cruise_mps, curve)


def rolling_motion(path: Path, cruise_mps: float | np.ndarray, limits: MotionLimits) -> Motion:
    v_max = speed_limit_along(path, cruise_mps, limits)
    v = _feasible(path.s, v_max, limits, v_start=float(v_max[0]))
    s, vt = _in_time(path.s, v, limits, pad_start=v[0], pad_end=v[-1])
    return Motion(s, vt)


def stopping_motion(path: Path, cruise_mps: float | np.ndarray, stop_s: float, limits: MotionLimits) -> Motion:
    """Drive, come to a standstill at `stop_s`, then go on; a wait can be inserted at the standstill."""
    v_max = speed_limit_along(path, cruise_mps, limits)
    k = int(np.searchsorted(path.s, stop_s))
    s_in = np.append(path.s[:k], stop_s)
    v_in = np.append(v_max[:k], 0.0)
    approach = _feasible(s_in, v_in, limits, v_start=float(v_max[0]))
    s1, v1 = _in_time(s_in, approach, limits, pad_start=approach[0], pad_end=0.0)
    s_out = np.concatenate([[stop_s], path.s[k:]])
    v_out = np.concatenate([[0.0], v_max[k:]])
    departure = _feasible(s_out, v_out, limits, v_start=0.0)
    s2, v2 = _in_time(s_out, departure, limits, pad_start=0.0, pad_end=departure[-1])
    return Motion(np.concatenate([s1, s2[1:]]), np.concatenate([v1, v2[1:]]), wait_index=len(s1) - 1)


def _feasible(s: np.ndarray, v_max: np.ndarray, limits: MotionLimits, v_start: float) -> np.ndarray:
    """The fastest speed over `s` within v_max that can brake and accelerate within the limits."""
    v = v_max.copy()
    v[0] = min(v[0], v_start)
    ds = np.diff(s)
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2.0 * limits.decel_mps2 * ds[i]))
    for i in range(1, len(v)):
        v[i] = min(v[i], np.sqrt(v[i - 1] ** 2 + 2.0 * limits.accel_mps2 * ds[i - 1]))
    return v


def _in_time(
    s: np.ndarray, v: np.ndarray, limits: MotionLimits, pad_start: float, pad_end: float
) -> tuple[np.ndarray, np.ndarray]:
    """Sample the speed-over-arclength profile every DT_S and smooth it; returns (s(t), v(t))."""
    v_mid = 0.5 * (v[1:] + v[:-1])
    # A segment between two standstills has no time; 1 mm/s only guards the division.
    t = np.concatenate([[0.0], np.cumsum(np.diff(s) / np.maximum(v_mid, 1e-3))])
    n = int(np.floor(t[-1] / DT_S)) + 1
    vt = np.interp(np.arange(n) * DT_S, t, v)
    w = max(1, int(round(limits.smoothing_s / DT_S)))
    if w > 1:
        # Padding with the speeds before and after keeps the average from bending the ends.
        padded = np.concatenate([np.full(w, pad_start), vt, np.full(w, pad_end)])
        vt = np.convolve(padded, np.ones(w) / w, mode="same")[w:-w]
    st = s[0] + np.concatenate([[0.0], np.cumsum(0.5 * (vt[1:] + vt[:-1]) * DT_S)])
    # Keep the end exact: the stop line, or the path's end, is where the profile was planned to go.
    st = np.minimum(st, s[-1])
    if pad_end == 0.0:
        st[-1], vt[-1] = s[-1], 0.0
    return st, vt
