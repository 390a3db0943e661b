"""`simulate`: one seeded, deterministic synthetic drive log of the demo area at 10 Hz.

Agents are placed one by one (ego first, then vehicles, then pedestrians), each at the first candidate
start time and waiting time whose footprint keeps clear of everyone already placed. The log then
samples the noise-free tracks through a simple perception model: Gaussian noise of a few centimetres on
positions, and on headings and velocities; agents appear when they enter the map (or the perception
range) and disappear when they leave it; track ids never change.

Determinism: every random draw comes from one numpy Generator seeded with `seed`, in a fixed order,
and values are rounded before they are written, so the same seed gives byte-identical logs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.errors import ConfigError
from core.logs.contract import (
    DriveLog,
    EgoPose,
    LogMetadata,
    Obstacle,
    ObstacleType,
    PerceptionFrame,
    PlannedPoint,
    PlannedTrajectory,
)
from core.sim.agents import (
    EgoConfig,
    VehicleConfig,
    ego_track,
    manoeuvre_sequence,
    plan_vehicle,
    vehicle_track,
)
from core.sim.demo_map import DemoLayout, demo_layout
from core.sim.parked import place_parked
from core.sim.pedestrians import PedestrianConfig, pedestrian_track, plan_pedestrian
from core.sim.profiles import DT_S
from core.sim.tracks import Track, tracks_overlap
from core.sim.truth import EGO, PARKED, PEDESTRIAN, AgentTruth, plain_truth, vehicle_truth

# An arbitrary fixed epoch (2023-11-14T22:13:20Z); each seed starts on its own day (seeds cycle over ten
# years), so logs of different seeds do not share timestamps.
BASE_EPOCH_NS = 1_700_000_000 * 10**9
_DAY_NS = 86_400 * 10**9


@dataclass(frozen=True, slots=True)
class PerceptionNoise:
    position_m: float = 0.03
    vehicle_heading_rad: float = 0.01
    pedestrian_heading_rad: float = 0.05
    velocity_mps: float = 0.05
    ego_position_m: float = 0.01  # localization is better than perception
    ego_heading_rad: float = 0.002


@dataclass(frozen=True, slots=True)
class ScenarioConfig:
    vehicles: VehicleConfig = field(default_factory=VehicleConfig)
    pedestrians: PedestrianConfig = field(default_factory=PedestrianConfig)
    ego: EgoConfig = field(default_factory=EgoConfig)
    noise: PerceptionNoise = field(default_factory=PerceptionNoise)
    # Vehicles enter between these times (s, relative to the log start); negative ones are already on
    # the road when the log starts.
    vehicle_entry_s: tuple[float, float] = (-25.0, -10.0)  # second value is relative to the log end
    pedestrian_entry_s: tuple[float, float] = (-10.0, -15.0)
    stop_waits_s: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0, 4.5, 6.0, 8.0)
    curb_waits_s: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 10.0, 13.0)
    retry_delay_s: float = 1.5
    max_attempts: int = 12
    perception_range_m: float | None = None  # None: everything on the map is perceived
    # Vehicles standing on a lane for the whole log. Placed after everyone else, so the default of none
    # leaves every other draw, and therefore every earlier log, unchanged.
    parked_vehicles: int = 0


@dataclass(slots=True)
class SimResult:
    log: DriveLog
    truth: dict[str, AgentTruth]  # by track id, every perceived obstacle's (and unseen agents')
    ego: AgentTruth


def simulate(
    seed: int,
    duration_s: float = 60.0,
    n_vehicles: int = 20,
    n_pedestrians: int = 6,
    area: str = "demo",
    config: ScenarioConfig = ScenarioConfig(),
) -> DriveLog:
    return simulate_with_truth(seed, duration_s, n_vehicles, n_pedestrians, area, config).log


def simulate_with_truth(
    seed: int,
    duration_s: float = 60.0,
    n_vehicles: int = 20,
    n_pedestrians: int = 6,
    area: str = "demo",
    config: ScenarioConfig = ScenarioConfig(),
) -> SimResult:
    """The log `simulate` returns for these arguments, with each agent's ground truth
    (core.sim.truth): route, manoeuvre, junction exit, lane change and noise-free motion."""
    if area != "demo":
        raise ConfigError("only the 'demo' area can be simulated", area=area)
    if not (duration_s > 0 and n_vehicles >= 0 and n_pedestrians >= 0):
        raise ConfigError(
            "duration must be positive and agent counts non-negative",
            duration_s=duration_s,
            n_vehicles=n_vehicles,
            n_pedestrians=n_pedestrians,
        )
    rng = np.random.default_rng(seed)
    layout = demo_layout()
    n_steps = int(round(duration_s / DT_S))
    ego = ego_track(layout, rng, duration_s, config.ego, config.vehicles.limits, config.vehicles.junction_speed_mps)
    truth: dict[str, AgentTruth] = {}
    placed = _place_vehicles(layout, rng, duration_s, n_vehicles, [ego], config, truth)
    placed = _place_pedestrians(layout, rng, duration_s, n_pedestrians, placed, config, first_id=100 + n_vehicles)
    if config.parked_vehicles > 0:
        first_id = 100 + n_vehicles + n_pedestrians
        parked = place_parked(layout, rng, config.parked_vehicles, n_steps, placed, config.vehicles, first_id)
        truth.update((t.track_id, plain_truth(t, PARKED)) for t in parked)
        placed = placed + parked
    for t in placed:
        if t.type is ObstacleType.PEDESTRIAN:
            truth[t.track_id] = plain_truth(t, PEDESTRIAN)
    others = [t for t in placed if t is not ego]
    t0_ns = BASE_EPOCH_NS + (seed % 3650) * _DAY_NS
    frames = _perceive(others, ego, n_steps, t0_ns, rng, config)
    poses, plans = _ego_messages(ego, n_steps, t0_ns, rng, config)
    meta = LogMetadata(road_test_id=f"sim-{area}-{seed}", vehicle_id="sim-ego", area=area)
    log = DriveLog(frames=frames, metadata=meta, ego_poses=poses, plans=plans)
    return SimResult(log, truth, plain_truth(ego, EGO))


def _entry_times(rng: np.random.Generator, n: int, window: tuple[float, float], duration_s: float) -> np.ndarray:
    lo, hi = window[0], duration_s + window[1]
    hi = max(hi, lo + 1.0)
    # Stratified: one draw per equal slice keeps entries spread out, which keeps the junction usable.
    edges = np.linspace(lo, hi, n + 1)
    return np.sort(edges[:-1] + rng.random(n) * np.diff(edges))


def _place_vehicles(
    layout: DemoLayout,
    rng: np.random.Generator,
    duration_s: float,
    n: int,
    placed: list[Track],
    cfg: ScenarioConfig,
    truth: dict[str, AgentTruth],
) -> list[Track]:
    """Vehicles in entry order; each accepted one's truth goes into `truth`."""
    placed = list(placed)
    manoeuvres = manoeuvre_sequence(rng, n)
    # Track ids are plain numbers, as perception stacks number tracks; they say nothing about the type.
    for k, (m, t_entry) in enumerate(
        zip(manoeuvres, _entry_times(rng, n, cfg.vehicle_entry_s, duration_s), strict=True)
    ):
        track = None
        for attempt in range(cfg.max_attempts):
            plan = plan_vehicle(layout, m, rng, cfg.vehicles)
            start = int(round((t_entry + attempt * cfg.retry_delay_s) / DT_S))
            for wait in cfg.stop_waits_s:
                motion = plan.rolling if wait == 0.0 or plan.stopping is None else plan.stopping.with_wait(wait)
                candidate = vehicle_track(str(100 + k), plan, motion, start, cfg.vehicles.margin_m)
                if not any(tracks_overlap(candidate, other) for other in placed):
                    track = candidate
                    truth[track.track_id] = vehicle_truth(track, plan, motion, layout.graph)
                    break
                if plan.stopping is None:
                    break
            if track is not None:
                break
        # A vehicle that finds no gap in max_attempts is left out rather than driven through another.
        if track is not None:
            placed.append(track)
    return placed


def _place_pedestrians(
    layout: DemoLayout,
    rng: np.random.Generator,
    duration_s: float,
    n: int,
    placed: list[Track],
    cfg: ScenarioConfig,
    first_id: int,
) -> list[Track]:
    vehicles = list(placed)  # pedestrians give way to vehicles and walk past each other
    out = list(placed)
    for k, t_entry in enumerate(_entry_times(rng, n, cfg.pedestrian_entry_s, duration_s)):
        track = None
        for attempt in range(cfg.max_attempts):
            plan = plan_pedestrian(layout, rng, cfg.pedestrians)
            start = int(round((t_entry + attempt * cfg.retry_delay_s) / DT_S))
            for wait in cfg.curb_waits_s:
                candidate = pedestrian_track(str(first_id + k), plan, wait, start, cfg.pedestrians.margin_m)
                if not any(tracks_overlap(candidate, v) for v in vehicles):
                    track = candidate
                    break
            if track is not None:
                break
        if track is not None:
            out.append(track)
    return out


def _perceive(
    tracks: list[Track], ego: Track, n_steps: int, t0_ns: int, rng: np.random.Generator, cfg: ScenarioConfig
) -> list[PerceptionFrame]:
    per_step: list[list[Obstacle]] = [[] for _ in range(n_steps)]
    nz = cfg.noise
    for t in tracks:
        lo, hi = max(0, t.start_step), min(n_steps, t.end_step)
        if lo >= hi:
            continue
        idx = np.arange(lo - t.start_step, hi - t.start_step)
        m = len(idx)
        xy = t.xy[idx] + rng.normal(0.0, nz.position_m, (m, 2))
        sigma_h = nz.pedestrian_heading_rad if t.type is ObstacleType.PEDESTRIAN else nz.vehicle_heading_rad
        true_h = t.heading[idx]
        noisy_h = true_h + rng.normal(0.0, sigma_h, m)
        heading = np.arctan2(np.sin(noisy_h), np.cos(noisy_h))
        vel = t.speed[idx, None] * np.column_stack([np.cos(true_h), np.sin(true_h)])
        vel = vel + rng.normal(0.0, nz.velocity_mps, (m, 2))
        visible = np.ones(m, dtype=bool)
        if cfg.perception_range_m is not None:
            visible = np.linalg.norm(t.xy[idx] - ego.xy[lo:hi], axis=1) <= cfg.perception_range_m
        xy, heading, vel = np.round(xy, 3), np.round(heading, 4), np.round(vel, 3)
        length, width = round(t.length_m, 3), round(t.width_m, 3)
        for j in np.flatnonzero(visible).tolist():
            per_step[lo + j].append(
                Obstacle(
                    t.track_id,
                    t.type,
                    float(xy[j, 0]),
                    float(xy[j, 1]),
                    float(heading[j]),
                    float(vel[j, 0]),
                    float(vel[j, 1]),
                    length,
                    width,
                )
            )
    return [PerceptionFrame(t0_ns + k * _step_ns(), obs) for k, obs in enumerate(per_step)]


def _ego_messages(
    ego: Track, n_steps: int, t0_ns: int, rng: np.random.Generator, cfg: ScenarioConfig
) -> tuple[list[EgoPose], list[PlannedTrajectory]]:
    nz = cfg.noise
    xy = np.round(ego.xy[:n_steps] + rng.normal(0.0, nz.ego_position_m, (n_steps, 2)), 3)
    h = ego.heading[:n_steps] + rng.normal(0.0, nz.ego_heading_rad, n_steps)
    h = np.round(np.arctan2(np.sin(h), np.cos(h)), 4)
    vel = np.round(
        ego.speed[:n_steps, None] * np.column_stack([np.cos(ego.heading[:n_steps]), np.sin(ego.heading[:n_steps])]),
        3,
    )
    poses = [
        EgoPose(
            t0_ns + k * _step_ns(),
            float(xy[k, 0]),
            float(xy[k, 1]),
            float(h[k]),
            float(vel[k, 0]),
            float(vel[k, 1]),
        )
        for k in range(n_steps)
    ]
    # The plan is where the ego will actually drive (it is what the ego then does), from now on.
    n_points = int(round(cfg.ego.plan_horizon_s / DT_S)) + 1
    gx, gy = np.round(ego.xy[:, 0], 3).tolist(), np.round(ego.xy[:, 1], 3).tolist()
    gh, gv = np.round(ego.heading, 4).tolist(), np.round(ego.speed, 3).tolist()
    rel = [round(i * DT_S, 1) for i in range(n_points)]
    plans = [
        PlannedTrajectory(
            t0_ns + k * _step_ns(),
            [PlannedPoint(rel[i], gx[k + i], gy[k + i], gh[k + i], gv[k + i]) for i in range(n_points)],
        )
        for k in range(n_steps)
    ]
    return poses, plans


def _step_ns() -> int:
    return int(round(DT_S * 1e9))
