"""The demo map: a junction, lanes with correctly placed neighbours, crosswalks, consistent links."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

from core.maps.json_format import dump_lane_graph_json, parse_lane_graph_json
from core.sim.demo_map import ARMS, demo_layout, demo_map


@pytest.fixture(scope="module")
def graph():
    return demo_map()


def _heading(line: np.ndarray, at_end: bool) -> float:
    d = line[-1] - line[-2] if at_end else line[1] - line[0]
    return float(np.arctan2(d[1], d[0]))


def _side(line: np.ndarray, p: np.ndarray) -> float:
    """Signed distance of p from the line's first segment direction (left positive)."""
    a, b = line[0], line[1]
    u = (b - a) / np.linalg.norm(b - a)
    return float(u[0] * (p[1] - a[1]) - u[1] * (p[0] - a[0]))


def test_map_round_trips_through_the_json_format(graph):
    again = parse_lane_graph_json(dump_lane_graph_json(graph))
    assert list(again.lanes) == list(graph.lanes)
    for lane_id, lane in graph.lanes.items():
        np.testing.assert_allclose(again.lanes[lane_id].centerline, lane.centerline)


def test_junction_lanes_lie_in_the_junction_and_cover_every_turn(graph):
    junction = Polygon(graph.junctions["J"].polygon)
    assert junction.contains(Point(0.0, 0.0))
    junction_lanes = [lane for lane in graph.lanes.values() if lane.junction_id == "J"]
    assert len(junction_lanes) == 16  # 4 arms x (2 straight + 1 left + 1 right)
    turns = {"left": 0, "right": 0, "straight": 0}
    for lane in junction_lanes:
        assert junction.buffer(0.01).contains(LineString(lane.centerline))
        change = np.angle(np.exp(1j * (_heading(lane.centerline, True) - _heading(lane.centerline, False))))
        if abs(change) < np.radians(2):
            turns["straight"] += 1
        elif abs(change - np.pi / 2) < np.radians(2):
            turns["left"] += 1
        elif abs(change + np.pi / 2) < np.radians(2):
            turns["right"] += 1
    assert turns == {"left": 4, "right": 4, "straight": 8}


def test_links_are_geometrically_continuous(graph):
    for lane in graph.lanes.values():
        for nxt in lane.successors:
            assert lane.id in graph.lanes[nxt].predecessors
            np.testing.assert_allclose(lane.centerline[-1], graph.lanes[nxt].centerline[0], atol=1e-9)


def test_neighbours_are_one_lane_width_away_on_the_named_side(graph):
    checked = 0
    for lane in graph.lanes.values():
        for other_id, same, sign in (
            (lane.left_neighbor, lane.left_same_direction, 1.0),
            (lane.right_neighbor, lane.right_same_direction, -1.0),
        ):
            if other_id is None:
                continue
            other = graph.lanes[other_id]
            mid = other.centerline[len(other.centerline) // 2]
            offset = _side(lane.centerline, mid)
            assert offset * sign == pytest.approx(lane.width_m, abs=0.05), (lane.id, other_id)
            parallel = np.cos(_heading(lane.centerline, False) - _heading(other.centerline, False))
            assert parallel == pytest.approx(1.0 if same else -1.0, abs=1e-6), (lane.id, other_id)
            checked += 1
    assert checked > 40
    assert graph.lanes["N_in_0"].left_neighbor == "N_out_0"
    assert graph.lanes["N_in_0"].left_same_direction is False
    assert graph.lanes["N_in_0"].right_neighbor == "N_in_1"


def test_crosswalks_cross_each_arm_just_outside_the_junction(graph):
    junction = Polygon(graph.junctions["J"].polygon)
    assert sorted(graph.crosswalks) == [f"C_{arm}" for arm in sorted(ARMS)]
    for arm in ARMS:
        walk = Polygon(graph.crosswalks[f"C_{arm}"].polygon)
        assert not walk.intersects(junction)
        assert walk.distance(junction) < 3.0
        crossed = {lane.id for lane in graph.lanes.values() if LineString(lane.centerline).intersects(walk)}
        # The crosswalk spans the whole road: both lanes in and both lanes out of that arm.
        assert {f"{arm}_in_0", f"{arm}_in_1", f"{arm}_out_0", f"{arm}_out_1"} <= crossed


def test_straight_section_has_three_lanes_each_way_and_a_lane_drop(graph):
    section = [lane_id for lane_id in graph.lanes if lane_id.startswith("X_")]
    assert len(section) == 6
    assert graph.lanes["X_in_2"].successors == []  # ends: traffic there must merge
    assert graph.lanes["X_out_2"].predecessors == []  # begins after the two-lane arm
    assert graph.lanes["X_in_1"].successors == ["W_in_1"]
    length = np.linalg.norm(graph.lanes["X_in_0"].centerline[-1] - graph.lanes["X_in_0"].centerline[0])
    assert length == pytest.approx(250.0)


def test_crossing_ends_are_on_the_sidewalk_past_the_road_edge():
    layout = demo_layout()
    for cid, (a, b) in layout.crossing_ends.items():
        walk = Polygon(layout.graph.crosswalks[cid].polygon)
        assert walk.buffer(1e-6).contains(Point(a)) and walk.buffer(1e-6).contains(Point(b))
        assert np.linalg.norm(b - a) == pytest.approx(16.0)
