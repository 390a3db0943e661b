"""INTERACTION files in the published format, written by the tests: the four-way intersection of
tests/core/maps/intersection_osm.py as a location map with lat/lon nodes (Lanelet2's UTM projector at
origin (0, 0), as the dataset's maps are), and a recording of vehicles and people driven through it."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pyproj

from core.importers.interaction import PEDESTRIAN_COLUMNS, VEHICLE_COLUMNS, interaction_projection
from core.logs.contract import ObstacleType
from core.maps.lanelet2 import parse_lanelet2_osm
from tests.core.maps.intersection_osm import intersection_log, intersection_osm


def location_osm() -> bytes:
    """The intersection with every node's local_x/local_y turned into the lat/lon the dataset would hold."""
    p = interaction_projection()
    to_wgs84 = pyproj.Transformer.from_crs(p.projection, "EPSG:4326", always_xy=True)

    def node(match: re.Match) -> str:
        x, y = float(match.group(2)), float(match.group(3))
        lon, lat = to_wgs84.transform(x + p.offset_x, y + p.offset_y)
        return f'<node id="{match.group(1)}" lat="{lat!r}" lon="{lon!r}"/>'

    text = intersection_osm().decode()
    text = re.sub(r'<node id="([^"]+)" lat="0" lon="0"><tag k="local_x" v="([^"]+)"/><tag k="local_y" v="([^"]+)"/>'
                  r"</node>", node, text)
    return text.encode()


def write_recording(directory: Path, number: int, seed: int, seconds: float = 40.0) -> Path:
    """vehicle_tracks_NNN.csv (and pedestrian_tracks_NNN.csv, two people crossing) in `directory`."""
    log = intersection_log(parse_lanelet2_osm(intersection_osm()), seed, seconds)
    vehicles = directory / f"vehicle_tracks_{number:03d}.csv"
    with open(vehicles, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(VEHICLE_COLUMNS)
        for k, frame in enumerate(log.frames):
            for o in frame.obstacles:
                if o.type is ObstacleType.VEHICLE:
                    w.writerow([o.track_id.removeprefix("car-"), k + 1, (k + 1) * 100, "car", f"{o.x:.3f}",
                                f"{o.y:.3f}", f"{o.vx:.3f}", f"{o.vy:.3f}", f"{o.heading:.3f}", o.length, o.width])
    with open(directory / f"pedestrian_tracks_{number:03d}.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(PEDESTRIAN_COLUMNS)
        for k in range(len(log.frames)):
            for i, (x0, vx) in enumerate(((-12.0, 1.2), (12.0, -1.4))):
                w.writerow([f"P{i + 1}", k + 1, (k + 1) * 100, "pedestrian/bicycle", f"{x0 + vx * k * 0.1:.3f}",
                            f"{-12.0 - i:.3f}", f"{vx:.3f}", "0.000"])
    return vehicles
