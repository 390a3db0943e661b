"""The log contract's schemas as files: `fleetcast_log.proto` (with its compiled FileDescriptorSet
`fleetcast_log.fds`) and one JSON Schema per message kind. Writers embed them in every log; the reader
validates JSON messages against the canonical JSON Schemas here, whatever schema a file embeds.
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


@cache
def descriptor_set_bytes() -> bytes:
    """The serialized FileDescriptorSet that protobuf channels embed as their schema data."""
    return DESCRIPTOR_SET_PATH.read_bytes()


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
