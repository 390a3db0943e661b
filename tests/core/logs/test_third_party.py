"""A third party writes logs from docs/log-format.md alone, with the plain `mcap` package, and
read_log accepts them. The docs' own example script, messages and schema copies are checked too, so
the page cannot drift from what the reader does."""

import json
import re
import runpy
import shutil
from pathlib import Path

import pytest
from mcap.writer import CompressionType, Writer

from core.logs.contract import ObstacleType
from core.logs.reader import log_stats, read_log
from tests.core.logs.raw_mcap import SCHEMA_DIR, RawChannel, schema_file, write_raw

REPO = Path(__file__).resolve().parents[3]
DOC = (REPO / "docs" / "log-format.md").read_text(encoding="utf-8")
T0 = 1_717_230_000_000_000_000


def _blocks(marker: str) -> dict[str, str]:
    """Fenced blocks that follow an `<!-- marker: name -->` line, by name."""
    pattern = rf"<!-- {marker}: (\S+) -->\n```\w*\n(.*?)\n```"
    return {name: body for name, body in re.findall(pattern, DOC, flags=re.DOTALL)}


def _third_party_log(path: Path, **writer_options) -> None:
    # Written the way the docs describe, without any Fleetcast code: schemas copied from the repo.
    with open(path, "wb") as stream:
        w = Writer(stream, **writer_options)
        w.start(profile="", library="acme-exporter 0.3")
        frame_schema = w.register_schema("fleetcast.log.PerceptionFrame", "jsonschema",
                                         (SCHEMA_DIR / "perception_frame.schema.json").read_bytes())
        plan_schema = w.register_schema("fleetcast.log.PlannedTrajectory", "jsonschema",
                                        (SCHEMA_DIR / "planned_trajectory.schema.json").read_bytes())
        frames = w.register_channel("/perception/obstacles", "json", frame_schema)
        plans = w.register_channel("/planning/trajectory", "json", plan_schema)
        camera = w.register_channel("/camera/front", "jpeg", 0)  # not ours: ignored
        for k in range(30):
            t = T0 + k * 100_000_000
            frame = {"timestamp_ns": t, "obstacles": [
                {"track_id": "truck-9", "type": "vehicle", "x": 3.0 * k, "y": 1.0, "heading": 0.0,
                 "vx": 30.0, "vy": 0.0, "length": 12.0, "width": 2.5, "confidence": 0.93},
                {"track_id": "bike-1", "type": "bicycle", "x": 50.0, "y": 0.2 * k, "heading": 1.57,
                 "vx": 0, "vy": 2, "length": 1.8, "width": 0.6, "polygon": None},
            ]}
            w.add_message(frames, log_time=t, publish_time=t, data=json.dumps(frame).encode())
            w.add_message(camera, log_time=t, publish_time=t, data=b"\xff\xd8 not really a jpeg")
            if k % 10 == 0:
                plan = {"timestamp_ns": t, "points": [
                    {"relative_time_s": 0.5 * (i + 1), "x": i, "y": 0, "heading": 0, "speed": 8}
                    for i in range(4)
                ]}
                w.add_message(plans, log_time=t, publish_time=t, data=json.dumps(plan).encode())
        w.finish()


@pytest.mark.parametrize(
    "writer_options",
    [
        {},
        {"compression": CompressionType.LZ4},
        {"compression": CompressionType.NONE, "enable_crcs": False},
        {"use_chunking": False, "use_summary_offsets": False, "repeat_schemas": False},
    ],
    ids=["defaults", "lz4", "no-crc", "unchunked"],
)
def test_read_log_accepts_a_plain_mcap_json_log(tmp_path, writer_options):
    path = tmp_path / "acme.mcap"
    _third_party_log(path, **writer_options)
    log = read_log(path)
    assert len(log.frames) == 30 and len(log.plans) == 3 and log.ego_poses == []
    truck = log.frames[7].obstacles[0]
    assert (truck.track_id, truck.type, truck.x) == ("truck-9", ObstacleType.VEHICLE, 21.0)
    assert (truck.length, truck.width) == (12.0, 2.5)
    assert log.frames[7].obstacles[1].polygon is None
    assert log.plans[1].points[3].relative_time_s == 2.0
    assert log_stats(log)["obstacles_by_type"] == {"vehicle": 1, "pedestrian": 0, "bicycle": 1, "unknown": 0}


def test_the_docs_example_script_writes_a_log_read_log_accepts(tmp_path, monkeypatch):
    script = _blocks("example")["write_drive_log.py"]
    for schema in SCHEMA_DIR.glob("*.schema.json"):
        shutil.copy(schema, tmp_path)  # as the docs tell a producer to
    (tmp_path / "write_drive_log.py").write_text(script)
    monkeypatch.chdir(tmp_path)
    runpy.run_path("write_drive_log.py", run_name="__main__")
    log = read_log(tmp_path / "drive.mcap")
    assert log_stats(log)["frames"] == 100 and log_stats(log)["ego"] is True
    assert log.metadata.road_test_id == "rt-2024-06-01-a"


def test_schema_copies_in_the_docs_are_the_files():
    copies = _blocks("file")
    expected = {
        f"core/logs/schemas/{p.name}" for p in SCHEMA_DIR.iterdir() if p.suffix in (".json", ".proto")
    }
    assert set(copies) == expected
    for rel, body in copies.items():
        original = (REPO / rel).read_text(encoding="utf-8")
        if rel.endswith(".json"):
            assert json.loads(body) == json.loads(original), rel
        else:
            assert body.strip() == original.strip(), rel


_EXAMPLES = {
    "frame": ("/perception/obstacles", "fleetcast.log.PerceptionFrame", "perception_frame.schema.json"),
    "pose": ("/localization/pose", "fleetcast.log.EgoPose", "ego_pose.schema.json"),
    "plan": ("/planning/trajectory", "fleetcast.log.PlannedTrajectory", "planned_trajectory.schema.json"),
    "metadata": ("/metadata", "fleetcast.log.LogMetadata", "log_metadata.schema.json"),
}


def test_example_messages_in_the_docs_are_accepted(tmp_path):
    examples = _blocks("message")
    assert set(examples) == set(_EXAMPLES)
    channels = [
        RawChannel(topic, [json.dumps(json.loads(examples[kind])).encode()], schema_name=name,
                   schema_data=schema_file(schema))
        for kind, (topic, name, schema) in _EXAMPLES.items()
    ]
    log = read_log(write_raw(tmp_path / "examples.mcap", channels))
    assert log.frames[0].obstacles[0].polygon[2] == (22.9, 4.45)
    assert log.ego_poses[0].vx == 8.0 and log.plans[0].points[1].heading == 0.02
    assert log.metadata.map_version == "2024.1"
