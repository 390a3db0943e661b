"""Read a drive log (one MCAP file, docs/log-format.md) into a validated DriveLog.

Two passes share one contract. The fast pass (core.logs.columnar) decodes each channel in bulk into
arrays and checks the contract on whole columns; it only ever accepts. Whenever it cannot vouch for a
log — in particular for every log that breaks the contract — the reference pass here decides: it reads
the file once more, message by message, decodes each by the schema its channel carries
(core.logs.decode), checks it (core.logs.validate), and rejects at the first problem with a
LogRejected naming file, topic, message index and field. Both read the file in one linear pass with
every CRC checked (core.logs.records).
"""

from __future__ import annotations

import os
from collections import Counter
from typing import IO, Any

from mcap.records import Channel, Message

from core.errors import ConfigError, LogRejected
from core.logs.columnar import Undecided
from core.logs.columnar.reading import read_columnar
from core.logs.contract import DriveLog, LogMetadata, ObstacleType, Topics
from core.logs.decode import Decoder, make_decoder
from core.logs.records import RecordPass, check_end, records
from core.logs.schemas import MessageKind
from core.logs.tracks import samples_by_type, track_types
from core.logs.validate import (
    DEFAULT_LIMITS,
    DEFAULT_TOPICS,
    ContractError,
    LogLimits,
    check_after,
    check_frame,
    check_plan,
    check_pose,
    check_topics,
)

__all__ = ["DEFAULT_LIMITS", "DEFAULT_TOPICS", "LogLimits", "log_stats", "read_log"]


def read_log(
    path: str | os.PathLike[str], topics: Topics = DEFAULT_TOPICS, limits: LogLimits = DEFAULT_LIMITS,
    name: str | None = None,
) -> DriveLog:
    """Decode and validate the drive log at `path`.

    Raises LogRejected when the file breaks the contract or a limit; OSError when it cannot be opened.
    Errors call the file `name` where given (the service passes "log <id>": a reason shown to a client
    never holds a server path), else its path.
    """
    file = name if name is not None else os.fspath(path)
    with open(path, "rb") as stream:
        log = _read_fast(stream, file, topics, limits)
    return log if log is not None else read_reference(path, topics, limits, name=file)


def read_reference(
    path: str | os.PathLike[str], topics: Topics = DEFAULT_TOPICS, limits: LogLimits = DEFAULT_LIMITS,
    name: str | None = None,
) -> DriveLog:
    """The reference pass alone, message by message: read_log's answer whenever the fast pass has none."""
    file = name if name is not None else os.fspath(path)
    with open(path, "rb") as stream:
        reading = _Reading(file, topics, limits)
        for record in records(stream, file, limits):
            reading.add(record)
        check_end(stream, file, reading.footer, reading.data_end)
    return reading.finish()


def _read_fast(stream: IO[bytes], file: str, topics: Topics, limits: LogLimits) -> DriveLog | None:
    try:
        return read_columnar(stream, file, topics, limits)
    except (Undecided, LogRejected):
        # Not a verdict: the reference pass reads the file again and rejects at its first problem,
        # so every reason (topic, message index, field) is the reference's.
        return None


def log_stats(log: DriveLog) -> dict[str, Any]:
    """A summary for listings: duration, frame count, distinct tracks per type, obstacle samples (one per
    obstacle per frame) per type, which size a job's compute estimate, ego and plans present."""
    frames = log.frames
    duration_ns = frames[-1].timestamp_ns - frames[0].timestamp_ns if frames else 0
    by_type = Counter(track_types(log).values())
    samples = samples_by_type(log)
    return {
        "duration_s": duration_ns / 1e9,
        "frames": len(frames),
        "obstacles_by_type": {t.value: by_type.get(t, 0) for t in ObstacleType},
        "samples_by_type": {t.value: samples.get(t, 0) for t in ObstacleType},
        "ego": bool(log.ego_poses),
        "plans": len(log.plans),
    }


def _kinds(topics: Topics, file: str) -> dict[str, MessageKind]:
    try:
        check_topics(topics)
    except ConfigError as exc:
        # Topics come with the upload, so colliding ones reject this log, with the reason, like any
        # other way the log cannot be read as asked.
        raise LogRejected(exc.message, file=file, field="topics") from exc
    return {
        topics.obstacles: MessageKind.FRAME,
        topics.pose: MessageKind.POSE,
        topics.plan: MessageKind.PLAN,
        topics.metadata: MessageKind.METADATA,
    }


class _Reading(RecordPass):
    """The state of one pass: schemas and channels seen so far, one decoder per channel, and the
    decoded messages with the per-topic checks (count limit, strictly increasing time)."""

    def __init__(self, file: str, topics: Topics, limits: LogLimits) -> None:
        self.file, self.topics, self.limits = file, topics, limits
        self.kinds = _kinds(topics, file)
        super().__init__()
        self.decoders: dict[int, Decoder] = {}
        self.counts: Counter[str] = Counter()
        self.last_ns: dict[str, int] = {}
        self.log = DriveLog(frames=[])
        self.metadata: list[LogMetadata] = []

    def _reject(self, message: str, topic: str | None = None, index: int | None = None,
                field: str | None = None) -> LogRejected:
        return LogRejected(message, file=self.file, topic=topic, message_index=index, field=field)

    def _message(self, record: Message) -> None:
        channel = self.channels.get(record.channel_id)
        if channel is None:
            raise self._reject(
                f"a message refers to channel id {record.channel_id}, which has no Channel record"
            )
        kind = self.kinds.get(channel.topic)
        if kind is None:
            return  # other topics are allowed and ignored
        topic = channel.topic
        index = self.counts[topic]
        self.counts[topic] += 1
        if index >= self.limits.max_frames and kind is not MessageKind.METADATA:
            raise self._reject(f"more than max_frames={self.limits.max_frames} messages", topic, index)
        if len(record.data) > self.limits.max_message_bytes:
            raise self._reject(
                f"message is {len(record.data)} bytes, more than max_message_bytes="
                f"{self.limits.max_message_bytes}", topic, index,
            )
        try:
            decoded = self._decoder(channel)(record.data)
            self._keep(kind, topic, decoded)
        except ContractError as exc:
            raise self._reject(exc.message, topic, index, exc.field) from exc

    def _decoder(self, channel: Channel) -> Decoder:
        decoder = self.decoders.get(channel.id)
        if decoder is None:
            schema = None
            if channel.schema_id != 0:
                schema = self.schemas.get(channel.schema_id)
                if schema is None:
                    raise ContractError(f"the channel's schema id {channel.schema_id} has no Schema record")
            decoder = make_decoder(
                self.kinds[channel.topic], channel.message_encoding, schema,
                self.limits.max_obstacles_per_frame,
            )
            self.decoders[channel.id] = decoder
        return decoder

    def _keep(self, kind: MessageKind, topic: str, decoded: Any) -> None:
        if kind is MessageKind.METADATA:
            if self.metadata:
                raise ContractError("a second metadata message; a log has at most one")
            self.metadata.append(decoded)
            return
        if kind is MessageKind.FRAME:
            check_frame(decoded)
            target = self.log.frames
        elif kind is MessageKind.POSE:
            check_pose(decoded)
            target = self.log.ego_poses
        else:
            check_plan(decoded)
            target = self.log.plans
        check_after(self.last_ns.get(topic), decoded.timestamp_ns)
        self.last_ns[topic] = decoded.timestamp_ns
        target.append(decoded)

    def finish(self) -> DriveLog:
        obstacles = self.topics.obstacles
        present = sorted({c.topic for c in self.channels.values()})
        if obstacles not in present:
            raise self._reject(
                f"no obstacle channel {obstacles!r}; the file has topics {present}", obstacles
            )
        if not self.log.frames:
            raise self._reject(f"the obstacle channel {obstacles!r} has no messages", obstacles)
        if self.metadata:
            self.log.metadata = self.metadata[0]
        return self.log
