"""Read a drive log (one MCAP file, docs/log-format.md) into a validated DriveLog.

The file is read in one linear pass with every CRC checked: chunk CRCs, the data-section CRC and the
summary CRC. `mcap.reader.make_reader` would hand a seekable file to SeekingReader, which trusts the
summary's chunk index and never checks the data-section CRC, so a damaged byte outside a chunk would
pass; the linear StreamReader sees every record. Messages are decoded by the schema each channel
carries (core.logs.decode); anything wrong becomes a LogRejected naming file, topic, message index and
field. Corrupt input never escapes as the mcap library's own exceptions.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections import Counter
from collections.abc import Iterator
from typing import IO, Any

import zstandard
from mcap.exceptions import (
    EndOfFile,
    InvalidMagic,
    McapError,
    RecordLengthLimitExceeded,
    UnsupportedCompressionError,
)
from mcap.records import Channel, DataEnd, Footer, McapRecord, Message, Schema
from mcap.stream_reader import CRCValidationError, StreamReader

from core.errors import ConfigError, LogRejected
from core.logs.contract import DriveLog, LogMetadata, ObstacleType, Topics
from core.logs.decode import Decoder, make_decoder
from core.logs.schemas import MessageKind
from core.logs.tracks import track_types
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

MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_RECORD_BYTES = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
# What the mcap parser raises on damaged bytes besides its own McapError, found by flipping every byte
# of sample files: a short read fails in struct.unpack, a garbled string in UTF-8 decoding
# (ValueError), a garbled chunk in the decompressor (zstd: ZstdError, lz4: RuntimeError), and an
# 8-byte length too large for read() raises OverflowError. MemoryError is handled on its own.
_CORRUPTION = (McapError, ValueError, struct.error, zstandard.ZstdError, RuntimeError, OverflowError)


def read_log(
    path: str | os.PathLike[str], topics: Topics = DEFAULT_TOPICS, limits: LogLimits = DEFAULT_LIMITS
) -> DriveLog:
    """Decode and validate the drive log at `path`.

    Raises LogRejected when the file breaks the contract or a limit; OSError when it cannot be opened.
    """
    file = os.fspath(path)
    with open(file, "rb") as stream:
        reading = _Reading(file, topics, limits)
        for record in _records(stream, file, limits):
            reading.add(record)
        _check_end(stream, file, reading.footer, reading.data_end)
    return reading.finish()


def log_stats(log: DriveLog) -> dict[str, Any]:
    """A summary for listings: duration, frame count, distinct tracks per type, ego and plans present."""
    frames = log.frames
    duration_ns = frames[-1].timestamp_ns - frames[0].timestamp_ns if frames else 0
    by_type = Counter(track_types(log).values())
    return {
        "duration_s": duration_ns / 1e9,
        "frames": len(frames),
        "obstacles_by_type": {t.value: by_type.get(t, 0) for t in ObstacleType},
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


class _Reading:
    """The state of one pass: schemas and channels seen so far, one decoder per channel, and the
    decoded messages with the per-topic checks (count limit, strictly increasing time)."""

    def __init__(self, file: str, topics: Topics, limits: LogLimits) -> None:
        self.file, self.topics, self.limits = file, topics, limits
        self.kinds = _kinds(topics, file)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.decoders: dict[int, Decoder] = {}
        self.counts: Counter[str] = Counter()
        self.last_ns: dict[str, int] = {}
        self.footer: Footer | None = None
        self.data_end = False
        self.log = DriveLog(frames=[])
        self.metadata: list[LogMetadata] = []

    def add(self, record: McapRecord) -> None:
        if isinstance(record, Message):
            self._message(record)
        elif isinstance(record, Channel):
            self.channels[record.id] = record
        elif isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, DataEnd):
            self.data_end = True
        elif isinstance(record, Footer):
            self.footer = record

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


def _records(stream: IO[bytes], file: str, limits: LogLimits) -> Iterator[McapRecord]:
    """The file's records in order, with the mcap library's exceptions translated to LogRejected.
    Only the library's parsing runs inside the try, so a bug in our own code is not misreported as a
    corrupt file."""
    head = stream.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise LogRejected(
            f"not an MCAP file: it starts with {head[:8]!r}, not the MCAP magic {MCAP_MAGIC!r}", file=file
        )
    stream.seek(0)
    records = StreamReader(stream, validate_crcs=True, record_size_limit=limits.max_record_bytes).records
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except EndOfFile as exc:
            raise LogRejected(
                "MCAP file is truncated (or a damaged length hides its end): it ends before its footer",
                file=file, offset=stream.tell(),
            ) from exc
        except InvalidMagic as exc:
            raise LogRejected(
                "MCAP file is corrupt or truncated: the closing magic bytes are wrong",
                file=file, offset=stream.tell(),
            ) from exc
        except CRCValidationError as exc:
            raise LogRejected(f"MCAP file is corrupt: {exc}", file=file, offset=stream.tell()) from exc
        except RecordLengthLimitExceeded as exc:
            raise LogRejected(
                f"MCAP file is corrupt or too large: {exc} (max_record_bytes={limits.max_record_bytes})",
                file=file, offset=stream.tell(),
            ) from exc
        except UnsupportedCompressionError as exc:
            raise LogRejected(f"MCAP chunk uses an {exc}", file=file, offset=stream.tell()) from exc
        except MemoryError as exc:
            raise LogRejected(
                "MCAP file is corrupt: a length field asks for more memory than there is",
                file=file, offset=stream.tell(),
            ) from exc
        except _CORRUPTION as exc:
            offset = stream.tell()
            # A record cut short surfaces as a failed unpack of its last field; say what it means.
            problem = "truncated: it ends inside a record" if stream.read(1) == b"" else "corrupt"
            raise LogRejected(
                f"MCAP file is {problem} ({type(exc).__name__}: {exc})", file=file, offset=offset
            ) from exc
        yield record


def _check_end(stream: IO[bytes], file: str, footer: Footer | None, data_end: bool) -> None:
    """What the mcap library leaves unchecked at the end: the DataEnd record (a damaged opcode would
    turn it into a skipped unknown record, and its data-section CRC with it), the summary CRC, and
    that nothing follows the closing magic."""
    if footer is None:  # StreamReader only stops at a footer; kept as a guard against its changes
        raise LogRejected("MCAP file has no footer", file=file)
    if not data_end:
        raise LogRejected("MCAP file is corrupt: it has no DataEnd record", file=file)
    end = stream.tell()
    size = stream.seek(0, io.SEEK_END)
    if size != end:
        raise LogRejected(f"MCAP file has {size - end} unexpected bytes after its closing magic", file=file)
    if footer.summary_crc == 0:  # 0 means the writer did not compute it
        return
    footer_start = end - len(MCAP_MAGIC) - _FOOTER_RECORD_BYTES
    start = footer.summary_start or footer_start
    crc_end = end - len(MCAP_MAGIC) - 4  # the CRC covers the summary and the footer up to the CRC
    if not 0 < start <= footer_start:
        raise LogRejected(f"MCAP footer is corrupt: summary_start {start} is outside the file", file=file)
    stream.seek(start)
    crc, remaining = 0, crc_end - start
    while remaining:
        block = stream.read(min(remaining, 1 << 20))
        if not block:
            break  # cannot happen after a full pass; a mismatch below reports it if it does
        crc = zlib.crc32(block, crc)
        remaining -= len(block)
    if crc != footer.summary_crc:
        raise LogRejected(
            f"MCAP file is corrupt: summary CRC {crc:#010x} does not match the footer's "
            f"{footer.summary_crc:#010x}", file=file, offset=start,
        )
