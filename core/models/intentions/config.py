"""The intention families' configs: torch-free, so validating a job never imports the network."""

from __future__ import annotations

from dataclasses import dataclass

from core.checks import number
from core.models.neural.training_config import TrainingConfig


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

    def sample_seconds(self) -> float:
        # The exit and lane-sequence MLPs train at about 20,000 samples/s: 0.05 ms, rounded up.
        return 0.1e-3 * max(0.1, (self.hidden / 64) ** 2)

    def sample_types(self) -> tuple[str, ...] | None:
        return ("vehicle",)


@dataclass(frozen=True)
class JunctionExitConfig(CandidateModelConfig):
    pass


@dataclass(frozen=True)
class LaneSequenceConfig(CandidateModelConfig):
    lane_points: int = 10  # centreline points per candidate the MLP sees (10 × 4 m by default)

    def __post_init__(self) -> None:
        CandidateModelConfig.__post_init__(self)
        number("models.lane_sequence", "lane_points", self.lane_points, 1, 200, integer=True)
