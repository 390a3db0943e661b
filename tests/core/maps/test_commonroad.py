from __future__ import annotations

import gzip
import pyexpat
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from core.errors import MapImportError
from core.maps.commonroad import parse_commonroad_map
from core.maps.index import MapIndex
from core.maps.xml_input import gunzip_bounded
from tests.core.maps.helpers import assert_graphs_equal, ngsim_file


def _lanelet(lanelet_id: str, left: list, right: list, extra: str = "", types: str = "urban") -> str:
    def bound(name: str, pts: list) -> str:
        points = "".join(f"<point><x>{x}</x><y>{y}</y></point>" for x, y in pts)
        return f"<{name}>{points}</{name}>"

    return (
        f'<lanelet id="{lanelet_id}">{bound("leftBound", left)}{bound("rightBound", right)}{extra}'
        f"<laneletType>{types}</laneletType></lanelet>"
    )


def _scenario(*elements: str) -> bytes:
    return (
        '<?xml version="1.0"?><commonRoad commonRoadVersion="2020a">' + "".join(elements) + "</commonRoad>"
    ).encode()


# --- real NGSIM files -------------------------------------------------------------------------------


def test_lankershim_lanelets_and_relations() -> None:
    graph = parse_commonroad_map(ngsim_file("USA_Lanker-1_10_T-1.xml.gz"))
    assert len(graph.lanes) == 95
    assert graph.crosswalks == {}
    lane = graph.lanes["3419"]
    assert lane.successors == ["3432"] and lane.predecessors == []
    assert (lane.left_neighbor, lane.left_same_direction) == ("3464", False)
    assert (lane.right_neighbor, lane.right_same_direction) == ("3422", True)
    # trafficSignRef 3681 is an R2-1 speed limit sign of 13.4112 m/s (30 mph).
    assert lane.speed_limit_mps == pytest.approx(13.4112)
    # CommonRoad center vertices: the midpoints of corresponding bound points.
    np.testing.assert_allclose(
        lane.centerline[0], [(30.6183386 + 27.9870954) / 2, (53.7152105 + 55.0677449) / 2]
    )
    assert 2.9 < lane.width_m < 3.2
    widths = [lane.width_m for lane in graph.lanes.values()]
    assert 2.5 < min(widths) and max(widths) < 6.5


def test_lankershim_intersection_becomes_a_junction() -> None:
    graph = parse_commonroad_map(ngsim_file("USA_Lanker-1_10_T-1.xml.gz"))
    assert list(graph.junctions) == ["3780"]
    members = sorted(k for k, lane in graph.lanes.items() if lane.junction_id == "3780")
    assert len(members) == 20
    # The lanelets that lead into the intersection are not part of it.
    assert graph.lanes["3561"].junction_id is None and "3671" in members
    hull = Polygon(graph.junctions["3780"].polygon)
    assert hull.is_valid and 1500 < hull.area < 2200
    for lane_id in members:
        lane = graph.lanes[lane_id]
        assert hull.buffer(1e-6).contains(Polygon(np.vstack([lane.left_boundary, lane.right_boundary[::-1]])))

    index = MapIndex(graph)
    cx, cy = hull.centroid.x, hull.centroid.y
    assert index.junction_at(cx, cy) == "3780"
    x, y = index.lane_point_at("3419", 0.0)  # upstream on the approach
    assert index.junction_at(x, y) is None


def test_lankershim_2_has_two_intersections() -> None:
    graph = parse_commonroad_map(ngsim_file("USA_Lanker-2_10_T-1.xml.gz"))
    assert len(graph.lanes) == 116
    assert sorted(graph.junctions) == ["3839", "3844"]
    counts = {j: sum(lane.junction_id == j for lane in graph.lanes.values()) for j in graph.junctions}
    assert counts == {"3839": 20, "3844": 5}
    assert not Polygon(graph.junctions["3839"].polygon).intersects(Polygon(graph.junctions["3844"].polygon))


def test_us101_freeway_has_no_junctions() -> None:
    graph = parse_commonroad_map(ngsim_file("USA_US101-22_1_T-1.xml.gz"))
    assert len(graph.lanes) == 18
    assert graph.junctions == {}
    assert all(lane.speed_limit_mps is None for lane in graph.lanes.values())


def test_plain_and_gzipped_bytes_give_the_same_graph() -> None:
    raw = ngsim_file("USA_US101-10_1_T-1.xml.gz")
    assert_graphs_equal(parse_commonroad_map(raw), parse_commonroad_map(gzip.decompress(raw)))


def test_recorded_cars_match_lanes_in_their_direction() -> None:
    """The map frame is the scenario's frame: moving cars lie on a lane heading their way."""

    raw = ngsim_file("USA_Lanker-1_10_T-1.xml.gz")
    index = MapIndex(parse_commonroad_map(raw))
    states = []
    for state in ET.fromstring(gzip.decompress(raw)).iter("state"):
        speed = float(state.findtext("velocity/exact"))
        if speed > 2.0:
            x, y = float(state.findtext("position/point/x")), float(state.findtext("position/point/y"))
            states.append((x, y, float(state.findtext("orientation/exact"))))
    assert len(states) > 100
    matched = sum(bool(index.nearest_lanes(x, y, h, max_distance_m=3.0)) for x, y, h in states)
    assert matched / len(states) > 0.97
    # Turned around, the cars are on no lane going their way: the heading filter is doing the work.
    reversed_matches = sum(
        bool(index.nearest_lanes(x, y, h + np.pi, max_distance_m=1.0, max_heading_diff_rad=0.3))
        for x, y, h in states
    )
    assert reversed_matches / len(states) < 0.1


# --- synthetic scenarios ----------------------------------------------------------------------------


def test_crosswalk_lanelet_becomes_a_crosswalk_and_links_to_it_are_dropped() -> None:
    xml = _scenario(
        _lanelet(
            "1",
            [(0, 3), (10, 3)],
            [(0, 0), (10, 0)],
            '<successor ref="2"/><adjacentLeft ref="9" drivingDir="same"/>',
        ),
        _lanelet("2", [(10, 3), (20, 3)], [(10, 0), (20, 0)], '<predecessor ref="1"/>'),
        _lanelet("9", [(0, 6), (0, 3)], [(3, 6), (3, 3)], types="crosswalk"),
    )
    graph = parse_commonroad_map(xml)
    assert sorted(graph.lanes) == ["1", "2"]
    assert list(graph.crosswalks) == ["9"]
    np.testing.assert_array_equal(graph.crosswalks["9"].polygon, [[0, 6], [0, 3], [3, 3], [3, 6]])
    assert graph.lanes["1"].left_neighbor is None
    assert graph.lanes["1"].successors == ["2"] and graph.lanes["2"].predecessors == ["1"]


def test_intersection_without_lanelet_area_uses_convex_hull() -> None:
    xml = _scenario(
        _lanelet("1", [(0, 3), (10, 3)], [(0, 0), (10, 0)], '<successor ref="2"/><successor ref="3"/>'),
        _lanelet("2", [(10, 3), (20, 3)], [(10, 0), (20, 0)], '<predecessor ref="1"/>'),
        _lanelet("3", [(10, 3), (13, 13)], [(10, 0), (16, 13)], '<predecessor ref="1"/>'),
        '<intersection id="50"><incoming id="51"><incomingLanelet ref="1"/>'
        '<successorsStraight ref="2"/><successorsLeft ref="3"/></incoming></intersection>',
    )
    graph = parse_commonroad_map(xml)
    assert graph.lanes["2"].junction_id == "50" and graph.lanes["3"].junction_id == "50"
    assert graph.lanes["1"].junction_id is None
    hull = Polygon(graph.junctions["50"].polygon)
    assert hull.area == pytest.approx(Polygon([(10, 0), (20, 0), (20, 3), (16, 13), (13, 13), (10, 3)]).area)
    assert hull.contains(Point(14, 5))  # between the two lanelets, inside neither


def test_unknown_successor_is_rejected_naming_both_lanelets() -> None:
    xml = _scenario(_lanelet("1", [(0, 3), (10, 3)], [(0, 0), (10, 0)], '<successor ref="77"/>'))
    with pytest.raises(MapImportError) as err:
        parse_commonroad_map(xml)
    assert err.value.message == "successor refers to unknown lane"
    assert err.value.where == {"lane": "1", "successor": "77"}


def test_intersection_referring_to_unknown_lanelet() -> None:
    xml = _scenario(
        _lanelet("1", [(0, 3), (10, 3)], [(0, 0), (10, 0)]),
        '<intersection id="50"><incoming id="51"><successorsRight ref="404"/></incoming></intersection>',
    )
    with pytest.raises(MapImportError, match="intersection refers to unknown lanelet") as err:
        parse_commonroad_map(xml)
    assert err.value.where == {"intersection": "50", "lanelet": "404"}


def test_bad_driving_direction() -> None:
    xml = _scenario(
        _lanelet("1", [(0, 3), (10, 3)], [(0, 0), (10, 0)], '<adjacentLeft ref="2" drivingDir="backwards"/>'),
        _lanelet("2", [(0, 6), (10, 6)], [(0, 3), (10, 3)]),
    )
    with pytest.raises(MapImportError, match="drivingDir") as err:
        parse_commonroad_map(xml)
    assert err.value.where["lanelet"] == "1"


def test_malformed_coordinate_names_the_point() -> None:
    xml = _scenario(_lanelet("1", [(0, 3), ("ten", 3)], [(0, 0), (10, 0)]))
    with pytest.raises(MapImportError, match="x is not a number") as err:
        parse_commonroad_map(xml)
    assert err.value.where == {"value": "ten", "lanelet": "1", "bound": "leftBound", "point": 1}


def test_not_commonroad_xml() -> None:
    with pytest.raises(MapImportError, match="<commonRoad> root"):
        parse_commonroad_map(b"<osm/>")
    with pytest.raises(MapImportError, match="not well-formed XML") as err:
        parse_commonroad_map(b"<commonRoad><lanelet></commonRoad>")
    assert err.value.where["line"] == 1


def test_entity_expansion_bomb_is_refused() -> None:
    # ElementTree is safe against this only with expat >= 2.4.1; this fails on an older build.
    assert pyexpat.version_info >= (2, 4, 1)
    entities = "".join(f'<!ENTITY e{i} "{f"&e{i - 1};" * 10}">' for i in range(1, 12))
    doctype = f'<!DOCTYPE commonRoad [<!ENTITY e0 "lol">{entities}]>'
    bomb = f'<?xml version="1.0"?>{doctype}<commonRoad>&e11;</commonRoad>'
    with pytest.raises(MapImportError, match="not well-formed XML"):
        parse_commonroad_map(bomb.encode())


def test_gzip_output_is_capped() -> None:
    bomb = gzip.compress(b"<" * 100_000)
    with pytest.raises(MapImportError, match="larger than the limit"):
        gunzip_bounded(bomb, limit=50_000)
    assert gunzip_bounded(gzip.compress(b"ab") + gzip.compress(b"cd")) == b"abcd"
    with pytest.raises(MapImportError, match="truncated"):
        gunzip_bounded(gzip.compress(b"x" * 1000)[:-12])
