"""A protobuf wire-format encoder small enough to trust by reading, for hand-made messages that no
protobuf library would write (fields out of order, twice, overlong varints, cut short)."""

from __future__ import annotations

import struct


def varint(n: int) -> bytes:
    n &= (1 << 64) - 1
    out = bytearray()
    while True:
        byte, n = n & 0x7F, n >> 7
        out.append(byte | (0x80 if n else 0))
        if not n:
            return bytes(out)


def tag(number: int, wire_type: int) -> bytes:
    return varint(number << 3 | wire_type)


def f64(number: int, value: float) -> bytes:
    return tag(number, 1) + struct.pack("<d", value)


def nested(number: int, payload: bytes) -> bytes:
    return tag(number, 2) + varint(len(payload)) + payload


def packed_f64(number: int, values: list[float]) -> bytes:
    return nested(number, b"".join(struct.pack("<d", v) for v in values))
