"""Model names → classes. Jobs name models; bundles record them; the onboard runtime loads them."""

from __future__ import annotations

from core.errors import ConfigError
from core.models.base import PredictionModel
from core.models.constant_velocity import ConstantVelocityModel
from core.models.kalman import KalmanModel

MODELS: dict[str, type[PredictionModel]] = {
    ConstantVelocityModel.name: ConstantVelocityModel,
    KalmanModel.name: KalmanModel,
}

DEFAULT_MODELS = ("constant_velocity", "kalman")


def model_class(name: str) -> type[PredictionModel]:
    try:
        return MODELS[name]
    except KeyError as e:
        raise ConfigError(f"unknown model {name!r}; available: {sorted(MODELS)}", model=name) from e
