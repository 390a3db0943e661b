"""Import Argoverse 2 motion-forecasting scenarios (scenario parquet + log map JSON) as drive logs and one
area map per city (docs/importers.md, "Argoverse 2").

A scenario directory holds `scenario_<id>.parquet` (one row per track and timestep: observed, track_id,
object_type, object_category, timestep, position_x/y, heading, velocity_x/y, scenario_id,
start_timestamp, end_timestamp, num_timestamps, focal_track_id, city) and `log_map_archive_<id>.json`
(lane_segments, pedestrian_crossings, drivable_areas) in the same city frame. Each scenario becomes one
log, `<out>/<city>/logs/<scenario id>.mcap`, with every track over all 11 s (observed and future: a log
is what was recorded). The scenarios' local maps of one city are merged by lane-segment id into
`<out>/<city>/map.json`: Argoverse's `is_intersection` lanes become junctions (core/maps/junctions.py),
crosswalks come from the two edges of each pedestrian crossing.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.errors import ConfigError, ImportDataError
from core.importers.staging import staged_directory
from core.logs.contract import DriveLog, LogMetadata, Obstacle, ObstacleType, PerceptionFrame
from core.logs.validate import DEFAULT_TOPICS, validate_log
from core.logs.writer import write_log
from core.maps.geometry import midline_and_width
from core.maps.import_options import ImportReport
from core.maps.json_format import dump_lane_graph_json
from core.maps.junctions import derive_junctions
from core.maps.model import Crosswalk, Lane, LaneGraph
from core.maps.validate import validate_lane_graph

COLUMNS = ("track_id", "object_type", "timestep", "position_x", "position_y", "heading", "velocity_x",
           "velocity_y", "scenario_id", "start_timestamp", "city")
# Argoverse 2 gives no extents: a typical footprint per object type (length, width, m).
TYPES = {"vehicle": (ObstacleType.VEHICLE, 4.5, 1.9), "bus": (ObstacleType.VEHICLE, 12.0, 2.6),
         "pedestrian": (ObstacleType.PEDESTRIAN, 0.5, 0.5), "cyclist": (ObstacleType.BICYCLE, 1.8, 0.6),
         "motorcyclist": (ObstacleType.BICYCLE, 2.0, 0.8), "riderless_bicycle": (ObstacleType.BICYCLE, 1.8, 0.6),
         "static": (ObstacleType.UNKNOWN, 1.0, 1.0), "background": (ObstacleType.UNKNOWN, 1.0, 1.0),
         "construction": (ObstacleType.UNKNOWN, 1.0, 1.0), "unknown": (ObstacleType.UNKNOWN, 1.0, 1.0)}
STEP_NS = 100_000_000  # 10 Hz
MAX_ROWS = 200_000  # per scenario; a real one has a few thousand


@dataclass
class ImportedCity:
    city: str
    map_path: Path
    logs: list[Path] = field(default_factory=list)
    report: ImportReport = field(default_factory=ImportReport)


def import_argoverse2(scenario_dirs: Iterable[Path | str], out_dir: Path | str,
                      encoding: str = "json") -> list[ImportedCity]:
    if encoding not in ("json", "protobuf"):
        raise ConfigError("log encoding must be 'json' or 'protobuf'", encoding=encoding)
    by_city: dict[str, tuple[dict, list[tuple[str, DriveLog]], ImportReport]] = {}
    for directory in sorted(Path(d) for d in scenario_dirs):
        parquet = _one(directory, "scenario_*.parquet")
        archive = _one(directory, "log_map_archive_*.json")
        log, city = scenario_log(parquet)
        validate_log(log, DEFAULT_TOPICS, file=str(parquet))
        maps, logs, report = by_city.setdefault(city, ({}, [], ImportReport()))
        _merge_map(maps, archive, report)
        logs.append((log.metadata.road_test_id, log))
    if not by_city:
        raise ImportDataError("no scenario directories given")
    built = {city: (city_map(json_maps, report), logs, report) for city, (json_maps, logs, report) in by_city.items()}
    out = Path(out_dir)
    done = []
    with staged_directory(out) as stage:
        for city, (graph, logs, report) in sorted(built.items()):
            (stage / city / "logs").mkdir(parents=True)
            (stage / city / "map.json").write_bytes(dump_lane_graph_json(graph))
            imported = ImportedCity(city, out / city / "map.json", report=report)
            for scenario_id, log in logs:
                write_log(stage / city / "logs" / f"{scenario_id}.mcap", log, encoding=encoding)
                imported.logs.append(out / city / "logs" / f"{scenario_id}.mcap")
            done.append(imported)
    return done


def _one(directory: Path, pattern: str) -> Path:
    found = sorted(directory.glob(pattern))
    if len(found) != 1:
        raise ImportDataError(f"a scenario directory must hold exactly one {pattern}", directory=str(directory),
                              found=len(found))
    return found[0]


def scenario_log(path: Path) -> tuple[DriveLog, str]:
    import pyarrow.parquet as pq  # only this importer needs parquet

    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as e:
        raise ImportDataError(f"not a readable parquet file: {e}", file=str(path)) from e
    missing = [c for c in COLUMNS if c not in table.column_names]
    if missing:
        raise ImportDataError(f"scenario lacks columns {', '.join(missing)}", file=str(path))
    if table.num_rows == 0 or table.num_rows > MAX_ROWS:
        raise ImportDataError(f"scenario must have 1 to {MAX_ROWS} rows", file=str(path), rows=table.num_rows)
    cols = {c: table.column(c).to_pylist() for c in COLUMNS}
    scenario_id, city, start = str(cols["scenario_id"][0]), str(cols["city"][0]), int(cols["start_timestamp"][0])
    frames: dict[int, list[Obstacle]] = {}
    seen: set[tuple[str, int]] = set()
    for i in range(table.num_rows):
        kind = TYPES.get(cols["object_type"][i])
        if kind is None:
            raise ImportDataError(f"object_type is not one of {', '.join(TYPES)}", file=str(path), row=i,
                                  object_type=str(cols["object_type"][i])[:40])
        values = [cols[c][i] for c in ("position_x", "position_y", "heading", "velocity_x", "velocity_y")]
        if any(v is None or not np.isfinite(v) for v in values):
            raise ImportDataError("positions, heading and velocity must be finite numbers", file=str(path), row=i)
        step, track = int(cols["timestep"][i]), str(cols["track_id"][i])
        if step < 0 or (track, step) in seen:
            raise ImportDataError("timestep must be non-negative and a track appear once per timestep",
                                  file=str(path), row=i, track_id=track, timestep=step)
        seen.add((track, step))
        x, y, heading, vx, vy = (float(v) for v in values)
        frames.setdefault(step, []).append(Obstacle(track, kind[0], x, y, heading, vx, vy, kind[1], kind[2]))
    steps = range(min(frames), max(frames) + 1)
    log = DriveLog([PerceptionFrame(start + k * STEP_NS, frames.get(k, [])) for k in steps],
                   LogMetadata(road_test_id=scenario_id, vehicle_id="argoverse2", area=city))
    return log, city


def _merge_map(segments: dict, archive: Path, report: ImportReport) -> None:
    try:
        doc = json.loads(archive.read_text(encoding="utf-8"))
        lanes, crossings = doc["lane_segments"], doc.get("pedestrian_crossings", {})
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ImportDataError(f"not an Argoverse 2 log map: {e}", file=str(archive)) from e
    for kind, items in (("lane", lanes), ("crossing", crossings)):
        for key, item in items.items():
            known = segments.setdefault(kind, {})
            if str(key) in known and known[str(key)] != item:
                report.repair(kind, str(key), f"differs in {archive.name} from an earlier scenario's map: "
                              "the first is kept")
                continue
            known.setdefault(str(key), item)


def city_map(segments: dict, report: ImportReport) -> LaneGraph:
    """One lane graph from a city's merged lane segments and crossings."""
    raw = segments.get("lane", {})
    lanes: dict[str, Lane] = {}
    intersection: set[str] = set()
    for key, seg in raw.items():
        try:
            left, right = _xy(seg["left_lane_boundary"]), _xy(seg["right_lane_boundary"])
        except (KeyError, TypeError, ValueError):
            report.skip("lane", key, "its boundaries are not lists of {x, y} points")
            continue
        if len(left) < 2 or len(right) < 2:
            report.skip("lane", key, "a boundary has fewer than 2 points")
            continue
        centerline, width = midline_and_width(left, right)
        lanes[key] = Lane(id=key, centerline=centerline, width_m=width, left_boundary=left, right_boundary=right)
        if seg.get("is_intersection"):
            intersection.add(key)
    for key, lane in lanes.items():
        seg = raw[key]
        for rel in ("successors", "predecessors"):
            ids = [str(i) for i in seg.get(rel, [])]
            # A local map ends a few tens of metres out: references past its edge are dropped, not errors.
            setattr(lane, rel, [i for i in ids if i in lanes and i != key])
        for side in ("left", "right"):
            other = seg.get(f"{side}_neighbor_id")
            if other is not None and str(other) in lanes and str(other) != key:
                o = lanes[str(other)]
                same = float(np.dot(lane.centerline[-1] - lane.centerline[0], o.centerline[-1] - o.centerline[0])) > 0
                setattr(lane, f"{side}_neighbor", str(other))
                setattr(lane, f"{side}_same_direction", same)
    crosswalks = {}
    for key, c in segments.get("crossing", {}).items():
        try:
            ring = np.vstack([_xy(c["edge1"]), _xy(c["edge2"])[::-1]])
        except (KeyError, TypeError, ValueError):
            report.skip("crossing", key, "its edges are not lists of {x, y} points")
            continue
        crosswalks[key] = Crosswalk(key, ring)
    graph = LaneGraph(lanes=lanes, crosswalks=crosswalks)
    derive_junctions(graph, intersection)
    validate_lane_graph(graph)
    return graph


def _xy(points: list[dict]) -> np.ndarray:
    return np.asarray([[float(p["x"]), float(p["y"])] for p in points], dtype=np.float64).reshape(-1, 2)
