"""Protobuf channels into arrays, decoded by core.logs.columnar.wire and checked on whole columns.

Only for channels whose embedded schema is the canonical one (same_layout): then field numbers, types
and presence are known, and the wire decoder's strict subset reads exactly what upb would. A channel
with another compatible schema (renumbered fields, extra fields) is decoded by the reference decoder.

The messages of a channel are kept as they come and decoded in finish(), all at once: the wire decoder's
cost is per field position, so one call for the whole channel is what makes it fast.
"""

from __future__ import annotations

import numpy as np
from google.protobuf.descriptor import Descriptor, FieldDescriptor
from google.protobuf.descriptor_pb2 import DescriptorProto, EnumDescriptorProto, FileDescriptorProto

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
from core.logs.columnar.wire import Buffer, Decoded, Field, Kind, Spans, Unsupported, decode
from core.logs.contract import EgoPose, ObstacleType, PerceptionFrame, PlannedTrajectory
from core.logs.schemas import MessageKind, message_class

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


def _fields(descriptor: Descriptor) -> list[Field]:
    """The wire decoder's view of a canonical message type."""
    out = []
    for f in descriptor.fields:
        if f.type == FieldDescriptor.TYPE_DOUBLE:
            kind = Kind.FIXED64
        elif f.type in (FieldDescriptor.TYPE_INT64, FieldDescriptor.TYPE_ENUM):
            kind = Kind.VARINT
        else:  # string, message
            kind = Kind.LEN
        out.append(Field(f.number, kind, repeated=f.is_repeated))
    return out


def _canonical(kind: MessageKind, *path: str) -> Descriptor:
    descriptor = message_class(kind).DESCRIPTOR
    for name in path:
        descriptor = descriptor.fields_by_name[name].message_type
    return descriptor


def _number(descriptor: Descriptor, name: str) -> int:
    return descriptor.fields_by_name[name].number


def _decode(buffer: Buffer, starts: np.ndarray, ends: np.ndarray, descriptor: Descriptor) -> Decoded:
    try:
        return decode(buffer, starts, ends, _fields(descriptor))
    except Unsupported as exc:
        raise Undecided(f"protobuf outside the wire decoder's subset: {exc}") from exc


def _timestamps(decoded: Decoded, descriptor: Descriptor) -> np.ndarray:
    # At most 9 varint bytes (wire.Field): never negative, always <= 2^63-1.
    stamps = decoded.varint[_number(descriptor, "timestamp_ns")]
    if (np.diff(stamps) <= 0).any():
        raise Undecided("timestamps are not strictly increasing")
    return stamps


def _finite(values: np.ndarray) -> np.ndarray:
    if not np.isfinite(values).all():
        raise Undecided("a number is not finite")
    return values


def _counts(spans: Spans, owners: int) -> np.ndarray:
    return np.bincount(spans.owner, minlength=owners)


class ProtobufChannel:
    """Messages of one canonical protobuf channel, kept until finish()."""

    def __init__(self) -> None:
        self._messages: list[bytes] = []

    def add(self, data: bytes) -> None:
        self._messages.append(data)

    def _buffer(self) -> Buffer:
        return Buffer(self._messages)


class ProtobufFrames(ProtobufChannel):
    def __init__(self, max_obstacles: int) -> None:
        super().__init__()
        self._max = max_obstacles

    def finish(self) -> list[PerceptionFrame]:
        buffer = self._buffer()
        frame_type = _canonical(MessageKind.FRAME)
        frames = _decode(buffer, buffer.starts, buffer.ends, frame_type)
        stamps = _timestamps(frames, frame_type)
        spans = frames.spans[_number(frame_type, "obstacles")]
        counts = _counts(spans, len(stamps))
        if (counts > self._max).any():
            raise Undecided("too many obstacles")
        obstacle_type = _canonical(MessageKind.FRAME, "obstacles")
        obstacles = _decode(buffer, spans.start, spans.end, obstacle_type)
        n = len(spans.start)
        track_id_spans = obstacles.spans[_number(obstacle_type, "track_id")]
        # proto3 does not write an empty string, so an obstacle without the field has an empty id.
        if len(track_id_spans.start) != n or (track_id_spans.end == track_id_spans.start).any():
            raise Undecided("a track_id is empty")
        try:
            track_ids, id_codes = buffer.text(track_id_spans)
        except Unsupported as exc:
            raise Undecided(str(exc)) from exc
        codes = _type_codes(obstacles.varint[_number(obstacle_type, "type")], obstacle_type)
        values = _finite(np.stack([obstacles.fixed64[_number(obstacle_type, k)] for k in OBSTACLE_NUMBERS]))
        if (values[5:7] < 0).any():
            raise Undecided("a length or width is negative")
        starts = starts_of(counts)
        if not unique_per_group(id_codes, starts):
            raise Undecided("a track_id repeats within a frame")
        polygons = _polygons(buffer, obstacles.spans[_number(obstacle_type, "polygon")], n)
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


def _polygons(buffer: Buffer, spans: Spans, n_obstacles: int) -> dict[int, Polygon]:
    if not len(spans.owner):
        return {}
    counts = _counts(spans, n_obstacles)
    if ((counts > 0) & (counts < 3)).any():
        raise Undecided("a polygon has fewer than 3 points")
    point_type = _canonical(MessageKind.FRAME, "obstacles", "polygon")
    points = _decode(buffer, spans.start, spans.end, point_type)
    xs = _finite(points.fixed64[_number(point_type, "x")]).tolist()
    ys = _finite(points.fixed64[_number(point_type, "y")]).tolist()
    out: dict[int, Polygon] = {}
    starts = starts_of(counts).tolist()
    for row in np.flatnonzero(counts).tolist():
        lo, hi = starts[row], starts[row + 1]
        out[row] = tuple(zip(xs[lo:hi], ys[lo:hi], strict=True))
    return out


class ProtobufPlans(ProtobufChannel):
    def finish(self) -> list[PlannedTrajectory]:
        buffer = self._buffer()
        plan_type = _canonical(MessageKind.PLAN)
        plans = _decode(buffer, buffer.starts, buffer.ends, plan_type)
        stamps = _timestamps(plans, plan_type)
        spans = plans.spans[_number(plan_type, "points")]
        point_type = _canonical(MessageKind.PLAN, "points")
        points = _decode(buffer, spans.start, spans.end, point_type)
        values = _finite(np.stack([points.fixed64[_number(point_type, k)] for k in POINT_NUMBERS]))
        starts = starts_of(_counts(spans, len(stamps)))
        if not increasing_within(values[0], starts):
            raise Undecided("relative_time_s is not strictly increasing within a plan")
        return lazy_plans(stamps.tolist(), PlanColumns(starts, values))


class ProtobufPoses(ProtobufChannel):
    def finish(self) -> list[EgoPose]:
        buffer = self._buffer()
        pose_type = _canonical(MessageKind.POSE)
        decoded = _decode(buffer, buffer.starts, buffer.ends, pose_type)
        stamps = _timestamps(decoded, pose_type)
        values = _finite(np.stack([decoded.fixed64[_number(pose_type, k)] for k in _POSE_NUMBERS]))
        return poses(stamps.tolist(), values)
