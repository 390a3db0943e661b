"""Ground truth of a simulated log: what each agent really did, independent of perception noise.

The simulator knows every agent's route (lane ids), its lane change (where the path crosses the lane
boundary), its junction lane and exit lane, and its noise-free motion. Label tests (core.labels) compare
what annotation recovers from the noisy log with this.

Per-step truths (`behaviour_truth`) are derived from the noise-free motion with the thresholds a caller
passes in, so the simulator does not depend on the annotation code it is used to check.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.logs.contract import ObstacleType
from core.maps.model import LaneGraph
from core.sim.agents import VehiclePlan
from core.sim.profiles import Motion
from core.sim.tracks import Track

# Manoeuvres of agents that follow no vehicle route.
PARKED = "parked"
PEDESTRIAN = "pedestrian"
EGO = "ego"


@dataclass(frozen=True, slots=True)
class LaneChangeTruth:
    direction: str  # "left" or "right", seen in the driving direction
    from_lane: str
    to_lane: str
    cross_step: int  # first step at which the path is past the boundary between the two lanes


@dataclass(slots=True)
class AgentTruth:
    """One agent's truth on the simulation's step grid (step k is at time k * DT_S from the log start)."""

    track_id: str
    type: ObstacleType
    manoeuvre: str  # core.sim.agents.Manoeuvre value, or PARKED / PEDESTRIAN / EGO
    start_step: int
    xy: np.ndarray  # (N, 2) noise-free
    heading: np.ndarray  # (N,)
    speed: np.ndarray  # (N,)
    route: list[str] = field(default_factory=list)
    junction_lane: str | None = None
    exit_lane: str | None = None  # the lane it leaves the junction through
    junction_entry_step: int | None = None  # first step on the junction lane
    exit_step: int | None = None  # first step on the exit lane
    lane_change: LaneChangeTruth | None = None

    @property
    def end_step(self) -> int:
        return self.start_step + len(self.xy)


def vehicle_truth(track: Track, plan: VehiclePlan, motion: Motion, graph: LaneGraph) -> AgentTruth:
    """Truth of a placed vehicle from the plan and the motion (with its wait) it was placed with."""
    route = plan.route

    def step_at(path_s: float) -> int:
        return track.start_step + int(np.searchsorted(motion.s, path_s, side="left"))

    jl = route.junction_lane
    exit_lane = route.lanes[route.lanes.index(jl) + 1]
    change = None
    for k, ch in route.changes.items():
        src, dst = route.lanes[k], route.lanes[k + 1]
        direction = "left" if graph.lanes[src].left_neighbor == dst else "right"
        # The blend is a quintic smoothstep, symmetric about its middle: half-way along it the path is
        # half a lane across, on the boundary.
        cross_s = plan.path.entry_s(src) + ch.start_s_m + 0.5 * ch.length_m
        change = LaneChangeTruth(direction, src, dst, step_at(cross_s))
    return AgentTruth(
        track_id=track.track_id,
        type=track.type,
        manoeuvre=route.manoeuvre.value,
        start_step=track.start_step,
        xy=track.xy,
        heading=track.heading,
        speed=track.speed,
        route=list(route.lanes),
        junction_lane=jl,
        exit_lane=exit_lane,
        junction_entry_step=step_at(plan.path.entry_s(jl)),
        exit_step=step_at(plan.path.entry_s(exit_lane)),
        lane_change=change,
    )


def plain_truth(track: Track, manoeuvre: str) -> AgentTruth:
    """Truth of an agent without a lane route (pedestrian, parked vehicle, ego)."""
    return AgentTruth(track.track_id, track.type, manoeuvre, track.start_step, track.xy, track.heading, track.speed)


def behaviour_truth(
    truth: AgentTruth, horizon_steps: int, turn_threshold_rad: float, stationary_max_displacement_m: float
) -> np.ndarray:
    """Per step of the agent: its behaviour over the next `horizon_steps`, as a name.

    "" where the agent's motion does not reach that far. Precedence as in docs/annotation.md:
    stationary (never farther than the threshold from where it is), then a turn (net heading change
    beyond the threshold), then a lane change (the boundary crossing falls in the window), else
    straight. Computed from the noise-free motion and the simulator's own lane-change record.
    """
    n = len(truth.xy)
    out = np.full(n, "", dtype=object)
    h = np.unwrap(truth.heading)
    for k in range(max(0, n - horizon_steps)):
        window = truth.xy[k : k + horizon_steps + 1]
        if np.max(np.linalg.norm(window - window[0], axis=1)) < stationary_max_displacement_m:
            out[k] = "stationary"
            continue
        dh = h[k + horizon_steps] - h[k]
        if dh >= turn_threshold_rad:
            out[k] = "turn_left"
        elif dh <= -turn_threshold_rad:
            out[k] = "turn_right"
        elif truth.lane_change is not None and k < truth.lane_change.cross_step - truth.start_step <= (
            k + horizon_steps
        ):
            out[k] = f"lane_change_{truth.lane_change.direction}"
        else:
            out[k] = "straight"
    return out
