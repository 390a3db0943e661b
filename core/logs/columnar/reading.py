"""The fast pass over a file's records: route each message to its channel's collector, then finish the
collectors into a DriveLog. Mirrors the reference pass (core.logs.reader) step for step, except that
where the reference rejects, this raises Undecided (core.logs.columnar explains why that is safe)."""

from __future__ import annotations

from collections import Counter
from typing import IO, Any, Protocol

from mcap.records import Channel, Message

from core.errors import ConfigError
from core.logs.columnar import Undecided
from core.logs.columnar.from_json import JsonFrames, JsonPlans, JsonPoses
from core.logs.columnar.from_protobuf import ProtobufFrames, ProtobufPlans, ProtobufPoses, layout_revision
from core.logs.contract import DriveLog, Topics
from core.logs.decode import ChannelDecoder, channel_decoder
from core.logs.records import RecordPass, check_end, records
from core.logs.schemas import MessageKind
from core.logs.validate import (
    ContractError,
    LogLimits,
    check_after,
    check_frame,
    check_plan,
    check_pose,
    check_topics,
)

_CHECKS = {MessageKind.FRAME: check_frame, MessageKind.POSE: check_pose, MessageKind.PLAN: check_plan}


class Collector(Protocol):
    def add(self, data: bytes) -> None: ...

    def finish(self) -> list[Any]: ...


class _ByReference:
    """A channel the bulk decoders do not cover (metadata, a non-canonical protobuf schema): decoded
    and checked message by message with the reference decoder and rules."""

    def __init__(self, kind: MessageKind, decoder: ChannelDecoder) -> None:
        self._kind, self._decode = kind, decoder.decode
        self._messages: list[Any] = []

    def add(self, data: bytes) -> None:
        try:
            decoded = self._decode(data)
            if self._kind is MessageKind.METADATA:
                if self._messages:
                    raise ContractError("a second metadata message")
            else:
                _CHECKS[self._kind](decoded)
                check_after(self._messages[-1].timestamp_ns if self._messages else None, decoded.timestamp_ns)
        except ContractError as exc:
            raise Undecided(exc.message) from exc
        self._messages.append(decoded)

    def finish(self) -> list[Any]:
        return self._messages


def read_columnar(stream: IO[bytes], file: str, topics: Topics, limits: LogLimits) -> DriveLog:
    """Decode and validate the log in `stream` in bulk; raises Undecided (or LogRejected, for a damaged
    file) wherever the reference pass must decide."""
    reading = _Reading(topics, limits)
    for record in records(stream, file, limits):
        reading.add(record)
    check_end(stream, file, reading.footer, reading.data_end)
    return reading.finish()


class _Reading(RecordPass):
    def __init__(self, topics: Topics, limits: LogLimits) -> None:
        try:
            check_topics(topics)
        except ConfigError as exc:
            raise Undecided(exc.message) from exc
        self.topics, self.limits = topics, limits
        self.kinds = {
            topics.obstacles: MessageKind.FRAME,
            topics.pose: MessageKind.POSE,
            topics.plan: MessageKind.PLAN,
            topics.metadata: MessageKind.METADATA,
        }
        super().__init__()
        self.collectors: dict[int, Collector] = {}  # by channel id
        self.topic_channel: dict[str, int] = {}
        self.counts: Counter[str] = Counter()

    def _message(self, record: Message) -> None:
        channel = self.channels.get(record.channel_id)
        if channel is None:
            raise Undecided("a message refers to a channel without a Channel record")
        kind = self.kinds.get(channel.topic)
        if kind is None:
            return
        index = self.counts[channel.topic]
        self.counts[channel.topic] += 1
        if index >= self.limits.max_frames and kind is not MessageKind.METADATA:
            raise Undecided("more than max_frames messages")
        if len(record.data) > self.limits.max_message_bytes:
            raise Undecided("message larger than max_message_bytes")
        collector = self.collectors.get(channel.id)
        if collector is None:
            collector = self._collector(channel, kind)
        collector.add(record.data)

    def _collector(self, channel: Channel, kind: MessageKind) -> Collector:
        # One channel per topic: the collectors check time order within themselves, and two channels
        # on one topic share the reference's order check.
        if self.topic_channel.setdefault(channel.topic, channel.id) != channel.id:
            raise Undecided("two channels on one topic")
        schema = None
        if channel.schema_id != 0:
            schema = self.schemas.get(channel.schema_id)
            if schema is None:
                raise Undecided("the channel's schema has no Schema record")
        try:
            decoder = channel_decoder(kind, channel.message_encoding, schema, self.limits.max_obstacles_per_frame)
        except ContractError as exc:
            raise Undecided(exc.message) from exc
        collector = _bulk(kind, decoder, self.limits.max_obstacles_per_frame) or _ByReference(kind, decoder)
        self.collectors[channel.id] = collector
        return collector

    def finish(self) -> DriveLog:
        by_topic = {self.channels[cid].topic: c for cid, c in self.collectors.items()}
        if self.topics.obstacles not in by_topic:
            raise Undecided("no obstacle messages")
        log = DriveLog(frames=by_topic[self.topics.obstacles].finish())
        if self.topics.pose in by_topic:
            log.ego_poses = by_topic[self.topics.pose].finish()
        if self.topics.plan in by_topic:
            log.plans = by_topic[self.topics.plan].finish()
        if self.topics.metadata in by_topic:
            (log.metadata,) = by_topic[self.topics.metadata].finish()
        return log


def _bulk(kind: MessageKind, decoder: ChannelDecoder, max_obstacles: int) -> Collector | None:
    if kind is MessageKind.METADATA:
        return None
    if decoder.encoding == "json":
        return {MessageKind.FRAME: lambda: JsonFrames(max_obstacles), MessageKind.POSE: JsonPoses,
                MessageKind.PLAN: JsonPlans}[kind]()
    descriptor = decoder.descriptor
    revision = None if descriptor is None else layout_revision(descriptor, kind)
    if descriptor is None or revision is None:
        return None
    return {MessageKind.FRAME: lambda: ProtobufFrames(descriptor, revision, max_obstacles),
            MessageKind.POSE: lambda: ProtobufPoses(descriptor, revision),
            MessageKind.PLAN: lambda: ProtobufPlans(descriptor, revision)}[kind]()
