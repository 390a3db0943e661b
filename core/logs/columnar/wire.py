"""Vectorised decoding of the protobuf wire format, for the flat messages of the log contract.

upb parses a log's protobuf messages quickly, but getting the values back out costs a Python attribute
access per field: for a 300 s log, several times what the parse itself costs. Here many messages are
decoded at once with numpy: every message has a cursor, and all cursors step through their message's
fields in lock-step, so the Python cost is per field *position* (at most a few dozen), not per field.

Only a strict subset of the wire format is decoded: one-byte tags of the fields the caller names, each
with the wire type of its field, a singular field at most once per message, varints no longer than a
bound, and every length inside its message. That is what protobuf libraries write for these messages.
Anything else (an unknown or repeated field, an overlong encoding, a negative int64) raises Unsupported
and the caller leaves the message to upb. Within the subset the decoding is exact — doubles bit for
bit, varints, absent fields as proto3 defaults — so whatever is accepted here reads as upb reads it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

_VARINT_WINDOW = 10  # bytes looked at per varint; a longer one is Unsupported anyway
_PAD = 16  # zero bytes after the data, so that windows starting near the end stay inside the buffer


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
        self._windows: dict[int, np.ndarray] = {}

    def windows(self, width: int) -> np.ndarray:
        """(len, width) view: row p is the `width` bytes from p."""
        if width not in self._windows:
            self._windows[width] = sliding_window_view(self.data, width)
        return self._windows[width]

    def doubles(self, positions: np.ndarray) -> np.ndarray:
        """The little-endian doubles at byte `positions`, whatever their alignment."""
        return np.ascontiguousarray(self.windows(8)[positions]).view("<f8").reshape(-1)

    def text(self, spans: Spans) -> list[str]:
        """Each span as UTF-8 text; upb checks proto3 strings the same way, so bad UTF-8 is refused."""
        raw = self.raw
        try:
            return [raw[s:e].decode("utf-8") for s, e in zip(spans.start.tolist(), spans.end.tolist(), strict=True)]
        except UnicodeDecodeError as exc:
            raise Unsupported(f"string is not UTF-8: {exc}") from exc


def decode(buffer: Buffer, starts: np.ndarray, ends: np.ndarray, fields: Sequence[Field]) -> Decoded:
    """Decode the messages at [starts, ends) of `buffer` that all have the message type `fields`."""
    if all(f.kind is Kind.FIXED64 and not f.repeated for f in fields):
        return _decode_fixed64(buffer, starts, ends, fields)
    return _decode_general(buffer, starts, ends, fields)


def _slot_table(fields: Sequence[Field]) -> np.ndarray:
    table = np.full(256, -1, dtype=np.int64)
    for slot, f in enumerate(fields):
        if not 1 <= f.number <= 15 or (f.repeated and f.kind is not Kind.LEN):
            raise ValueError(f"field {f} is outside what this decoder supports")
        table[(f.number << 3) | f.kind] = slot
    return table


def _decode_fixed64(buffer: Buffer, starts: np.ndarray, ends: np.ndarray, fields: Sequence[Field]) -> Decoded:
    # Every field is a 9-byte tag + double, so a message is a whole number of 9-byte records and the
    # tags sit at fixed offsets: no cursor loop needed.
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
    if m and np.bincount(owner * n_fields + slot, minlength=m * n_fields).max(initial=0) > 1:
        raise Unsupported("a field appears twice in one message")
    out = np.zeros((n_fields, m))
    out[slot, owner] = buffer.doubles(tag_at + 1)
    return Decoded({f.number: out[i] for i, f in enumerate(fields)}, {}, {})


def _decode_general(buffer: Buffer, starts: np.ndarray, ends: np.ndarray, fields: Sequence[Field]) -> Decoded:
    m = len(starts)
    table = _slot_table(fields)
    kinds = np.array([f.kind for f in fields], dtype=np.int64)
    singular_bit = np.array([0 if f.repeated else 1 << i for i, f in enumerate(fields)], dtype=np.int64)
    varint_limit = np.array([f.max_varint_bytes if f.kind is Kind.VARINT else 5 for f in fields])
    shifts = 7 * np.arange(9, dtype=np.int64)
    windows = buffer.windows(_VARINT_WINDOW)
    data = buffer.data
    seen = np.zeros(m, dtype=np.int64)
    found: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []  # owner, slot, payload pos, value
    cursor = np.asarray(starts, dtype=np.int64).copy()
    active = np.flatnonzero(cursor < ends)
    while active.size:
        pos = cursor[active]
        slot = table[data[pos]]
        if (slot < 0).any():
            raise Unsupported("unknown field, wire type or multi-byte tag")
        bit = singular_bit[slot]
        if (seen[active] & bit).any():
            raise Unsupported("a singular field appears twice in one message")
        seen[active] |= bit
        kind = kinds[slot]
        # A varint follows every non-fixed64 tag: the value itself, or the payload's length.
        win = windows[pos + 1]
        stop = win < 0x80
        nbytes = np.where(stop.any(axis=1), stop.argmax(axis=1) + 1, _VARINT_WINDOW + 1)
        varint = kind != Kind.FIXED64
        if (nbytes[varint] > varint_limit[slot[varint]]).any():
            raise Unsupported("varint longer than this field allows")
        keep = np.arange(9) < nbytes[:, None]
        value = (((win[:, :9] & 0x7F).astype(np.int64) << shifts) * keep).sum(axis=1)
        payload = np.where(kind == Kind.LEN, pos + 1 + nbytes, pos + 1)
        step_end = np.where(kind == Kind.FIXED64, pos + 9,
                            np.where(kind == Kind.LEN, payload + value, pos + 1 + nbytes))
        if (step_end > ends[active]).any():
            raise Unsupported("a field runs past the end of its message")
        found.append((active, slot, payload, value))
        cursor[active] = step_end
        active = active[step_end < ends[active]]
    return _assemble(buffer, m, fields, found)


def _assemble(
    buffer: Buffer, m: int, fields: Sequence[Field],
    found: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
) -> Decoded:
    if found:
        owner, slot, payload, value = (np.concatenate(parts) for parts in zip(*found, strict=True))
        # Steps are recorded one field position at a time; a stable sort by owner restores each message's
        # wire order, which is the order of a repeated field's elements.
        order = np.argsort(owner, kind="stable")
        owner, slot, payload, value = owner[order], slot[order], payload[order], value[order]
    else:
        owner = slot = payload = value = np.zeros(0, dtype=np.int64)
    fixed64, varint, spans = {}, {}, {}
    for i, f in enumerate(fields):
        mine = slot == i
        if f.kind is Kind.FIXED64:
            column = np.zeros(m)
            column[owner[mine]] = buffer.doubles(payload[mine])
            fixed64[f.number] = column
        elif f.kind is Kind.VARINT:
            column = np.zeros(m, dtype=np.int64)
            column[owner[mine]] = value[mine]
            varint[f.number] = column
        else:
            spans[f.number] = Spans(owner[mine], payload[mine], payload[mine] + value[mine])
    return Decoded(fixed64, varint, spans)
