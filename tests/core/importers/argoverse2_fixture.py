"""Argoverse 2 motion-forecasting files in the published format, written by the tests: the four-way
intersection of tests/core/maps/intersection_osm.py as a log map archive in a city frame, and scenarios
of vehicles driving through it as scenario parquet files (the columns of the av2 API's schema)."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from core.maps.lanelet2 import parse_lanelet2_osm
from tests.core.maps.intersection_osm import intersection_log, intersection_osm

CITY_OFFSET = (4200.0, 1800.0)  # city frames are metres far from their origin
CITY = "austin"


def _points(xy) -> list[dict]:
    return [{"x": float(x) + CITY_OFFSET[0], "y": float(y) + CITY_OFFSET[1], "z": 150.0} for x, y in xy]


def log_map_archive() -> dict:
    graph = parse_lanelet2_osm(intersection_osm(turn_tags=False))
    ids = {k: 100_000 + i for i, k in enumerate(graph.lanes)}  # integer ids, as Argoverse's
    lanes = {}
    for k, lane in graph.lanes.items():
        lanes[str(ids[k])] = {
            "id": ids[k], "is_intersection": k.split("-")[1] in ("straight", "left", "right"),
            "lane_type": "VEHICLE", "left_lane_boundary": _points(lane.left_boundary),
            "right_lane_boundary": _points(lane.right_boundary), "left_lane_mark_type": "NONE",
            "right_lane_mark_type": "NONE", "successors": [ids[s] for s in lane.successors] + [999_999],
            "predecessors": [ids[p] for p in lane.predecessors], "right_neighbor_id": None, "left_neighbor_id": None}
    crossing = {"id": 7, "edge1": _points([(-14.0, -3.5), (-14.0, 3.5)]),
                "edge2": _points([(-12.0, -3.5), (-12.0, 3.5)])}
    return {"lane_segments": lanes, "pedestrian_crossings": {"7": crossing}, "drivable_areas": {}}


def write_scenario(directory: Path, seed: int) -> Path:
    """`directory/<id>/scenario_<id>.parquet` and `log_map_archive_<id>.json`; returns the scenario directory."""
    scenario_id = f"0000{seed:04d}-a1b2-c3d4"
    out = directory / scenario_id
    out.mkdir(parents=True)
    log = intersection_log(parse_lanelet2_osm(intersection_osm()), seed, seconds=11.0)
    start = 315_967_000_000_000_000 + seed * 10**12
    rows: dict[str, list] = {c: [] for c in (
        "observed", "track_id", "object_type", "object_category", "timestep", "position_x", "position_y", "heading",
        "velocity_x", "velocity_y", "scenario_id", "start_timestamp", "end_timestamp", "num_timestamps",
        "focal_track_id", "city")}
    for step, frame in enumerate(log.frames[:110]):
        for o in frame.obstacles:
            for c, v in (("observed", step < 50), ("track_id", o.track_id.removeprefix("car-")),
                         ("object_type", "vehicle"), ("object_category", 3 if o.track_id == "car-0" else 2),
                         ("timestep", step), ("position_x", o.x + CITY_OFFSET[0]), ("position_y", o.y + CITY_OFFSET[1]),
                         ("heading", o.heading), ("velocity_x", o.vx), ("velocity_y", o.vy),
                         ("scenario_id", scenario_id), ("start_timestamp", start),
                         ("end_timestamp", start + 109 * 100_000_000), ("num_timestamps", 110),
                         ("focal_track_id", "0"), ("city", CITY)):
                rows[c].append(v)
    pq.write_table(pa.table(rows), out / f"scenario_{scenario_id}.parquet")
    (out / f"log_map_archive_{scenario_id}.json").write_text(json.dumps(log_map_archive()))
    return out
