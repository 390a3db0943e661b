"""The records of an MCAP file in one linear pass, with every CRC checked and the mcap library's
exceptions turned into LogRejected (file, byte offset). Both of read_log's passes read through here.

`mcap.reader.make_reader` would hand a seekable file to SeekingReader, which trusts the summary's chunk
index and never checks the data-section CRC, so a damaged byte outside a chunk would pass; the linear
StreamReader sees every record. Corrupt input never escapes as the mcap library's own exceptions.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Iterator
from typing import IO

import zstandard
from mcap.exceptions import (
    EndOfFile,
    InvalidMagic,
    McapError,
    RecordLengthLimitExceeded,
    UnsupportedCompressionError,
)
from mcap.records import Channel, Chunk, DataEnd, Footer, McapRecord, Message, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

from core.errors import LogRejected
from core.logs.validate import LogLimits

MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_RECORD_BYTES = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
# What the mcap parser raises on damaged bytes besides its own McapError, found by flipping every byte
# of sample files: a short read fails in struct.unpack, a garbled string in UTF-8 decoding
# (ValueError), a garbled chunk in the decompressor (zstd: ZstdError, lz4: RuntimeError), and an
# 8-byte length too large for read() raises OverflowError. MemoryError is handled on its own.
_CORRUPTION = (McapError, ValueError, struct.error, zstandard.ZstdError, RuntimeError, OverflowError)


def records(stream: IO[bytes], file: str, limits: LogLimits) -> Iterator[McapRecord]:
    """The file's records in order, with the mcap library's exceptions translated to LogRejected.
    Only the library's parsing runs inside the try, so a bug in our own code is not misreported as a
    corrupt file."""
    head = stream.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise LogRejected(
            f"not an MCAP file: it starts with {head[:8]!r}, not the MCAP magic {MCAP_MAGIC!r}", file=file
        )
    stream.seek(0)
    # Chunks come out whole and are opened here, within the limits (_open_chunk): the library would
    # decompress a chunk to whatever size it claims, or to any size at all for lz4.
    records = StreamReader(stream, validate_crcs=True, record_size_limit=limits.max_record_bytes,
                           emit_chunks=True).records
    inner: list[McapRecord] = []
    while True:
        if inner:
            yield inner.pop()
            continue
        try:
            record = next(records)
            if isinstance(record, Chunk):
                inner = _open_chunk(record, file, stream.tell(), limits)[::-1]
                continue
        except LogRejected:
            raise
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


def _open_chunk(chunk: Chunk, file: str, offset: int, limits: LogLimits) -> list[McapRecord]:
    """A chunk's records, decompressed to at most max_record_bytes and to no more than the chunk says
    it holds: a compression bomb stops at the limit instead of filling the memory."""
    size = chunk.uncompressed_size
    if size > limits.max_record_bytes:
        raise LogRejected(f"MCAP chunk claims {size} bytes uncompressed, over max_record_bytes="
                          f"{limits.max_record_bytes}", file=file, offset=offset)
    if chunk.compression == "zstd":
        with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data)) as reader:
            data = reader.read(size + 1)
    elif chunk.compression == "lz4":
        try:
            import lz4.frame
        except ImportError:
            raise UnsupportedCompressionError("lz4") from None
        data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=size + 1)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise UnsupportedCompressionError(chunk.compression)
    if len(data) != size:
        raise LogRejected(f"MCAP chunk is corrupt: it decompresses to {'more' if len(data) > size else len(data)} "
                          f"bytes, not the {size} it claims", file=file, offset=offset)
    plain = Chunk(compression="", data=data, message_end_time=chunk.message_end_time,
                  message_start_time=chunk.message_start_time, uncompressed_crc=chunk.uncompressed_crc,
                  uncompressed_size=size)
    return breakup_chunk(plain, validate_crc=True)


def check_end(stream: IO[bytes], file: str, footer: Footer | None, data_end: bool) -> None:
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


class RecordPass:
    """What both reading passes share: the schemas and channels seen so far and the end-of-file state.
    A pass overrides `_message`."""

    def __init__(self) -> None:
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.footer: Footer | None = None
        self.data_end = False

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

    def _message(self, record: Message) -> None:
        raise NotImplementedError
