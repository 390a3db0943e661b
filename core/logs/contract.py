"""Domain types of a drive log, independent of the encoding on disk (docs/log-format.md)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum


class ObstacleType(StrEnum):
    VEHICLE = "vehicle"
    PEDESTRIAN = "pedestrian"
    BICYCLE = "bicycle"
    UNKNOWN = "unknown"


# The integer code of each type in feature tables, rasters and model inputs. Stored in feature tables
# and bundles: append new types, never renumber. Keys are the type names, so an ObstacleType (a str)
# looks its code up directly.
TYPE_CODES: dict[str, int] = {"vehicle": 0, "pedestrian": 1, "bicycle": 2, "unknown": 3}
assert tuple(TYPE_CODES) == tuple(t.value for t in ObstacleType)


@dataclass(frozen=True, slots=True)
class Topics:
    """Channel topics of a log; configurable per upload or per area."""

    obstacles: str = "/perception/obstacles"
    pose: str = "/localization/pose"
    plan: str = "/planning/trajectory"
    metadata: str = "/metadata"


@dataclass(frozen=True, slots=True)
class Obstacle:
    """One perceived obstacle in one frame. Positions in metres in the area map frame."""

    track_id: str
    type: ObstacleType
    x: float
    y: float
    heading: float  # rad, map frame, counter-clockwise from +x
    vx: float  # m/s
    vy: float  # m/s
    length: float  # m
    width: float  # m
    polygon: tuple[tuple[float, float], ...] | None = None


@dataclass(slots=True)
class PerceptionFrame:
    timestamp_ns: int
    obstacles: list[Obstacle]


@dataclass(frozen=True, slots=True)
class EgoPose:
    timestamp_ns: int
    x: float
    y: float
    heading: float
    vx: float
    vy: float


@dataclass(frozen=True, slots=True)
class PlannedPoint:
    relative_time_s: float  # from the plan's timestamp
    x: float
    y: float
    heading: float
    speed: float  # m/s


@dataclass(slots=True)
class PlannedTrajectory:
    timestamp_ns: int
    points: list[PlannedPoint]


@dataclass(frozen=True, slots=True)
class LogMetadata:
    road_test_id: str = ""
    vehicle_id: str = ""
    area: str = ""
    map_version: str = ""


@dataclass(slots=True)
class DriveLog:
    """A decoded drive log. Frames are sorted by timestamp, strictly increasing."""

    frames: list[PerceptionFrame]
    metadata: LogMetadata = field(default_factory=LogMetadata)
    ego_poses: list[EgoPose] = field(default_factory=list)
    plans: list[PlannedTrajectory] = field(default_factory=list)
