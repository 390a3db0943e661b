from __future__ import annotations

import math

import numpy as np
import pytest

from core.maps.commonroad import parse_commonroad_map
from core.maps.index import LaneMatch, MapIndex, UnknownLaneError, wrap_angle
from core.maps.model import LaneGraph
from tests.core.maps.helpers import junction_graph, lane, ngsim_file, straight, two_way_road


def test_nearest_lane_without_heading_is_the_closest_centerline() -> None:
    index = MapIndex(two_way_road())
    matches = index.nearest_lanes(30.0, 1.5)
    assert [m.lane_id for m in matches] == ["east", "west", "east_right"]
    east, west, right = matches
    assert east == LaneMatch("east", pytest.approx(1.5), pytest.approx(30.0), pytest.approx(1.5), None)
    # The west-bound lane runs from x=100: s counts from its start, and the point is on its left.
    assert west.distance_m == pytest.approx(2.0) and west.s_m == pytest.approx(70.0)
    assert west.lateral_m == pytest.approx(2.0)
    assert right.lateral_m == pytest.approx(5.0)  # left of the right-hand lane


def test_heading_filter_rejects_the_opposite_lane() -> None:
    index = MapIndex(two_way_road())
    # Closer to the east-bound centerline, but driving west: only the west-bound lane fits.
    west_bound = index.nearest_lanes(30.0, 1.5, heading=math.pi)
    assert [m.lane_id for m in west_bound] == ["west"]
    assert west_bound[0].heading_diff_rad == pytest.approx(0.0)
    east_bound = index.nearest_lanes(30.0, 1.5, heading=0.3)
    assert [m.lane_id for m in east_bound] == ["east", "east_right"]
    assert east_bound[0].heading_diff_rad == pytest.approx(0.3)
    # 0.3 rad off is rejected when the tolerance is tighter.
    assert index.nearest_lanes(30.0, 1.5, heading=0.3, max_heading_diff_rad=0.2) == []


def test_lateral_sign_right_of_lane_is_negative() -> None:
    index = MapIndex(two_way_road())
    (match,) = index.nearest_lanes(60.0, -1.0, heading=0.0, k=1)
    assert match.lane_id == "east" and match.lateral_m == pytest.approx(-1.0)
    (match,) = index.nearest_lanes(60.0, 4.5, heading=math.pi, k=1)
    assert match.lane_id == "west" and match.lateral_m == pytest.approx(-1.0)  # north is west's right


def test_max_distance_and_k() -> None:
    index = MapIndex(two_way_road())
    assert [m.lane_id for m in index.nearest_lanes(30.0, 1.5, max_distance_m=1.6)] == ["east"]
    assert [m.lane_id for m in index.nearest_lanes(30.0, 1.5, k=2)] == ["east", "west"]
    assert index.nearest_lanes(30.0, 50.0) == []


def test_projection_beyond_the_lane_end_is_clamped() -> None:
    index = MapIndex(two_way_road())
    (match,) = index.nearest_lanes(102.0, 0.0, heading=0.0, k=1)
    assert match.lane_id == "east" and match.s_m == pytest.approx(100.0)
    assert match.distance_m == pytest.approx(2.0)


def test_lanes_within_radius_nearest_first() -> None:
    index = MapIndex(two_way_road())
    assert index.lanes_within(30.0, 1.5, 2.5) == ["east", "west"]
    assert index.lanes_within(30.0, 1.5, 10.0) == ["east", "west", "east_right"]
    assert index.lanes_within(30.0, 40.0, 10.0) == []


def test_junction_at() -> None:
    index = MapIndex(junction_graph())
    assert index.junction_at(60.0, 5.0) == "J"
    assert index.junction_at(50.0, 0.0) == "J"  # on the edge
    assert index.junction_at(49.0, 0.0) is None
    assert MapIndex(two_way_road()).junction_at(0.0, 0.0) is None  # a map without junctions


def test_lane_sequences_branch_at_a_junction() -> None:
    index = MapIndex(junction_graph())
    # 10 m left on `in`, then each 20 m branch covers the remaining 20 m.
    assert index.lane_sequences_ahead("in", 40.0, 30.0) == [
        ["in", "left"],
        ["in", "straight"],
        ["in", "right"],
    ]
    # 50 m ahead: only `straight` continues; the turns end where their successors end.
    assert index.lane_sequences_ahead("in", 40.0, 50.0) == [
        ["in", "left"],
        ["in", "straight", "out"],
        ["in", "right"],
    ]
    assert index.lane_sequences_ahead("in", 40.0, 50.0, max_sequences=2) == [
        ["in", "left"],
        ["in", "straight", "out"],
    ]
    # The length fits on the current lane: no successor is needed.
    assert index.lane_sequences_ahead("in", 10.0, 30.0) == [["in"]]


def test_lane_sequences_stop_at_a_loop() -> None:
    ring = LaneGraph(
        lanes={
            "a": lane("a", straight(0, 0, 10, 0), successors=["b"], predecessors=["b"]),
            "b": lane("b", straight(10, 0, 0, 0.1), successors=["a"], predecessors=["a"]),
        }
    )
    assert MapIndex(ring).lane_sequences_ahead("a", 0.0, 1000.0) == [["a", "b"]]


def test_point_and_heading_along_a_lane() -> None:
    graph = LaneGraph(lanes={"l": lane("l", np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 0.0], [10.0, 10.0]]))})
    index = MapIndex(graph)
    assert index.lane_length("l") == pytest.approx(20.0)
    assert index.lane_point_at("l", 5.0) == pytest.approx((5.0, 0.0))
    assert index.lane_point_at("l", 15.0) == pytest.approx((10.0, 5.0))
    assert index.lane_point_at("l", 99.0) == pytest.approx((10.0, 10.0))
    assert index.lane_point_at("l", -1.0) == pytest.approx((0.0, 0.0))
    assert index.lane_heading_at("l", 5.0) == pytest.approx(0.0)
    # At the corner vertex the repeated point is skipped and the next segment's heading applies.
    assert index.lane_heading_at("l", 10.0) == pytest.approx(math.pi / 2)
    assert index.lane_heading_at("l", 20.0) == pytest.approx(math.pi / 2)


def test_unknown_lane_is_a_typed_error() -> None:
    index = MapIndex(two_way_road())
    with pytest.raises(UnknownLaneError) as err:
        index.lane_sequences_ahead("nope", 0.0, 10.0)
    assert err.value.where == {"lane": "nope"}
    assert isinstance(err.value, KeyError)


def test_wrap_angle() -> None:
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(0.25) == pytest.approx(0.25)


def test_lankershim_sequences_branch_into_the_intersection() -> None:
    graph = parse_commonroad_map(ngsim_file("USA_Lanker-1_10_T-1.xml.gz"))
    index = MapIndex(graph)
    # Lanelet 3570 leads into intersection 3780 and splits there into straight on (3632) and a right
    # turn (3678); each continues into a lanelet beyond the intersection.
    sequences = index.lane_sequences_ahead("3570", 0.0, index.lane_length("3570") + 30.0)
    assert [s[:2] for s in sequences] == [["3570", "3632"], ["3570", "3678"]]
    assert all(graph.lanes[s[1]].junction_id == "3780" for s in sequences)
    assert all(graph.lanes[s[2]].junction_id is None for s in sequences)
