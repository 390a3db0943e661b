"""Simulated vehicles and the ego vehicle on the demo map: routes by manoeuvre, sizes, motions.

A vehicle enters at the edge of the map, follows a lane sequence (straight through the junction, a left
or right turn, or a lane change on a multi-lane road first) and leaves at another edge. Its motion is
either rolling (slowing for the junction and for curves) or stopping at the stop line, where the
scheduler in core.sim.scenario can make it wait until the junction is clear.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from core.logs.contract import ObstacleType
from core.sim.demo_map import ARMS, LEFT_OF, OPPOSITE, RIGHT_OF, DemoLayout
from core.sim.paths import LaneChange, Path, route_path
from core.sim.profiles import DT_S, Motion, MotionLimits, rolling_motion, stopping_motion
from core.sim.tracks import Track


class Manoeuvre(StrEnum):
    STRAIGHT = "straight"
    LEFT = "left"
    RIGHT = "right"
    LANE_CHANGE = "lane_change"


# The mix of manoeuvres, drawn as shuffled blocks so every manoeuvre appears once n_vehicles >= 5.
MANOEUVRE_BLOCK = (
    Manoeuvre.STRAIGHT,
    Manoeuvre.STRAIGHT,
    Manoeuvre.LEFT,
    Manoeuvre.RIGHT,
    Manoeuvre.LANE_CHANGE,
)


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    cruise_mps: tuple[float, float] = (9.0, 13.0)
    junction_speed_mps: float = 8.0  # no signals: everyone slows down through the junction
    car_length_m: tuple[float, float] = (4.2, 4.9)
    car_width_m: tuple[float, float] = (1.75, 1.95)
    truck_share: float = 0.1
    truck_length_m: tuple[float, float] = (6.5, 9.0)
    truck_width_m: tuple[float, float] = (2.3, 2.5)
    lane_change_s: tuple[float, float] = (3.0, 5.0)
    margin_m: float = 0.6  # keeps gaps of at least 1.2 m between accepted vehicles
    limits: MotionLimits = field(default_factory=MotionLimits)


@dataclass(frozen=True, slots=True)
class EgoConfig:
    cruise_mps: float = 10.0
    length_m: float = 4.9
    width_m: float = 1.9
    plan_horizon_s: float = 8.0
    margin_m: float = 0.6


@dataclass(frozen=True, slots=True)
class RouteSpec:
    lanes: list[str]
    changes: dict[int, LaneChange]
    junction_lane: str
    manoeuvre: Manoeuvre


@dataclass(slots=True)
class VehiclePlan:
    """A vehicle's path and its two ways through the junction; placed by the scheduler."""

    route: RouteSpec
    path: Path
    length_m: float
    width_m: float
    rolling: Motion
    stopping: Motion | None


def manoeuvre_sequence(rng: np.random.Generator, n: int) -> list[Manoeuvre]:
    out: list[Manoeuvre] = []
    while len(out) < n:
        out += [MANOEUVRE_BLOCK[i] for i in rng.permutation(len(MANOEUVRE_BLOCK))]
    return out[:n]


def plan_vehicle(layout: DemoLayout, manoeuvre: Manoeuvre, rng: np.random.Generator, cfg: VehicleConfig) -> VehiclePlan:
    truck = rng.random() < cfg.truck_share
    length = rng.uniform(*(cfg.truck_length_m if truck else cfg.car_length_m))
    width = rng.uniform(*(cfg.truck_width_m if truck else cfg.car_width_m))
    cruise = rng.uniform(*cfg.cruise_mps) * (0.85 if truck else 1.0)
    route = _route(layout, manoeuvre, rng, cruise, cfg)
    path = route_path(layout.graph, route.lanes, route.changes)
    speed = _speed_caps(layout, path, cruise, cfg.junction_speed_mps)
    rolling = rolling_motion(path, speed, cfg.limits)
    # The vehicle's centre stops half a length before the stop line, so its front does not reach the
    # crosswalk in front of the junction.
    stop_s = path.entry_s(route.junction_lane) - (layout.stop_distance_m() - layout.config.junction_half_size_m)
    stop_s -= 0.5 * length
    stopping = stopping_motion(path, speed, stop_s, cfg.limits) if stop_s > 20.0 else None
    return VehiclePlan(route, path, float(length), float(width), rolling, stopping)


def vehicle_track(track_id: str, plan: VehiclePlan, motion: Motion, start_step: int, margin_m: float) -> Track:
    xy, heading = plan.path.at(motion.s)
    return Track(
        track_id,
        ObstacleType.VEHICLE,
        plan.length_m,
        plan.width_m,
        start_step,
        xy,
        heading,
        motion.v.copy(),
        margin_m,
    )


# Long routes for the ego (entry arm, lane, turn), each through the junction and along the straight
# section, so that a minute of driving stays on the map.
_EGO_ROUTES = (
    ("W", 1, "straight"),
    ("E", 1, "straight"),
    ("N", 1, "right"),
    ("S", 0, "left"),
    ("W", 0, "left"),
    ("W", 1, "right"),
)


def ego_track(
    layout: DemoLayout,
    rng: np.random.Generator,
    duration_s: float,
    cfg: EgoConfig,
    limits: MotionLimits,
    junction_speed_mps: float,
) -> Track:
    """The ego from step 0, extended (standing at the route end if need be) past the log by the plan
    horizon, so that every frame can publish a full plan."""
    arm, lane, turn = _EGO_ROUTES[int(rng.integers(len(_EGO_ROUTES)))]
    lanes, _ = _through(arm, lane, turn)
    path = route_path(layout.graph, lanes)
    needed_s = duration_s + cfg.plan_horizon_s
    # Slow enough to still be driving at the end of the log where the route allows.
    cruise = float(np.clip(path.length_m / needed_s, 4.0, cfg.cruise_mps))
    motion = rolling_motion(path, _speed_caps(layout, path, cruise, junction_speed_mps), limits)
    n = int(round(needed_s / DT_S)) + 1
    s = np.concatenate([motion.s, np.full(max(0, n - len(motion.s)), motion.s[-1])])[:n]
    v = np.concatenate([motion.v, np.zeros(max(0, n - len(motion.v)))])[:n]
    xy, heading = path.at(s)
    return Track("ego", ObstacleType.VEHICLE, cfg.length_m, cfg.width_m, 0, xy, heading, v, cfg.margin_m)


def _speed_caps(layout: DemoLayout, path: Path, cruise: float, junction_speed: float) -> np.ndarray:
    caps = np.full(len(path.s), cruise)
    bounds = [s for _, s in path.lane_entry_s] + [path.length_m]
    for (lane_id, s0), s1 in zip(path.lane_entry_s, bounds[1:], strict=True):
        lane = layout.graph.lanes[lane_id]
        limit = min(cruise, lane.speed_limit_mps or cruise)
        if lane.junction_id is not None:
            limit = min(limit, junction_speed)
        caps[(path.s >= s0) & (path.s <= s1)] = limit
    return caps


def _entry(arm: str, i: int) -> list[str]:
    # Traffic entering from the west starts on the straight section that precedes the west arm.
    return [f"X_in_{i}", f"W_in_{i}"] if arm == "W" else [f"{arm}_in_{i}"]


def _exit(arm: str, j: int) -> list[str]:
    return [f"W_out_{j}", f"X_out_{j}"] if arm == "W" else [f"{arm}_out_{j}"]


def _through(arm: str, i: int, turn: str) -> tuple[list[str], str]:
    """Lanes from entering on lane i of `arm` to leaving the map on lane i after `turn`."""
    to_arm = {"straight": OPPOSITE, "left": LEFT_OF, "right": RIGHT_OF}[turn][arm]
    junction_lane = f"J_{arm}{i}_{to_arm}{i}"
    return _entry(arm, i) + [junction_lane] + _exit(to_arm, i), junction_lane


def _route(layout: DemoLayout, m: Manoeuvre, rng: np.random.Generator, cruise: float, cfg: VehicleConfig) -> RouteSpec:
    arm = ARMS[int(rng.integers(4))]
    if m is Manoeuvre.LANE_CHANGE:
        return _lane_change_route(layout, arm, rng, cruise, cfg)
    # Left turns leave from the inner lane and right turns from the outer one, as the map connects them.
    lane = {Manoeuvre.STRAIGHT: int(rng.integers(2)), Manoeuvre.LEFT: 0, Manoeuvre.RIGHT: 1}[m]
    lanes, junction_lane = _through(arm, lane, m.value)
    return RouteSpec(lanes, {}, junction_lane, m)


# Routes that leave westwards on lane i and then move one lane right, onto X_out_{i+1}.
_WESTBOUND = (("N", 1, "right"), ("E", 1, "straight"), ("S", 0, "left"))


def _lane_change_route(
    layout: DemoLayout, arm: str, rng: np.random.Generator, cruise: float, cfg: VehicleConfig
) -> RouteSpec:
    """A lane change before the junction (most), a merge out of the section's ending lane X_in_2, or
    a change to the right on the westbound section after the junction."""
    length = cruise * rng.uniform(*cfg.lane_change_s)
    variant = rng.random()
    if variant < 0.2:
        lanes, jl = _through("W", 1, "straight" if rng.random() < 0.5 else "right")
        lanes = ["X_in_2"] + lanes
        changes = {0: _change_at(layout, "X_in_2", length, rng)}
    elif variant < 0.4:
        from_arm, i, turn = _WESTBOUND[int(rng.integers(len(_WESTBOUND)))]
        lanes, jl = _through(from_arm, i, turn)
        lanes = lanes + [f"X_out_{i + 1}"]
        changes = {len(lanes) - 2: _change_at(layout, f"X_out_{i}", length, rng)}
    else:
        a = int(rng.integers(2))
        b = 1 - a
        turn = "straight" if rng.random() < 0.5 else ("left" if b == 0 else "right")
        lanes, jl = _through(arm, b, turn)
        src = _entry(arm, a)[0]
        lanes = [src] + lanes
        changes = {0: _change_at(layout, src, length, rng)}
    return RouteSpec(lanes, changes, jl, Manoeuvre.LANE_CHANGE)


def _change_at(layout: DemoLayout, lane_id: str, length: float, rng: np.random.Generator) -> LaneChange:
    """A lane change that starts at least 10 m into the lane and ends 25 m before the lane ends."""
    lane_len = float(np.sum(np.linalg.norm(np.diff(layout.graph.lanes[lane_id].centerline, axis=0), axis=1)))
    hi = max(10.0, lane_len - 25.0 - length)
    return LaneChange(start_s_m=float(rng.uniform(10.0, hi)), length_m=float(length))
