"""Constant-velocity baseline: every later model must beat it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from core.checks import number
from core.errors import ConfigError
from core.models.base import OutputKind, PredictionModel, TrainingData, TrajectoryPrediction


@dataclass(frozen=True, slots=True)
class ConstantVelocityConfig:
    # "state": the perceived velocity in the log; "finite_difference": from the last two positions.
    velocity_source: Literal["state", "finite_difference"] = "state"
    step_s: float = 0.1

    def __post_init__(self) -> None:
        if self.velocity_source not in ("state", "finite_difference"):
            raise ConfigError("models.constant_velocity.velocity_source must be 'state' or 'finite_difference'",
                              key="velocity_source")
        number("models.constant_velocity", "step_s", self.step_s, 0.0, 1.0, open_lo=True)


class ConstantVelocityModel(PredictionModel):
    name = "constant_velocity"
    consumes = ("history",)
    output = OutputKind.TRAJECTORY
    Config = ConstantVelocityConfig

    def fit(self, data: TrainingData) -> dict[str, Any]:
        return {"samples": int(len(data.future_xy)), "learned_parameters": 0}

    def predict(self, features: dict[str, dict[str, np.ndarray]], steps: int) -> TrajectoryPrediction:
        h = features["history"]
        current = h["history_xy"][:, -1, :]
        velocity = velocity_estimate(h, self.config.velocity_source, self.config.step_s)
        t = np.arange(1, steps + 1) * self.config.step_s
        points = current[:, None, :] + velocity[:, None, :] * t[None, :, None]
        return TrajectoryPrediction(points=points, step_s=self.config.step_s)


def velocity_estimate(history: dict[str, np.ndarray], source: str, step_s: float) -> np.ndarray:
    """Velocity per row; finite differences fall back to the perceived velocity without a previous point."""
    if source == "state":
        return history["velocity"]
    xy, ok = history["history_xy"], history["history_valid"]
    diff = (xy[:, -1] - xy[:, -2]) / step_s
    has_prev = ok[:, -1] & ok[:, -2]
    return np.where(has_prev[:, None], diff, history["velocity"])
