"""The log contract's schemas as files: `fleetcast_log.proto` (with its compiled FileDescriptorSet
`fleetcast_log.fds`) and one JSON Schema per message kind. Writers embed them in every log; the reader
validates JSON messages against the canonical JSON Schemas here, whatever schema a file embeds.

The protobuf schema has two revisions (docs/log-format.md, "Protobuf schema revisions"): revision 2, the .proto
here, added column fields to PerceptionFrame and PlannedTrajectory; revision 1 is the same file without
them (revision_1_descriptor_set_bytes). Writers embed revision 2; logs embedding revision 1 stay valid.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from enum import StrEnum
from functools import cache
from pathlib import Path
from typing import Any

import fastjsonschema
from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from google.protobuf.message import Message

SCHEMA_DIR = Path(__file__).resolve().parent
PROTO_PATH = SCHEMA_DIR / "fleetcast_log.proto"
DESCRIPTOR_SET_PATH = SCHEMA_DIR / "fleetcast_log.fds"


class MessageKind(StrEnum):
    """What a channel carries; each kind has one protobuf message and one JSON Schema."""

    FRAME = "frame"
    POSE = "pose"
    PLAN = "plan"
    METADATA = "metadata"


PROTO_NAMES: dict[MessageKind, str] = {
    MessageKind.FRAME: "fleetcast.log.PerceptionFrame",
    MessageKind.POSE: "fleetcast.log.EgoPose",
    MessageKind.PLAN: "fleetcast.log.PlannedTrajectory",
    MessageKind.METADATA: "fleetcast.log.LogMetadata",
}

JSON_SCHEMA_PATHS: dict[MessageKind, Path] = {
    MessageKind.FRAME: SCHEMA_DIR / "perception_frame.schema.json",
    MessageKind.POSE: SCHEMA_DIR / "ego_pose.schema.json",
    MessageKind.PLAN: SCHEMA_DIR / "planned_trajectory.schema.json",
    MessageKind.METADATA: SCHEMA_DIR / "log_metadata.schema.json",
}


# The fields revision 2 added, by message kind: the obstacle and point columns (protobuf only; JSON
# messages keep one object per obstacle and per point).
OBSTACLE_COLUMNS = ("track_id", "type", "x", "y", "heading", "vx", "vy", "length", "width")
POLYGON_COLUMNS = ("polygon_size", "polygon_x", "polygon_y")
POINT_COLUMNS = ("relative_time_s", "x", "y", "heading", "speed")
REVISION_2_FIELDS: dict[MessageKind, tuple[str, ...]] = {
    MessageKind.FRAME: OBSTACLE_COLUMNS + POLYGON_COLUMNS,
    MessageKind.PLAN: POINT_COLUMNS,
}


@cache
def descriptor_set_bytes() -> bytes:
    """The serialized FileDescriptorSet that protobuf channels embed as their schema data."""
    return DESCRIPTOR_SET_PATH.read_bytes()


@cache
def revision_1_descriptor_set_bytes() -> bytes:
    """The FileDescriptorSet of schema revision 1 (the checked-in set without REVISION_2_FIELDS): what
    logs written before revision 2 embed, and what write_log embeds when asked for revision 1."""
    added = {PROTO_NAMES[kind].rpartition(".")[2]: names for kind, names in REVISION_2_FIELDS.items()}
    descriptor_set = FileDescriptorSet.FromString(descriptor_set_bytes())
    (file,) = descriptor_set.file
    for message in file.message_type:
        kept = [f for f in message.field if f.name not in added.get(message.name, ())]
        del message.field[:]
        message.field.extend(kept)
    return descriptor_set.SerializeToString(deterministic=True)


@cache
def _pool() -> descriptor_pool.DescriptorPool:
    # A private pool: the default one is process-global, and another library registering a file of
    # the same name would make Add() fail at import time far from here.
    pool = descriptor_pool.DescriptorPool()
    for file_proto in FileDescriptorSet.FromString(descriptor_set_bytes()).file:
        pool.Add(file_proto)
    return pool


@cache
def message_class(kind: MessageKind) -> type[Message]:
    """The canonical protobuf class of `kind`, built from the checked-in descriptor set."""
    return message_factory.GetMessageClass(_pool().FindMessageTypeByName(PROTO_NAMES[kind]))


@cache
def json_schema_text(kind: MessageKind) -> str:
    return JSON_SCHEMA_PATHS[kind].read_text(encoding="utf-8")


@cache
def json_schema(kind: MessageKind) -> dict[str, Any]:
    return json.loads(json_schema_text(kind))


@cache
def json_validator(kind: MessageKind) -> Callable[[Any], Any]:
    """The compiled canonical JSON Schema of `kind`; compiling is slow, so once per process."""
    return fastjsonschema.compile(json_schema(kind))
