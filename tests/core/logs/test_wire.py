"""The vectorised wire decoder reads what upb reads, and refuses what lies outside its subset."""

import math
import struct

import numpy as np
import pytest

from core.logs.columnar.wire import Buffer, Field, Kind, Unsupported, decode
from core.logs.schemas import MessageKind, message_class
from tests.core.logs.protowire import f64, nested, tag, varint

POSE = [Field(1, Kind.VARINT), *(Field(n, Kind.FIXED64) for n in range(2, 7))]
POINT = [Field(n, Kind.FIXED64) for n in range(1, 6)]
PLAN = [Field(1, Kind.VARINT), Field(2, Kind.LEN, repeated=True)]


def _decode(messages, fields):
    buffer = Buffer(messages)
    return buffer, decode(buffer, buffer.starts, buffer.ends, fields)


def test_poses_match_upb_including_defaults_order_and_odd_doubles():
    Pose = message_class(MessageKind.POSE)
    tiny = struct.unpack("<d", b"\x01" + bytes(7))[0]  # a subnormal: compared bit for bit below
    messages = [
        Pose(timestamp_ns=2**62 + 3, x=1.5, y=-2.25, heading=0.0, vx=tiny, vy=-0.0).SerializeToString(),
        b"",  # every field at its default
        f64(6, 1e300) + f64(2, -1e-300) + tag(1, 0) + varint(7),  # reversed field order
        tag(1, 0) + b"\x85\x80\x80\x00" + f64(3, 0.0),  # an overlong varint and an explicit zero
    ]
    _, out = _decode(messages, POSE)
    for i, data in enumerate(messages):
        ref = Pose.FromString(data)
        assert out.varint[1][i] == ref.timestamp_ns
        for number, name in zip(range(2, 7), ("x", "y", "heading", "vx", "vy"), strict=True):
            assert struct.pack("<d", out.fixed64[number][i]) == struct.pack("<d", getattr(ref, name)), (i, name)


def test_plans_spans_and_points_match_upb():
    Plan = message_class(MessageKind.PLAN)
    plan = Plan(timestamp_ns=10)
    for i in range(200):  # 200 points make the outer message's lengths span two varint bytes
        plan.points.add(relative_time_s=0.1 * i, x=i if i % 3 else 0.0, y=-i, heading=0.0, speed=2.0)
    messages = [plan.SerializeToString(), Plan(timestamp_ns=11).SerializeToString()]
    buffer, outer = _decode(messages, PLAN)
    spans = outer.spans[2]
    assert list(outer.varint[1]) == [10, 11] and list(np.bincount(spans.owner, minlength=2)) == [200, 0]
    points = decode(buffer, spans.start, spans.end, POINT)
    got = np.stack([points.fixed64[n] for n in range(1, 6)], axis=1)
    want = np.array([(p.relative_time_s, p.x, p.y, p.heading, p.speed) for p in plan.points])
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize(
    ("data", "fields"),
    [
        (f64(2, 1.0) + f64(2, 2.0), POSE),  # a singular field twice (upb: last wins)
        (f64(2, 1.0) + f64(2, 2.0), POINT[:2]),  # same, on the fixed-offset path
        (tag(7, 0) + varint(1), POSE),  # unknown field
        (tag(2, 0) + varint(1), POSE),  # known number, wrong wire type
        (tag(1, 0) + varint(-1), POSE),  # negative int64: a 10-byte varint
        (tag(1, 0) + b"\x80" * 9 + b"\x01", POSE),  # longer than 9 bytes
        (f64(2, 1.0)[:-1], POSE),  # double cut short
        (f64(2, 1.0)[:-1], POINT),
        (tag(2, 2) + varint(5) + b"abc", PLAN),  # payload runs past the message
        (tag(2, 2) + b"\x80\x80\x80\x80\x80\x01", PLAN),  # length varint over 5 bytes
        (b"\x88\x01" + varint(1), POSE),  # field 17: a two-byte tag
        (tag(1, 5) + b"\x00" * 4, POSE),  # fixed32 wire type
    ],
)
def test_outside_the_subset_is_unsupported(data, fields):
    valid = nested(2, f64(1, 0.5)) if fields is PLAN else f64(2, 0.5)
    _decode([valid, valid], fields)  # the neighbour alone decodes
    with pytest.raises(Unsupported):
        _decode([valid, data], fields)


def test_text_must_be_utf8():
    buffer, out = _decode([nested(1, "größe".encode()), nested(1, b"\xed\xa0\x80")],  # the second: a surrogate
                          [Field(1, Kind.LEN)])
    spans = out.spans[1]
    assert buffer.text(type(spans)(spans.owner[:1], spans.start[:1], spans.end[:1]))[0] == ["größe"]
    with pytest.raises(Unsupported):
        buffer.text(spans)


@pytest.mark.parametrize(
    "texts",
    [
        # Shared prefixes, lengths either side of the 8-byte words, NUL bytes at the end (which a numpy
        # bytes dtype would strip), and the longest string last so its words reach the buffer's end.
        [b"a", b"a\x00", b"", b"veh-12345678", b"veh-1234567", b"veh-12345678", b"a", b"\x00",
         b"x" * 23, "δ-7".encode(), b"x" * 24, b"x" * 23, b"z" * 40],
        # All within 7 bytes: length and content packed into one word.
        [b"a", b"a\x00", b"\x00", b"\x00\x00", b"1234567", b"123456", b"1234567", b"a", "δ".encode()],
    ],
    ids=["long", "short"],
)
def test_text_codes_are_equal_exactly_for_equal_strings(texts):
    buffer, out = _decode([nested(1, t) for t in texts], [Field(1, Kind.LEN)])
    spans = out.spans[1]
    strings, codes = buffer.text(spans)
    assert strings == [t.decode() for t in texts]
    pairs = list(zip(strings, codes.tolist(), strict=True))
    for s1, c1 in pairs:
        for s2, c2 in pairs:
            assert (s1 == s2) == (c1 == c2), (s1, s2)


def test_no_messages_and_empty_messages():
    _, out = _decode([], POSE)
    assert out.varint[1].shape == (0,) and out.fixed64[2].shape == (0,)
    _, out = _decode([b"", b""], PLAN)
    assert list(out.varint[1]) == [0, 0] and out.spans[2].owner.size == 0
    assert math.copysign(1.0, _decode([b""], POINT)[1].fixed64[1][0]) == 1.0  # default +0.0


def test_fields_the_decoder_cannot_take_are_a_programming_error():
    with pytest.raises(ValueError):
        _decode([b""], [Field(16, Kind.FIXED64)])
    with pytest.raises(ValueError):
        _decode([b""], [Field(1, Kind.FIXED64, repeated=True)])
