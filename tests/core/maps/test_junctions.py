"""Junctions derived where lanelets of different routes overlap or cross (core/maps/junctions.py), on a
Lanelet2 four-way intersection and on the small fixture map."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Polygon

from core.maps.index import MapIndex
from core.maps.junctions import derive_junctions
from core.maps.lanelet2 import parse_lanelet2_osm
from core.maps.model import Junction
from tests.core.maps.intersection_osm import ARMS, intersection_osm
from tests.core.maps.osm_fixture import build_osm

CONNECTORS = sorted(f"{arm}-{turn}" for arm in ARMS for turn in ("straight", "left", "right"))


@pytest.mark.parametrize("turn_tags", [True, False])
def test_a_four_way_intersection_gets_one_junction_of_its_twelve_connectors(turn_tags: bool) -> None:
    graph = parse_lanelet2_osm(intersection_osm(turn_tags=turn_tags))
    assert len(graph.lanes) == 20 and list(graph.junctions) == ["junction-e-left"]
    inside = sorted(k for k, lane in graph.lanes.items() if lane.junction_id == "junction-e-left")
    assert inside == CONNECTORS
    outline = Polygon(graph.junctions["junction-e-left"].polygon)
    # The union of the connectors covers the box between the arms' ends, and nothing of the arms.
    assert outline.is_valid and outline.contains(Polygon([(-9, -3), (9, -3), (9, 3), (-9, 3)]))
    assert 14 * 14 < outline.area < 20.5 * 20.5
    index = MapIndex(graph)
    assert index.junction_at(0.0, 0.0) == "junction-e-left"
    assert index.junction_at(-30.0, -1.75) is None and index.junction_at(1.75, 40.0) is None


def test_routes_through_the_junction_follow_the_lanelets() -> None:
    graph = parse_lanelet2_osm(intersection_osm())
    assert sorted(graph.lanes["e-in"].successors) == ["e-left", "e-right", "e-straight"]
    assert graph.lanes["e-left"].successors == ["n-out"] and graph.lanes["e-right"].successors == ["s-out"]


def test_a_fork_is_a_junction_and_lanes_that_only_touch_are_not() -> None:
    # The small map: A forks into C (straight on) and D (turning off north-east); the two overlap
    # where they leave A. A, R and W lie side by side and only share bounds.
    graph = parse_lanelet2_osm(build_osm())
    assert list(graph.junctions) == ["junction-C"]
    assert sorted(k for k, lane in graph.lanes.items() if lane.junction_id) == ["C", "D"]


def test_a_map_with_junctions_keeps_them() -> None:
    graph = parse_lanelet2_osm(intersection_osm())
    given = {"j": Junction("j", np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]))}
    graph.junctions = dict(given)
    derive_junctions(graph)
    assert graph.junctions == given
