"""Model names → classes. Jobs name models; bundles record them; the onboard runtime loads them.

Learned models are imported on first use, so that a process that only validates a job (the API) or
runs the analytic baselines does not load torch.
"""

from __future__ import annotations

import importlib

from core.errors import ConfigError
from core.models.base import PredictionModel

_LOCATIONS: dict[str, str] = {
    "constant_velocity": "core.models.constant_velocity:ConstantVelocityModel",
    "kalman": "core.models.kalman:KalmanModel",
    "lstm": "core.models.neural.trajectory:LSTMModel",
    "semantic_lstm": "core.models.neural.trajectory:SemanticLSTMModel",
    "semantic_lstm_uncertainty": "core.models.neural.trajectory:SemanticLSTMUncertaintyModel",
    "junction_exit": "core.models.neural.junction_exit:JunctionExitModel",
    "lane_sequence": "core.models.neural.lane_sequence:LaneSequenceModel",
    "pedestrian": "core.models.neural.pedestrian:PedestrianModel",
}

MODEL_NAMES: tuple[str, ...] = tuple(_LOCATIONS)
# Every model the product trains; a job on an area without a map or without pedestrians reports the
# models that cannot apply as skipped, with the reason.
DEFAULT_MODELS: tuple[str, ...] = MODEL_NAMES
BASELINES: tuple[str, ...] = ("constant_velocity", "kalman")


def model_class(name: str) -> type[PredictionModel]:
    location = _LOCATIONS.get(name)
    if location is None:
        raise ConfigError(f"unknown model {name!r}; available: {sorted(_LOCATIONS)}", model=name)
    module, attr = location.split(":")
    return getattr(importlib.import_module(module), attr)
