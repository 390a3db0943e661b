"""GenerationConfig: the sampling grid and the physical limits of generated trajectories."""

from __future__ import annotations

from dataclasses import dataclass

from core.checks import number, numbers
from core.errors import ConfigError


@dataclass(frozen=True, slots=True)
class GenerationConfig:
    step_s: float = 0.1
    horizon_s: float = 8.0
    # Longitudinal grid: quartic s(t) from the current speed and acceleration to an end speed
    # v0 + a * T, reached with zero acceleration at T and held after it. Apollo samples 5 end speeds x
    # end times {1, 2, 3} s (15 profiles); 6 mean accelerations x {1, 2, 3, 4} s gives 24, with a
    # 4 s end time for the slow changes of speed the 3 s grid misses.
    end_times_s: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0)
    mean_accels_mps2: tuple[float, ...] = (-3.0, -1.5, -0.5, 0.0, 0.5, 1.5)
    # Lateral grid: quintic l(s) from the current offset and heading to the path's centre line, settled
    # within the road the obstacle covers at its current speed in each of these times; plus, with
    # lateral_hold, one profile that keeps the current offset.
    lateral_times_s: tuple[float, ...] = (2.0, 4.0)
    lateral_hold: bool = True
    # Physical limits; a profile outside them is infeasible (probability 0). At least one profile per
    # path is kept: the one that breaks them least (see core.trajectory.profiles).
    max_speed_mps: float = 40.0
    max_accel_mps2: float = 4.0
    max_decel_mps2: float = 8.0
    max_jerk_mps3: float = 15.0
    # Paths are extended past the lane graph by a straight line along the last heading, so that a
    # fast obstacle on a short mapped section still gets a full horizon.
    path_extension_m: float = 400.0
    top_k: int = 5
    # Sub-costs are summed over the first cost_horizon_s: every profile of the grid has finished
    # changing speed by 4 s, and ground truth that long is common in logs while 8 s is not (NGSIM
    # tracks last 7 s on average), so tuning can use most of an area's data.
    cost_horizon_s: float = 4.0

    def __post_init__(self) -> None:
        s = "generation"
        number(s, "step_s", self.step_s, 0.0, 1.0, open_lo=True)
        number(s, "horizon_s", self.horizon_s, self.step_s, 20.0)
        numbers(s, "end_times_s", self.end_times_s, 0.0, 20.0, open_lo=True)
        numbers(s, "mean_accels_mps2", self.mean_accels_mps2, -20.0, 20.0)
        numbers(s, "lateral_times_s", self.lateral_times_s, 0.0, 20.0, open_lo=True)
        number(s, "max_speed_mps", self.max_speed_mps, 0.0, 100.0, open_lo=True)
        number(s, "max_accel_mps2", self.max_accel_mps2, 0.0, 30.0, open_lo=True)
        number(s, "max_decel_mps2", self.max_decel_mps2, 0.0, 30.0, open_lo=True)
        number(s, "max_jerk_mps3", self.max_jerk_mps3, 0.0, 500.0, open_lo=True)
        if not isinstance(self.lateral_hold, bool):
            raise ConfigError(f"{s}.lateral_hold must be true or false", section=s, key="lateral_hold")
        number(s, "path_extension_m", self.path_extension_m, 0.0, 5000.0)
        number(s, "top_k", self.top_k, 1, 1000, integer=True)
        number(s, "cost_horizon_s", self.cost_horizon_s, 1.0, self.horizon_s)
        # Sub-costs are read every 0.5 s (core.trajectory.cost): the step must divide it and the cost
        # horizon must be a whole number of such samples.
        if abs(round(0.5 / self.step_s) * self.step_s - 0.5) > 1e-9:
            raise ConfigError(f"{s}.step_s = {self.step_s} must divide 0.5 s, the cost sample interval",
                              section=s, key="step_s")
        if abs(round(self.cost_horizon_s / 0.5) * 0.5 - self.cost_horizon_s) > 1e-9:
            raise ConfigError(f"{s}.cost_horizon_s = {self.cost_horizon_s} must be a multiple of 0.5 s",
                              section=s, key="cost_horizon_s")

    @property
    def steps(self) -> int:
        return int(round(self.horizon_s / self.step_s))

    @property
    def cost_steps(self) -> int:
        return int(round(self.cost_horizon_s / self.step_s))

    @property
    def profiles_per_path(self) -> int:
        return len(self.end_times_s) * len(self.mean_accels_mps2) * (len(self.lateral_times_s) + self.lateral_hold)
