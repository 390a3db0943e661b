"""import_commonroad on three real NGSIM Lankershim scenarios (../shared/data/ngsim; skipped where absent).

The expectations are read from the XML here with ElementTree, independently of the importer's parser.
"""

from __future__ import annotations

import gzip
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from core.importers.commonroad_scenarios import import_commonroad
from core.logs.reader import read_log
from core.maps.json_format import parse_lane_graph_json

# 13 and 14 overlap in time (14 starts 2 s later, 34 vehicles in both); 10 shares no moving vehicle.
NAMES = ["USA_Lanker-2_14_T-1", "USA_Lanker-2_10_T-1", "USA_Lanker-2_13_T-1"]


@pytest.fixture(scope="module")
def files(ngsim_dir: Path) -> list[Path]:
    return [ngsim_dir / f"{n}.xml.gz" for n in NAMES]


@pytest.fixture(scope="module")
def area(files, tmp_path_factory):
    (only,) = import_commonroad(files, tmp_path_factory.mktemp("ngsim"))
    return only


def _xml(path: Path) -> ET.Element:
    return ET.fromstring(gzip.decompress(path.read_bytes()))


def _first_left_point(root: ET.Element, lanelet_id: str) -> np.ndarray:
    p = root.find(f"lanelet[@id='{lanelet_id}']/leftBound/point")
    return np.array([float(p.findtext("x")), float(p.findtext("y"))])


def test_one_area_in_the_frame_of_the_first_sorted_scenario(area):
    assert area.map_id == "USA_Lanker-2"
    assert area.reference == "USA_Lanker-2_10_T-1"
    assert [s.benchmark_id for s in area.scenarios] == sorted(NAMES)
    assert [p.name for p in area.log_paths] == [f"{n}.mcap" for n in sorted(NAMES)]
    for s in area.scenarios:
        assert s.residual_std_m < 1e-4


def test_solved_offsets_match_the_lanelet_coordinates(area, files):
    ref = _xml(files[1])
    for s in area.scenarios:
        root = _xml(s.source)
        for lanelet_id in ("3498", "3716"):
            expected = _first_left_point(ref, lanelet_id) - _first_left_point(root, lanelet_id)
            np.testing.assert_allclose(s.offset_m, expected, atol=2e-4)
    assert np.linalg.norm(area.scenarios[1].offset_m) > 10.0  # a real shift, not a no-op


def test_map_is_the_reference_lane_graph(area, files):
    graph = parse_lane_graph_json(area.map_path.read_bytes())
    lanelets = _xml(files[1]).findall("lanelet")
    crosswalks = [e for e in lanelets if "crosswalk" in {t.text for t in e.findall("laneletType")}]
    assert len(graph.lanes) + len(graph.crosswalks) == len(lanelets)
    assert len(graph.crosswalks) == len(crosswalks)
    assert graph.junctions  # Lankershim has signalised intersections


def test_tracks_frames_and_metadata_match_the_xml(area):
    for s in area.scenarios:
        root = _xml(s.source)
        obstacles = root.findall("dynamicObstacle")
        log = read_log(s.log_path)
        assert {o.track_id for f in log.frames for o in f.obstacles} == {o.get("id") for o in obstacles}
        assert s.n_tracks == len(obstacles)
        last = max(
            int(st.findtext("time/exact"))
            for o in obstacles
            for st in [o.find("initialState"), *o.findall("trajectory/state")]
        )
        assert len(log.frames) == last + 1
        assert log.frames[0].timestamp_ns == 0 and log.frames[1].timestamp_ns == 100_000_000
        assert log.metadata.road_test_id == s.benchmark_id
        assert (log.metadata.vehicle_id, log.metadata.area) == ("ngsim", "USA_Lanker-2")
        assert log.ego_poses == [] and log.plans == []


def test_an_obstacle_is_its_xml_states_shifted_by_the_offset(area):
    s = area.scenarios[1]  # USA_Lanker-2_13_T-1, shifted against the reference
    obstacle = _xml(s.source).findall("dynamicObstacle")[0]
    states = [obstacle.find("initialState")] + obstacle.findall("trajectory/state")
    log = read_log(s.log_path)
    by_step = {k: {o.track_id: o for o in f.obstacles} for k, f in enumerate(log.frames)}
    length = float(obstacle.findtext("shape/rectangle/length"))
    for st in states:
        k = int(st.findtext("time/exact"))
        o = by_step[k][obstacle.get("id")]
        x = float(st.findtext("position/point/x")) + s.offset_m[0]
        y = float(st.findtext("position/point/y")) + s.offset_m[1]
        theta, v = float(st.findtext("orientation/exact")), float(st.findtext("velocity/exact"))
        assert (o.x, o.y) == pytest.approx((x, y), abs=1e-9)
        assert math.cos(o.heading - theta) == pytest.approx(1.0)
        assert (o.vx, o.vy) == pytest.approx((v * math.cos(theta), v * math.sin(theta)), abs=1e-9)
        assert o.length == length
    assert len(states) > 10


def test_overlapping_scenarios_form_one_group(area):
    assert area.overlap_groups == [["USA_Lanker-2_10_T-1"], ["USA_Lanker-2_13_T-1", "USA_Lanker-2_14_T-1"]]
    doc = json.loads(area.overlap_groups_path.read_text())
    (pair,) = doc["shared_pairs"]
    assert (pair["a"], pair["b"]) == ("USA_Lanker-2_13_T-1", "USA_Lanker-2_14_T-1")
    assert pair["n_shared_vehicles"] >= 30 and pair["b_starts_after_a_s"] == [2.0]
