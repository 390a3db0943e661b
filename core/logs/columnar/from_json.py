"""JSON channels into arrays, with the JSON Schema and contract checks done on whole columns.

Per message only json.loads and one itemgetter pass over its obstacles (or points) run; the checks run
once per channel in finish(). Each check is at least as strict as the rule it stands for:

- JSON Schema "number": the Python type is exactly int or float (json.loads makes nothing else; bool
  is excluded, as fastjsonschema does);
- "integer" timestamps: exactly int (the reference also refuses 1.0), in [0, 2^63-1];
- "required": itemgetter raises KeyError for a missing key, TypeError for a non-object;
- the reference's float() of an int: np.fromiter converts with float() too, so the same rounding, and
  the same OverflowError where the reference turns the int into inf and then rejects it.
Extra properties are allowed, as in the schemas. Anything short of that raises Undecided.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from itertools import chain
from operator import itemgetter, methodcaller
from typing import Any

import numpy as np

from core.logs.columnar import Undecided
from core.logs.columnar.checks import increasing_within, starts_of, unique_per_group
from core.logs.columnar.store import (
    OBSTACLE_NUMBERS,
    POINT_NUMBERS,
    ObstacleColumns,
    PlanColumns,
    Polygon,
    lazy_frames,
    lazy_plans,
    poses,
)
from core.logs.contract import TYPE_CODES, EgoPose, PerceptionFrame, PlannedTrajectory
from core.logs.validate import valid_track_id

_NUMBER_TYPES = frozenset({int, float})
_POLYGON_TYPES = frozenset({type(None), list})
_track_id_of = itemgetter("track_id")
_type_of = itemgetter("type")
_obstacle_numbers = itemgetter(*OBSTACLE_NUMBERS)
_polygon_of = methodcaller("get", "polygon")
_point_row = itemgetter(*POINT_NUMBERS)
_pose_row = itemgetter("timestamp_ns", "x", "y", "heading", "vx", "vy")
_xy = itemgetter("x", "y")


def _object(data: bytes) -> dict[str, Any]:
    try:
        doc = json.loads(data)
    except (ValueError, RecursionError) as exc:
        raise Undecided("message is not valid JSON") from exc
    if type(doc) is not dict:
        raise Undecided("message is not a JSON object")
    return doc


def _items(doc: dict[str, Any], key: str) -> list[Any]:
    try:
        items = doc[key]
    except KeyError as exc:
        raise Undecided(f"no {key}") from exc
    if type(items) is not list:
        raise Undecided(f"{key} is not an array")
    return items


def timestamps(values: Sequence[Any]) -> np.ndarray:
    """JSON integers in [0, 2^63-1], strictly increasing, as int64."""
    if values and set(map(type, values)) != {int}:
        raise Undecided("a timestamp is not a JSON integer")
    try:
        stamps = np.array(values, dtype=np.int64)
    except OverflowError as exc:
        raise Undecided("a timestamp is outside int64") from exc
    if stamps.size and (stamps[0] < 0 or (np.diff(stamps) <= 0).any()):
        raise Undecided("timestamps are negative or not strictly increasing")
    return stamps


def numbers(rows: Sequence[tuple[Any, ...]], width: int) -> np.ndarray:
    """Rows of `width` JSON numbers, all finite, as a (width, len(rows)) float64 array."""
    if not set(map(type, chain.from_iterable(rows))) <= _NUMBER_TYPES:
        raise Undecided("a value is not a JSON number")
    try:
        # Exact ints and floats only, as checked: fromiter converts each with float(), which rounds an
        # int as the reference's float() does and raises the same OverflowError.
        flat = np.fromiter(chain.from_iterable(rows), dtype=np.float64, count=width * len(rows))
    except OverflowError as exc:
        raise Undecided("an integer is too large for a double") from exc
    if not np.isfinite(flat).all():
        raise Undecided("a number is not finite")
    return np.ascontiguousarray(flat.reshape(len(rows), width).T)


class JsonFrames:
    def __init__(self, max_obstacles: int) -> None:
        self._max = max_obstacles
        self._stamps: list[Any] = []
        self._counts: list[int] = []
        self._track_ids: list[Any] = []
        self._types: list[Any] = []
        self._numbers: list[tuple[Any, ...]] = []
        self._polygons: list[Any] = []

    def add(self, data: bytes) -> None:
        doc = _object(data)
        obstacles = _items(doc, "obstacles")
        if len(obstacles) > self._max:
            raise Undecided("too many obstacles")
        try:
            self._stamps.append(doc["timestamp_ns"])
            self._numbers.extend(map(_obstacle_numbers, obstacles))
            self._track_ids.extend(map(_track_id_of, obstacles))
            self._types.extend(map(_type_of, obstacles))
        except (KeyError, TypeError) as exc:
            raise Undecided("an obstacle is not an object with every required property") from exc
        self._polygons.extend(map(_polygon_of, obstacles))
        self._counts.append(len(obstacles))

    def finish(self) -> list[PerceptionFrame]:
        stamps = timestamps(self._stamps)
        starts = starts_of(self._counts)
        track_ids, n = self._track_ids, len(self._track_ids)
        if n and (set(map(type, track_ids)) != {str} or not all(map(valid_track_id, track_ids))):
            raise Undecided("a track_id is not a non-empty printable string")
        try:
            codes = np.fromiter(map(TYPE_CODES.__getitem__, self._types), dtype=np.int8, count=n)
        except (KeyError, TypeError) as exc:
            raise Undecided("an obstacle type is not one of the four") from exc
        values = numbers(self._numbers, len(OBSTACLE_NUMBERS))
        if (values[5:7] < 0).any():
            raise Undecided("a length or width is negative")
        if not unique_per_group(track_ids, starts):
            raise Undecided("a track_id repeats within a frame")
        obstacle_columns = ObstacleColumns(starts, track_ids, codes, values, _polygons(self._polygons))
        return lazy_frames(stamps.tolist(), obstacle_columns)


def _polygons(values: list[Any]) -> dict[int, Polygon]:
    """Footprints by row. Absent, null and [] are no footprint; anything else must be an array of at
    least 3 points with finite numeric x and y (the schema's Point2, then check_obstacle)."""
    kinds = set(map(type, values))
    if not kinds <= _POLYGON_TYPES:
        raise Undecided("a polygon is neither an array nor null")
    if list not in kinds:
        return {}
    out: dict[int, Polygon] = {}
    for row, polygon in enumerate(values):
        if not polygon:
            continue
        try:
            points = list(map(_xy, polygon))
        except (KeyError, TypeError) as exc:
            raise Undecided("a polygon point is not an object with x and y") from exc
        if len(points) < 3 or not set(map(type, chain.from_iterable(points))) <= _NUMBER_TYPES:
            raise Undecided("a polygon has fewer than 3 points or a non-numeric coordinate")
        try:
            footprint = tuple((float(x), float(y)) for x, y in points)
        except OverflowError as exc:
            raise Undecided("a polygon coordinate is too large for a double") from exc
        if not all(map(math.isfinite, chain.from_iterable(footprint))):
            raise Undecided("a polygon coordinate is not finite")
        out[row] = footprint
    return out


class JsonPlans:
    def __init__(self) -> None:
        self._stamps: list[Any] = []
        self._counts: list[int] = []
        self._rows: list[tuple[Any, ...]] = []

    def add(self, data: bytes) -> None:
        doc = _object(data)
        points = _items(doc, "points")
        try:
            self._rows.extend(map(_point_row, points))
            self._stamps.append(doc["timestamp_ns"])
        except (KeyError, TypeError) as exc:
            raise Undecided("a point is not an object with every required property") from exc
        self._counts.append(len(points))

    def finish(self) -> list[PlannedTrajectory]:
        stamps = timestamps(self._stamps)
        starts = starts_of(self._counts)
        values = numbers(self._rows, len(POINT_NUMBERS))
        if not increasing_within(values[0], starts):
            raise Undecided("relative_time_s is not strictly increasing within a plan")
        return lazy_plans(stamps.tolist(), PlanColumns(starts, values))


class JsonPoses:
    def __init__(self) -> None:
        self._rows: list[tuple[Any, ...]] = []

    def add(self, data: bytes) -> None:
        try:
            self._rows.append(_pose_row(_object(data)))
        except KeyError as exc:
            raise Undecided("a pose lacks a required property") from exc

    def finish(self) -> list[EgoPose]:
        stamps = timestamps([row[0] for row in self._rows])
        return poses(stamps.tolist(), numbers([row[1:] for row in self._rows], 5))
