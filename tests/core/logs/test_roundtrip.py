import dataclasses
import json
import math
import os

import pytest
from mcap.reader import make_reader

from core.errors import ConfigError, LogRejected
from core.logs.contract import Obstacle, ObstacleType, PerceptionFrame, Topics
from core.logs.reader import log_stats, read_log
from core.logs.schemas import MessageKind, descriptor_set_bytes, message_class, revision_1_descriptor_set_bytes
from core.logs.writer import write_log
from tests.core.logs.samples import T0_NS, sample_log


@pytest.mark.parametrize(("encoding", "revision"), [("json", 2), ("protobuf", 2), ("protobuf", 1)],
                         ids=["json", "protobuf", "protobuf-revision-1"])
def test_round_trip_preserves_every_field(tmp_path, encoding, revision):
    log = sample_log()
    path = tmp_path / "drive.mcap"
    write_log(path, log, encoding=encoding, protobuf_revision=revision)
    assert read_log(path) == log


@pytest.mark.parametrize("revision", [1, 2])
def test_protobuf_revision_decides_the_embedded_schema_and_the_message_form(tmp_path, revision):
    path = tmp_path / "drive.mcap"
    write_log(path, sample_log(), encoding="protobuf", protobuf_revision=revision)
    with open(path, "rb") as f:
        reader = make_reader(f)
        schemas = {s.data for s in reader.get_summary().schemas.values()}
        frame = next(m for _, c, m in reader.iter_messages(topics=["/perception/obstacles"]))
    assert schemas == {descriptor_set_bytes() if revision == 2 else revision_1_descriptor_set_bytes()}
    parsed = message_class(MessageKind.FRAME).FromString(frame.data)
    assert (len(parsed.obstacles), len(parsed.track_id)) == ((0, 2) if revision == 2 else (2, 0))


@pytest.mark.parametrize("encoding", ["json", "protobuf"])
def test_file_declares_the_encoding_and_schema_the_contract_names(tmp_path, encoding):
    path = tmp_path / "drive.mcap"
    write_log(path, sample_log(), encoding=encoding)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == {
        "/perception/obstacles", "/localization/pose", "/planning/trajectory", "/metadata"
    }
    frame_channel = channels["/perception/obstacles"]
    schema = summary.schemas[frame_channel.schema_id]
    assert frame_channel.message_encoding == encoding
    assert schema.name == "fleetcast.log.PerceptionFrame"
    assert schema.encoding == ("jsonschema" if encoding == "json" else "protobuf")
    if encoding == "json":
        assert json.loads(schema.data)["title"] == "fleetcast.log.PerceptionFrame"
    # The writer compresses: chunks are zstd, which the mcap package supports without extra packages.
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}


def test_custom_topics_round_trip_and_default_topics_then_miss_the_obstacles(tmp_path):
    topics = Topics(obstacles="/perc/objs", pose="/loc", plan="/plan", metadata="/meta")
    path = tmp_path / "custom.mcap"
    write_log(path, sample_log(), encoding="protobuf", topics=topics)
    assert read_log(path, topics) == sample_log()
    with pytest.raises(LogRejected) as e:
        read_log(path)
    assert "/perception/obstacles" in str(e.value) and "/perc/objs" in str(e.value)


def test_other_topics_are_ignored_and_absent_optional_topics_stay_empty(tmp_path):
    path = tmp_path / "frames-only.mcap"
    log = sample_log()
    write_log(path, log, topics=Topics(pose="/somewhere/else", plan="/another", metadata="/meta2"))
    frames_only = read_log(path)
    assert frames_only.frames == log.frames
    assert frames_only.ego_poses == [] and frames_only.plans == []
    assert frames_only.metadata.road_test_id == ""


def test_stats_count_distinct_tracks_and_samples_per_type(tmp_path):
    log = sample_log(n_frames=20)
    stats = log_stats(log)
    assert stats == {
        "duration_s": pytest.approx(1.9),
        "frames": 20,
        "obstacles_by_type": {"vehicle": 1, "pedestrian": 1, "bicycle": 1, "unknown": 0},
        # One sample per obstacle per frame: the bicycle is in 7 of the 20 frames.
        "samples_by_type": {"vehicle": 20, "pedestrian": 20, "bicycle": 7, "unknown": 0},
        "ego": True,
        "plans": 4,
    }
    no_ego = dataclasses.replace(log, ego_poses=[], plans=[])
    assert log_stats(no_ego)["ego"] is False and log_stats(no_ego)["plans"] == 0


def test_a_failed_write_leaves_the_previous_file_and_no_temporary(tmp_path):
    path = tmp_path / "drive.mcap"
    write_log(path, sample_log())
    before = path.read_bytes()
    bad = sample_log()
    bad.frames[3].obstacles[0] = dataclasses.replace(bad.frames[3].obstacles[0], x=math.nan)
    with pytest.raises(LogRejected) as e:
        write_log(path, bad)
    assert e.value.where["message_index"] == 3 and e.value.where["field"] == "obstacles[0].x"
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["drive.mcap"]


def test_writer_refuses_what_the_reader_would_reject(tmp_path):
    backwards = sample_log()
    backwards.frames[4].timestamp_ns = backwards.frames[2].timestamp_ns
    with pytest.raises(LogRejected, match="strictly increasing"):
        write_log(tmp_path / "a.mcap", backwards)
    with pytest.raises(LogRejected, match="at least one perception frame"):
        write_log(tmp_path / "b.mcap", dataclasses.replace(sample_log(), frames=[]))
    with pytest.raises(ConfigError, match="distinct"):
        write_log(tmp_path / "c.mcap", sample_log(), topics=Topics(pose="/perception/obstacles"))
    with pytest.raises(ConfigError, match="encoding"):
        write_log(tmp_path / "d.mcap", sample_log(), encoding="cbor")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="protobuf_revision"):
        write_log(tmp_path / "e.mcap", sample_log(), encoding="protobuf", protobuf_revision=3)  # type: ignore[arg-type]
    assert os.listdir(tmp_path) == []


def test_reader_rejects_colliding_topics_as_a_log_problem(tmp_path):
    path = tmp_path / "drive.mcap"
    write_log(path, sample_log())
    with pytest.raises(LogRejected, match="distinct") as e:
        read_log(path, Topics(obstacles="/x", pose="/x"))
    assert e.value.where["field"] == "topics"


def test_empty_polygon_is_no_polygon_and_zero_size_is_allowed(tmp_path):
    unknown = Obstacle("u", ObstacleType.UNKNOWN, 1, 2, 0, 0, 0, 0.0, 0.0, polygon=None)
    frame = PerceptionFrame(T0_NS, [unknown])
    log = dataclasses.replace(sample_log(1), frames=[frame])
    for encoding, revision in (("json", 2), ("protobuf", 2), ("protobuf", 1)):
        path = tmp_path / f"{encoding}-{revision}.mcap"
        write_log(path, log, encoding=encoding, protobuf_revision=revision)
        assert read_log(path).frames == [frame]
