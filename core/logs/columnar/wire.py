"""Vectorised decoding of the protobuf wire format, for the flat messages of the log contract.

upb parses a log's protobuf messages quickly, but getting the values back out costs a Python attribute
access per field: for a 300 s log, several times what the parse itself costs. Here many messages are
decoded at once with numpy: every message has a cursor, and all cursors step through their message's
fields in lock-step, so the Python cost is per field *position* (at most a few dozen), not per field.

Only a strict subset of the wire format is decoded: one-byte tags of the fields the caller names, each
with the wire type of its field, a singular field at most once per message, varints no longer than a
bound, and every length inside its message. That is what protobuf libraries write for these messages.
Anything else (an unknown field, a singular field twice, a negative int64, a 10-byte varint) raises
Unsupported and the caller leaves the message to upb. Within the subset the decoding is exact — doubles
bit for bit, varints (overlong encodings included), absent fields as proto3 defaults — so whatever is
accepted here reads as upb reads it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np

_PAD = 16  # zero bytes after the data: a varint or double read near the end stays inside the buffer
_LENGTH_BYTES = 5  # a length varint: up to 2^35, more than any message the reader allows
_LOW_BYTES = np.array([(1 << (8 * r)) - 1 for r in range(9)], dtype=np.uint64)  # masks of the low r bytes


class Unsupported(Exception):
    """The bytes are outside the subset decoded here (they may still be valid protobuf)."""


class Kind(IntEnum):
    """Wire types, by their number on the wire."""

    VARINT = 0
    FIXED64 = 1
    LEN = 2


@dataclass(frozen=True, slots=True)
class Field:
    number: int  # 1..15: the tag is one byte
    kind: Kind
    repeated: bool = False  # only LEN fields may repeat (repeated submessages)
    # 9 bytes hold 63 bits: an int64 varint of 9 bytes or fewer is non-negative, and a longer one is
    # refused rather than reasoned about (upb's truncation rules for 10-byte varints).
    max_varint_bytes: int = 9


@dataclass(frozen=True, slots=True)
class Spans:
    """Occurrences of a LEN field: owner message, start and end of the payload, ordered by owner and
    within an owner in wire order."""

    owner: np.ndarray
    start: np.ndarray
    end: np.ndarray


@dataclass(frozen=True, slots=True)
class Decoded:
    fixed64: dict[int, np.ndarray]  # field number -> (M,) float64, 0.0 where absent
    varint: dict[int, np.ndarray]  # field number -> (M,) int64, 0 where absent
    spans: dict[int, Spans]  # field number -> occurrences


class Buffer:
    """Messages laid end to end in one array, with the bounds of each."""

    def __init__(self, messages: Sequence[bytes]) -> None:
        self.raw = b"".join(messages)
        self.data = np.frombuffer(self.raw + bytes(_PAD), dtype=np.uint8)
        lengths = np.fromiter(map(len, messages), dtype=np.int64, count=len(messages))
        self.ends = np.cumsum(lengths)
        self.starts = self.ends - lengths
        # Element p is the 8 bytes from byte p: one gather reads unaligned doubles anywhere.
        self._words = np.ndarray((len(self.data) - 7,), dtype="<u8", buffer=self.data, strides=(1,))

    def doubles(self, positions: np.ndarray) -> np.ndarray:
        """The little-endian doubles at byte `positions`, bit for bit."""
        return self._words[positions].view("<f8")

    def text(self, spans: Spans) -> tuple[list[str], np.ndarray]:
        """Each span as UTF-8 text, and a code per span that is equal exactly for equal texts.

        Ids repeat frame after frame, so only distinct byte strings are decoded: spans are told apart
        by length and content (read 8 bytes at a time, bytes past the span masked off) with numpy.
        upb checks proto3 strings as Python's strict decoder does (RFC 3629: no surrogates, no
        overlong forms), so what is refused here upb would refuse too.
        """
        lengths = spans.end - spans.start
        longest = int(lengths.max(initial=0))
        last = len(self._words) - 1
        words = []
        for w in range((longest + 7) // 8):
            remaining = np.clip(lengths - 8 * w, 0, 8)
            words.append(self._words[np.minimum(spans.start + 8 * w, last)] & _LOW_BYTES[remaining])
        if longest <= 7:  # length and content fit one word: the top byte is free for the length
            key = lengths.astype(np.uint64) << np.uint64(56)
            codes, first = _rank(key | words[0] if words else key)
        else:
            codes, first = _rank(lengths)
            for word in words:
                word_codes, _ = _rank(word)
                codes, first = _rank(codes * (len(lengths) + 1) + word_codes)
        raw = self.raw
        try:
            distinct = [raw[s:e].decode("utf-8") for s, e in zip(spans.start[first].tolist(),
                                                                   spans.end[first].tolist(), strict=True)]
        except UnicodeDecodeError as exc:
            raise Unsupported(f"string is not UTF-8: {exc}") from exc
        return np.array(distinct, dtype=object)[codes].tolist(), codes


def _rank(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dense codes (0, 1, ...) equal exactly where keys are equal, and one index per code holding it.
    By sorting: numpy's np.unique is several times slower here."""
    order = np.argsort(keys)
    ordered = keys[order]
    new = np.empty(len(keys), dtype=bool)
    new[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=new[1:])
    codes = np.empty(len(keys), dtype=np.int64)
    codes[order] = np.cumsum(new) - 1
    return codes, order[new]


def decode(buffer: Buffer, starts: np.ndarray, ends: np.ndarray, fields: Sequence[Field]) -> Decoded:
    """Decode the messages at [starts, ends) of `buffer`, all of the message type `fields`."""
    for f in fields:
        if not 1 <= f.number <= 15 or (f.repeated and f.kind is not Kind.LEN):
            raise ValueError(f"field {f} is outside what this decoder supports")
    if all(f.kind is Kind.FIXED64 and not f.repeated for f in fields):
        return _decode_fixed64(buffer, starts, ends, fields)
    return _decode_general(buffer, starts, ends, fields)


def _slot_table(fields: Sequence[Field]) -> np.ndarray:
    """Tag byte -> index into `fields`; -1 for any other field, wire type or a multi-byte tag."""
    table = np.full(256, -1, dtype=np.int64)
    for slot, f in enumerate(fields):
        table[(f.number << 3) | f.kind] = slot
    return table


def _decode_fixed64(buffer: Buffer, starts: np.ndarray, ends: np.ndarray, fields: Sequence[Field]) -> Decoded:
    # Every field is a one-byte tag and a double, so a message is a whole number of 9-byte records
    # and its tags sit at fixed offsets: no cursor loop needed.
    n_fields, m = len(fields), len(starts)
    lengths = ends - starts
    if (lengths % 9).any() or (lengths > 9 * n_fields).any():
        raise Unsupported("a message is not a sequence of its double fields")
    counts = lengths // 9
    first = np.cumsum(counts) - counts
    owner = np.repeat(np.arange(m), counts)
    tag_at = np.repeat(starts - 9 * first, counts) + 9 * np.arange(int(counts.sum()))
    slot = _slot_table(fields)[buffer.data[tag_at]]
    if (slot < 0).any():
        raise Unsupported("unknown field or wire type")
    key = owner * n_fields + slot
    # Writers put fields in number order, which makes the keys strictly increasing and rules out a
    # repeated field at once; any other order is counted.
    if (np.diff(key) <= 0).any() and np.bincount(key, minlength=m * n_fields).max() > 1:
        raise Unsupported("a field appears twice in one message")
    out = np.zeros(n_fields * m)
    out[slot * m + owner] = buffer.doubles(tag_at + 1)
    out = out.reshape(n_fields, m)
    return Decoded({f.number: out[i] for i, f in enumerate(fields)}, {}, {})


def _decode_general(buffer: Buffer, starts: np.ndarray, ends: np.ndarray, fields: Sequence[Field]) -> Decoded:
    table = _slot_table(fields)
    kinds = np.array([f.kind for f in fields], dtype=np.int64)
    limits = np.array([f.max_varint_bytes if f.kind is Kind.VARINT else _LENGTH_BYTES for f in fields])
    data = buffer.data
    # Per field: the (owner, payload start, value or length) of each step that met it.
    found: list[list[tuple[np.ndarray, np.ndarray, np.ndarray | None]]] = [[] for _ in fields]
    owner = np.flatnonzero(starts < ends)
    pos, end = np.asarray(starts)[owner], np.asarray(ends)[owner]
    while owner.size:
        tags = data[pos]
        first = int(tags[0])
        if (tags == first).all():  # every message is at the same field: the usual case, fewer steps
            slot = int(table[first])
            if slot < 0:
                raise Unsupported("unknown field, wire type or multi-byte tag")
            payload, step_end, value = _field_step(data, pos, int(kinds[slot]), int(limits[slot]))
            found[slot].append((owner, payload, value))
        else:
            slots = table[tags]
            if (slots < 0).any():
                raise Unsupported("unknown field, wire type or multi-byte tag")
            payload, step_end, value = _mixed_step(data, pos, kinds[slots], limits[slots])
            for i in np.unique(slots).tolist():
                mine = slots == i
                found[i].append((owner[mine], payload[mine], value[mine]))
        if (step_end > end).any():
            raise Unsupported("a field runs past the end of its message")
        more = step_end < end
        if more.all():
            pos = step_end
        else:
            owner, pos, end = owner[more], step_end[more], end[more]
    return _assemble(buffer, len(starts), fields, found)


def _field_step(data: np.ndarray, pos: np.ndarray, kind: int, limit: int) -> tuple[np.ndarray, np.ndarray, Any]:
    """(payload start, field end, value or payload length) for fields of one kind at `pos`."""
    if kind == Kind.FIXED64:
        return pos + 1, pos + 9, None
    lead = data[pos + 1]
    if (lead < 0x80).all():  # one-byte varints: small values, lengths under 128
        value, after = lead.astype(np.int64), pos + 2
    else:
        value, nbytes = _varints(data, pos + 1, limit)
        after = pos + 1 + nbytes
    if kind == Kind.LEN:
        return after, after + value, value
    return pos + 1, after, value


def _mixed_step(data: np.ndarray, pos: np.ndarray, kind: np.ndarray, limit: np.ndarray) -> tuple[np.ndarray, ...]:
    payload, step_end, value = pos + 1, pos + 9, np.zeros(len(pos), dtype=np.int64)
    # Every field but a double starts with a varint: the value itself, or its payload's length.
    varint = np.flatnonzero(kind != Kind.FIXED64)
    if varint.size:
        v, nbytes = _varints(data, pos[varint] + 1, int(limit.max()))
        if (nbytes > limit[varint]).any():
            raise Unsupported("varint longer than its field allows")
        after = pos[varint] + 1 + nbytes
        is_len = kind[varint] == Kind.LEN
        payload[varint] = np.where(is_len, after, pos[varint] + 1)
        step_end[varint] = np.where(is_len, after + v, after)
        value[varint] = v
    return payload, step_end, value


def _varints(data: np.ndarray, at: np.ndarray, max_bytes: int) -> tuple[np.ndarray, np.ndarray]:
    """The varints starting at byte positions `at`: values and lengths in bytes. One step per byte
    position, over the varints not finished yet; most are one byte long."""
    byte = data[at].astype(np.int64)
    if (byte < 0x80).all():
        return byte, np.ones(len(at), dtype=np.int64)
    value = byte & 0x7F
    nbytes = np.ones(len(at), dtype=np.int64)
    pending = np.flatnonzero(byte >= 0x80)
    for j in range(1, max_bytes):
        byte = data[at[pending] + j].astype(np.int64)
        value[pending] |= (byte & 0x7F) << (7 * j)
        nbytes[pending] += 1
        pending = pending[byte >= 0x80]
        if not pending.size:
            return value, nbytes
    raise Unsupported(f"varint longer than {max_bytes} bytes")


def _assemble(
    buffer: Buffer, m: int, fields: Sequence[Field],
    found: list[list[tuple[np.ndarray, np.ndarray, Any]]],
) -> Decoded:
    fixed64, varint, spans = {}, {}, {}
    for f, parts in zip(fields, found, strict=True):
        if parts:
            owner = np.concatenate([p[0] for p in parts])
            payload = np.concatenate([p[1] for p in parts])
            value = None if f.kind is Kind.FIXED64 else np.concatenate([p[2] for p in parts])
        else:
            owner = payload = value = np.zeros(0, dtype=np.int64)
        # One step meets each message at most once, so a field can repeat only across steps.
        if len(parts) > 1 and not f.repeated and np.bincount(owner, minlength=m).max() > 1:
            raise Unsupported(f"field {f.number} appears twice in one message")
        if f.kind is Kind.FIXED64:
            column = np.zeros(m)
            column[owner] = buffer.doubles(payload)
            fixed64[f.number] = column
        elif f.kind is Kind.VARINT:
            column = np.zeros(m, dtype=np.int64)
            column[owner] = value
            varint[f.number] = column
        else:
            if len(parts) > 1:
                # Steps go one field position at a time over all messages; a stable sort by owner
                # restores each message's wire order, which is the order of a repeated field.
                order = np.argsort(owner, kind="stable")
                owner, payload, value = owner[order], payload[order], value[order]
            spans[f.number] = Spans(owner, payload, payload + value)
    return Decoded(fixed64, varint, spans)
