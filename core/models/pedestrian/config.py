"""The pedestrian family's config: torch-free, so validating a job never imports the network."""

from __future__ import annotations

from dataclasses import dataclass

from core.checks import number
from core.errors import ConfigError
from core.models.neural.training_config import TrainingConfig

# The losses core/models/pedestrian/model.py LOSSES implements.
PEDESTRIAN_LOSSES = ("mse", "distance")


@dataclass(frozen=True)
class PedestrianConfig(TrainingConfig):
    steps: int = 30  # 3 s at step_s
    step_s: float = 0.1  # of the labels, and of the history the constant-velocity prior is taken from
    hidden: int = 64  # target encoding and attention width
    embed: int = 32
    neighbour_hidden: int = 32
    heads: int = 2
    cv_residual: bool = True
    # The correction over constant velocity is a few centimetres; 2e-3 overshoots it (ETH/UCY, docs/pedestrian.md).
    learning_rate: float = 1e-3
    # mse: squared error (core.models.lstm.net.masked_mse); distance: mean Euclidean error, which
    # is what ADE measures and weighs the rare large misses less (docs/pedestrian.md compares the two).
    loss: str = "mse"

    def __post_init__(self) -> None:
        TrainingConfig.__post_init__(self)
        s = "models.pedestrian"
        number(s, "steps", self.steps, 1, 200, integer=True)
        number(s, "step_s", self.step_s, 0.0, 1.0, open_lo=True)
        number(s, "hidden", self.hidden, 4, 4096, integer=True)
        number(s, "embed", self.embed, 4, 4096, integer=True)
        number(s, "neighbour_hidden", self.neighbour_hidden, 4, 4096, integer=True)
        number(s, "heads", self.heads, 1, 64, integer=True)
        if self.hidden % self.heads:
            raise ConfigError("models.pedestrian.hidden must be a multiple of heads", section=s, key="heads")
        if not isinstance(self.cv_residual, bool):
            raise ConfigError("models.pedestrian.cv_residual must be true or false", section=s, key="cv_residual")
        if self.loss not in PEDESTRIAN_LOSSES:
            raise ConfigError(f"models.pedestrian.loss must be one of {sorted(PEDESTRIAN_LOSSES)}", section=s,
                              key="loss")

    def sample_seconds(self) -> float:
        return 1e-3 * max(0.1, (self.hidden / 64) ** 2)  # an LSTM-sized step at the default width

    def sample_types(self) -> tuple[str, ...] | None:
        return ("pedestrian",)
