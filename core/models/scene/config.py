"""The scene family's config: torch-free, so validating a job never imports the network."""

from __future__ import annotations

from dataclasses import dataclass

from core.checks import number
from core.errors import ConfigError
from core.models.neural.training_config import TrainingConfig


@dataclass(frozen=True)
class SceneConfig(TrainingConfig):
    steps: int = 30  # 3 s at step_s; the onboard extension carries every mode on to 8 s
    step_s: float = 0.1
    modes: int = 6  # K, as Argoverse scores (minADE6 / minFDE6)
    hidden: int = 64  # width of every token and of the attention
    heads: int = 4
    layers: int = 2  # attention layers from the target to its context (lanes and agents)
    agents: int = 8  # N nearest neighbours within agent_radius_m
    agent_radius_m: float = 40.0
    lanes: int = 24  # M nearest polylines (lane pieces and crosswalks) within lane_radius_m
    lane_radius_m: float = 50.0
    lane_points: int = 8  # P points per polyline
    lane_piece_m: float = 14.0  # lanes are cut into pieces of this length
    mode_loss_weight: float = 0.5  # cross-entropy on the winning mode, beside its regression
    top_loss_weight: float = 0.1  # regression of the most probable mode as well (net.multimodal_loss)
    central_loss_weight: float = 1.0  # regression of mode 0 on every sample (net.multimodal_loss)
    # > 0: the scores learn soft targets, exp(−mean distance / this), not the endpoint winner alone (net.py):
    # the most probable mode becomes the one close all along. 0.3 m: 3 s ADE 1.075 and 1.019 (seeds 0, 1)
    # against 1.120 and 1.116 with winner-takes-all scores, on Lankershim-2 (docs/benchmarks.md).
    score_temperature_m: float = 0.3
    mirror: float = 0.5  # share of training samples mirrored left to right (augmentation)
    batch_size: int = 256  # the 2-core CPU's best throughput (docs/models.md)
    # The whole one-cycle schedule: patience counts only in its second half (training.py). 3 s ADE on
    # Lankershim-2 (seeds 0, 1): 15 epochs 1.171 / 1.129, 25 epochs 1.095 / 1.068, 40 epochs 1.105 / 1.000.
    epochs: int = 40
    patience: int = 10  # the winner-takes-all validation loss is noisy from epoch to epoch
    average_epochs: float = 2.0  # validate and keep the weights' average over ~2 epochs (training.py)

    def __post_init__(self) -> None:
        TrainingConfig.__post_init__(self)
        s = "models.scene"
        number(s, "steps", self.steps, 2, 200, integer=True)
        number(s, "step_s", self.step_s, 0.0, 1.0, open_lo=True)
        number(s, "modes", self.modes, 1, 64, integer=True)
        number(s, "hidden", self.hidden, 8, 1024, integer=True)
        number(s, "heads", self.heads, 1, 32, integer=True)
        number(s, "layers", self.layers, 1, 8, integer=True)
        number(s, "agents", self.agents, 1, 64, integer=True)
        number(s, "agent_radius_m", self.agent_radius_m, 1.0, 500.0)
        number(s, "lanes", self.lanes, 1, 256, integer=True)
        number(s, "lane_radius_m", self.lane_radius_m, 1.0, 500.0)
        number(s, "lane_points", self.lane_points, 2, 64, integer=True)
        number(s, "lane_piece_m", self.lane_piece_m, 1.0, 200.0)
        number(s, "mirror", self.mirror, 0.0, 1.0)
        number(s, "mode_loss_weight", self.mode_loss_weight, 0.0, 100.0)
        number(s, "top_loss_weight", self.top_loss_weight, 0.0, 100.0)
        number(s, "central_loss_weight", self.central_loss_weight, 0.0, 100.0)
        number(s, "score_temperature_m", self.score_temperature_m, 0.0, 100.0)
        if self.hidden % self.heads:
            raise ConfigError("models.scene.hidden must be a multiple of heads", section=s, key="heads")

    def sample_seconds(self) -> float:
        # About 4,000 samples/s in harness fits on Lankershim-2 at the defaults, loading included:
        # 0.25 ms, rounded up to 0.3. Of the network's time (bench: doubling each size alone), the lane
        # slots take 45 %, the attention layers 25 %, the decoded modes 20 % and the agents 10 %; the
        # pieces, encoded once per batch, hardly count.
        share = (0.45 * self.lanes / 24 + 0.1 * self.agents / 8 + 0.25 * self.layers / 2
                 + 0.2 * self.modes * self.steps / 180)
        return 0.3e-3 * (self.hidden / 64) ** 2 * max(0.1, share)
