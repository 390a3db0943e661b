"""The learned models' configs, apart from their networks: validating a job's model overrides (the API
does, at job creation) needs these dataclasses only, never torch."""

from __future__ import annotations

from dataclasses import dataclass

from core.checks import number
from core.errors import ConfigError

# The pedestrian model's losses (core/models/neural/pedestrian.py LOSSES implements them).
PEDESTRIAN_LOSSES = ("mse", "distance")


@dataclass(frozen=True)
class TrainingConfig:
    """Fields every learned model's config carries (flattened into it so the jobs API can override any)."""

    epochs: int = 20
    batch_size: int = 64
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    patience: int = 4  # epochs without validation improvement before stopping
    validation_fraction: float = 0.2  # of the training logs, held out for early stopping
    max_train_samples: int = 0  # 0: all; else a seeded random subset per epoch (bounds CPU time)
    max_validation_samples: int = 2000  # a fixed seeded subset of the held-out logs; 0: all
    grad_clip: float = 1.0
    seed: int = 0
    device: str = "auto"  # auto | cpu | cuda
    loader_workers: int = -1  # -1: none on the CPU, min(8, cores - 1) on CUDA (rasters render there)
    bf16: bool = True  # autocast on CUDA only; CPU trains in fp32

    def __post_init__(self) -> None:
        s = "models.training"
        number(s, "epochs", self.epochs, 1, 10_000, integer=True)
        number(s, "batch_size", self.batch_size, 1, 65_536, integer=True)
        number(s, "learning_rate", self.learning_rate, 0.0, 10.0, open_lo=True)
        number(s, "weight_decay", self.weight_decay, 0.0, 10.0)
        number(s, "patience", self.patience, 1, 10_000, integer=True)
        number(s, "validation_fraction", self.validation_fraction, 0.0, 0.9)
        number(s, "max_train_samples", self.max_train_samples, 0, 10**9, integer=True)
        number(s, "max_validation_samples", self.max_validation_samples, 0, 10**9, integer=True)
        number(s, "grad_clip", self.grad_clip, 0.0, 1e6)
        number(s, "seed", self.seed, 0, 2**31 - 1, integer=True)
        number(s, "loader_workers", self.loader_workers, -1, 64, integer=True)
        if self.device not in ("auto", "cpu", "cuda"):
            raise ConfigError("device must be auto, cpu or cuda", section=s, key="device", value=self.device)


@dataclass(frozen=True)
class CandidateModelConfig(TrainingConfig):
    history_steps: int = 20  # the most recent steps of the `history` sub-key the MLP sees (2 s at 10 Hz)
    hidden: int = 64  # Apollo's junction MLP: 60 → 30 → 12
    embed: int = 32  # size of the obstacle and candidate encodings

    def __post_init__(self) -> None:
        TrainingConfig.__post_init__(self)
        number("models.candidates", "history_steps", self.history_steps, 1, 200, integer=True)
        number("models.candidates", "hidden", self.hidden, 2, 4096, integer=True)
        number("models.candidates", "embed", self.embed, 2, 4096, integer=True)


@dataclass(frozen=True)
class JunctionExitConfig(CandidateModelConfig):
    pass


@dataclass(frozen=True)
class LaneSequenceConfig(CandidateModelConfig):
    lane_points: int = 10  # centreline points per candidate the MLP sees (10 × 4 m by default)

    def __post_init__(self) -> None:
        CandidateModelConfig.__post_init__(self)
        number("models.lane_sequence", "lane_points", self.lane_points, 1, 200, integer=True)


@dataclass(frozen=True)
class LSTMConfig(TrainingConfig):
    steps: int = 30  # 3 s at step_s
    step_s: float = 0.1
    hidden: int = 128
    embed: int = 64
    velocity_prior: bool = True  # predict corrections to constant velocity (trajectory_net.TrajectoryNet)

    def __post_init__(self) -> None:
        TrainingConfig.__post_init__(self)
        number("models.lstm", "steps", self.steps, 1, 200, integer=True)
        number("models.lstm", "step_s", self.step_s, 0.0, 1.0, open_lo=True)
        number("models.lstm", "hidden", self.hidden, 4, 4096, integer=True)
        number("models.lstm", "embed", self.embed, 4, 4096, integer=True)


@dataclass(frozen=True)
class SemanticLSTMConfig(LSTMConfig):
    batch_size: int = 32
    map_dim: int = 128  # CNN feature concatenated with the decoder's hidden state
    width_mult: float = 1.0  # MobileNetV2 width multiplier
    raster_px: int = 224  # 224 by default; 400 is the paper's un-resized raster
    init_weights: str | None = None  # optional local torchvision mobilenet_v2 state-dict file

    def __post_init__(self) -> None:
        LSTMConfig.__post_init__(self)
        number("models.semantic_lstm", "map_dim", self.map_dim, 1, 4096, integer=True)
        number("models.semantic_lstm", "width_mult", self.width_mult, 0.1, 4.0)
        number("models.semantic_lstm", "raster_px", self.raster_px, 32, 1024, integer=True)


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
    # mse: squared error (core.models.neural.trajectory_net.masked_mse); distance: mean Euclidean error, which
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
