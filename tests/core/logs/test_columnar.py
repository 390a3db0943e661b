"""The fast pass (core.logs.columnar) only ever accepts what the reference pass accepts, and then with the
same result, down to the repr (so 1 vs 1.0, -0.0 vs 0.0 and str vs ObstacleType all count). Checked on
valid logs and on hundreds of broken variants of one, JSON and protobuf."""

from __future__ import annotations

import copy
import json
import math
import random
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from core.errors import LogRejected
from core.logs.columnar import Undecided, from_protobuf
from core.logs.columnar.reading import read_columnar
from core.logs.columnar.store import LazyFrame, LazyPlan
from core.logs.contract import DriveLog
from core.logs.reader import read_log, read_reference
from core.logs.schemas import MessageKind, descriptor_set_bytes, message_class
from core.logs.validate import DEFAULT_TOPICS, LogLimits
from core.logs.writer import write_log
from core.sim import simulate
from tests.core.logs.protowire import f64, nested, packed_f64, tag, varint
from tests.core.logs.raw_mcap import T0_NS, RawChannel, schema_file, write_raw
from tests.core.logs.samples import sample_log

DELETE = object()
LIMITS = LogLimits(max_obstacles_per_frame=3)  # so that one more obstacle breaks a limit


def fast_or_none(path: Path, limits: LogLimits = LIMITS) -> DriveLog | None:
    with open(path, "rb") as stream:
        try:
            return read_columnar(stream, str(path), DEFAULT_TOPICS, limits)
        except (Undecided, LogRejected):
            return None


def reference_or_error(path: Path, limits: LogLimits = LIMITS) -> DriveLog | LogRejected:
    try:
        return read_reference(path, limits=limits)
    except LogRejected as exc:
        return exc


def check_agreement(path: Path, limits: LogLimits = LIMITS) -> tuple[DriveLog | None, Any]:
    """The invariant: fast accepts => reference accepts, identically; and read_log answers as the
    reference does, with the same reason when it rejects."""
    fast, reference = fast_or_none(path, limits), reference_or_error(path, limits)
    if fast is not None:
        assert not isinstance(reference, LogRejected), f"fast pass accepted a log the reference rejects: {reference}"
        assert fast == reference and reference == fast
        assert repr(fast) == repr(reference)
    try:
        answer: Any = read_log(path, limits=limits)
    except LogRejected as exc:
        answer = exc
    if isinstance(reference, LogRejected):
        assert isinstance(answer, LogRejected) and answer.to_dict() == reference.to_dict()
    else:
        assert answer == reference and repr(answer) == repr(reference)
    return fast, reference


@pytest.mark.parametrize(("encoding", "revision"), [("json", 2), ("protobuf", 2), ("protobuf", 1)],
                         ids=["json", "protobuf", "protobuf-revision-1"])
def test_valid_logs_take_the_fast_pass_with_the_reference_result(tmp_path, encoding, revision):
    for name, log in {"sample": sample_log(), "sim": simulate(3, duration_s=8.0)}.items():
        path = tmp_path / f"{name}.mcap"
        write_log(path, log, encoding=encoding, protobuf_revision=revision)
        fast, reference = check_agreement(path, LogLimits())
        assert fast is not None, "a valid log written by write_log should not need the reference pass"
        assert isinstance(fast.frames[0], LazyFrame) and isinstance(fast.plans[0], LazyPlan)
        assert fast == log


# --- JSON: every rule of the schema and the contract, broken one at a time -------------------------

def _json_log() -> dict[str, list[Any]]:
    frames = []
    for k in range(4):
        frames.append({"timestamp_ns": T0_NS + k * 100_000_000, "obstacles": [
            {"track_id": "car-1", "type": "vehicle", "x": 1.5 + k, "y": 2, "heading": 0.25, "vx": 5.0,
             "vy": 0, "length": 4.5, "width": 1.8,
             "polygon": [{"x": 0.5, "y": 0}, {"x": 2, "y": 0}, {"x": 2, "y": 1.5}]},
            {"track_id": "ped-2", "type": "pedestrian", "x": -3.0, "y": 0.1 * k, "heading": 1.5, "vx": 0.0,
             "vy": 1.0, "length": 0.5, "width": 0.5, "polygon": None, "extra": "ignored"},
            {"track_id": "u", "type": "unknown", "x": 7, "y": 8, "heading": 0, "vx": 0, "vy": 0,
             "length": 0, "width": 0, "polygon": []},
        ]})
    poses = [{"timestamp_ns": T0_NS + k * 50_000_000, "x": 0.5 * k, "y": 0, "heading": 0.0, "vx": 10,
              "vy": 0.0} for k in range(4)]
    plans = [{"timestamp_ns": T0_NS + k * 100_000_000, "points": [
        {"relative_time_s": 0.5 * (i + 1), "x": 5.0 * i, "y": 0, "heading": 0.0, "speed": 10.0} for i in range(3)
    ]} for k in range(3)]
    return {"frames": frames, "poses": poses, "plans": plans, "metadata": [{"road_test_id": "rt-1"}]}


_CHANNELS = {
    "frames": ("/perception/obstacles", "fleetcast.log.PerceptionFrame", "perception_frame.schema.json"),
    "poses": ("/localization/pose", "fleetcast.log.EgoPose", "ego_pose.schema.json"),
    "plans": ("/planning/trajectory", "fleetcast.log.PlannedTrajectory", "planned_trajectory.schema.json"),
    "metadata": ("/metadata", "fleetcast.log.LogMetadata", "log_metadata.schema.json"),
}


def _write_json(path: Path, docs: dict[str, list[Any]], raw: dict[str, dict[int, bytes]] | None = None) -> Path:
    channels = []
    for name, (topic, schema_name, schema) in _CHANNELS.items():
        messages = [json.dumps(d).encode() for d in docs[name]]
        for index, data in (raw or {}).get(name, {}).items():
            messages[index] = data
        channels.append(RawChannel(topic, messages, schema_name=schema_name, schema_data=schema_file(schema)))
    return write_raw(path, channels)


def _set(doc: Any, path: tuple[Any, ...], value: Any) -> None:
    for key in path[:-1]:
        doc = doc[key]
    if value is DELETE:
        del doc[path[-1]]
    else:
        doc[path[-1]] = value


_VALUES = [DELETE, None, True, False, "1.5", "", "car", "vehicle", [], {}, math.nan, math.inf, -math.inf,
           -1.0, -0.0, 0, 7, 2.5, 10**400, 2**70, 2**63, 2**63 - 1, -(2**63), 1.0,
           [{"x": 0, "y": 0}] * 2, [{"x": 0, "y": 0}] * 3, [{"x": 0}] * 3, [{"x": "0", "y": 0}] * 3]

_PATHS = [
    ("frames", 2, "timestamp_ns"), ("frames", 2, "obstacles"), ("frames", 2, "obstacles", 1),
    ("frames", 2, "obstacles", 1, "track_id"), ("frames", 2, "obstacles", 1, "type"),
    ("frames", 2, "obstacles", 1, "x"), ("frames", 2, "obstacles", 1, "heading"),
    ("frames", 2, "obstacles", 1, "length"), ("frames", 2, "obstacles", 2, "width"),
    ("frames", 2, "obstacles", 0, "polygon"), ("frames", 2, "obstacles", 1, "polygon"),
    ("frames", 2, "obstacles", 0, "polygon", 1, "y"), ("frames", 2, "obstacles", 0, "polygon", 2),
    ("poses", 1, "timestamp_ns"), ("poses", 1, "vx"), ("poses", 3, "heading"),
    ("plans", 1, "timestamp_ns"), ("plans", 1, "points"), ("plans", 1, "points", 1, "relative_time_s"),
    ("plans", 2, "points", 0, "speed"), ("plans", 2, "points", 2),
    ("metadata", 0, "road_test_id"),
]


def test_json_broken_one_rule_at_a_time(tmp_path):
    accepted = rejected = 0
    for n, (channel, index, *path) in enumerate(_PATHS):
        for value in _VALUES:
            docs = _json_log()
            _set(docs[channel][index], tuple(path), value if value is DELETE else copy.deepcopy(value))
            fast, reference = check_agreement(_write_json(tmp_path / f"{n}.mcap", docs))
            accepted += fast is not None
            rejected += isinstance(reference, LogRejected)
    # Both outcomes occur often, so the invariant was exercised both ways.
    assert accepted > 50 and rejected > 300


@pytest.mark.parametrize(
    "change",
    [
        lambda d: d["frames"][2].update(timestamp_ns=d["frames"][1]["timestamp_ns"]),  # not increasing
        lambda d: d["frames"][3]["obstacles"].append(dict(d["frames"][3]["obstacles"][0], track_id="x")),
        lambda d: d["frames"][1]["obstacles"][1].update(track_id="car-1"),  # repeated in the frame
        lambda d: d["plans"][0]["points"][2].update(relative_time_s=1.0),  # equal to the previous point
        lambda d: d["poses"].reverse(),
        lambda d: d["metadata"].append({"road_test_id": "second"}),
        lambda d: d["frames"].clear(),
    ],
    ids=["frame-time", "limit", "repeated-id", "plan-time", "pose-order", "second-metadata", "no-frames"],
)
def test_json_rules_across_messages(tmp_path, change):
    docs = _json_log()
    change(docs)
    fast, reference = check_agreement(_write_json(tmp_path / "t.mcap", docs))
    assert fast is None and isinstance(reference, LogRejected)


@pytest.mark.parametrize("data", [b"{", b"[]", b'"frame"', b"5", b"NaN", b"[" * 100_000])
def test_json_messages_that_are_not_objects(tmp_path, data):
    fast, reference = check_agreement(_write_json(tmp_path / "t.mcap", _json_log(), {"frames": {1: data}}))
    assert fast is None and isinstance(reference, LogRejected)


# --- protobuf: hand-encoded variants and random damage ----------------------------------------------

def obstacle_bytes(track_id: bytes = b"car-1", type_number: int = 1, x: float = 1.5, *, extra: bytes = b"",
                   order: list[int] | None = None) -> bytes:
    parts = {1: nested(1, track_id), 2: tag(2, 0) + varint(type_number), 3: f64(3, x), 4: f64(4, -2.0),
             5: f64(5, 0.5), 8: f64(8, 4.5), 9: f64(9, 1.8)}
    return b"".join(parts[k] for k in (order or list(parts))) + extra


def frame_bytes(k: int, obstacles: list[bytes]) -> bytes:
    return tag(1, 0) + varint(T0_NS + k * 100_000_000) + b"".join(nested(2, o) for o in obstacles)


def _write_protobuf(path: Path, frames: list[bytes]) -> Path:
    channel = RawChannel("/perception/obstacles", frames, message_encoding="protobuf",
                         schema_encoding="protobuf", schema_data=descriptor_set_bytes())
    return write_raw(path, [channel])


def _frames_with(obstacle: bytes) -> list[bytes]:
    return [frame_bytes(k, [obstacle_bytes(b"a", x=k), obstacle] if k == 1 else [obstacle_bytes(b"a", x=k)])
            for k in range(3)]


@pytest.mark.parametrize(
    ("obstacle", "fast_accepts", "valid"),
    [
        (obstacle_bytes(order=[9, 3, 1, 8, 2, 5, 4]), True, True),  # any field order is protobuf
        (obstacle_bytes(x=0.0), True, True),  # an explicit zero reads as the default
        (obstacle_bytes(x=-0.0), True, True),
        (obstacle_bytes(track_id="é" .encode() * 100), True, True),  # two-byte length varint
        (obstacle_bytes().replace(tag(2, 0) + b"\x01", tag(2, 0) + b"\x81\x80\x00"), True, True),  # overlong 1
        (obstacle_bytes(extra=f64(3, 9.0)), True, True),  # repeated singular: upb keeps the last
        (obstacle_bytes(extra=tag(15, 0) + varint(3)), True, True),  # unknown field: upb keeps it aside
        (obstacle_bytes(extra=nested(10, f64(1, 1.0) + f64(2, 2.0)) * 3), True, True),  # polygon
        (obstacle_bytes(extra=nested(10, f64(1, 1.0)) * 2), False, False),  # polygon of 2 points
        (obstacle_bytes(extra=nested(10, f64(1, math.nan) + f64(2, 2.0)) * 3), False, False),
        (obstacle_bytes(type_number=0), False, False),
        (obstacle_bytes(type_number=7), False, False),
        (obstacle_bytes(type_number=2**32 + 1), True, True),  # upb truncates to int32: 1, a vehicle
        (obstacle_bytes(track_id=b""), False, False),
        (obstacle_bytes(track_id=b"a"), False, False),  # repeats the frame's other obstacle
        (obstacle_bytes(track_id=b"\xff\xfe"), False, False),  # not UTF-8: upb refuses the message
        (obstacle_bytes(x=math.inf), False, False),
        (obstacle_bytes()[:-3], False, False),  # truncated double
    ],
    ids=["field-order", "explicit-zero", "minus-zero", "long-id", "overlong-varint", "field-twice",
         "unknown-field", "polygon", "polygon-2-points", "polygon-nan", "type-0", "type-7", "type-2^32+1",
         "empty-id", "repeated-id", "bad-utf8", "inf", "truncated"],
)
def test_protobuf_variants(tmp_path, obstacle, fast_accepts, valid):
    fast, reference = check_agreement(_write_protobuf(tmp_path / "t.mcap", _frames_with(obstacle)))
    assert (fast is not None) == fast_accepts
    assert (not isinstance(reference, LogRejected)) == valid


def test_protobuf_negative_and_repeated_timestamps(tmp_path):
    negative = [tag(1, 0) + varint(-5) + nested(2, obstacle_bytes())]
    fast, reference = check_agreement(_write_protobuf(tmp_path / "n.mcap", negative))
    assert fast is None and "outside [0, 2^63-1]" in reference.message
    twice = [frame_bytes(0, [obstacle_bytes()]) + tag(1, 0) + varint(T0_NS - 1)]  # upb keeps the last
    _, reference = check_agreement(_write_protobuf(tmp_path / "t.mcap", twice))
    assert reference.frames[0].timestamp_ns == T0_NS - 1


def test_protobuf_random_damage(tmp_path):
    # Random edits of valid messages: many still parse (a changed double, a changed id), some break
    # the contract, some are not protobuf. Whatever happens, the invariant holds.
    source = tmp_path / "source.mcap"
    write_log(source, sample_log(6), encoding="protobuf")
    messages: dict[str, list[bytes]] = {}
    with open(source, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            messages.setdefault(channel.topic, []).append(message.data)
    del messages["/metadata"]
    rng = random.Random(7)
    accepted = 0
    for trial in range(250):
        topic = rng.choice(sorted(messages))
        damaged = {k: list(v) for k, v in messages.items()}
        index = rng.randrange(len(damaged[topic]))
        damaged[topic][index] = _damage(rng, damaged[topic][index])
        fast, _ = check_agreement(_write_pb_log(tmp_path / f"{trial}.mcap", damaged))
        accepted += fast is not None
    assert accepted > 25


def _damage(rng: random.Random, data: bytes) -> bytes:
    data = bytearray(data)
    at = rng.randrange(len(data))
    how = rng.randrange(4)
    if how == 0:
        data[at] ^= 1 << rng.randrange(8)
    elif how == 1:
        del data[at:at + rng.randint(1, 4)]
    elif how == 2:
        data[at:at] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 3)))
    else:
        data[at] = rng.randrange(256)
    return bytes(data)


def _write_pb_log(path: Path, messages: dict[str, list[bytes]]) -> Path:
    names = {"/perception/obstacles": "fleetcast.log.PerceptionFrame", "/localization/pose": "fleetcast.log.EgoPose",
             "/planning/trajectory": "fleetcast.log.PlannedTrajectory"}
    channels = [RawChannel(topic, data, message_encoding="protobuf", schema_name=names[topic],
                           schema_encoding="protobuf", schema_data=descriptor_set_bytes())
                for topic, data in messages.items()]
    return write_raw(path, channels)


def test_protobuf_schema_other_than_the_canonical_is_read_by_reference(tmp_path):
    # A compatible schema with an extra field: the bulk decoder does not apply, the per-message
    # reference decoder inside the fast pass does, and the log reads the same.
    from google.protobuf.descriptor_pb2 import FieldDescriptorProto, FileDescriptorSet

    fds = FileDescriptorSet.FromString(descriptor_set_bytes())
    obstacle = next(m for m in fds.file[0].message_type if m.name == "Obstacle")
    obstacle.field.add(name="confidence", number=11, type=FieldDescriptorProto.TYPE_DOUBLE,
                       label=FieldDescriptorProto.LABEL_OPTIONAL)
    frames = [frame_bytes(k, [obstacle_bytes(x=k, extra=f64(11, 0.9))]) for k in range(3)]
    channel = RawChannel("/perception/obstacles", frames, message_encoding="protobuf",
                         schema_encoding="protobuf", schema_data=fds.SerializeToString())
    fast, reference = check_agreement(write_raw(tmp_path / "t.mcap", [channel]))
    assert fast is not None and not isinstance(fast.frames[0], LazyFrame)
    assert [f.obstacles[0].x for f in fast.frames] == [0.0, 1.0, 2.0]


def test_protobuf_schema_with_code_generator_options_takes_the_fast_pass(tmp_path):
    from google.protobuf.descriptor_pb2 import FileDescriptorSet

    fds = FileDescriptorSet.FromString(descriptor_set_bytes())
    fds.file[0].options.go_package = "example.com/acme/fleetcastpb"
    frames = [frame_bytes(k, [obstacle_bytes(x=k)]) for k in range(3)]
    channel = RawChannel("/perception/obstacles", frames, message_encoding="protobuf",
                         schema_encoding="protobuf", schema_data=fds.SerializeToString())
    fast, _ = check_agreement(write_raw(tmp_path / "t.mcap", [channel]))
    assert fast is not None and isinstance(fast.frames[0], LazyFrame)


def test_canonical_message_class_round_trips_through_the_hand_encoder():
    # The test encoder above writes what protobuf itself parses: keeps the variants honest.
    parsed = message_class(MessageKind.FRAME).FromString(frame_bytes(0, [obstacle_bytes(order=[9, 3, 1, 8, 2, 5, 4])]))
    assert parsed.timestamp_ns == T0_NS and parsed.obstacles[0].track_id == "car-1"
    assert parsed.obstacles[0].x == 1.5 and parsed.obstacles[0].width == 1.8


# --- protobuf schema revision 2: obstacles and points as columns ------------------------------------

FRAME, PLAN = message_class(MessageKind.FRAME), message_class(MessageKind.PLAN)


def _column_frames() -> list[Any]:
    frames = []
    for k in range(3):
        f = FRAME(timestamp_ns=T0_NS + k * 100_000_000, track_id=["car-1", "ped-2", "u"], type=[1, 2, 4],
                  x=[1.5 + k, -3.0, 7.0], y=[2.0, 0.1 * k, 8.0], heading=[0.25, 1.5, 0.0], vx=[5.0, 0.0, 0.0],
                  vy=[0.0, 1.0, 0.0], length=[4.5, 0.5, 0.0], width=[1.8, 0.5, 0.0], polygon_size=[3, 0, 0],
                  polygon_x=[0.5, 2.0, 2.0], polygon_y=[0.0, 0.0, 1.5])
        frames.append(f)
    return frames


def _column_plans() -> list[Any]:
    return [PLAN(timestamp_ns=T0_NS + k * 100_000_000, relative_time_s=[0.5, 1.0, 1.5], x=[0.0, 5.0, 10.0],
                 y=[0.0, 0.0, 0.5], heading=[0.0, 0.0, 0.1], speed=[10.0, 10.0, 9.5]) for k in range(3)]


def _write_pb_columns(path: Path, frames: list[Any], plans: list[Any] | None = None) -> Path:
    messages = {"/perception/obstacles": [f if isinstance(f, bytes) else f.SerializeToString() for f in frames]}
    if plans is not None:
        messages["/planning/trajectory"] = [p if isinstance(p, bytes) else p.SerializeToString() for p in plans]
    return _write_pb_log(path, messages)


def _to_rows(f: Any) -> None:
    # The same obstacles as Obstacle messages (the form of one message per obstacle) in place of columns.
    for i in range(len(f.track_id)):
        f.obstacles.add(track_id=f.track_id[i], type=f.type[i], x=f.x[i], y=f.y[i], heading=f.heading[i],
                        vx=f.vx[i], vy=f.vy[i], length=f.length[i], width=f.width[i])
    for name in ("track_id", "type", "x", "y", "heading", "vx", "vy", "length", "width", "polygon_size",
                 "polygon_x", "polygon_y"):
        f.ClearField(name)


def _set_item(column: Any, index: int, value: Any) -> None:
    column[index] = value


@pytest.mark.parametrize(
    ("change", "outcome"),
    [
        (lambda f: None, True),
        (lambda f: _set_item(f.x, 1, -0.0), True),
        (lambda f: [f.ClearField(n) for n in ("polygon_size", "polygon_x", "polygon_y")], True),  # no footprints
        (lambda f: (f.polygon_size.__setitem__(1, 3), f.polygon_x.extend([5, 6, 6]), f.polygon_y.extend([0, 0, 1])),
         True),  # a second footprint
        (lambda f: [f.ClearField(n.name) for n, _ in f.ListFields() if n.name != "timestamp_ns"], True),  # empty
        (lambda f: _to_rows(f), "declined"),  # a channel mixing the two forms: valid, left to the reference
        (lambda f: f.x.append(9.0), False),
        (lambda f: f.y.pop(), False),
        (lambda f: f.track_id.append("extra"), False),
        (lambda f: f.obstacles.add(track_id="row", type=1), False),  # both forms in one frame
        (lambda f: _set_item(f.track_id, 1, "car-1"), False),
        (lambda f: _set_item(f.track_id, 2, ""), False),
        (lambda f: _set_item(f.type, 0, 0), False),
        (lambda f: _set_item(f.type, 0, 7), False),
        (lambda f: _set_item(f.x, 1, math.nan), False),
        (lambda f: _set_item(f.vy, 2, -math.inf), False),
        (lambda f: _set_item(f.length, 0, -1.0), False),
        (lambda f: f.ClearField("polygon_size"), False),  # polygon_x/y left without sizes
        (lambda f: f.polygon_size.pop(), False),  # neither empty nor one per obstacle
        (lambda f: (f.polygon_size.__setitem__(0, 2), f.polygon_x.pop(), f.polygon_y.pop()), False),  # 2 points
        (lambda f: f.polygon_x.append(1.0), False),
        (lambda f: _set_item(f.polygon_y, 1, math.nan), False),
    ],
    ids=["valid", "minus-zero", "no-polygons", "two-polygons", "empty-frame", "mixed-forms", "x-longer",
         "y-shorter", "track-id-longer", "both-forms", "repeated-id", "empty-id", "type-0", "type-7", "nan",
         "inf", "negative-length", "no-polygon-size", "polygon-size-short", "polygon-2-points",
         "polygon-x-longer", "polygon-nan"],
)
def test_protobuf_column_frames(tmp_path, change, outcome):
    # outcome: True valid (and read by the fast pass), False rejected, "declined" valid but read by the
    # reference pass.
    frames = _column_frames()
    change(frames[1])
    fast, reference = check_agreement(_write_pb_columns(tmp_path / "t.mcap", frames), LogLimits())
    assert (not isinstance(reference, LogRejected)) == bool(outcome)
    assert (fast is not None) == (outcome is True)
    if fast is not None:
        assert isinstance(fast.frames[0], LazyFrame)


def test_protobuf_column_frames_read_as_obstacles(tmp_path):
    fast, reference = check_agreement(_write_pb_columns(tmp_path / "t.mcap", _column_frames()), LogLimits())
    assert fast is not None
    car, ped, unknown = fast.frames[2].obstacles
    assert (car.track_id, car.type, car.x, car.width) == ("car-1", "vehicle", 3.5, 1.8)
    assert car.polygon == ((0.5, 0.0), (2.0, 0.0), (2.0, 1.5)) and ped.polygon is None
    assert (unknown.type, unknown.length) == ("unknown", 0.0)


@pytest.mark.parametrize(
    ("change", "outcome"),
    [
        (lambda p: None, True),
        (lambda p: [p.ClearField(n) for n in ("relative_time_s", "x", "y", "heading", "speed")], True),
        (lambda p: (p.points.add(relative_time_s=1.0), [p.ClearField(n) for n in
                    ("relative_time_s", "x", "y", "heading", "speed")]), "declined"),  # mixed forms
        (lambda p: p.speed.append(1.0), False),
        (lambda p: p.relative_time_s.pop(), False),
        (lambda p: p.points.add(relative_time_s=3.0), False),  # both forms in one plan
        (lambda p: _set_item(p.relative_time_s, 2, 1.0), False),  # not increasing
        (lambda p: _set_item(p.heading, 0, math.nan), False),
    ],
    ids=["valid", "empty-plan", "mixed-forms", "speed-longer", "time-shorter", "both-forms", "not-increasing",
         "nan"],
)
def test_protobuf_column_plans(tmp_path, change, outcome):
    plans = _column_plans()
    change(plans[1])
    fast, reference = check_agreement(_write_pb_columns(tmp_path / "t.mcap", _column_frames(), plans), LogLimits())
    assert (not isinstance(reference, LogRejected)) == bool(outcome)
    assert (fast is not None) == (outcome is True)
    if fast is not None:
        assert isinstance(fast.plans[0], LazyPlan)


def _plan_bytes(k: int, columns: list[list[float]], encoding: str) -> bytes:
    # Fields 3-7 as protobuf allows a parser to meet them: packed, packed in two parts, or one value each.
    out = tag(1, 0) + varint(T0_NS + k * 100_000_000)
    for number, values in enumerate(columns, start=3):
        if encoding == "packed":
            out += packed_f64(number, values)
        elif encoding == "split":
            out += packed_f64(number, values[:1]) + packed_f64(number, values[1:])
        else:
            out += b"".join(f64(number, v) for v in values)
    return out


@pytest.mark.parametrize("encoding", ["packed", "split", "unpacked"])
def test_protobuf_columns_in_every_wire_encoding_read_alike(tmp_path, encoding):
    columns = [[0.5, 1.0, 1.5], [0.0, 5.0, 10.0], [0.0, -0.0, 0.5], [0.0, 0.0, 0.1], [10.0, 10.0, 9.5]]
    plans = [_plan_bytes(k, columns, encoding) for k in range(3)]
    fast, reference = check_agreement(_write_pb_columns(tmp_path / "t.mcap", _column_frames(), plans), LogLimits())
    assert fast is not None
    assert [tuple(vars_of(p)) for p in fast.plans[1].points] == list(zip(*columns, strict=True))


def vars_of(point: Any) -> tuple[float, ...]:
    return (point.relative_time_s, point.x, point.y, point.heading, point.speed)


def test_protobuf_columns_merged_in_batches_read_alike(tmp_path, monkeypatch):
    # A long channel is merged in runs of messages; runs of a few hundred bytes make many here.
    path = tmp_path / "sim.mcap"
    write_log(path, simulate(5, duration_s=4.0), encoding="protobuf")
    whole = fast_or_none(path, LogLimits())
    monkeypatch.setattr(from_protobuf, "_MERGE_BATCH_BYTES", 300)
    fast, reference = check_agreement(path, LogLimits())
    assert fast is not None and fast == whole and repr(fast) == repr(whole)


def test_protobuf_revision_1_schema_reads_the_message_form(tmp_path):
    # A log as written before revision 2: the embedded schema has no column fields.
    from tests.core.logs.test_schemas import REVISION_1_FDS

    frames = [frame_bytes(k, [obstacle_bytes(x=k)]) for k in range(3)]
    channel = RawChannel("/perception/obstacles", frames, message_encoding="protobuf",
                         schema_encoding="protobuf", schema_data=REVISION_1_FDS.read_bytes())
    fast, _ = check_agreement(write_raw(tmp_path / "t.mcap", [channel]))
    assert fast is not None and isinstance(fast.frames[0], LazyFrame)
    assert [f.obstacles[0].x for f in fast.frames] == [0.0, 1.0, 2.0]
