"""Protobuf channels into arrays: parsed by the protobuf library (upb) and checked on whole columns.

Only for channels whose embedded schema is the canonical one (same_layout); a channel with another
compatible schema (renumbered fields, extra fields) is decoded by the reference decoder.

Each message is parsed with the class built from the file's embedded descriptor — the very class the
reference decoder uses (core.logs.decode, through mcap_protobuf), so both read the same values. The
messages of a channel are kept as bytes and parsed in finish(); the fields are then gathered a column
at a time over every message of the channel (one C-level attribute read per value, no Python loop
body), and the contract's rules run on the resulting arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from operator import attrgetter
from typing import Any

import numpy as np
from google.protobuf import message_factory
from google.protobuf.descriptor import Descriptor
from google.protobuf.descriptor_pb2 import DescriptorProto, EnumDescriptorProto, FileDescriptorProto
from google.protobuf.message import DecodeError

from core.logs.columnar import Undecided
from core.logs.columnar.checks import increasing_within, starts_of, unique_per_group
from core.logs.columnar.store import (
    OBSTACLE_NUMBERS,
    POINT_NUMBERS,
    TYPE_CODE,
    ObstacleColumns,
    PlanColumns,
    Polygon,
    lazy_frames,
    lazy_plans,
    poses,
)
from core.logs.contract import EgoPose, ObstacleType, PerceptionFrame, PlannedTrajectory

_PB_TYPE_PREFIX = "OBSTACLE_TYPE_"
_POSE_NUMBERS = ("x", "y", "heading", "vx", "vy")


def same_layout(embedded: Descriptor, canonical: Descriptor) -> bool:
    """Whether the embedded message type, and every message and enum type it uses, is defined exactly
    as the canonical one: the same fields, numbers, types, labels and options, in a file of the same
    syntax, edition and features."""
    if not _same_file_rules(embedded, canonical):
        return False
    mine, theirs = DescriptorProto(), DescriptorProto()
    embedded.CopyToProto(mine)
    canonical.CopyToProto(theirs)
    if mine != theirs:
        return False
    for field in canonical.fields:
        other = embedded.fields_by_name[field.name]
        if field.message_type is not None and not same_layout(other.message_type, field.message_type):
            return False
        if field.enum_type is not None:
            mine_enum, theirs_enum = EnumDescriptorProto(), EnumDescriptorProto()
            other.enum_type.CopyToProto(mine_enum)
            field.enum_type.CopyToProto(theirs_enum)
            if mine_enum != theirs_enum:
                return False
    return True


def _same_file_rules(embedded: Descriptor, canonical: Descriptor) -> bool:
    # Syntax, edition and the file's feature set decide field presence, defaults and UTF-8 checking;
    # other file options (go_package, java_package, ...) only steer code generators.
    mine, theirs = FileDescriptorProto(), FileDescriptorProto()
    embedded.file.CopyToProto(mine)
    canonical.file.CopyToProto(theirs)
    return (mine.syntax, mine.edition, mine.options.features) == (
        theirs.syntax, theirs.edition, theirs.options.features)


def _floats(items: Sequence[Any], name: str) -> np.ndarray:
    return np.fromiter(map(attrgetter(name), items), dtype=np.float64, count=len(items))


def _columns(items: Sequence[Any], names: Sequence[str]) -> np.ndarray:
    """(len(names), len(items)) float64, every value finite."""
    values = np.stack([_floats(items, name) for name in names]) if items else np.zeros((len(names), 0))
    if not np.isfinite(values).all():
        raise Undecided("a number is not finite")
    return values


def _timestamps(messages: Sequence[Any]) -> np.ndarray:
    # int64 on the wire: at most 2^63-1 by type, but a negative value parses.
    stamps = np.fromiter(map(attrgetter("timestamp_ns"), messages), dtype=np.int64, count=len(messages))
    if (stamps < 0).any():
        raise Undecided("a timestamp is negative")
    if (np.diff(stamps) <= 0).any():
        raise Undecided("timestamps are not strictly increasing")
    return stamps


def _counts(containers: Sequence[Any]) -> np.ndarray:
    return np.fromiter(map(len, containers), dtype=np.int64, count=len(containers))


class ProtobufChannel:
    """Messages of one canonical protobuf channel, kept until finish()."""

    def __init__(self, descriptor: Descriptor) -> None:
        self._descriptor = descriptor
        self._parse = message_factory.GetMessageClass(descriptor).FromString
        self._messages: list[bytes] = []

    def add(self, data: bytes) -> None:
        self._messages.append(data)

    def _parsed(self) -> list[Any]:
        try:
            return list(map(self._parse, self._messages))
        except DecodeError as exc:
            raise Undecided(f"a message does not parse: {exc}") from exc


class ProtobufFrames(ProtobufChannel):
    def __init__(self, descriptor: Descriptor, max_obstacles: int) -> None:
        super().__init__(descriptor)
        self._max = max_obstacles

    def finish(self) -> list[PerceptionFrame]:
        frames = self._parsed()
        stamps = _timestamps(frames)
        per_frame = [frame.obstacles for frame in frames]
        counts = _counts(per_frame)
        if (counts > self._max).any():
            raise Undecided("too many obstacles")
        obstacles = [o for container in per_frame for o in container]
        track_ids = list(map(attrgetter("track_id"), obstacles))
        if not all(track_ids):
            raise Undecided("a track_id is empty")
        starts = starts_of(counts)
        if not unique_per_group(track_ids, starts):
            raise Undecided("a track_id repeats within a frame")
        numbers = np.fromiter(map(attrgetter("type"), obstacles), dtype=np.int64, count=len(obstacles))
        codes = _type_codes(numbers, self._descriptor.fields_by_name["obstacles"].message_type)
        values = _columns(obstacles, OBSTACLE_NUMBERS)
        if (values[5:7] < 0).any():
            raise Undecided("a length or width is negative")
        polygons = _polygons([o.polygon for o in obstacles])
        return lazy_frames(stamps.tolist(), ObstacleColumns(starts, track_ids, codes, values, polygons))


def _type_codes(numbers: np.ndarray, obstacle_type: Descriptor) -> np.ndarray:
    # By enum value name, as the reference maps them; UNSPECIFIED (0) and unknown numbers map to -1.
    enum = obstacle_type.fields_by_name["type"].enum_type
    lookup = np.full(max(v.number for v in enum.values) + 1, -1, dtype=np.int8)
    for value in enum.values:
        name = value.name.removeprefix(_PB_TYPE_PREFIX).lower()
        if name in ObstacleType._value2member_map_:
            lookup[value.number] = TYPE_CODE[ObstacleType(name)]
    if ((numbers < 0) | (numbers >= len(lookup))).any():
        raise Undecided("an obstacle type number is outside the enum")
    codes = lookup[numbers]
    if (codes < 0).any():
        raise Undecided("an obstacle type is unspecified")
    return codes


def _polygons(per_obstacle: Sequence[Any]) -> dict[int, Polygon]:
    counts = _counts(per_obstacle)
    if ((counts > 0) & (counts < 3)).any():
        raise Undecided("a polygon has fewer than 3 points")
    out: dict[int, Polygon] = {}
    for row in np.flatnonzero(counts).tolist():
        points = list(per_obstacle[row])
        xy = _columns(points, ("x", "y")).tolist()
        out[row] = tuple(zip(xy[0], xy[1], strict=True))
    return out


class ProtobufPlans(ProtobufChannel):
    def finish(self) -> list[PlannedTrajectory]:
        plans = self._parsed()
        stamps = _timestamps(plans)
        per_plan = [plan.points for plan in plans]
        points = [p for container in per_plan for p in container]
        values = _columns(points, POINT_NUMBERS)
        starts = starts_of(_counts(per_plan))
        if not increasing_within(values[0], starts):
            raise Undecided("relative_time_s is not strictly increasing within a plan")
        return lazy_plans(stamps.tolist(), PlanColumns(starts, values))


class ProtobufPoses(ProtobufChannel):
    def finish(self) -> list[EgoPose]:
        messages = self._parsed()
        stamps = _timestamps(messages)
        return poses(stamps.tolist(), _columns(messages, _POSE_NUMBERS))
