"""Protobuf channels into arrays: parsed by the protobuf library (upb) and checked on whole columns.

Only for channels whose embedded schema is the canonical one of either schema revision
(layout_revision); a channel with another compatible schema (extra fields, other options) is decoded
by the reference decoder.

Each message is parsed with the class built from the file's embedded descriptor — the very class the
reference decoder uses (core.logs.decode, through mcap_protobuf), so both read the same values. The
messages of a channel are kept as bytes and parsed in finish(), and the contract's rules run on
whole-channel arrays:

- revision 2's column form (what write_log writes): every message's packed columns are read in one go
  per channel. Parsing the channel's messages end to end is, by the protobuf encoding's rules, parsing
  their merge, in which each repeated field holds every message's values in order; upb converts such
  a field to a numpy array in one call. Only lengths are read message by message, to check that the
  columns of each message line up;
- the message-per-obstacle and message-per-point form (revision 1, and allowed in revision 2): each
  field is gathered a column at a time over every obstacle (point) of the channel, one C-level
  attribute read per value, which costs a Python object per obstacle (point) and per value.
A channel that mixes the two forms is left to the reference decoder.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import chain
from operator import attrgetter
from typing import Any

import numpy as np
from google.protobuf import message_factory
from google.protobuf.descriptor import Descriptor
from google.protobuf.descriptor_pb2 import DescriptorProto, EnumDescriptorProto, FileDescriptorProto
from google.protobuf.message import DecodeError
from google.protobuf.unknown_fields import UnknownFieldSet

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
from core.logs.contract import TYPE_CODES, EgoPose, ObstacleType, PerceptionFrame, PlannedTrajectory
from core.logs.schemas import (
    OBSTACLE_COLUMNS,
    POINT_COLUMNS,
    POLYGON_COLUMNS,
    REVISION_2_FIELDS,
    MessageKind,
    message_class,
)
from core.logs.validate import valid_track_id

_PB_TYPE_PREFIX = "OBSTACLE_TYPE_"
_POSE_NUMBERS = ("x", "y", "heading", "vx", "vy")
# Messages parsed end to end at once, at most: far below protobuf's 2 GiB limit on one message, and a
# bound on the extra memory.
_MERGE_BATCH_BYTES = 64 * 2**20


def layout_revision(embedded: Descriptor, kind: MessageKind) -> int | None:
    """2 if the embedded type of `kind` is the canonical one, 1 if it is the canonical one without the
    fields schema revision 2 added, else None."""
    canonical = message_class(kind).DESCRIPTOR
    if same_layout(embedded, canonical):
        return 2
    added = REVISION_2_FIELDS.get(kind, ())
    if added and same_layout(embedded, canonical, without=added):
        return 1
    return None


def same_layout(embedded: Descriptor, canonical: Descriptor, without: Sequence[str] = ()) -> bool:
    """Whether the embedded message type, and every message and enum type it uses, is defined exactly
    as the canonical one less its fields named in `without`: the same fields, numbers, types, labels
    and options, in a file of the same syntax, edition and features."""
    if not _same_file_rules(embedded, canonical):
        return False
    mine, theirs = DescriptorProto(), DescriptorProto()
    embedded.CopyToProto(mine)
    canonical.CopyToProto(theirs)
    if without:
        kept = [f for f in theirs.field if f.name not in without]
        del theirs.field[:]
        theirs.field.extend(kept)
    if mine != theirs:
        return False
    for field in canonical.fields:
        if field.name in without:
            continue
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


def _lengths(messages: Sequence[Any], name: str) -> np.ndarray:
    """len() of the repeated field `name` of each message."""
    return np.fromiter(map(len, map(attrgetter(name), messages)), dtype=np.int64, count=len(messages))


class ProtobufChannel:
    """Messages of one canonical protobuf channel, kept until finish(). `revision` is the schema
    revision the channel embeds (layout_revision)."""

    def __init__(self, descriptor: Descriptor, revision: int) -> None:
        self._descriptor = descriptor
        self._revision = revision
        self._parse = message_factory.GetMessageClass(descriptor).FromString
        self._messages: list[bytes] = []

    def add(self, data: bytes) -> None:
        self._messages.append(data)

    def _parsed(self) -> list[Any]:
        try:
            messages = list(map(self._parse, self._messages))
        except DecodeError as exc:
            raise Undecided(f"a message does not parse: {exc}") from exc
        # A known field sent with another wire type parses as an unknown one and reads as its default;
        # the reference pass names it (core.logs.decode._check_wire_types).
        known = self._descriptor.fields_by_number
        for m in messages:
            unknown = UnknownFieldSet(m)
            if len(unknown) and any(f.field_number in known for f in unknown):
                raise Undecided("a known field has another wire type")
        return messages

    def _column_form(self, messages: Sequence[Any], rows: str, columns: Sequence[str],
                     others: Sequence[str] = ()) -> np.ndarray | None:
        """Per message, the length of `columns[0]` when the channel uses the column form (every other
        column of each message checked to be as long), None when it uses the form of one message per
        row (`rows`) throughout. `others` are further columns of the form, whose lengths the caller
        checks."""
        if self._revision < 2:
            return None
        counts = _lengths(messages, columns[0])
        for name in columns[1:]:
            if (_lengths(messages, name) != counts).any():
                raise Undecided(f"column {name} does not line up with column {columns[0]}")
        if not counts.any() and not any(_lengths(messages, name).any() for name in others):
            return None
        if _lengths(messages, rows).any():
            raise Undecided("the channel (or a message) uses both forms")
        return counts

    def _merged(self, columns: Sequence[tuple[str, Any]]) -> list[Any]:
        """The repeated fields `columns` (name and numpy dtype, or `list` for a list) of every message
        of the channel, end to end, read from the messages' merge (the module docstring)."""
        # Not np.asarray on each message's field: upb's conversion costs some 4 us a call, 15,000 calls
        # for the five columns of 3,000 plans. Not Message.MergeFrom message by message either: measured
        # slower than parsing the joined bytes once.
        try:
            merged = [self._parse(b"".join(batch)) for batch in _batches(self._messages)]
        except DecodeError as exc:  # cannot happen to messages that parse one by one
            raise Undecided(f"the merged messages do not parse: {exc}") from exc
        out: list[Any] = []
        for name, dtype in columns:
            fields = [getattr(m, name) for m in merged]
            if dtype is list:
                out.append(list(chain.from_iterable(fields)))
            else:
                arrays = [np.asarray(field, dtype=dtype) for field in fields]
                out.append(arrays[0] if len(arrays) == 1 else np.concatenate(arrays))
        return out


def _batches(messages: list[bytes]) -> list[list[bytes]]:
    """`messages` in runs of at most _MERGE_BATCH_BYTES (or one message, if larger)."""
    if sum(map(len, messages)) <= _MERGE_BATCH_BYTES:
        return [messages]
    batches: list[list[bytes]] = [[]]
    size = 0
    for data in messages:
        if size + len(data) > _MERGE_BATCH_BYTES and batches[-1]:
            batches.append([])
            size = 0
        batches[-1].append(data)
        size += len(data)
    return batches


class ProtobufFrames(ProtobufChannel):
    def __init__(self, descriptor: Descriptor, revision: int, max_obstacles: int) -> None:
        super().__init__(descriptor, revision)
        self._max = max_obstacles

    def finish(self) -> list[PerceptionFrame]:
        frames = self._parsed()
        stamps = _timestamps(frames)
        counts = self._column_form(frames, "obstacles", OBSTACLE_COLUMNS, POLYGON_COLUMNS)
        if counts is None:
            counts, track_ids, numbers, values, polygons = self._from_rows(frames)
        else:
            track_ids, numbers, values, polygons = self._from_columns(frames, counts)
        if not all(map(valid_track_id, track_ids)):
            raise Undecided("a track_id is empty or not printable")
        starts = starts_of(counts)
        if not unique_per_group(track_ids, starts):
            raise Undecided("a track_id repeats within a frame")
        codes = _type_codes(numbers, self._descriptor.fields_by_name["obstacles"].message_type)
        if (values[5:7] < 0).any():
            raise Undecided("a length or width is negative")
        return lazy_frames(stamps.tolist(), ObstacleColumns(starts, track_ids, codes, values, polygons))

    def _from_rows(self, frames: list[Any]) -> tuple[np.ndarray, list[str], np.ndarray, np.ndarray,
                                                    dict[int, Polygon]]:
        """Counts, track ids, type numbers, numbers (finite) and polygons of Obstacle messages."""
        per_frame = [frame.obstacles for frame in frames]
        counts = _counts(per_frame)
        if (counts > self._max).any():  # before reading them all
            raise Undecided("too many obstacles")
        obstacles = [o for container in per_frame for o in container]
        track_ids = list(map(attrgetter("track_id"), obstacles))
        numbers = np.fromiter(map(attrgetter("type"), obstacles), dtype=np.int64, count=len(obstacles))
        values = _columns(obstacles, OBSTACLE_NUMBERS)
        return counts, track_ids, numbers, values, _polygons([o.polygon for o in obstacles])

    def _from_columns(self, frames: list[Any], counts: np.ndarray) -> tuple[list[str], np.ndarray, np.ndarray,
                                                                             dict[int, Polygon]]:
        """_from_rows for the column form, whose obstacle columns _column_form has lined up."""
        if (counts > self._max).any():
            raise Undecided("too many obstacles")
        size_counts = _lengths(frames, "polygon_size")
        if ((size_counts != 0) & (size_counts != counts)).any():
            raise Undecided("polygon_size is neither empty nor one value per obstacle")
        track_ids, numbers, *numeric, sizes, xs, ys = self._merged(
            [("track_id", list), ("type", np.int64)] + [(name, np.float64) for name in OBSTACLE_NUMBERS]
            + [("polygon_size", np.int64), ("polygon_x", np.float64), ("polygon_y", np.float64)]
        )
        values = np.stack(numeric)
        if not np.isfinite(values).all():
            raise Undecided("a number is not finite")
        # Obstacle i's footprint size, 0 in frames that have no polygon_size column.
        per_obstacle = np.zeros(len(track_ids), dtype=np.int64)
        per_obstacle[np.repeat(size_counts > 0, counts)] = sizes
        ends = np.cumsum(per_obstacle)
        starts = starts_of(counts)
        frame_points = np.diff(np.concatenate([[0], ends])[starts])
        if (_lengths(frames, "polygon_x") != frame_points).any() or (
                _lengths(frames, "polygon_y") != frame_points).any():
            raise Undecided("polygon_x or polygon_y does not add up to polygon_size")
        return track_ids, numbers, values, _column_polygons(per_obstacle, ends, xs, ys)


def _type_codes(numbers: np.ndarray, obstacle_type: Descriptor) -> np.ndarray:
    # By enum value name, as the reference maps them; UNSPECIFIED (0) and unknown numbers map to -1.
    enum = obstacle_type.fields_by_name["type"].enum_type
    lookup = np.full(max(v.number for v in enum.values) + 1, -1, dtype=np.int8)
    for value in enum.values:
        name = value.name.removeprefix(_PB_TYPE_PREFIX).lower()
        if name in ObstacleType._value2member_map_:
            lookup[value.number] = TYPE_CODES[ObstacleType(name)]
    if ((numbers < 0) | (numbers >= len(lookup))).any():
        raise Undecided("an obstacle type number is outside the enum")
    codes = lookup[numbers]
    if (codes < 0).any():
        raise Undecided("an obstacle type is unspecified")
    return codes


def _column_polygons(sizes: np.ndarray, ends: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> dict[int, Polygon]:
    if ((sizes > 0) & (sizes < 3)).any():
        raise Undecided("a polygon has fewer than 3 points")
    if not (np.isfinite(xs).all() and np.isfinite(ys).all()):
        raise Undecided("a polygon coordinate is not finite")
    xs_list, ys_list = xs.tolist(), ys.tolist()
    out: dict[int, Polygon] = {}
    for row in np.flatnonzero(sizes).tolist():
        lo, hi = int(ends[row] - sizes[row]), int(ends[row])
        out[row] = tuple(zip(xs_list[lo:hi], ys_list[lo:hi], strict=True))
    return out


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
        counts = self._column_form(plans, "points", POINT_COLUMNS)
        if counts is None:
            per_plan = [plan.points for plan in plans]
            points = [p for container in per_plan for p in container]
            values = _columns(points, POINT_NUMBERS)
            counts = _counts(per_plan)
        else:
            values = np.stack(self._merged([(name, np.float64) for name in POINT_COLUMNS]))
            if not np.isfinite(values).all():
                raise Undecided("a number is not finite")
        starts = starts_of(counts)
        if not increasing_within(values[0], starts):
            raise Undecided("relative_time_s is not strictly increasing within a plan")
        return lazy_plans(stamps.tolist(), PlanColumns(starts, values))


class ProtobufPoses(ProtobufChannel):
    def finish(self) -> list[EgoPose]:
        messages = self._parsed()
        stamps = _timestamps(messages)
        return poses(stamps.tolist(), _columns(messages, _POSE_NUMBERS))
