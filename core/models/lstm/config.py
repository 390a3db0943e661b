"""The LSTM families' configs: torch-free, so validating a job never imports the network."""

from __future__ import annotations

from dataclasses import dataclass

from core.checks import number
from core.errors import ConfigError
from core.models.neural.training_config import TrainingConfig

# The point losses core/models/lstm/model.py implements (the uncertainty model's NLL aside).
LSTM_LOSSES = ("mse", "distance")


@dataclass(frozen=True)
class LSTMConfig(TrainingConfig):
    steps: int = 30  # 3 s at step_s
    step_s: float = 0.1
    hidden: int = 128
    embed: int = 64
    velocity_prior: bool = True  # predict corrections to constant velocity (net.TrajectoryNet)
    # mse: squared error; distance: mean Euclidean error, what ADE measures. With squared errors the
    # LSTM traded its near steps for the far ones and lost to constant velocity at 1 s (docs/models.md).
    loss: str = "distance"
    patience: int = 8

    def __post_init__(self) -> None:
        TrainingConfig.__post_init__(self)
        number("models.lstm", "steps", self.steps, 1, 200, integer=True)
        number("models.lstm", "step_s", self.step_s, 0.0, 1.0, open_lo=True)
        number("models.lstm", "hidden", self.hidden, 4, 4096, integer=True)
        number("models.lstm", "embed", self.embed, 4, 4096, integer=True)
        if self.loss not in LSTM_LOSSES:
            raise ConfigError(f"models.lstm.loss must be one of {list(LSTM_LOSSES)}", section="models.lstm", key="loss")

    def sample_seconds(self) -> float:
        # 1,045 samples/s in the Lankershim-2 job at hidden 128, embed 64, 30 steps: 0.96 ms, rounded up.
        gates = self.hidden * (self.hidden + self.embed) / (128 * 192)
        return 1.2e-3 * max(0.1, gates * self.steps / 30)


@dataclass(frozen=True)
class SemanticLSTMConfig(LSTMConfig):
    # The paper's models as the paper trains them: squared error, and the loop's default patience.
    loss: str = "mse"
    patience: int = 4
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

    def sample_seconds(self) -> float:
        # MobileNetV2 at 224 px, width 1: 15.8 samples/s, 63 ms (64 /s at 112 px: the cost goes with the
        # pixels); its FLOPs go about with the square of the width. Rounded up, plus the LSTM.
        pixels = (self.raster_px / 224) ** 2
        return 80e-3 * pixels * max(0.05, self.width_mult**2) + LSTMConfig.sample_seconds(self)

    def sample_activation_bytes(self) -> float:
        # Measured: 92 MiB per sample at 224 px, width 1 (27 MiB at 112 px); activations go with the
        # pixels and the channel count, which the width multiplies.
        return 100 * 2**20 * (self.raster_px / 224) ** 2 * self.width_mult
