"""Foxglove scene output (api/cli/foxglove_scene.py): the MCAP decodes as `foxglove.SceneUpdate` with the
schemas that foxglove-sdk publishes, and shows the map, the obstacles, their truth and the modes."""

from __future__ import annotations

import json

import numpy as np
from foxglove.messages import SceneUpdate
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from typer.testing import CliRunner

from api.cli.foxglove_scene import TOPICS, SceneRecording, record_log
from api.cli.main import app
from core.logs.reader import read_log
from core.logs.writer import write_log
from core.maps.lanelet2 import parse_lanelet2_osm
from core.onboard.predictor import ObstaclePrediction
from tests.core.maps.intersection_osm import intersection_log, intersection_osm


class _Json(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):  # noqa: ANN001, ANN201 - mcap's interface
        return json.loads if message_encoding == "json" else None


def decoded(path) -> dict[str, list]:
    """topic → decoded messages; every SceneUpdate channel carries foxglove-sdk's own schema."""
    out: dict[str, list] = {}
    published = SceneUpdate.get_schema()
    with open(path, "rb") as fh:
        for schema, channel, _message, msg in make_reader(fh, decoder_factories=[DecoderFactory(), _Json()]) \
                .iter_decoded_messages():
            if schema.name == "foxglove.SceneUpdate":
                assert (schema.encoding, schema.data) == (published.encoding, published.data)
            out.setdefault(channel.topic, []).append(msg)
    return out


def _scene(tmp_path):
    osm = intersection_osm()
    graph = parse_lanelet2_osm(osm)
    (tmp_path / "crossing.osm").write_bytes(osm)
    write_log(tmp_path / "crossing.mcap", intersection_log(graph, seed=3, seconds=12.0))
    return graph, read_log(tmp_path / "crossing.mcap")


def test_export_scene_draws_the_map_the_obstacles_and_their_ground_truth(tmp_path):
    graph, log = _scene(tmp_path)
    out = tmp_path / "scene.mcap"
    result = CliRunner().invoke(app, ["export-scene", str(tmp_path / "crossing.mcap"), "--out", str(out),
                                      "--map", str(tmp_path / "crossing.osm")])
    assert result.exit_code == 0, result.output
    assert f"{len(log.frames)} frames" in result.output and "20 lanes" in result.output
    topics = decoded(out)
    assert set(topics) == {TOPICS["map"], TOPICS["obstacles"], TOPICS["truth"]}
    (scene_map,) = topics[TOPICS["map"]]
    ids = [e.id for e in scene_map.entities]
    assert ids == ["lanes", "junctions"]
    # 20 centre lines and 40 bounds; the junction's outline closes on itself.
    outline = scene_map.entities[1].lines[0]
    line_loop = outline.DESCRIPTOR.fields_by_name["type"].enum_type.values_by_name["LINE_LOOP"].number
    assert len(scene_map.entities[0].lines) == 60 and outline.type == line_loop
    assert len(topics[TOPICS["obstacles"]]) == len(log.frames) == len(topics[TOPICS["truth"]])
    k = 50  # one frame, checked against the log itself
    frame, update = log.frames[k], topics[TOPICS["obstacles"]][k]
    deletion = update.deletions[0]
    # ALL: the previous frame's obstacles go.
    assert deletion.type == deletion.DESCRIPTOR.fields_by_name["type"].enum_type.values_by_name["ALL"].number
    assert sorted(e.id for e in update.entities) == sorted(o.track_id for o in frame.obstacles)
    first = {e.id: e for e in update.entities}[frame.obstacles[0].track_id]
    cube = first.cubes[0]
    assert (round(cube.pose.position.x, 6), round(cube.pose.position.y, 6)) == \
        (round(frame.obstacles[0].x, 6), round(frame.obstacles[0].y, 6))
    assert abs(2 * np.arctan2(cube.pose.orientation.z, cube.pose.orientation.w) - frame.obstacles[0].heading) < 1e-6
    assert first.timestamp.seconds * 10**9 + first.timestamp.nanos == frame.timestamp_ns
    truth = {e.id: e for e in topics[TOPICS["truth"]][k].entities}[frame.obstacles[0].track_id]
    # The ground truth starts where the obstacle is and runs on along its future track.
    start = truth.lines[0].points[0]
    assert (round(start.x, 6), round(start.y, 6)) == (round(frame.obstacles[0].x, 6), round(frame.obstacles[0].y, 6))
    assert len(truth.lines[0].points) > 10


def test_predicted_modes_are_drawn_most_probable_boldest_beside_the_json_channel(tmp_path):
    graph, log = _scene(tmp_path)
    stamp = log.frames[10].timestamp_ns
    modes = np.stack([np.column_stack([np.linspace(0, 20 + i, 80), np.full(80, float(i))]) for i in range(3)])
    pred = ObstaclePrediction("car-0", "scene", modes[0], None, 0.6, "normal", modes, np.array([0.6, 0.3, 0.1]))
    out = tmp_path / "pred.mcap"
    with SceneRecording(out) as rec:
        rec.json_channel("/prediction/obstacles", "fleetcast.Predictions", {"type": "object"})
        record_log(rec, log, graph)
        rec.log_json("/prediction/obstacles", stamp, {"timestamp_ns": stamp})
        rec.predictions(stamp, [pred])
    topics = decoded(out)
    assert topics["/prediction/obstacles"] == [{"timestamp_ns": stamp}]
    (update,) = topics[TOPICS["predictions"]]
    (entity,) = update.entities
    assert entity.id == "car-0" and len(entity.lines) == 3
    thickness = [line.thickness for line in entity.lines]
    alpha = [line.color.a for line in entity.lines]
    assert thickness == sorted(thickness, reverse=True) and alpha == sorted(alpha, reverse=True)
    assert [round(p.x, 3) for p in entity.lines[1].points[:2]] == [0.0, round(21 / 79, 3)]


def test_a_failed_recording_leaves_no_file(tmp_path):
    out = tmp_path / "broken.mcap"
    try:
        with SceneRecording(out) as rec:
            rec.json_channel("/x", "x", {"type": "object"})
            raise RuntimeError("the log could not be read")
    except RuntimeError:
        pass
    assert not out.exists() and list(tmp_path.iterdir()) == []
