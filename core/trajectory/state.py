"""The kinematic state generation starts from, estimated from the `history` sub-key (the one history
representation training, tuning and the onboard runtime share)."""

from __future__ import annotations

import numpy as np

from core.trajectory.config import GenerationConfig
from core.trajectory.generate import ObstacleState

ACCEL_WINDOW_S = 1.0  # the speed's least-squares slope over this much history is the acceleration


def states_from_history(history: dict[str, np.ndarray], step_s: float, cfg: GenerationConfig) -> list[ObstacleState]:
    """One state per row: the current position and heading, the speed of the velocity column, and the
    acceleration as the slope of the history's speeds over the last ACCEL_WINDOW_S (clipped to the
    limits; 0 with fewer than three valid speeds)."""
    xy = history["history_xy"][:, -1]
    heading = history["heading"]
    speed = np.hypot(history["velocity"][:, 0], history["velocity"][:, 1])
    k = max(3, int(round(ACCEL_WINDOW_S / step_s)) + 1)
    v = history["history_speed"][:, -k:].astype(np.float64)
    ok = history["history_valid"][:, -k:].astype(bool)
    t = np.arange(v.shape[1]) * step_s
    n = ok.sum(axis=1)
    tm = np.where(ok, t, 0.0).sum(axis=1) / np.maximum(n, 1)
    vm = np.where(ok, v, 0.0).sum(axis=1) / np.maximum(n, 1)
    cov = np.where(ok, (t - tm[:, None]) * (v - vm[:, None]), 0.0).sum(axis=1)
    var = np.where(ok, (t - tm[:, None]) ** 2, 0.0).sum(axis=1)
    accel = np.where((n >= 3) & (var > 0), cov / np.maximum(var, 1e-12), 0.0)
    accel = np.clip(accel, -cfg.max_decel_mps2, cfg.max_accel_mps2)
    return [ObstacleState(float(xy[i, 0]), float(xy[i, 1]), float(heading[i]), float(speed[i]), float(accel[i]))
            for i in range(len(xy))]
