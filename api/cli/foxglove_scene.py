"""Foxglove-ready MCAP: a log, its map and predictions drawn as `foxglove.SceneUpdate` channels, written
with Foxglove's own SDK (foxglove-sdk), so its 3D panel shows them without any custom schema.

Channels (frame `map`, the area map frame):
- /scene/map: lanes (centre lines, bounds), junctions and crosswalks, once, at the log's start;
- /scene/obstacles: each obstacle as a box with its id, and its last HISTORY_S of track;
- /scene/ground_truth: where each obstacle really goes next, up to FUTURE_S;
- /scene/predictions: each predicted obstacle's modes, coloured and sized by probability.
Every frame replaces the previous one's obstacles, truth and predictions (a deletion of all, then the
new entities), so nothing lingers.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import foxglove
import numpy as np
from foxglove.channels import SceneUpdateChannel
from foxglove.messages import (
    Color,
    CubePrimitive,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    TextPrimitive,
    Timestamp,
    Vector3,
)

from core.logs.contract import DriveLog, ObstacleType
from core.logs.tracks import Track, tracks_from_log
from core.maps.model import LaneGraph
from core.onboard.predictor import ObstaclePrediction

FRAME = "map"
TOPICS = {"map": "/scene/map", "obstacles": "/scene/obstacles", "truth": "/scene/ground_truth",
          "predictions": "/scene/predictions"}
HISTORY_S, FUTURE_S = 2.0, 8.0
_TYPE_COLOURS = {ObstacleType.VEHICLE: (0.25, 0.55, 1.0), ObstacleType.PEDESTRIAN: (1.0, 0.85, 0.2),
                 ObstacleType.BICYCLE: (0.3, 0.9, 0.4)}
_OTHER = (0.7, 0.7, 0.7)


def _colour(rgb: tuple[float, float, float], a: float = 1.0) -> Color:
    return Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)


def _stamp(ns: int) -> Timestamp:
    return Timestamp(int(ns // 1_000_000_000), int(ns % 1_000_000_000))


def _line(points: np.ndarray, rgb: tuple[float, float, float], a: float, thickness: float, z: float = 0.0,
          loop: bool = False) -> LinePrimitive:
    return LinePrimitive(type=LinePrimitiveLineType.LineLoop if loop else LinePrimitiveLineType.LineStrip,
                         thickness=thickness, points=[Point3(x=float(x), y=float(y), z=z) for x, y in points],
                         color=_colour(rgb, a))


def _yaw(heading: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(heading / 2), w=math.cos(heading / 2))


class SceneRecording:
    """Write one MCAP of scene channels (and JSON channels beside them); the file appears whole, at
    `path`, only when the recording closes without an error."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        fd, self._tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", dir=self.path.parent)
        os.close(fd)
        self.context = foxglove.Context()
        self._writer = foxglove.open_mcap(self._tmp, allow_overwrite=True, context=self.context)
        self._scene = {k: SceneUpdateChannel(t, context=self.context) for k, t in TOPICS.items()}
        self._json: dict[str, foxglove.Channel] = {}
        self._xy: dict[str, np.ndarray] = {}  # each track's (N, 2) points, built once, not once per frame

    def __enter__(self) -> SceneRecording:
        return self

    def __exit__(self, kind: type[BaseException] | None, *_: object) -> None:
        self._writer.close()
        if kind is None:
            os.replace(self._tmp, self.path)
        else:
            Path(self._tmp).unlink(missing_ok=True)

    def json_channel(self, topic: str, schema_name: str, schema: dict[str, Any]) -> None:
        self._json[topic] = foxglove.Channel(
            topic, message_encoding="json", context=self.context,
            schema=foxglove.Schema(name=schema_name, encoding="jsonschema", data=json.dumps(schema).encode()))

    def log_json(self, topic: str, stamp_ns: int, doc: dict[str, Any]) -> None:
        self._json[topic].log(json.dumps(doc).encode(), log_time=stamp_ns)

    def map(self, graph: LaneGraph, stamp_ns: int) -> None:
        lanes = []
        for lane in graph.lanes.values():
            lanes.append(_line(lane.centerline, (0.85, 0.85, 0.85), 0.9, 0.12))
            for bound in (lane.left_boundary, lane.right_boundary):
                if bound is not None:
                    lanes.append(_line(bound, (0.5, 0.5, 0.5), 0.6, 0.06))
        t = _stamp(stamp_ns)
        entities = [SceneEntity(timestamp=t, frame_id=FRAME, id="lanes", lines=lanes)]
        if graph.junctions:
            entities.append(SceneEntity(timestamp=t, frame_id=FRAME, id="junctions", lines=[
                _line(j.polygon, (1.0, 0.6, 0.1), 0.8, 0.2, 0.01, loop=True) for j in graph.junctions.values()]))
        if graph.crosswalks:
            entities.append(SceneEntity(timestamp=t, frame_id=FRAME, id="crosswalks", lines=[
                _line(c.polygon, (1.0, 1.0, 1.0), 0.8, 0.2, 0.01, loop=True) for c in graph.crosswalks.values()]))
        self._scene["map"].log(SceneUpdate(entities=entities), log_time=stamp_ns)

    def frame(self, stamp_ns: int, tracks: dict[str, Track], present: Iterable[str]) -> None:
        """The obstacles of the frame at `stamp_ns`, with their history and their ground-truth future."""
        t = _stamp(stamp_ns)
        boxes, truths = [], []
        for track_id in present:
            tr = tracks[track_id]
            i = int(np.searchsorted(tr.timestamps_ns, stamp_ns))
            if i >= len(tr.timestamps_ns) or tr.timestamps_ns[i] != stamp_ns:
                continue
            rgb = _TYPE_COLOURS.get(tr.type, _OTHER)
            x, y, h = float(tr.x[i]), float(tr.y[i]), float(tr.heading[i])
            past = np.searchsorted(tr.timestamps_ns, stamp_ns - int(HISTORY_S * 1e9))
            future = np.searchsorted(tr.timestamps_ns, stamp_ns + int(FUTURE_S * 1e9), side="right")
            xy = self._xy.get(track_id)
            if xy is None:
                xy = self._xy[track_id] = np.column_stack([tr.x, tr.y])
            lines = [_line(xy[past:i + 1], rgb, 0.8, 0.15)] if i > past else []
            boxes.append(SceneEntity(
                timestamp=t, frame_id=FRAME, id=track_id, lines=lines,
                cubes=[CubePrimitive(pose=Pose(position=Vector3(x=x, y=y, z=0.75), orientation=_yaw(h)),
                                     size=Vector3(x=float(tr.length[i]), y=float(tr.width[i]), z=1.5),
                                     color=_colour(rgb, 0.85))],
                texts=[TextPrimitive(pose=Pose(position=Vector3(x=x, y=y, z=2.2), orientation=_yaw(0.0)),
                                     billboard=True, font_size=12.0, scale_invariant=True, text=track_id,
                                     color=_colour((1.0, 1.0, 1.0)))]))
            if future > i + 1:
                truths.append(SceneEntity(timestamp=t, frame_id=FRAME, id=track_id,
                                          lines=[_line(xy[i:future], (0.2, 1.0, 0.3), 0.9, 0.12, 0.05)]))
        self._replace("obstacles", stamp_ns, boxes)
        self._replace("truth", stamp_ns, truths)

    def predictions(self, stamp_ns: int, preds: Iterable[ObstaclePrediction]) -> None:
        """Each obstacle's modes (or its one trajectory), most probable drawn thickest and reddest."""
        t = _stamp(stamp_ns)
        entities = []
        for p in preds:
            modes = [p.points] if p.modes is None else list(p.modes)
            probs = [1.0] if p.modes is None else [float(v) for v in p.mode_probabilities]
            entities.append(SceneEntity(timestamp=t, frame_id=FRAME, id=p.track_id, lines=[
                _line(m, (1.0, 0.2 + 0.6 * (1 - q), 0.2), 0.35 + 0.65 * q, 0.08 + 0.3 * q, 0.1)
                for m, q in zip(modes, probs, strict=True)]))
        self._replace("predictions", stamp_ns, entities)

    def _replace(self, kind: str, stamp_ns: int, entities: list[SceneEntity]) -> None:
        deletion = SceneEntityDeletion(timestamp=_stamp(stamp_ns), type=SceneEntityDeletionType.All)
        self._scene[kind].log(SceneUpdate(deletions=[deletion], entities=entities), log_time=stamp_ns)


def record_log(rec: SceneRecording, log: DriveLog, graph: LaneGraph | None) -> dict[str, Track]:
    """The map (where given) and every frame's obstacles and ground truth; returns the log's tracks."""
    tracks = tracks_from_log(log)
    if graph is not None and log.frames:
        rec.map(graph, log.frames[0].timestamp_ns)
    for frame in log.frames:
        rec.frame(frame.timestamp_ns, tracks, [o.track_id for o in frame.obstacles])
    return tracks


def export_scene(log_path: Path, out: Path, map_path: Path | None = None) -> None:
    """`fleetcast export-scene`: a plain log (and its map) as scene channels, printed as a one-line summary."""
    from core.logs.reader import read_log
    from core.maps.io import load_map

    graph = None if map_path is None else load_map(map_path.read_bytes())
    log = read_log(log_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with SceneRecording(out) as rec:
        tracks = record_log(rec, log, graph)
    lanes = "no map" if graph is None else f"{len(graph.lanes)} lanes"
    print(f"{out}: {len(log.frames)} frames, {len(tracks)} obstacles, {lanes}; open it in Foxglove (3D panel, "
          f"frame '{FRAME}')")
