"""The lane graph of an area (docs/map-format.md). Coordinates in metres in the area map frame."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# The rule a vehicle on a lane meets at a stop line: what the map says, not the signal's state.
REGULATION_KINDS = ("traffic_light", "stop", "yield", "priority", "all_way_stop")
MAX_REGULATIONS_PER_LANE = 16


@dataclass(slots=True)
class Regulation:
    id: str  # the source's element id (a Lanelet2 regulatory element)
    kind: str  # one of REGULATION_KINDS
    s_m: float  # arclength along the lane's centerline of its stop line (the lane's end where none is drawn)


@dataclass(slots=True)
class Lane:
    id: str
    centerline: np.ndarray  # (N, 2) float64, in driving direction
    width_m: float
    predecessors: list[str] = field(default_factory=list)
    successors: list[str] = field(default_factory=list)
    left_neighbor: str | None = None
    left_same_direction: bool = True
    right_neighbor: str | None = None
    right_same_direction: bool = True
    junction_id: str | None = None
    left_boundary: np.ndarray | None = None  # (M, 2) where the source has it
    right_boundary: np.ndarray | None = None
    speed_limit_mps: float | None = None
    regulations: list[Regulation] = field(default_factory=list)  # by s_m


@dataclass(slots=True)
class Junction:
    id: str
    polygon: np.ndarray  # (K, 2) exterior ring


@dataclass(slots=True)
class Crosswalk:
    id: str
    polygon: np.ndarray  # (K, 2) exterior ring


@dataclass(slots=True)
class LaneGraph:
    lanes: dict[str, Lane]
    junctions: dict[str, Junction] = field(default_factory=dict)
    crosswalks: dict[str, Crosswalk] = field(default_factory=dict)
    # WGS84 origin (lat, lon) of the map frame, where the source defines one.
    origin_lat_lon: tuple[float, float] | None = None
