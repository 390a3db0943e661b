"""What the tune stage tunes on held-in data, and how: TuneConfig (the Kalman filter's process noise)
and AutoTuneConfig (the trajectory cost weights θ)."""

from __future__ import annotations

from dataclasses import dataclass

from core.checks import number, numbers
from core.errors import ConfigError


@dataclass(frozen=True, slots=True)
class AutoTuneConfig:
    negatives: int = 32  # M sampled candidates per datum
    # A candidate this close to the truth (mean distance over the cost horizon) is the truth, not a
    # negative: the hinge must not push apart trajectories nobody could tell apart.
    min_negative_distance_m: float = 0.5
    # "nearest_candidate": the truth enters the hinge as the candidate closest to it; "observed": as
    # observed. Observed positions carry perception noise (3 cm reads as ~0.5 m/s^2 at 2 Hz) and shapes
    # no profile of the grid has, so observed truths look rougher than every smooth candidate and the
    # tuner learns to ignore acceleration; the nearest candidate is the truth as the generator can
    # express it, and making it the cheapest is what puts the best trajectory next to the truth.
    truth: str = "nearest_candidate"
    max_positive_distance_m: float = 2.0
    # "same_intention": negatives follow the positive's path; "all": any path. The cost ranks profiles
    # along an intention and the intention model ranks intentions (the posterior multiplies both);
    # with negatives on other paths θ learns to tell lanes apart by lateral acceleration, which is the
    # prior's job, and overweights the centripetal term.
    negatives_from: str = "same_intention"  # a truth no candidate comes this close to is not expressible
    # δ candidates, in cost units. Each gives a θ; the one whose winners land nearest the truth on the
    # validation logs is kept. The hinge's optimum moves with δ and no one δ suits every area: on
    # planted data δ = 0.1 recovers θ* (cosine 0.99) where δ = 5 does not (0.86); on NGSIM Lankershim
    # δ = 20 gives 3 s ADE 0.659 m where δ = 0.1 gives 0.716 m (docs/trajectory-generation.md).
    margins: tuple[float, ...] = (0.1, 1.0, 10.0)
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
        numbers(s, "margins", self.margins, 0.0, 1e6)
        if self.truth not in ("nearest_candidate", "observed"):
            raise ConfigError(f"autotune.truth must be 'nearest_candidate' or 'observed', not {self.truth!r}",
                              section=s, key="truth")
        if self.negatives_from not in ("same_intention", "all"):
            raise ConfigError(f"autotune.negatives_from must be 'same_intention' or 'all', not {self.negatives_from!r}",
                              section=s, key="negatives_from")
        number(s, "max_positive_distance_m", self.max_positive_distance_m, 0.0, 100.0, open_lo=True)
        number(s, "steps", self.steps, 1, 1_000_000, integer=True)
        number(s, "learning_rate", self.learning_rate, 0.0, 10.0, open_lo=True)
        number(s, "max_datums", self.max_datums, 1, 10_000_000, integer=True)
        number(s, "validation_fraction", self.validation_fraction, 0.0, 0.9)
        number(s, "max_truth_accel_mps2", self.max_truth_accel_mps2, 0.0, 100.0, open_lo=True)
        number(s, "max_truth_speed_mps", self.max_truth_speed_mps, 0.0, 200.0, open_lo=True)
        number(s, "min_truth_ego_distance_m", self.min_truth_ego_distance_m, 0.0, 50.0)
        number(s, "seed", self.seed, 0, 2**32 - 1, integer=True)


@dataclass(frozen=True, slots=True)
class TuneConfig:
    # Candidate KF process-noise densities (m²/s³); the best on held-in logs wins.
    kalman_process_noise_grid: tuple[float, ...] = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0)
    max_windows: int = 20000
    horizon_s: float = 3.0
    seed: int = 0

    def __post_init__(self) -> None:
        numbers("tune", "kalman_process_noise_grid", self.kalman_process_noise_grid, 0.0, 1e6, open_lo=True)
        number("tune", "max_windows", self.max_windows, 1, 10_000_000, integer=True)
        number("tune", "horizon_s", self.horizon_s, 0.0, 10.0, open_lo=True)
        number("tune", "seed", self.seed, 0, 2**32 - 1, integer=True)
