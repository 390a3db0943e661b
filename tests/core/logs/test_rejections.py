"""Each way a log can break the contract is rejected with a LogRejected that says what and where."""

import math

import pytest
from mcap.writer import CompressionType

from core.errors import LogRejected
from core.logs.reader import LogLimits, read_log
from core.logs.schemas import MessageKind, descriptor_set_bytes, message_class
from core.logs.writer import write_log
from tests.core.logs.raw_mcap import (
    RawChannel,
    frame,
    frames_channel,
    json_messages,
    obstacle,
    schema_file,
    write_raw,
)
from tests.core.logs.samples import sample_log

OBSTACLES = "/perception/obstacles"


def rejected(path, **kwargs) -> LogRejected:
    with pytest.raises(LogRejected) as e:
        read_log(path, **kwargs)
    return e.value


@pytest.fixture
def good_log(tmp_path):
    path = tmp_path / "good.mcap"
    write_log(path, sample_log())
    return path


def test_not_an_mcap_file(tmp_path):
    path = tmp_path / "zip.mcap"
    path.write_bytes(b"PK\x03\x04 this is a zip file, not a drive log" * 10)
    assert "not an MCAP file" in rejected(path).message
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert "not an MCAP file" in rejected(empty).message


@pytest.mark.parametrize("keep", [0.5, 0.9, "all but the closing magic"])
def test_truncated_file(good_log, keep):
    data = good_log.read_bytes()
    cut = len(data) - 8 if isinstance(keep, str) else int(len(data) * keep)
    good_log.write_bytes(data[:cut])
    error = rejected(good_log)
    assert "truncated" in error.message
    assert error.where["file"] == str(good_log)


def test_flipped_byte_in_a_message_fails_the_chunk_crc(tmp_path):
    path = write_raw(tmp_path / "plain.mcap", [frames_channel([frame(k) for k in range(5)])],
                     compression=CompressionType.NONE)
    data = bytearray(path.read_bytes())
    at = data.index(b'"track_id": "car-1"') + len(b'"track_id": "c')
    data[at] ^= 0x01  # "car-1" becomes "bar-1": still valid JSON, so only the CRC can tell
    path.write_bytes(bytes(data))
    assert "crc" in rejected(path).message.lower()


def test_every_flipped_byte_is_rejected_and_never_as_a_raw_exception(good_log):
    # Damage anywhere (header, chunk, index, summary, footer) must surface as LogRejected. A sample of
    # positions keeps this fast; an exhaustive run over every byte passed when this was written.
    data = good_log.read_bytes()
    for at in range(0, len(data), max(1, len(data) // 150)):
        damaged = bytearray(data)
        damaged[at] ^= 0x5A
        good_log.write_bytes(bytes(damaged))
        with pytest.raises(LogRejected):
            read_log(good_log)


def test_missing_obstacle_channel_lists_the_topics_present(tmp_path):
    path = write_raw(tmp_path / "t.mcap", [
        frames_channel([frame(0)], topic="/perception/objects"),
        RawChannel("/localization/pose", json_messages([{"timestamp_ns": 1, "x": 0, "y": 0, "heading": 0,
                                                          "vx": 0, "vy": 0}]),
                   schema_name="fleetcast.log.EgoPose", schema_data=schema_file("ego_pose.schema.json")),
    ])
    error = rejected(path)
    assert OBSTACLES in error.message
    assert "/perception/objects" in error.message and "/localization/pose" in error.message
    assert error.where["topic"] == OBSTACLES


def test_undecodable_protobuf_schema(tmp_path):
    pb = message_class(MessageKind.FRAME)(timestamp_ns=1)
    path = write_raw(tmp_path / "t.mcap", [RawChannel(
        OBSTACLES, [pb.SerializeToString()], message_encoding="protobuf", schema_encoding="protobuf",
        schema_data=b"\xff\xfe this is not a FileDescriptorSet",
    )])
    error = rejected(path)
    assert "cannot be loaded from its FileDescriptorSet" in error.message
    assert error.where["topic"] == OBSTACLES and error.where["message_index"] == 0


def test_undecodable_json_schema(tmp_path):
    channel = frames_channel([frame(0)])
    channel.schema_data = b"{ not json"
    assert "JSON Schema" in rejected(write_raw(tmp_path / "t.mcap", [channel])).message


def test_unsupported_encoding(tmp_path):
    channel = RawChannel(OBSTACLES, [b"\x00\x01"], message_encoding="cdr", schema_name="pkg/msg/Frame",
                         schema_encoding="ros2msg", schema_data=b"int64 timestamp_ns")
    assert "unsupported message encoding 'cdr'" in rejected(write_raw(tmp_path / "t.mcap", [channel])).message


def test_protobuf_schema_missing_a_contract_field(tmp_path):
    from google.protobuf.descriptor_pb2 import FileDescriptorSet

    fds = FileDescriptorSet.FromString(descriptor_set_bytes())
    obstacle_proto = next(m for m in fds.file[0].message_type if m.name == "Obstacle")
    kept = [f for f in obstacle_proto.field if f.name != "width"]
    del obstacle_proto.field[:]
    obstacle_proto.field.extend(kept)
    path = write_raw(tmp_path / "t.mcap", [RawChannel(
        OBSTACLES, [message_class(MessageKind.FRAME)(timestamp_ns=1).SerializeToString()],
        message_encoding="protobuf", schema_encoding="protobuf", schema_data=fds.SerializeToString(),
    )])
    assert "no field 'obstacles.width'" in rejected(path).message


def test_nan_position_json(tmp_path):
    docs = [frame(k) for k in range(4)]
    docs[2]["obstacles"][0]["x"] = float("nan")
    error = rejected(write_raw(tmp_path / "t.mcap", [frames_channel(docs)]))
    assert "nan" in error.message and "finite" in error.message
    assert error.where == {"file": str(tmp_path / "t.mcap"), "topic": OBSTACLES, "message_index": 2,
                           "field": "obstacles[0].x"}


def test_infinite_speed_protobuf(tmp_path):
    msgs = []
    for k in range(3):
        pb = message_class(MessageKind.FRAME)(timestamp_ns=1_000 + k)
        pb.obstacles.add(track_id="a", type=1, vy=math.inf if k == 1 else 0.0)
        msgs.append(pb.SerializeToString())
    path = write_raw(tmp_path / "t.mcap", [RawChannel(
        OBSTACLES, msgs, message_encoding="protobuf", schema_encoding="protobuf",
        schema_data=descriptor_set_bytes(),
    )])
    error = rejected(path)
    assert "inf" in error.message
    assert (error.where["message_index"], error.where["field"]) == (1, "obstacles[0].vy")


def test_time_going_backwards(tmp_path):
    docs = [frame(0), frame(2), frame(1), frame(3)]
    error = rejected(write_raw(tmp_path / "t.mcap", [frames_channel(docs)]))
    assert "strictly increasing" in error.message
    assert error.where["message_index"] == 2 and error.where["field"] == "timestamp_ns"


def test_repeated_timestamp_is_not_increasing(tmp_path):
    assert "strictly increasing" in rejected(
        write_raw(tmp_path / "t.mcap", [frames_channel([frame(0), frame(0)])])
    ).message


def test_float_timestamp_is_rejected(tmp_path):
    doc = frame(0)
    doc["timestamp_ns"] = float(doc["timestamp_ns"])
    assert "not a float" in rejected(write_raw(tmp_path / "t.mcap", [frames_channel([doc])])).message


def test_too_many_obstacles(tmp_path):
    docs = [frame(0, [obstacle(f"car-{i}", x=i) for i in range(5)])]
    path = write_raw(tmp_path / "t.mcap", [frames_channel(docs)])
    error = rejected(path, limits=LogLimits(max_obstacles_per_frame=4))
    assert "5 obstacles" in error.message and "max_obstacles_per_frame=4" in error.message
    accepted = read_log(path, limits=LogLimits(max_obstacles_per_frame=5))
    assert accepted.frames[0].obstacles[4].track_id == "car-4"


def test_too_many_frames(tmp_path):
    path = write_raw(tmp_path / "t.mcap", [frames_channel([frame(k) for k in range(4)])])
    error = rejected(path, limits=LogLimits(max_frames=3))
    assert "max_frames=3" in error.message and error.where["message_index"] == 3


def test_message_too_large(tmp_path):
    docs = [frame(0, [obstacle(f"c{i}") for i in range(50)])]
    path = write_raw(tmp_path / "t.mcap", [frames_channel(docs)])
    error = rejected(path, limits=LogLimits(max_message_bytes=1000))
    assert "max_message_bytes=1000" in error.message


@pytest.mark.parametrize(
    ("change", "field", "needle"),
    [
        ({"length": -1.0}, "obstacles[1].length", "must be"),  # the JSON Schema's minimum
        ({"type": "car"}, "obstacles[1].type", "must be one of"),
        ({"track_id": ""}, "obstacles[1].track_id", "must be longer"),
        ({"track_id": "car-0"}, "obstacles[1].track_id", "appears twice"),
        ({"polygon": [{"x": 0, "y": 0}, {"x": 1, "y": 0}]}, "obstacles[1].polygon", "at least 3"),
        ({"x": "12.5"}, "obstacles[1].x", "must be number"),
    ],
)
def test_bad_obstacle_json(tmp_path, change, field, needle):
    docs = [frame(0, [obstacle("car-0"), {**obstacle("car-1"), **change}])]
    error = rejected(write_raw(tmp_path / "t.mcap", [frames_channel(docs)]))
    assert needle in error.message and error.where["field"] == field


@pytest.mark.parametrize(
    ("fields", "field", "needle"),
    [
        ({"type": 0}, "obstacles[0].type", "OBSTACLE_TYPE_UNSPECIFIED"),
        ({"type": 9}, "obstacles[0].type", "not one of"),
        ({"type": 1, "length": -0.5}, "obstacles[0].length", ">= 0"),
        ({"type": 1, "track_id": ""}, "obstacles[0].track_id", "empty"),
    ],
)
def test_bad_obstacle_protobuf(tmp_path, fields, field, needle):
    pb = message_class(MessageKind.FRAME)(timestamp_ns=5)
    pb.obstacles.add(**{"track_id": "a", **fields})
    path = write_raw(tmp_path / "t.mcap", [RawChannel(
        OBSTACLES, [pb.SerializeToString()], message_encoding="protobuf", schema_encoding="protobuf",
        schema_data=descriptor_set_bytes(),
    )])
    error = rejected(path)
    assert needle in error.message and error.where["field"] == field


def test_second_metadata_message(tmp_path):
    meta = RawChannel("/metadata", json_messages([{"road_test_id": "a"}, {"road_test_id": "b"}]),
                      schema_name="fleetcast.log.LogMetadata",
                      schema_data=schema_file("log_metadata.schema.json"))
    error = rejected(write_raw(tmp_path / "t.mcap", [frames_channel([frame(0)]), meta]))
    assert "at most one" in error.message and error.where["topic"] == "/metadata"


def test_bad_pose_is_located_on_the_pose_topic(tmp_path):
    poses = [{"timestamp_ns": k, "x": 0, "y": 0, "heading": 0, "vx": 0, "vy": 0} for k in range(3)]
    poses[1]["heading"] = float("-inf")
    channel = RawChannel("/localization/pose", json_messages(poses), schema_name="fleetcast.log.EgoPose",
                         schema_data=schema_file("ego_pose.schema.json"))
    error = rejected(write_raw(tmp_path / "t.mcap", [frames_channel([frame(0)]), channel]))
    assert error.where["topic"] == "/localization/pose" and error.where["field"] == "heading"


def test_obstacle_channel_without_messages(tmp_path):
    assert "has no messages" in rejected(write_raw(tmp_path / "t.mcap", [frames_channel([])])).message


def test_record_larger_than_the_record_limit(good_log):
    error = rejected(good_log, limits=LogLimits(max_record_bytes=100))
    assert "max_record_bytes=100" in error.message


def test_boolean_is_not_a_number(tmp_path):
    docs = [frame(0, [obstacle(heading=True)])]
    error = rejected(write_raw(tmp_path / "t.mcap", [frames_channel(docs)]))
    assert error.where["field"] == "obstacles[0].heading"


def _column_frame(**columns) -> bytes:
    values = {"track_id": ["a", "b"], "type": [1, 2], "x": [0.0, 1.0], "y": [0.0, 1.0], "heading": [0.0, 0.0],
              "vx": [0.0, 0.0], "vy": [0.0, 0.0], "length": [1.0, 1.0], "width": [1.0, 1.0]}
    return message_class(MessageKind.FRAME)(timestamp_ns=5, **{**values, **columns}).SerializeToString()


def _protobuf_frames(tmp_path, messages: list[bytes], schema_data: bytes | None = None):
    return write_raw(tmp_path / "t.mcap", [RawChannel(
        OBSTACLES, messages, message_encoding="protobuf", schema_encoding="protobuf",
        schema_data=schema_data or descriptor_set_bytes(),
    )])


@pytest.mark.parametrize(
    ("columns", "field", "needle"),
    [
        ({"y": [0.0]}, "y", "column y has 1 values for 2 obstacles"),
        ({"x": [0.0, math.nan]}, "obstacles[1].x", "finite"),
        ({"type": [1, 0]}, "obstacles[1].type", "OBSTACLE_TYPE_UNSPECIFIED"),
        ({"track_id": ["a", "a"]}, "obstacles[1].track_id", "appears twice"),
        ({"polygon_size": [3]}, "polygon_size", "one value per obstacle"),
        ({"polygon_size": [3, 0], "polygon_x": [0, 1, 1], "polygon_y": [0, 0]}, "polygon_y", "polygon points"),
        ({"polygon_size": [0, 2], "polygon_x": [0, 1], "polygon_y": [0, 0]}, "obstacles[1].polygon", "at least 3"),
    ],
)
def test_bad_obstacle_columns_protobuf(tmp_path, columns, field, needle):
    error = rejected(_protobuf_frames(tmp_path, [_column_frame(), _column_frame(**columns)]))
    assert needle in error.message
    assert error.where["message_index"] == 1 and error.where["field"] == field


def test_a_frame_with_both_forms_is_rejected(tmp_path):
    pb = message_class(MessageKind.FRAME).FromString(_column_frame())
    pb.obstacles.add(track_id="c", type=1)
    error = rejected(_protobuf_frames(tmp_path, [pb.SerializeToString()]))
    assert "both obstacles and their columns" in error.message and error.where["field"] == "obstacles"


def test_a_plan_with_both_forms_or_uneven_columns_is_rejected(tmp_path):
    plan = message_class(MessageKind.PLAN)
    both = plan(timestamp_ns=5, relative_time_s=[1.0], x=[0.0], y=[0.0], heading=[0.0], speed=[1.0])
    both.points.add(relative_time_s=2.0)
    uneven = plan(timestamp_ns=6, relative_time_s=[1.0, 2.0], x=[0.0, 1.0], y=[0.0, 1.0], heading=[0.0], speed=[])
    for messages, field, needle in [([both], "points", "both points and their columns"),
                                    ([uneven], "heading", "column heading has 1 values for 2 points")]:
        channel = RawChannel("/planning/trajectory", [m.SerializeToString() for m in messages],
                             message_encoding="protobuf", schema_name="fleetcast.log.PlannedTrajectory",
                             schema_encoding="protobuf", schema_data=descriptor_set_bytes())
        frames = RawChannel(OBSTACLES, [_column_frame()], message_encoding="protobuf",
                            schema_encoding="protobuf", schema_data=descriptor_set_bytes())
        error = rejected(write_raw(tmp_path / "p.mcap", [frames, channel]))
        assert needle in error.message and error.where["field"] == field
        assert error.where["topic"] == "/planning/trajectory"


def test_protobuf_schema_with_some_revision_2_columns_only(tmp_path):
    from google.protobuf.descriptor_pb2 import FileDescriptorSet

    fds = FileDescriptorSet.FromString(descriptor_set_bytes())
    frame_proto = next(m for m in fds.file[0].message_type if m.name == "PerceptionFrame")
    kept = [f for f in frame_proto.field if f.name != "polygon_y"]
    del frame_proto.field[:]
    frame_proto.field.extend(kept)
    error = rejected(_protobuf_frames(tmp_path, [_column_frame()], fds.SerializeToString()))
    assert "some of the column fields of schema revision 2 but not 'polygon_y'" in error.message
