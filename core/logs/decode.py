"""Turn one MCAP channel's messages into domain objects, by the schema the file carries.

Two encodings are accepted (docs/log-format.md):
- protobuf: the class is built from the FileDescriptorSet embedded in the file (mcap_protobuf's
  DecoderFactory), then checked field by field against the canonical descriptor, so a file compiled
  from a foreign .proto is rejected up front instead of failing on its first message. A schema of
  revision 1 (without the column fields of revision 2) is accepted, and its messages read in the
  message-per-obstacle and message-per-point form;
- json: the file must embed a JSON Schema, but messages are validated against the project's canonical
  JSON Schema for the topic, since a third party's copy may be stale or permissive.

Decoders raise ContractError; the reader adds file, topic and message index.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from itertools import accumulate
from typing import Any

from fastjsonschema import JsonSchemaValueException
from google.protobuf.descriptor import Descriptor, FieldDescriptor
from google.protobuf.message import DecodeError
from google.protobuf.unknown_fields import UnknownFieldSet
from mcap.decoder import DecoderFactory
from mcap.exceptions import McapError
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

from core.logs.contract import (
    EgoPose,
    LogMetadata,
    Obstacle,
    ObstacleType,
    PerceptionFrame,
    PlannedPoint,
    PlannedTrajectory,
)
from core.logs.schemas import (
    OBSTACLE_COLUMNS,
    POINT_COLUMNS,
    POLYGON_COLUMNS,
    PROTO_NAMES,
    REVISION_2_FIELDS,
    MessageKind,
    json_validator,
    message_class,
)
from core.logs.validate import ContractError

Decoded = PerceptionFrame | EgoPose | PlannedTrajectory | LogMetadata
Decoder = Callable[[bytes], Decoded]

_PB_TYPE_PREFIX = "OBSTACLE_TYPE_"
_TYPE_NAMES = ", ".join(t.value for t in ObstacleType)
_SCALAR_NAMES = {
    value: name.removeprefix("TYPE_").lower()
    for name, value in vars(FieldDescriptor).items()
    if name.startswith("TYPE_") and isinstance(value, int)
}


@dataclass(frozen=True, slots=True)
class ChannelDecoder:
    decode: Decoder
    encoding: str  # "json" or "protobuf"
    # The message type the channel's embedded FileDescriptorSet defines (protobuf channels only): the
    # columnar reader decodes a channel in bulk only where this is the canonical type.
    descriptor: Descriptor | None = None


def make_decoder(
    kind: MessageKind, message_encoding: str, schema: Schema | None, max_obstacles: int
) -> Decoder:
    """The decoder for one channel; raises ContractError when its encoding or schema is unusable."""
    return channel_decoder(kind, message_encoding, schema, max_obstacles).decode


def channel_decoder(
    kind: MessageKind, message_encoding: str, schema: Schema | None, max_obstacles: int
) -> ChannelDecoder:
    """make_decoder's decoder with what it was built from."""
    json_factory = _JsonFactory(kind, max_obstacles)
    decoder = json_factory.decoder_for(message_encoding, schema)
    if decoder is not None:
        return ChannelDecoder(decoder, "json")
    protobuf_factory = _ProtobufFactory(kind, max_obstacles)
    decoder = protobuf_factory.decoder_for(message_encoding, schema)
    if decoder is not None:
        return ChannelDecoder(decoder, "protobuf", protobuf_factory.descriptor)
    raise ContractError(
        f"unsupported message encoding {message_encoding!r}"
        f" (schema encoding {schema.encoding if schema else 'none'!r});"
        ' expected "json" with a "jsonschema" schema or "protobuf" with a "protobuf" schema'
    )


class _JsonFactory(DecoderFactory):
    def __init__(self, kind: MessageKind, max_obstacles: int) -> None:
        self._kind = kind
        self._max_obstacles = max_obstacles

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Decoder | None:
        if message_encoding != "json":
            return None
        if schema is None or schema.encoding != "jsonschema":
            found = "no schema" if schema is None else f"schema encoding {schema.encoding!r}"
            raise ContractError(f'a json channel needs a "jsonschema" schema; it has {found}')
        try:
            embedded = json.loads(schema.data)
        except ValueError as exc:
            raise ContractError(
                f"the channel's JSON Schema {schema.name!r} is not valid JSON: {exc}"
            ) from exc
        if not isinstance(embedded, dict):
            raise ContractError(f"the channel's JSON Schema {schema.name!r} is not a JSON object")
        validate = json_validator(self._kind)
        convert = _FROM_JSON[self._kind]
        kind, max_obstacles = self._kind, self._max_obstacles

        def decode(data: bytes) -> Decoded:
            try:
                doc = json.loads(data)
            except (ValueError, RecursionError) as exc:
                raise ContractError(f"message is not valid JSON: {exc}") from exc
            if kind is MessageKind.FRAME and isinstance(doc, dict) and isinstance(doc.get("obstacles"), list):
                _check_obstacle_count(len(doc["obstacles"]), max_obstacles)
            try:
                validate(doc)
            except JsonSchemaValueException as exc:
                raise ContractError(
                    f"message does not match the {PROTO_NAMES[kind]} JSON Schema: {exc.message}",
                    _json_field(exc.path),
                ) from exc
            return convert(doc)

        return decode


class _ProtobufFactory(DecoderFactory):
    def __init__(self, kind: MessageKind, max_obstacles: int) -> None:
        self._kind = kind
        self._max_obstacles = max_obstacles
        self.descriptor: Descriptor | None = None  # set by decoder_for

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Decoder | None:
        if message_encoding != "protobuf":
            return None
        if schema is None or schema.encoding != "protobuf":
            found = "no schema" if schema is None else f"schema encoding {schema.encoding!r}"
            raise ContractError(f'a protobuf channel needs a "protobuf" schema; it has {found}')
        expected = PROTO_NAMES[self._kind]
        if schema.name != expected:
            raise ContractError(f"the channel's schema is {schema.name!r}; this topic carries {expected!r}")
        try:
            parse = ProtobufDecoderFactory().decoder_for(message_encoding, schema)
            # Parsing nothing yields an empty message: the cheapest way to reach the class's descriptor.
            descriptor = parse(b"").DESCRIPTOR  # type: ignore[misc]
        # What a bad embedded set raises: DecodeError (not a FileDescriptorSet), McapError (the message
        # is not in it), and for an unresolvable file or type TypeError (upb) or KeyError (pure Python).
        except (DecodeError, McapError, TypeError, KeyError) as exc:
            raise ContractError(
                f"the channel's protobuf schema {schema.name!r} cannot be loaded"
                f" from its FileDescriptorSet: {exc}"
            ) from exc
        added = REVISION_2_FIELDS.get(self._kind, ())
        _check_compatible(descriptor, message_class(self._kind).DESCRIPTOR, "", added)
        self.descriptor = descriptor
        kind, max_obstacles = self._kind, self._max_obstacles
        # After _check_compatible a schema has all of revision 2's column fields or none of them.
        columns = bool(added) and added[0] in descriptor.fields_by_name
        if kind is MessageKind.FRAME:
            type_map = _type_map(descriptor)
            type_names = _type_names(descriptor)

            def convert(msg: Any) -> Decoded:
                return _frame_from_pb(msg, type_map, type_names, max_obstacles, columns)
        elif kind is MessageKind.PLAN:

            def convert(msg: Any) -> Decoded:
                return _plan_from_pb(msg, columns)
        else:
            convert = _FROM_PROTOBUF[kind]

        def decode(data: bytes) -> Decoded:
            try:
                msg = parse(data)  # type: ignore[misc]
            except DecodeError as exc:
                raise ContractError(f"message is not a valid {expected}: {exc}") from exc
            _check_wire_types(msg, expected)
            return convert(msg)

        return decode


def _check_wire_types(msg: Any, expected: str) -> None:
    """A known field sent with another wire type (a varint as bytes, say) is kept by the parser as an
    unknown field, and the field reads as its default: refuse it rather than read a silent zero. Checked
    on the message itself; its nested messages (obstacles) are not walked, which would cost a Python
    loop per obstacle."""
    unknown = UnknownFieldSet(msg)
    if not len(unknown):
        return
    fields = msg.DESCRIPTOR.fields_by_number
    for field in unknown:
        if field.field_number in fields:
            raise ContractError(f"message is not a valid {expected}: field {fields[field.field_number].name!r} "
                                f"(number {field.field_number}) has wire type {field.wire_type}, not its type's",
                                fields[field.field_number].name)


def _check_obstacle_count(count: int, max_obstacles: int) -> None:
    # Before conversion and validation, so an oversized frame costs nothing more than its parse.
    if count > max_obstacles:
        raise ContractError(
            f"frame has {count} obstacles, more than max_obstacles_per_frame={max_obstacles}", "obstacles"
        )


def _json_field(path: list[str]) -> str | None:
    # fastjsonschema's path is ["data", "obstacles", "3", "x"]; rendered as obstacles[3].x.
    out = ""
    for part in map(str, path[1:]):
        out += f"[{part}]" if part.isdigit() else (f".{part}" if out else part)
    return out or None


def _type_desc(field: FieldDescriptor) -> str:
    if field.message_type is not None:
        base = field.message_type.full_name
    elif field.enum_type is not None:
        base = field.enum_type.full_name
    else:
        base = _SCALAR_NAMES.get(field.type, str(field.type))
    return f"repeated {base}" if field.is_repeated else base


def _check_compatible(
    embedded: Descriptor, canonical: Descriptor, path: str, added: tuple[str, ...] = ()
) -> None:
    """Every canonical field must exist in the embedded schema with the same type; extra embedded
    fields are allowed, so a newer writer can add fields without breaking this reader. The fields
    `added` by schema revision 2 may be missing, all together (a revision 1 schema)."""
    missing = [name for name in added if name not in embedded.fields_by_name]
    if missing and len(missing) != len(added):
        raise ContractError(
            f"the embedded schema {embedded.full_name!r} has some of the column fields of schema"
            f" revision 2 but not {', '.join(map(repr, missing))}; a schema has all of them or none"
        )
    for field in canonical.fields:
        other = embedded.fields_by_name.get(field.name)
        where = f"{path}{field.name}"
        if other is None:
            if field.name in missing:
                continue
            raise ContractError(
                f"the embedded schema {embedded.full_name!r} has no field {where!r}"
                f" ({_type_desc(field)}); see core/logs/schemas/fleetcast_log.proto"
            )
        if field.type != other.type or field.is_repeated != other.is_repeated:
            raise ContractError(
                f"field {where!r} of the embedded schema is {_type_desc(other)};"
                f" the contract says {_type_desc(field)}"
            )
        if field.message_type is not None:
            _check_compatible(other.message_type, field.message_type, f"{where}.")


def _obstacle_enum(frame_descriptor: Descriptor) -> Any:
    return frame_descriptor.fields_by_name["obstacles"].message_type.fields_by_name["type"].enum_type


def _type_names(frame_descriptor: Descriptor) -> dict[int, str]:
    return {v.number: v.name for v in _obstacle_enum(frame_descriptor).values}


def _type_map(frame_descriptor: Descriptor) -> dict[int, ObstacleType]:
    # Enum numbers are mapped through the names of the embedded enum, so a file is read by its own
    # schema; OBSTACLE_TYPE_UNSPECIFIED (0) maps to nothing and is rejected.
    values = {t.value for t in ObstacleType}
    out: dict[int, ObstacleType] = {}
    for value in _obstacle_enum(frame_descriptor).values:
        name = value.name.removeprefix(_PB_TYPE_PREFIX).lower()
        if name in values:
            out[value.number] = ObstacleType(name)
    return out


def _uses_columns(msg: Any, columns: tuple[str, ...], rows: str) -> bool:
    """Whether a revision 2 message carries its obstacles (points) as columns; raises when it also
    has them as messages in `rows`. A message with neither is read as an empty list either way."""
    if not any(len(getattr(msg, name)) for name in columns):
        return False
    if len(getattr(msg, rows)):
        raise ContractError(
            f"the message has both {rows} and their columns ({', '.join(columns)}); it must use one form",
            rows,
        )
    return True


def _check_lengths(msg: Any, columns: tuple[str, ...], n: int, what: str) -> None:
    for name in columns:
        if len(getattr(msg, name)) != n:
            raise ContractError(
                f"column {name} has {len(getattr(msg, name))} values for {n} {what}; the columns must line up",
                name,
            )


def _obstacle_rows(msg: Any) -> Iterator[tuple[Any, ...]]:
    """A revision 2 frame's obstacle columns as rows (track_id, type, x, ..., width, polygon)."""
    n = len(msg.track_id)
    _check_lengths(msg, OBSTACLE_COLUMNS, n, "obstacles")
    sizes = list(msg.polygon_size)
    if sizes and len(sizes) != n:
        raise ContractError(
            f"column polygon_size has {len(sizes)} values for {n} obstacles; it is empty (no footprints) or"
            " has one value per obstacle",
            "polygon_size",
        )
    _check_lengths(msg, POLYGON_COLUMNS[1:], sum(sizes), "polygon points (the sum of polygon_size)")
    ends = list(accumulate(sizes))
    xs, ys = list(msg.polygon_x), list(msg.polygon_y)
    polygons = [tuple(zip(xs[end - size:end], ys[end - size:end], strict=True))
                for size, end in zip(sizes, ends, strict=True)] or [()] * n
    return zip(*(getattr(msg, name) for name in OBSTACLE_COLUMNS), polygons, strict=True)


def _frame_from_pb(
    msg: Any, type_map: dict[int, ObstacleType], type_names: dict[int, str], max_obstacles: int,
    columns: bool,
) -> PerceptionFrame:
    if columns and _uses_columns(msg, OBSTACLE_COLUMNS + POLYGON_COLUMNS, "obstacles"):
        _check_obstacle_count(len(msg.track_id), max_obstacles)
        rows = _obstacle_rows(msg)
    else:
        _check_obstacle_count(len(msg.obstacles), max_obstacles)
        rows = ((o.track_id, o.type, o.x, o.y, o.heading, o.vx, o.vy, o.length, o.width,
                 tuple((p.x, p.y) for p in o.polygon)) for o in msg.obstacles)
    obstacles = []
    for i, (track_id, type_number, x, y, heading, vx, vy, length, width, polygon) in enumerate(rows):
        obstacle_type = type_map.get(type_number)
        if obstacle_type is None:
            name = type_names.get(type_number, "not in the schema's enum")
            raise ContractError(
                f"obstacle type {type_number} ({name}) is not one of {_TYPE_NAMES}; an unclassified"
                f" obstacle is {_PB_TYPE_PREFIX}UNKNOWN",
                f"obstacles[{i}].type",
            )
        obstacles.append(Obstacle(track_id, obstacle_type, x, y, heading, vx, vy, length, width, polygon or None))
    return PerceptionFrame(msg.timestamp_ns, obstacles)


def _pose_from_pb(m: Any) -> EgoPose:
    return EgoPose(m.timestamp_ns, m.x, m.y, m.heading, m.vx, m.vy)


def _plan_from_pb(m: Any, columns: bool) -> PlannedTrajectory:
    if columns and _uses_columns(m, POINT_COLUMNS, "points"):
        _check_lengths(m, POINT_COLUMNS, len(m.relative_time_s), "points")
        points = list(map(PlannedPoint, *(getattr(m, name) for name in POINT_COLUMNS)))
    else:
        points = [PlannedPoint(p.relative_time_s, p.x, p.y, p.heading, p.speed) for p in m.points]
    return PlannedTrajectory(m.timestamp_ns, points)


def _metadata_from_pb(m: Any) -> LogMetadata:
    return LogMetadata(m.road_test_id, m.vehicle_id, m.area, m.map_version)


def _num(value: int | float) -> float:
    # JSON integers are unbounded; one too large for a double becomes inf and is rejected as such.
    try:
        return float(value)
    except OverflowError:
        # Not math.copysign: it converts `value` to float too, and fails the same way.
        return math.inf if value > 0 else -math.inf


def _timestamp(value: int | float, field: str = "timestamp_ns") -> int:
    # The JSON Schema's "integer" admits 1.0; a float cannot carry nanoseconds of a Unix time exactly.
    if not isinstance(value, int):
        raise ContractError(f"timestamp {value!r} must be a JSON integer, not a float", field)
    return value


def _frame_from_json(d: dict[str, Any]) -> PerceptionFrame:
    obstacles = []
    for o in d["obstacles"]:
        polygon = tuple((_num(p["x"]), _num(p["y"])) for p in o.get("polygon") or ()) or None
        obstacles.append(
            Obstacle(
                o["track_id"], ObstacleType(o["type"]), _num(o["x"]), _num(o["y"]), _num(o["heading"]),
                _num(o["vx"]), _num(o["vy"]), _num(o["length"]), _num(o["width"]), polygon,
            )
        )
    return PerceptionFrame(_timestamp(d["timestamp_ns"]), obstacles)


def _pose_from_json(d: dict[str, Any]) -> EgoPose:
    return EgoPose(
        _timestamp(d["timestamp_ns"]), _num(d["x"]), _num(d["y"]), _num(d["heading"]),
        _num(d["vx"]), _num(d["vy"]),
    )


def _plan_from_json(d: dict[str, Any]) -> PlannedTrajectory:
    points = [
        PlannedPoint(
            _num(p["relative_time_s"]), _num(p["x"]), _num(p["y"]), _num(p["heading"]), _num(p["speed"])
        )
        for p in d["points"]
    ]
    return PlannedTrajectory(_timestamp(d["timestamp_ns"]), points)


def _metadata_from_json(d: dict[str, Any]) -> LogMetadata:
    return LogMetadata(**{k: d.get(k, "") for k in ("road_test_id", "vehicle_id", "area", "map_version")})


_FROM_JSON: dict[MessageKind, Callable[[Any], Decoded]] = {
    MessageKind.FRAME: _frame_from_json,
    MessageKind.POSE: _pose_from_json,
    MessageKind.PLAN: _plan_from_json,
    MessageKind.METADATA: _metadata_from_json,
}
_FROM_PROTOBUF: dict[MessageKind, Callable[[Any], Decoded]] = {
    MessageKind.POSE: _pose_from_pb,
    MessageKind.METADATA: _metadata_from_pb,
}
