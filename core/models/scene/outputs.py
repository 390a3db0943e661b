"""The scene model's outputs into a prediction, numpy only: the evaluation stage and the onboard runtime
turn the network's modes into map-frame trajectories with this one function."""

from __future__ import annotations

import numpy as np

from core.models.base import TrajectoryPrediction
from core.models.extension import extend
from core.models.inputs import to_map_points


def to_prediction(modes: np.ndarray, probs: np.ndarray, origin: np.ndarray, heading: np.ndarray,
                  vehicle: np.ndarray, step_s: float, steps: int) -> TrajectoryPrediction:
    """Obstacle-frame modes (n, K, T, 2) and probabilities (n, K) → the map-frame prediction, modes
    most probable first (ties keep the network's order), each extended to `steps` by
    core.models.extension as every direct model is; `points` is the most probable mode."""
    n, k, t, _ = modes.shape
    order = np.argsort(-probs, axis=1, kind="stable")
    modes = np.take_along_axis(modes, order[:, :, None, None], axis=1)
    probs = np.take_along_axis(probs, order, axis=1)
    flat, _ = extend(modes.reshape(n * k, t, 2), None, step_s, steps, np.repeat(np.asarray(vehicle, bool), k),
                     with_covariances=False)
    steps_out = flat.shape[1]
    pts = to_map_points(flat.reshape(n, k * steps_out, 2), origin, heading).reshape(n, k, steps_out, 2)
    return TrajectoryPrediction(pts[:, 0], step_s, modes=pts, probabilities=probs)
