"""Columnar storage behind the DriveLog that read_log returns.

A 300 s log holds tens of thousands of obstacle samples and hundreds of thousands of plan points;
building a frozen dataclass for each costs more than decoding the file, and the pipeline
(core.logs.tracks) wants arrays anyway. So the reader keeps a channel's obstacles (and plan points) as
arrays, and each frame's list of Obstacle objects is built the first time something reads
`frame.obstacles`.

LazyFrame and LazyPlan are PerceptionFrame and PlannedTrajectory to every caller: isinstance, the
same fields, equality with plain frames, repr, dataclasses.replace, copying and pickling (as a plain
frame). Once built, `obstacles` / `points` is an ordinary list owned by the frame, which the caller
may change like any other; only frames whose list was never built are read from the arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.logs.contract import (
    EgoPose,
    Obstacle,
    ObstacleType,
    PerceptionFrame,
    PlannedPoint,
    PlannedTrajectory,
)

OBSTACLE_TYPES = tuple(ObstacleType)  # by code: core.logs.contract.TYPE_CODES
OBSTACLE_NUMBERS = ("x", "y", "heading", "vx", "vy", "length", "width")  # rows of ObstacleColumns.values
POINT_NUMBERS = ("relative_time_s", "x", "y", "heading", "speed")  # rows of PlanColumns.values
Polygon = tuple[tuple[float, float], ...]

# The dataclass's slot descriptor: reading it raises AttributeError while the slot is unset, which is
# how a lazy frame tells "not built yet" without building.
_OBSTACLES_SLOT: Any = PerceptionFrame.__dict__["obstacles"]


@dataclass(frozen=True, slots=True, eq=False)
class ObstacleColumns:
    """The obstacles of a channel's frames, frame after frame: frame i is rows starts[i]:starts[i+1]."""

    starts: np.ndarray  # (F+1,) int64
    track_ids: Sequence[str]  # (N,)
    type_codes: np.ndarray  # (N,) int8, index into OBSTACLE_TYPES
    values: np.ndarray  # (7, N) float64, rows in OBSTACLE_NUMBERS order
    polygons: dict[int, Polygon]  # row -> footprint; rows without one are absent

    def obstacles(self, frame: int) -> list[Obstacle]:
        lo, hi = int(self.starts[frame]), int(self.starts[frame + 1])
        polygons = self.polygons
        rows = zip(range(lo, hi), self.track_ids[lo:hi], self.type_codes[lo:hi].tolist(),
                   *self.values[:, lo:hi].tolist(), strict=True)
        return [
            Obstacle(track_id, OBSTACLE_TYPES[code], x, y, heading, vx, vy, length, width, polygons.get(row))
            for row, track_id, code, x, y, heading, vx, vy, length, width in rows
        ]


@dataclass(frozen=True, slots=True, eq=False)
class PlanColumns:
    """The points of a channel's plans, plan after plan: plan i is columns starts[i]:starts[i+1]."""

    starts: np.ndarray  # (P+1,) int64
    values: np.ndarray  # (5, M) float64, rows in POINT_NUMBERS order

    def points(self, plan: int) -> list[PlannedPoint]:
        lo, hi = int(self.starts[plan]), int(self.starts[plan + 1])
        return list(map(PlannedPoint, *self.values[:, lo:hi].tolist()))


class LazyFrame(PerceptionFrame):
    """A PerceptionFrame whose obstacles are built from ObstacleColumns on first access."""

    __slots__ = ("_columns", "_index")

    def __getattr__(self, name: str) -> Any:
        # Python calls this only for an attribute it did not find: `obstacles` before it was built.
        if name != "obstacles":
            raise AttributeError(name)
        obstacles = self._columns.obstacles(self._index)
        self.obstacles = obstacles
        return obstacles

    def __eq__(self, other: object) -> bool:
        # The dataclass's __eq__ requires the very same class; a lazy frame equals the plain frame
        # with the same content. Python asks the subclass first, whichever side it is on.
        if isinstance(other, PerceptionFrame):
            return self.timestamp_ns == other.timestamp_ns and self.obstacles == other.obstacles
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]  # mutable, like PerceptionFrame

    def __repr__(self) -> str:
        return f"PerceptionFrame(timestamp_ns={self.timestamp_ns!r}, obstacles={self.obstacles!r})"

    def __reduce__(self) -> tuple[Any, ...]:
        return PerceptionFrame, (self.timestamp_ns, self.obstacles)


class LazyPlan(PlannedTrajectory):
    """A PlannedTrajectory whose points are built from PlanColumns on first access."""

    __slots__ = ("_columns", "_index")

    def __getattr__(self, name: str) -> Any:
        if name != "points":
            raise AttributeError(name)
        points = self._columns.points(self._index)
        self.points = points
        return points

    def __eq__(self, other: object) -> bool:
        if isinstance(other, PlannedTrajectory):
            return self.timestamp_ns == other.timestamp_ns and self.points == other.points
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"PlannedTrajectory(timestamp_ns={self.timestamp_ns!r}, points={self.points!r})"

    def __reduce__(self) -> tuple[Any, ...]:
        return PlannedTrajectory, (self.timestamp_ns, self.points)


def lazy_frames(timestamps_ns: Sequence[int], columns: ObstacleColumns) -> list[PerceptionFrame]:
    frames: list[PerceptionFrame] = []
    for index, stamp in enumerate(timestamps_ns):
        frame = LazyFrame.__new__(LazyFrame)
        frame.timestamp_ns = stamp
        frame._columns = columns
        frame._index = index
        frames.append(frame)
    return frames


def lazy_plans(timestamps_ns: Sequence[int], columns: PlanColumns) -> list[PlannedTrajectory]:
    plans: list[PlannedTrajectory] = []
    for index, stamp in enumerate(timestamps_ns):
        plan = LazyPlan.__new__(LazyPlan)
        plan.timestamp_ns = stamp
        plan._columns = columns
        plan._index = index
        plans.append(plan)
    return plans


def poses(timestamps_ns: Sequence[int], values: np.ndarray) -> list[EgoPose]:
    """EgoPose objects from (5, P) x, y, heading, vx, vy: poses are few, so they are built at once."""
    return list(map(EgoPose, timestamps_ns, *values.tolist()))


def unbuilt_source(frame: PerceptionFrame) -> tuple[ObstacleColumns, int] | None:
    """Where a frame's obstacles are still only arrays: (columns, frame index), else None."""
    if type(frame) is not LazyFrame:
        return None
    try:
        _OBSTACLES_SLOT.__get__(frame, LazyFrame)
    except AttributeError:
        return frame._columns, frame._index
    return None
