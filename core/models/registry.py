"""Model names → classes. Jobs name models; bundles record them; the onboard runtime loads them.

Learned models are imported on first use, so that a process that only validates a job (the API) or
runs the analytic baselines does not load torch.
"""

from __future__ import annotations

import importlib

from core.errors import ConfigError
from core.models.base import PredictionModel, build_config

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

# The learned models' configs live apart from their networks (core/models/neural/configs.py), so that
# validating a job's overrides never imports torch; the baselines' modules are light already.
_CONFIG_LOCATIONS: dict[str, str] = {
    "lstm": "core.models.neural.configs:LSTMConfig",
    "semantic_lstm": "core.models.neural.configs:SemanticLSTMConfig",
    "semantic_lstm_uncertainty": "core.models.neural.configs:SemanticLSTMConfig",
    "junction_exit": "core.models.neural.configs:JunctionExitConfig",
    "lane_sequence": "core.models.neural.configs:LaneSequenceConfig",
    "pedestrian": "core.models.neural.configs:PedestrianConfig",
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


def config_class(name: str) -> type:
    """The config dataclass of model `name`, without importing the model (nor torch)."""
    location = _CONFIG_LOCATIONS.get(name)
    if location is None:
        return model_class(name).Config
    module, attr = location.split(":")
    return getattr(importlib.import_module(module), attr)


def model_config(name: str, overrides: dict | None) -> object:
    """Model `name`'s config with `overrides` applied and validated, as a job would build it."""
    return build_config(config_class(name), name, overrides)
