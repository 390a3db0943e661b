"""Simulated pedestrians: walk along the sidewalk to a crosswalk, cross it at walking speed, walk on.

Speed and lateral position wander a little (low-pass filtered noise), as people do. A pedestrian can
wait at the curb; the scheduler in core.sim.scenario picks the wait so that no vehicle hits them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.logs.contract import ObstacleType
from core.sim.demo_map import DemoLayout
from core.sim.paths import Path, polyline_path
from core.sim.profiles import DT_S, Motion
from core.sim.tracks import Track


@dataclass(frozen=True, slots=True)
class PedestrianConfig:
    speed_mps: tuple[float, float] = (1.1, 1.6)
    speed_wander: float = 0.06  # relative standard deviation of the walking speed
    lateral_wander_m: float = 0.04
    sidewalk_leg_m: tuple[float, float] = (4.0, 10.0)  # walked before and after the crossing
    length_m: tuple[float, float] = (0.35, 0.55)  # chest depth, along the heading
    width_m: tuple[float, float] = (0.5, 0.7)  # shoulder width
    margin_m: float = 0.4


@dataclass(slots=True)
class PedestrianPlan:
    path: Path
    curb_s: float  # where the crossing starts; a wait is inserted here
    length_m: float
    width_m: float
    motion: Motion
    lateral: np.ndarray  # (N,) lateral offset per step of `motion`, before any wait


def plan_pedestrian(layout: DemoLayout, rng: np.random.Generator, cfg: PedestrianConfig) -> PedestrianPlan:
    crosswalk = sorted(layout.crossing_ends)[int(rng.integers(len(layout.crossing_ends)))]
    a, b = layout.crossing_ends[crosswalk]
    if rng.random() < 0.5:
        a, b = b, a
    # Sidewalks run along the arm; walking there means moving away from or towards the junction.
    outward = 0.5 * (a + b)
    outward = outward / np.linalg.norm(outward)
    before = a + outward * rng.uniform(*cfg.sidewalk_leg_m)
    after = b + outward * rng.uniform(*cfg.sidewalk_leg_m) * (1.0 if rng.random() < 0.5 else -0.4)
    path = polyline_path(np.array([before, a, b, after]))
    curb_s = float(np.linalg.norm(a - before))
    speed = rng.uniform(*cfg.speed_mps)
    n_max = int(np.ceil(path.length_m / (speed * 0.7) / DT_S)) + 2
    v = speed * (1.0 + cfg.speed_wander * _smooth_noise(rng, n_max, corr_steps=15))
    s = np.concatenate([[0.0], np.cumsum(v[:-1] * DT_S)])
    n = int(np.searchsorted(s, path.length_m)) + 1
    s = np.minimum(s[:n], path.length_m)
    wait_index = int(np.searchsorted(s, curb_s))
    s[wait_index] = curb_s  # so that a wait holds exactly at the curb
    motion = Motion(s, v[:n].copy(), wait_index=wait_index)
    lateral = cfg.lateral_wander_m * _smooth_noise(rng, n, corr_steps=10)
    return PedestrianPlan(
        path, curb_s, float(rng.uniform(*cfg.length_m)), float(rng.uniform(*cfg.width_m)), motion, lateral
    )


def pedestrian_track(track_id: str, plan: PedestrianPlan, wait_s: float, start_step: int, margin_m: float) -> Track:
    motion = plan.motion.with_wait(wait_s)
    lateral = plan.lateral
    if motion is not plan.motion:
        i = plan.motion.wait_index or 0
        hold = len(motion.s) - len(plan.motion.s)
        lateral = np.concatenate([lateral[: i + 1], np.full(hold, lateral[i]), lateral[i + 1 :]])
    xy, heading = plan.path.at(motion.s)
    normal = np.column_stack([-np.sin(heading), np.cos(heading)])
    xy = xy + lateral[:, None] * normal
    return Track(
        track_id,
        ObstacleType.PEDESTRIAN,
        plan.length_m,
        plan.width_m,
        start_step,
        xy,
        heading,
        motion.v,
        margin_m,
    )


def _smooth_noise(rng: np.random.Generator, n: int, corr_steps: int) -> np.ndarray:
    """Unit-variance noise correlated over about `corr_steps` steps (first-order low-pass)."""
    alpha = 1.0 / corr_steps
    white = rng.standard_normal(n)
    out = np.empty(n)
    acc = white[0]
    for i in range(n):
        acc = (1 - alpha) * acc + alpha * white[i]
        out[i] = acc
    # The stationary standard deviation of this filter is sqrt(alpha / (2 - alpha)).
    return out / np.sqrt(alpha / (2 - alpha))
