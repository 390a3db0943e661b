"""Shared inputs of the candidate-model tests (junction exit, lane sequence)."""

from __future__ import annotations

import numpy as np

TINY = {"epochs": 25, "batch_size": 64, "learning_rate": 5e-3, "hidden": 32, "embed": 16, "patience": 25,
        "device": "cpu", "seed": 0}


def straight_history(n: int, h: int, rng: np.random.Generator, max_speed: float) -> dict[str, np.ndarray]:
    """`history` sub-key columns of straight motion along +x at a random speed, current pose at the origin."""
    speed = rng.uniform(2.0, max_speed, n)
    t = (np.arange(h) - (h - 1)) * 0.1
    rel = np.stack([speed[:, None] * t, np.zeros((n, h))], axis=-1)
    return {"history_xy": rel, "history_rel_xy": rel, "history_rel_heading": np.zeros((n, h)),
            "history_speed": np.repeat(speed[:, None], h, 1), "history_valid": np.ones((n, h), bool),
            "heading": np.zeros(n), "velocity": np.stack([speed, np.zeros(n)], 1)}
