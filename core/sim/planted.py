"""Drivers with a planted driving style: each chooses its future among the generator's candidates by the
cost C(θ_i; ξ) of core.trajectory, where θ_i is the area's θ* with the driver's own log-normal deviation
(the "noise"), and is observed through perception noise. The planted-weight recovery of the tuner
(tests/core/tuning, bench/autotune.py) measures how well θ* comes back from such data.

Drivers start anywhere on the demo map's lanes before or in the junction (so turns, lane changes and
merges all occur), at a random speed and acceleration; on a share of them the ego drives ahead on one
of their intention paths, so that the collision term has something to say.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.labels.config import LabelConfig
from core.labels.lane_geometry import LaneGeometry, lane_geometry
from core.maps.index import MapIndex
from core.sim.demo_map import demo_map
from core.trajectory.config import GenerationConfig
from core.trajectory.cost import CostWeights, total_cost
from core.trajectory.generate import Intention, ObstacleState, candidates
from core.trajectory.intentions import lane_sequence_intentions, search_lane_sequences
from core.trajectory.profiles import times


@dataclass(frozen=True, slots=True)
class PlantedConfig:
    drivers: int = 400
    style_noise: float = 0.1  # σ of log θ_i - log θ*: how much drivers differ from the area's style
    perception_noise_m: float = 0.03  # on every observed future position, as core.sim's perception
    ego_share: float = 0.5
    speed_mps: tuple[float, float] = (3.0, 14.0)
    accel_mps2: tuple[float, float] = (-1.0, 1.0)
    ego_gap_m: tuple[float, float] = (8.0, 35.0)


@dataclass(slots=True)
class PlantedDatum:
    state: ObstacleState
    intentions: list[Intention]
    truth_xy: np.ndarray  # (T + 1, 2) observed, the current position first
    ego_plan: np.ndarray | None  # (T + 1, 2)
    chosen: int  # index of the chosen candidate


def planted_geometry() -> LaneGeometry:
    return lane_geometry(MapIndex(demo_map()))


def planted_drivers(theta_star: CostWeights, seed: int, config: PlantedConfig = PlantedConfig(),
                    gen: GenerationConfig | None = None,
                    geom: LaneGeometry | None = None) -> list[PlantedDatum]:
    gen = gen if gen is not None else GenerationConfig()
    geom = geom if geom is not None else planted_geometry()
    rng = np.random.default_rng(seed)
    label_cfg = LabelConfig()
    starts = [c for c, lane_id in enumerate(geom.lane_ids) if "_out_" not in lane_id]
    t = times(gen)
    out: list[PlantedDatum] = []
    while len(out) < config.drivers:
        lane = int(rng.choice(starts))
        pts, s = geom.lane_polyline(lane)
        s0 = rng.uniform(0.0, s[-1])
        x, y = np.interp(s0, s, pts[:, 0]), np.interp(s0, s, pts[:, 1])
        i = min(int(np.searchsorted(s, s0, side="right")) - 1, len(pts) - 2)
        heading = float(np.arctan2(*(pts[i + 1] - pts[i])[::-1]))
        normal = np.array([-np.sin(heading), np.cos(heading)])
        x, y = np.array([x, y]) + normal * rng.normal(0.0, 0.2)
        state = ObstacleState(float(x), float(y), heading + rng.normal(0.0, 0.02),
                              float(rng.uniform(*config.speed_mps)), float(rng.uniform(*config.accel_mps2)))
        routes = search_lane_sequences(geom, [state], label_cfg)[0]
        if not routes:
            continue
        intentions = lane_sequence_intentions(geom, state, routes, None, gen)
        plan = None
        if rng.random() < config.ego_share:
            path = intentions[int(rng.integers(len(intentions)))].path
            ahead, _, _ = path.project(state.x, state.y)
            u = rng.uniform(0.0, state.speed_mps)
            plan, _ = path.at(ahead + rng.uniform(*config.ego_gap_m) + u * t)
        cands = candidates(state, intentions, gen, plan)
        style = theta_star.as_array() * np.exp(rng.normal(0.0, config.style_noise, 3))
        cost = np.where(cands.feasible, total_cost(cands.sub_costs, style), np.inf)
        chosen = int(np.argmin(cost))
        truth = cands.xy[chosen].copy()
        truth[1:] += rng.normal(0.0, config.perception_noise_m, truth[1:].shape)
        out.append(PlantedDatum(state, intentions, truth, plan, chosen))
    return out
