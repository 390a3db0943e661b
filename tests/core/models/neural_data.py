"""Synthetic rows for the learned-model tests: obstacles on constant-turn-rate arcs, so the future is a
learnable function of the history (constant velocity is biased on every curved row)."""

from __future__ import annotations

import numpy as np

from core.features.history import to_obstacle_frame
from core.models.base import TrainingData


def arc_rows(n: int = 256, history: int = 20, future: int = 40, seed: int = 0, logs: int = 4) -> TrainingData:
    rng = np.random.default_rng(seed)
    speed = rng.uniform(3.0, 12.0, n)
    yaw_rate = rng.uniform(-0.4, 0.4, n)
    start_heading = rng.uniform(-np.pi, np.pi, n)
    t = np.arange(-(history - 1), future + 1) * 0.1  # history (incl. now) then future
    heading = start_heading[:, None] + yaw_rate[:, None] * t[None, :]
    # Integrate the arc numerically from a random origin at t = 0.
    step = np.stack([np.cos(heading), np.sin(heading)], -1) * speed[:, None, None] * 0.1
    path = np.cumsum(step, axis=1)
    now = history - 1
    origin = rng.uniform(-50, 50, (n, 2))
    xy = path - path[:, now: now + 1] + origin[:, None]
    hist_xy, fut_xy = xy[:, :history], xy[:, history:]
    hist_heading = heading[:, :history]
    valid = np.ones((n, history), bool)
    rel, rel_h = to_obstacle_frame(hist_xy, hist_heading, hist_xy[:, -1], hist_heading[:, -1], valid)
    vel = np.stack([np.cos(hist_heading[:, -1]), np.sin(hist_heading[:, -1])], -1) * speed[:, None]
    features = {"history": {
        "history_xy": hist_xy, "history_valid": valid, "history_rel_xy": rel, "history_rel_heading": rel_h,
        "history_speed": np.repeat(speed[:, None], history, 1), "heading": hist_heading[:, -1], "velocity": vel,
        "size": np.tile([4.5, 1.8], (n, 1)), "type": np.zeros(n, np.int8)}}
    keys = {"road_test_id": np.array([f"log{i % logs}" for i in range(n)]),
            "obstacle_id": np.array([f"o{i}" for i in range(n)]), "timestamp_ns": np.zeros(n, np.int64)}
    return TrainingData(features, fut_xy, np.ones((n, future), bool), 0.1, keys=keys,
                        log_index=np.arange(n) % logs)
