"""The hostile input corpus: drive logs and maps built to break the reader, each with what its
rejection must say. Generated, never hand-edited: `python -m tests.corpus.generate OUT_DIR` writes
them and `corpus.json` (tests/corpus/test_corpus.py generates them into a temporary directory).

MCAP files are put together record by record here (docs/log-format.md, the MCAP spec), so a file can
lie where no writer would: in a record length, a chunk's sizes, its compressed payload.
"""

from __future__ import annotations

import gzip
import io
import json
import struct
import sys
import zlib
from collections.abc import Callable
from pathlib import Path

import zstandard

from tests.core.logs.protowire import tag, varint

MAGIC = b"\x89MCAP0\r\n"
T0 = 1_700_000_000_000_000_000
OBSTACLES = "/perception/obstacles"
MiB = 1 << 20


def _string(text: str) -> bytes:
    data = text.encode()
    return struct.pack("<I", len(data)) + data


def _record(opcode: int, body: bytes) -> bytes:
    return bytes([opcode]) + struct.pack("<Q", len(body)) + body


def _schema_and_channel() -> bytes:
    schema = _record(0x03, struct.pack("<H", 1) + _string("fleetcast.log.PerceptionFrame") + _string("jsonschema")
                     + struct.pack("<I", 2) + b"{}")
    channel = _record(0x04, struct.pack("<HH", 1, 1) + _string(OBSTACLES) + _string("json") + struct.pack("<I", 0))
    return schema + channel


def _message(k: int, data: bytes) -> bytes:
    t = T0 + k * 100_000_000
    return _record(0x05, struct.pack("<HIQQ", 1, k, t, t) + data)


def _pb_channel() -> bytes:
    """A protobuf channel of PerceptionFrame, with the product's own FileDescriptorSet as its schema."""
    from core.logs.schemas import descriptor_set_bytes

    fds = descriptor_set_bytes()
    schema = _record(0x03, struct.pack("<H", 1) + _string("fleetcast.log.PerceptionFrame") + _string("protobuf")
                     + struct.pack("<I", len(fds)) + fds)
    channel = _record(0x04, struct.pack("<HH", 1, 1) + _string(OBSTACLES) + _string("protobuf") + struct.pack("<I", 0))
    return schema + channel


def _pb_log(*payloads: bytes) -> bytes:
    return _mcap(_pb_channel() + b"".join(_message(k, p) for k, p in enumerate(payloads)))


# Hostile protobuf payloads of a PerceptionFrame (core/logs/schemas/fleetcast_log.proto).
PB_WRONG_WIRE_TYPE = tag(1, 2) + varint(3) + b"abc"  # timestamp_ns (a varint) sent as bytes
PB_OVERLONG_VARINT = tag(1, 0) + b"\xff" * 11 + b"\x01"  # a varint of 12 bytes; 10 is the most there is
PB_PACKED_LIES = tag(5, 2) + varint(1_000_000) + struct.pack("<2d", 1.0, 2.0)  # packed x: 16 of 1 MB
PB_DEEP_GROUPS = tag(999, 3) * 200_000  # unknown field 999 opening 200,000 nested groups


def _mcap(body: bytes) -> bytes:
    header = _record(0x01, _string("") + _string("fleetcast hostile corpus"))
    data = MAGIC + header + body
    data_end = _record(0x0F, struct.pack("<I", zlib.crc32(data)))
    return data + data_end + _record(0x02, struct.pack("<QQI", 0, 0, 0)) + MAGIC


def _frames(docs: list[dict]) -> bytes:
    return _mcap(_schema_and_channel() + b"".join(_message(k, json.dumps(d).encode()) for k, d in enumerate(docs)))


def _obstacle(track_id: str = "car-1", x: float = 0.0, **changes: object) -> dict:
    doc = {"track_id": track_id, "type": "vehicle", "x": x, "y": 0.0, "heading": 0.0, "vx": 10.0, "vy": 0.0,
           "length": 4.5, "width": 1.8}
    return {**doc, **changes}


def _frame(k: int, obstacles: list[dict] | None = None) -> dict:
    return {"timestamp_ns": T0 + k * 100_000_000, "obstacles": obstacles if obstacles is not None else
            [_obstacle(x=float(k))]}


def _valid() -> bytes:
    return _frames([_frame(k) for k in range(30)])


def _chunk(inner: bytes, compression: str, payload: bytes, claimed_size: int) -> bytes:
    body = (struct.pack("<QQQI", T0, T0, claimed_size, zlib.crc32(inner)) + _string(compression)
            + struct.pack("<Q", len(payload)) + payload)
    return _mcap(_record(0x06, body))


def _zeros_zstd(n: int, content_size: bool) -> bytes:
    """n zero bytes, zstd-compressed in pieces (never held whole): about 1/30000 of n."""
    out = io.BytesIO()
    compressor = zstandard.ZstdCompressor(level=3, write_content_size=content_size)
    with compressor.stream_writer(out, size=n if content_size else -1, closefd=False) as writer:
        block = bytes(MiB)
        for _ in range(n // MiB):
            writer.write(block)
    return out.getvalue()


def _zeros_lz4(n: int) -> bytes:
    """n zero bytes as an lz4 frame, compressed in pieces: about 1/250 of n."""
    import lz4.frame

    compressor = lz4.frame.LZ4FrameCompressor()
    parts, block = [compressor.begin()], bytes(MiB)
    parts += [compressor.compress(block) for _ in range(n // MiB)]
    return b"".join([*parts, compressor.flush()])


def _nested_json(depth: int) -> bytes:
    return b'{"timestamp_ns": 1, "obstacles": ' + b"[" * depth + b"]" * depth + b"}"


def _million_obstacles() -> bytes:
    # Compact rows, so the message is about 60 MB: over the message limit before it is ever parsed.
    row = b'{"track_id":"c","type":"vehicle","x":0,"y":0,"heading":0,"vx":0,"vy":0,"length":4,"width":2},'
    body = b'{"timestamp_ns":%d,"obstacles":[' % T0 + row * 999_999 + row[:-1] + b"]}"
    return _mcap(_schema_and_channel() + _message(0, body))


def _flip_crc(data: bytes) -> bytes:
    """A valid file with one byte of a message changed: the data section's CRC no longer matches."""
    at = data.index(b'"x": 3.0') + 6
    return data[:at] + b"7" + data[at + 1:]


def _huge_record_length(data: bytes) -> bytes:
    """The first record after the header says it is 1 TiB long."""
    at = len(MAGIC) + 1 + 8 + struct.unpack_from("<Q", data, len(MAGIC) + 1)[0]  # after the header record
    return data[:at + 1] + struct.pack("<Q", 1 << 40) + data[at + 9:]


def _map(lanes: list[dict]) -> bytes:
    return json.dumps({"format_version": 1, "lanes": lanes}).encode()


def _lane(lane_id: str, x0: float, **links: list[str]) -> dict:
    return {"id": lane_id, "centerline": [[x0, 0.0], [x0 + 50.0, 0.0]], "width_m": 3.5, **links}


def element_bomb() -> bytes:
    """The map bomb: 39 KB of gzip that expands to 40 MiB of empty elements under <commonRoad>, about ten
    million elements, which as an ElementTree took the API gigabytes."""
    return gzip.compress(b"<commonRoad>" + b"<a/>" * (10 * MiB) + b"</commonRoad>", 9)


LAUGHS = b"""<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
<!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
<!ENTITY lol4 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">
<!ENTITY lol5 "&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;">
<!ENTITY lol6 "&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;">
<!ENTITY lol7 "&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;">
<!ENTITY lol8 "&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;">
<!ENTITY lol9 "&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;">]>
"""


def osm_entity_expansion() -> bytes:
    """Billion laughs in a Lanelet2 file: a tag value that expands to 10^9 characters."""
    return LAUGHS + b"<osm><node id='1' lat='0' lon='0'><tag k='name' v='&lol9;'/></node></osm>"


def commonroad_external_entity() -> bytes:
    """A CommonRoad file whose entity reads a local file (XXE)."""
    return (b'<?xml version="1.0"?><!DOCTYPE commonRoad [<!ENTITY leak SYSTEM "file:///etc/passwd">]>'
            b"<commonRoad><location><name>&leak;</name></location></commonRoad>")


def osm_huge_attribute() -> bytes:
    """One tag value of 64 MiB in a Lanelet2 file."""
    return b"<osm><node id='1' lat='0' lon='0'><tag k='name' v='" + b"x" * (64 * MiB) + b"'/></node></osm>"


def osm_missing_ways() -> bytes:
    """Every lanelet's bounds are ways that are not in the file."""
    rel = ("<relation id='{i}'><member type='way' ref='{l}' role='left'/><member type='way' ref='{r}' role='right'/>"
           "<tag k='type' v='lanelet'/><tag k='subtype' v='road'/></relation>")
    body = "".join(rel.format(i=100 + i, l=900 + 2 * i, r=901 + 2 * i) for i in range(3))
    return f"<osm><node id='1' lat='0' lon='0'/>{body}</osm>".encode()


def osm_node_flood(nodes: int = 2_100_000) -> bytes:
    """A Lanelet2 file of nothing but nodes, past the element limit: 2.1 million of them in 60 MB."""
    return b"<osm>" + b"<node id='1' lat='0' lon='0'/>" * nodes + b"</osm>"


def corpus() -> list[tuple[str, str, Callable[[], bytes], str]]:
    """(name, kind "log" or "map", a builder of its bytes, a phrase its rejection must contain)."""
    unicode_ids = [_frame(0, [_obstacle("car\u0000one")]), *[_frame(k) for k in range(1, 5)]]
    return [
        ("truncated.mcap", "log", lambda: _valid()[: len(_valid()) * 6 // 10], "truncated"),
        ("flipped-byte.mcap", "log", lambda: _flip_crc(_valid()), "crc"),
        ("record-length-1tib.mcap", "log", lambda: _huge_record_length(_valid()), "max_record_bytes"),
        ("zstd-bomb-claims-2gib.mcap", "log", lambda: _chunk(b"", "zstd", _zeros_zstd(64 * MiB, True), 2 << 30),
         "max_record_bytes"),
        ("zstd-bomb-lies-about-its-size.mcap", "log",
         lambda: _chunk(b"", "zstd", _zeros_zstd(1 << 30, False), 4096), "decompresses to more"),
        ("zstd-bomb-header-says-1gib.mcap", "log",
         lambda: _chunk(b"", "zstd", _zeros_zstd(1 << 30, True), 4096), "decompresses to more"),
        ("lz4-bomb-lies-about-its-size.mcap", "log", lambda: _chunk(b"", "lz4", _zeros_lz4(512 * MiB), 4096),
         "decompresses to more"),
        ("deeply-nested-json.mcap", "log",
         lambda: _mcap(_schema_and_channel() + _message(0, _nested_json(200_000))), "not valid JSON"),
        ("json-message-20mb.mcap", "log",
         lambda: _mcap(_schema_and_channel() + _message(0, b" " * (20 * MiB) + b"{}")), "max_message_bytes"),
        ("nan-position.mcap", "log", lambda: _frames([_frame(0, [_obstacle(x=float("nan"))])]), "finite"),
        ("infinite-speed.mcap", "log", lambda: _frames([_frame(0, [_obstacle(vx=float("inf"))])]), "finite"),
        ("million-obstacles.mcap", "log", _million_obstacles, "max_message_bytes"),
        ("time-backwards.mcap", "log", lambda: _frames([_frame(5), _frame(4)]), "increasing"),
        ("nul-in-track-id.mcap", "log", lambda: _frames(unicode_ids), "printable"),
        ("not-mcap-path-traversal-name.mcap", "log", lambda: b"../../../../etc/passwd\n" * 8, "not an MCAP file"),
        ("pb-wrong-wire-type.mcap", "log", lambda: _pb_log(PB_WRONG_WIRE_TYPE), "wire type 2"),
        ("pb-overlong-varint.mcap", "log", lambda: _pb_log(PB_OVERLONG_VARINT), "wire format was corrupt"),
        ("pb-packed-field-lies-about-its-length.mcap", "log", lambda: _pb_log(PB_PACKED_LIES),
         "wire format was corrupt"),
        ("pb-deep-nesting.mcap", "log", lambda: _pb_log(PB_DEEP_GROUPS), "wire format was corrupt"),
        ("map-dangling-successor.json", "map", lambda: _map([_lane("a", 0, successors=["nowhere"])]),
         "unknown lane"),
        ("map-self-loop.json", "map", lambda: _map([_lane("a", 0, successors=["a"], predecessors=["a"])]),
         "its own successor"),
        ("map-deeply-nested.json", "map", lambda: b"[" * 200_000 + b"]" * 200_000, "nested too deeply"),
        ("map-nan-coordinates.json", "map",
         lambda: _map([{"id": "a", "centerline": [[0, 0], [float("nan"), 0]], "width_m": 3.5}]), "non-finite"),
        ("map-element-bomb.xml.gz", "map", element_bomb, "more XML elements than the limit"),
        ("map-osm-node-flood.osm", "map", osm_node_flood, "more XML elements than the limit"),
        ("map-osm-entity-expansion.osm", "map", osm_entity_expansion, "not well-formed XML"),
        ("map-commonroad-external-entity.xml", "map", commonroad_external_entity, "not well-formed XML"),
        ("map-osm-huge-attribute.osm", "map", osm_huge_attribute, "no lanes"),
        ("map-osm-lanelets-of-missing-ways.osm", "map", osm_missing_ways, "no lanes"),
        ("map-centerline-100k-points.json", "map",
         lambda: _map([{"id": "a", "centerline": [[float(i), 0.0] for i in range(100_000)], "width_m": 3.5}]),
         "more points than the limit"),
    ]


def unicode_log() -> bytes:
    """Not hostile: ids in other scripts and emoji are ids like any other, and must be accepted."""
    return _frames([_frame(k, [_obstacle("车辆-७-🚗", x=float(k)), _obstacle("Ωmega", x=float(k) + 20)])
                    for k in range(20)])


def write(out: Path) -> list[dict]:
    out.mkdir(parents=True, exist_ok=True)
    index = []
    for name, kind, build, needle in corpus():
        data = build()
        (out / name).write_bytes(data)
        index.append({"name": name, "kind": kind, "bytes": len(data), "needle": needle})
    (out / "corpus.json").write_text(json.dumps(index, indent=2))
    return index


if __name__ == "__main__":
    for row in write(Path(sys.argv[1] if len(sys.argv) > 1 else "corpus")):
        print(f"{row['name']:44} {row['kind']:4} {row['bytes']:>10,} bytes")
