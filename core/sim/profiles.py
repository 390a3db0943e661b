"""Smooth longitudinal motion along a path: arclength s(t) sampled at the simulation step.

The speed follows a limit that is the cruise speed, lowered where the path curves (bounded lateral
acceleration) and before a stop, approached with bounded acceleration and jerk so that speed and
acceleration are continuous. A profile that stops is split into the approach and the departure so the
scheduler can insert any waiting time between them without integrating again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.sim.paths import Path

DT_S = 0.1
_MAX_STEPS = 20_000  # 2000 s: far beyond any route of the demo map; guards against a stuck agent


@dataclass(frozen=True, slots=True)
class MotionLimits:
    accel_mps2: float = 1.5
    decel_mps2: float = 2.0
    jerk_mps3: float = 2.0
    lateral_accel_mps2: float = 2.0
    response_s: float = 1.2  # time constant of speed tracking


def speed_limit_along(path: Path, cruise_mps: float | np.ndarray, limits: MotionLimits) -> np.ndarray:
    """The highest speed at each path sample that the curvature ahead still allows braking for.

    `cruise_mps` is one speed or one per path sample (e.g. lower inside a junction).
    """
    curve = np.sqrt(limits.lateral_accel_mps2 / np.maximum(np.abs(path.curvature), 1e-6))
    v = np.minimum(cruise_mps, curve)
    ds = np.diff(path.s)
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2.0 * limits.decel_mps2 * ds[i]))
    return v


def integrate(
    path: Path,
    v_limit: np.ndarray,
    limits: MotionLimits,
    *,
    s0: float = 0.0,
    v0: float,
    stop_at_s: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(s, v) per step from s0 until the end of the path or, with `stop_at_s`, until standing there."""
    s, v, a = s0, v0, 0.0
    out_s, out_v = [s], [v]
    end = path.length_m if stop_at_s is None else stop_at_s
    for _ in range(_MAX_STEPS):
        # Look a little ahead so the car starts slowing before the limit drops, not at it.
        v_ref = float(np.interp(s + v * 0.5, path.s, v_limit))
        if stop_at_s is not None:
            v_ref = min(v_ref, np.sqrt(2.0 * 0.7 * limits.decel_mps2 * max(0.0, stop_at_s - s - 0.3)))
        a_cmd = np.clip((v_ref - v) / limits.response_s, -limits.decel_mps2, limits.accel_mps2)
        a += np.clip(a_cmd - a, -limits.jerk_mps3 * DT_S, limits.jerk_mps3 * DT_S)
        v = max(0.0, v + a * DT_S)
        if stop_at_s is not None:
            # Never overrun the stop line whatever the jerk limit would allow.
            v = min(v, float(np.sqrt(2.0 * limits.decel_mps2 * max(0.0, stop_at_s - s))))
        s += v * DT_S
        out_s.append(s)
        out_v.append(v)
        if s >= end - 1e-6 and stop_at_s is None:
            break
        if stop_at_s is not None and v < 0.05 and stop_at_s - s < 1.0:
            out_v[-1] = 0.0
            break
    return np.asarray(out_s), np.asarray(out_v)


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


def rolling_motion(path: Path, cruise_mps: float | np.ndarray, limits: MotionLimits) -> Motion:
    v_limit = speed_limit_along(path, cruise_mps, limits)
    s, v = integrate(path, v_limit, limits, v0=float(v_limit[0]))
    return Motion(s, v)


def stopping_motion(
    path: Path, cruise_mps: float | np.ndarray, stop_s: float, limits: MotionLimits
) -> Motion:
    """Drive, come to a standstill at `stop_s`, then go on; a wait can be inserted at the standstill."""
    v_limit = speed_limit_along(path, cruise_mps, limits)
    s1, v1 = integrate(path, v_limit, limits, v0=float(v_limit[0]), stop_at_s=stop_s)
    s2, v2 = integrate(path, v_limit, limits, s0=float(s1[-1]), v0=0.0)
    return Motion(np.concatenate([s1, s2[1:]]), np.concatenate([v1, v2[1:]]), wait_index=len(s1) - 1)
