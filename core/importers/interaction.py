"""Import the INTERACTION dataset (track CSVs and the location's Lanelet2 map) as drive logs and an area
map (docs/importers.md, "INTERACTION").

Tracks: `vehicle_tracks_NNN.csv` (track_id, frame_id, timestamp_ms, agent_type, x, y, vx, vy, psi_rad,
length, width) and, where it exists, the `pedestrian_tracks_NNN.csv` of the same recording (the same
columns without psi_rad, length and width), both at 10 Hz in the location's metric frame. One log per
recording, `<out>/logs/<location>_<NNN>.mcap`; a frame every 100 ms from the recording's first to its
last timestamp. Agent types: `car` and `truck` are vehicles; `pedestrian/bicycle` (the dataset does not
tell them apart) are pedestrians, heading along their velocity, 0.5 m square.

Map: the dataset's .osm files hold lat/lon made with Lanelet2's UTM projector at origin (0, 0), which is
UTM zone 31 with the projected origin subtracted: the same metric frame as the tracks. It is read with
that projection (tolerantly: split bounds joined, broken lanelets skipped) and written as Fleetcast JSON,
`<out>/map.json`, which the API accepts as it is.

Everything is parsed, built and validated before anything is written; `out` is published whole.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyproj

from core.errors import ConfigError, ImportDataError
from core.importers.staging import staged_directory
from core.logs.contract import DriveLog, LogMetadata, Obstacle, ObstacleType, PerceptionFrame
from core.logs.validate import DEFAULT_TOPICS, validate_log
from core.logs.writer import write_log
from core.maps.import_options import ImportReport, MapImportOptions
from core.maps.io import load_map
from core.maps.json_format import dump_lane_graph_json

VEHICLE_COLUMNS = ("track_id", "frame_id", "timestamp_ms", "agent_type", "x", "y", "vx", "vy", "psi_rad",
                   "length", "width")
PEDESTRIAN_COLUMNS = VEHICLE_COLUMNS[:8]
TYPES = {"car": ObstacleType.VEHICLE, "truck": ObstacleType.VEHICLE, "pedestrian/bicycle": ObstacleType.PEDESTRIAN}
PERSON_SIZE_M = 0.5
STEP_MS = 100
MAX_ROWS = 5_000_000  # per file; the largest INTERACTION recording has about 400,000


def interaction_projection() -> MapImportOptions:
    """How INTERACTION's lat/lon become its metric frame: UTM zone 31 minus the projected (0, 0)."""
    x0, y0 = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32631", always_xy=True).transform(0.0, 0.0)
    return MapImportOptions(projection="EPSG:32631", offset_x=float(x0), offset_y=float(y0))


@dataclass(frozen=True, slots=True)
class ImportedInteraction:
    location: str
    map_path: Path
    logs: list[Path]
    obstacles: dict[str, int]  # per log file name
    map_report: ImportReport


def import_interaction(vehicle_files: Iterable[Path | str], map_file: Path | str, out_dir: Path | str,
                       encoding: str = "json") -> ImportedInteraction:
    if encoding not in ("json", "protobuf"):
        raise ConfigError("log encoding must be 'json' or 'protobuf'", encoding=encoding)
    map_file = Path(map_file)
    report = ImportReport()
    try:
        graph = load_map(map_file.read_bytes(), "lanelet2", interaction_projection(), report)
    except OSError as e:
        raise ImportDataError(f"cannot read the map: {e}", file=str(map_file)) from e
    location = map_file.stem
    logs = []
    for path in sorted(Path(f) for f in vehicle_files):
        rows = read_tracks(path, VEHICLE_COLUMNS)
        people = path.with_name(path.name.replace("vehicle_tracks", "pedestrian_tracks"))
        if people != path and people.exists():
            rows += read_tracks(people, PEDESTRIAN_COLUMNS)
        name = f"{location}_{path.stem.removeprefix('vehicle_tracks_')}"
        log = tracks_to_log(rows, name, location)
        validate_log(log, DEFAULT_TOPICS, file=str(path))
        logs.append((name, log))
    if not logs:
        raise ImportDataError("no vehicle track files given", map=str(map_file))
    out = Path(out_dir)
    with staged_directory(out) as stage:
        (stage / "logs").mkdir()
        (stage / "map.json").write_bytes(dump_lane_graph_json(graph))
        for name, log in logs:
            write_log(stage / "logs" / f"{name}.mcap", log, encoding=encoding)
    return ImportedInteraction(location, out / "map.json", [out / "logs" / f"{n}.mcap" for n, _ in logs],
                               {f"{n}.mcap": len({o.track_id for f in log.frames for o in f.obstacles})
                                for n, log in logs}, report)


def read_tracks(path: Path, columns: tuple[str, ...]) -> list[dict]:
    """The rows of one track file; ImportDataError names the file and 1-based line of the first bad one."""
    try:
        fh = open(path, newline="", encoding="utf-8")  # noqa: SIM115 - closed below, errors name the line
    except OSError as e:
        raise ImportDataError(f"cannot read track file: {e}", file=str(path)) from e
    with fh:
        reader = csv.DictReader(fh)
        missing = [c for c in columns if c not in (reader.fieldnames or [])]
        if missing:
            raise ImportDataError(f"track file lacks columns {', '.join(missing)}", file=str(path), line=1)
        rows = []
        for line, row in enumerate(reader, start=2):
            if len(rows) >= MAX_ROWS:
                raise ImportDataError("track file has more rows than the limit", file=str(path), limit=MAX_ROWS)
            rows.append(_row(row, columns, path, line))
    return rows


def _row(row: dict, columns: tuple[str, ...], path: Path, line: int) -> dict:
    kind = TYPES.get(row["agent_type"])
    if kind is None:
        raise ImportDataError(f"agent_type is not one of {', '.join(TYPES)}", file=str(path), line=line,
                              agent_type=row["agent_type"][:40])
    try:
        values = {c: float(row[c]) for c in columns if c not in ("track_id", "agent_type")}
    except (TypeError, ValueError):
        raise ImportDataError("a numeric column is not a number", file=str(path), line=line) from None
    if not all(math.isfinite(v) for v in values.values()):
        raise ImportDataError("numbers must be finite", file=str(path), line=line)
    if values["timestamp_ms"] < 0 or values["timestamp_ms"] % STEP_MS:
        raise ImportDataError(f"timestamp_ms must be a non-negative multiple of {STEP_MS}", file=str(path),
                              line=line, timestamp_ms=values["timestamp_ms"])
    person = kind is ObstacleType.PEDESTRIAN
    heading = math.atan2(values["vy"], values["vx"]) if person else values["psi_rad"]
    size = (PERSON_SIZE_M, PERSON_SIZE_M) if person else (values["length"], values["width"])
    if not (size[0] > 0 and size[1] > 0):
        raise ImportDataError("length and width must be positive", file=str(path), line=line)
    # Vehicle and pedestrian files number their tracks independently: P-prefixed ids stay apart.
    track_id = row["track_id"] if person or not row["track_id"].isdigit() else f"V{row['track_id']}"
    return {"t": int(values["timestamp_ms"]), "obstacle": Obstacle(
        track_id, kind, values["x"], values["y"], heading, values["vx"], values["vy"], size[0], size[1]),
        "where": (str(path), line)}


def tracks_to_log(rows: list[dict], road_test_id: str, location: str) -> DriveLog:
    if not rows:
        raise ImportDataError("recording has no track rows", recording=road_test_id)
    by_step: dict[int, dict[str, Obstacle]] = {}
    for r in rows:
        frame = by_step.setdefault(r["t"] // STEP_MS, {})
        if r["obstacle"].track_id in frame:
            file, line = r["where"]
            raise ImportDataError("track appears twice at one timestamp", file=file, line=line,
                                  track_id=r["obstacle"].track_id)
        frame[r["obstacle"].track_id] = r["obstacle"]
    first, last = min(by_step), max(by_step)
    steps = np.arange(first, last + 1)
    frames = [PerceptionFrame(int(k) * STEP_MS * 1_000_000, list(by_step.get(int(k), {}).values())) for k in steps]
    return DriveLog(frames, LogMetadata(road_test_id=road_test_id, vehicle_id="interaction", area=location))
