"""AutoTuneConfig: what the tune stage learns θ from, and how."""

from __future__ import annotations

from dataclasses import dataclass

from core.pipeline.checks import number


@dataclass(frozen=True, slots=True)
class AutoTuneConfig:
    negatives: int = 32  # M sampled candidates per datum
    # A candidate this close to the truth (mean distance over the cost horizon) is the truth, not a
    # negative: the hinge must not push apart trajectories nobody could tell apart.
    min_negative_distance_m: float = 0.5
    margin: float = 0.1  # δ in cost units: small, so only near-competitors of the truth shape θ
    steps: int = 400
    learning_rate: float = 0.05
    max_datums: int = 5000
    validation_fraction: float = 0.2  # of the logs, for the temperature and the reported ranks
    # Drop rule for ground truth that no cost should explain (docs/trajectory-generation.md):
    max_truth_accel_mps2: float = 8.0  # tracking glitches: harder than an emergency stop
    max_truth_speed_mps: float = 60.0
    min_truth_ego_distance_m: float = 2.0  # centre to centre: a near-collision was not a choice
    seed: int = 0

    def __post_init__(self) -> None:
        s = "autotune"
        number(s, "negatives", self.negatives, 1, 10_000, integer=True)
        number(s, "min_negative_distance_m", self.min_negative_distance_m, 0.0, 100.0)
        number(s, "margin", self.margin, 0.0, 1e6)
        number(s, "steps", self.steps, 1, 1_000_000, integer=True)
        number(s, "learning_rate", self.learning_rate, 0.0, 10.0, open_lo=True)
        number(s, "max_datums", self.max_datums, 1, 10_000_000, integer=True)
        number(s, "validation_fraction", self.validation_fraction, 0.0, 0.9)
        number(s, "max_truth_accel_mps2", self.max_truth_accel_mps2, 0.0, 100.0, open_lo=True)
        number(s, "max_truth_speed_mps", self.max_truth_speed_mps, 0.0, 200.0, open_lo=True)
        number(s, "min_truth_ego_distance_m", self.min_truth_ego_distance_m, 0.0, 50.0)
        number(s, "seed", self.seed, 0, 2**32 - 1, integer=True)
