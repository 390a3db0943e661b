"""Write a DriveLog as an MCAP drive log that read_log (and any third-party MCAP tool) reads.

Each channel embeds the schema the reader expects: the JSON Schema from core/logs/schemas for json,
the checked-in FileDescriptorSet for protobuf. Protobuf frames and plans are written in schema
revision 2's column form (one packed column per field instead of a message per obstacle and per
point), unless revision 1 is asked for. The log is validated first, written to a temporary file
beside the target and moved into place, so a failed write never leaves a partial log behind.
"""

from __future__ import annotations

import heapq
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from functools import cache, partial
from typing import Any, Literal

from mcap.writer import CompressionType, Writer

from core import __version__
from core.errors import ConfigError
from core.logs.contract import (
    DriveLog,
    EgoPose,
    LogMetadata,
    Obstacle,
    ObstacleType,
    PerceptionFrame,
    PlannedTrajectory,
    Topics,
)
from core.logs.schemas import (
    OBSTACLE_COLUMNS,
    POINT_COLUMNS,
    PROTO_NAMES,
    MessageKind,
    descriptor_set_bytes,
    json_schema_text,
    message_class,
    revision_1_descriptor_set_bytes,
)
from core.logs.validate import DEFAULT_TOPICS, check_topics, validate_log

Encoding = Literal["json", "protobuf"]
ProtobufRevision = Literal[1, 2]


def write_log(
    path: str | os.PathLike[str],
    log: DriveLog,
    encoding: Encoding = "json",
    topics: Topics = DEFAULT_TOPICS,
    protobuf_revision: ProtobufRevision = 2,
) -> None:
    """Write `log` to `path` atomically. Raises LogRejected, writing nothing, when the log breaks the
    contract, so read_log accepts whatever this writes (up to the reader's limits, which are policy
    of the reading side and not checked here). `protobuf_revision=1` writes the schema revision that
    readers from before revision 2 understand (docs/log-format.md, "Protobuf schema revisions")."""
    if encoding not in ("json", "protobuf"):
        raise ConfigError(f"encoding must be 'json' or 'protobuf', not {encoding!r}", field="encoding")
    if protobuf_revision not in _PB_BUILDERS:
        raise ConfigError(f"protobuf_revision must be 1 or 2, not {protobuf_revision!r}", field="protobuf_revision")
    file = os.fspath(path)
    check_topics(topics)
    validate_log(log, topics, file)
    directory, name = os.path.split(os.path.abspath(file))
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as stream:
            _write(stream, log, encoding, topics, protobuf_revision)
            stream.flush()
            os.fsync(stream.fileno())
        # mkstemp creates 0600; a log is read by other processes (workers, tools) like any file.
        os.chmod(tmp, 0o644)
        os.replace(tmp, file)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _write(stream: Any, log: DriveLog, encoding: Encoding, topics: Topics, revision: ProtobufRevision) -> None:
    # zstd: the mcap package depends on zstandard, so compression costs no extra dependency.
    # Data CRCs on as well as chunk CRCs: the reader checks every CRC it is given.
    writer = Writer(stream, compression=CompressionType.ZSTD, enable_data_crcs=True)
    writer.start(profile="", library=f"fleetcast {__version__}")
    serialize = _to_json if encoding == "json" else partial(_to_protobuf, _PB_BUILDERS[revision])
    register = partial(_register, writer, encoding=encoding, revision=revision)
    streams: list[Iterator[tuple[int, int, bytes]]] = []
    for kind, topic, messages in (
        (MessageKind.FRAME, topics.obstacles, log.frames),
        (MessageKind.POSE, topics.pose, log.ego_poses),
        (MessageKind.PLAN, topics.plan, log.plans),
    ):
        if kind is MessageKind.FRAME or messages:
            channel = register(kind, topic)
            streams.append(_serialized(serialize, kind, channel, messages))
    if log.metadata != LogMetadata():
        channel = register(MessageKind.METADATA, topics.metadata)
        first_ns = log.frames[0].timestamp_ns if log.frames else 0
        writer.add_message(channel, first_ns, serialize(MessageKind.METADATA, log.metadata), first_ns)
    # Interleaved by time, so tools that stream the file (players, the reader's linear pass) see the
    # topics in step. Each topic is already strictly increasing (validate_log).
    for stamp, channel, data in heapq.merge(*streams, key=lambda item: item[0]):
        writer.add_message(channel, log_time=stamp, data=data, publish_time=stamp)
    writer.finish()


def _serialized(
    serialize: Callable[[MessageKind, Any], bytes], kind: MessageKind, channel: int, messages: list[Any]
) -> Iterator[tuple[int, int, bytes]]:
    # A function, not a generator expression in the loop: those bind `kind` and `channel` late.
    for m in messages:
        yield m.timestamp_ns, channel, serialize(kind, m)


def _register(writer: Writer, kind: MessageKind, topic: str, encoding: Encoding, revision: ProtobufRevision) -> int:
    if encoding == "json":
        schema = writer.register_schema(PROTO_NAMES[kind], "jsonschema", json_schema_text(kind).encode())
    else:
        data = descriptor_set_bytes() if revision == 2 else revision_1_descriptor_set_bytes()
        schema = writer.register_schema(PROTO_NAMES[kind], "protobuf", data)
    return writer.register_channel(topic, encoding, schema)


def _obstacle_json(o: Obstacle) -> dict[str, Any]:
    out: dict[str, Any] = {
        "track_id": o.track_id, "type": str(o.type), "x": o.x, "y": o.y, "heading": o.heading,
        "vx": o.vx, "vy": o.vy, "length": o.length, "width": o.width,
    }
    if o.polygon:
        out["polygon"] = [{"x": px, "y": py} for px, py in o.polygon]
    return out


def _to_json(kind: MessageKind, m: Any) -> bytes:
    if kind is MessageKind.FRAME:
        doc: dict[str, Any] = {
            "timestamp_ns": m.timestamp_ns, "obstacles": [_obstacle_json(o) for o in m.obstacles]
        }
    elif kind is MessageKind.POSE:
        doc = {
            "timestamp_ns": m.timestamp_ns, "x": m.x, "y": m.y, "heading": m.heading, "vx": m.vx, "vy": m.vy
        }
    elif kind is MessageKind.PLAN:
        doc = {
            "timestamp_ns": m.timestamp_ns,
            "points": [
                {
                    "relative_time_s": p.relative_time_s, "x": p.x, "y": p.y,
                    "heading": p.heading, "speed": p.speed,
                }
                for p in m.points
            ],
        }
    else:
        doc = {"road_test_id": m.road_test_id, "vehicle_id": m.vehicle_id, "area": m.area,
               "map_version": m.map_version}
    # allow_nan=False: NaN is not JSON; validate_log has already refused it, this keeps it that way.
    return json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()


@cache
def _pb_type_numbers() -> dict[str, int]:
    # From the descriptor rather than a literal table, so the numbers cannot drift from the .proto.
    obstacle = message_class(MessageKind.FRAME).DESCRIPTOR.fields_by_name["obstacles"].message_type
    enum = obstacle.fields_by_name["type"].enum_type
    return {t.value: enum.values_by_name[f"OBSTACLE_TYPE_{t.name}"].number for t in ObstacleType}


def _frame_pb(m: PerceptionFrame) -> Any:
    """Revision 2: the obstacles as columns."""
    msg = message_class(MessageKind.FRAME)(timestamp_ns=m.timestamp_ns)
    obstacles = m.obstacles
    if not obstacles:
        return msg
    numbers = _pb_type_numbers()
    msg.track_id.extend([o.track_id for o in obstacles])
    msg.type.extend([numbers[str(o.type)] for o in obstacles])
    for name in OBSTACLE_COLUMNS[2:]:  # x ... width
        getattr(msg, name).extend([getattr(o, name) for o in obstacles])
    if any(o.polygon for o in obstacles):
        msg.polygon_size.extend([len(o.polygon or ()) for o in obstacles])
        msg.polygon_x.extend([px for o in obstacles for px, _ in o.polygon or ()])
        msg.polygon_y.extend([py for o in obstacles for _, py in o.polygon or ()])
    return msg


def _plan_pb(m: PlannedTrajectory) -> Any:
    """Revision 2: the points as columns."""
    msg = message_class(MessageKind.PLAN)(timestamp_ns=m.timestamp_ns)
    for name in POINT_COLUMNS:
        getattr(msg, name).extend([getattr(p, name) for p in m.points])
    return msg


def _frame_pb_revision_1(m: PerceptionFrame) -> Any:
    """Revision 1: one Obstacle message per obstacle."""
    msg = message_class(MessageKind.FRAME)(timestamp_ns=m.timestamp_ns)
    numbers = _pb_type_numbers()
    for o in m.obstacles:
        ob = msg.obstacles.add(
            track_id=o.track_id, type=numbers[str(o.type)], x=o.x, y=o.y, heading=o.heading,
            vx=o.vx, vy=o.vy, length=o.length, width=o.width,
        )
        for px, py in o.polygon or ():
            ob.polygon.add(x=px, y=py)
    return msg


def _pose_pb(m: EgoPose) -> Any:
    return message_class(MessageKind.POSE)(
        timestamp_ns=m.timestamp_ns, x=m.x, y=m.y, heading=m.heading, vx=m.vx, vy=m.vy
    )


def _plan_pb_revision_1(m: PlannedTrajectory) -> Any:
    """Revision 1: one PlannedPoint message per point."""
    msg = message_class(MessageKind.PLAN)(timestamp_ns=m.timestamp_ns)
    for p in m.points:
        msg.points.add(relative_time_s=p.relative_time_s, x=p.x, y=p.y, heading=p.heading, speed=p.speed)
    return msg


def _metadata_pb(m: LogMetadata) -> Any:
    return message_class(MessageKind.METADATA)(
        road_test_id=m.road_test_id, vehicle_id=m.vehicle_id, area=m.area, map_version=m.map_version
    )


_PB_BUILDERS: dict[ProtobufRevision, dict[MessageKind, Callable[[Any], Any]]] = {
    2: {MessageKind.FRAME: _frame_pb, MessageKind.POSE: _pose_pb, MessageKind.PLAN: _plan_pb,
        MessageKind.METADATA: _metadata_pb},
    1: {MessageKind.FRAME: _frame_pb_revision_1, MessageKind.POSE: _pose_pb,
        MessageKind.PLAN: _plan_pb_revision_1, MessageKind.METADATA: _metadata_pb},
}


def _to_protobuf(builders: dict[MessageKind, Callable[[Any], Any]], kind: MessageKind, m: Any) -> bytes:
    return builders[kind](m).SerializeToString()
