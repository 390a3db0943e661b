"""Lanelet2 import on the small OSM map of osm_fixture.py, and variations of it."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
import pyproj
import pytest
from shapely.geometry import Polygon

from core.errors import MapImportError
from core.maps.import_options import ImportReport, MapImportOptions
from core.maps.lanelet2 import REVERSE_SUFFIX, parse_lanelet2_osm
from tests.core.maps.osm_fixture import NODES, ORIGIN, RELATIONS, WAYS, build_osm, lanelet_relation, tmerc


def test_local_xy_geometry_and_topology() -> None:
    graph = parse_lanelet2_osm(build_osm())
    assert sorted(graph.lanes) == ["A", "C", "D", "R", "W"]
    assert graph.origin_lat_lon is None
    a = graph.lanes["A"]
    np.testing.assert_allclose(a.centerline, [[0, 1.75], [50, 1.75]])
    assert a.width_m == pytest.approx(3.5)
    assert a.speed_limit_mps == pytest.approx(50 / 3.6)
    assert graph.lanes["R"].speed_limit_mps == pytest.approx(30 * 0.44704)
    # Successors from shared end/start nodes of both bounds: A splits into C and D.
    assert sorted(a.successors) == ["C", "D"]
    assert graph.lanes["C"].predecessors == ["A"] and graph.lanes["D"].predecessors == ["A"]
    assert graph.lanes["W"].successors == [] and graph.lanes["W"].predecessors == []
    # Neighbours from shared bound ways.
    assert (a.left_neighbor, a.left_same_direction) == ("W", False)
    assert (a.right_neighbor, a.right_same_direction) == ("R", True)
    assert (graph.lanes["R"].left_neighbor, graph.lanes["R"].left_same_direction) == ("A", True)
    assert (graph.lanes["W"].left_neighbor, graph.lanes["W"].left_same_direction) == ("A", False)
    assert graph.lanes["W"].right_neighbor is None


def test_bound_drawn_against_the_driving_direction_is_inverted() -> None:
    w = parse_lanelet2_osm(build_osm()).lanes["W"]
    # W lies between y=3.5 and y=7 and drives west: its left bound is the southern one (B), reversed.
    np.testing.assert_allclose(w.left_boundary, [[50, 3.5], [0, 3.5]])
    np.testing.assert_allclose(w.right_boundary, [[50, 7], [0, 7]])
    np.testing.assert_allclose(w.centerline, [[50, 5.25], [0, 5.25]])


def test_centerline_member_is_used_in_the_driving_direction() -> None:
    c = parse_lanelet2_osm(build_osm()).lanes["C"]
    np.testing.assert_allclose(c.centerline, [[50, 1.75], [100, 1.75]])


def test_crosswalk_multipolygon() -> None:
    graph = parse_lanelet2_osm(build_osm())
    assert list(graph.crosswalks) == ["X"]
    ring = Polygon(graph.crosswalks["X"].polygon)
    assert ring.is_valid and ring.area == pytest.approx(4 * 10.5)
    assert "T" not in graph.lanes  # regulatory elements are ignored


def test_crosswalk_lanelet_is_not_a_lane() -> None:
    relations = dict(RELATIONS, Z=lanelet_relation("Dl", "Dr", subtype="crosswalk"))
    del relations["D"]
    graph = parse_lanelet2_osm(build_osm(relations=relations))
    assert "Z" in graph.crosswalks and "Z" not in graph.lanes
    assert graph.lanes["A"].successors == ["C"]


def test_lat_lon_with_given_origin() -> None:
    graph = parse_lanelet2_osm(build_osm(lat_lon_origin=ORIGIN), origin=ORIGIN)
    assert graph.origin_lat_lon == ORIGIN
    np.testing.assert_allclose(graph.lanes["A"].centerline, [[0, 1.75], [50, 1.75]], atol=1e-6)
    np.testing.assert_allclose(graph.lanes["D"].right_boundary, [[50, 0], [63.5, 20]], atol=1e-6)
    assert sorted(graph.lanes["A"].successors) == ["C", "D"]


def test_lat_lon_distances_agree_with_the_geodesic() -> None:
    """Independent of the projection code: map-frame distances equal ellipsoidal ones."""
    data = build_osm(lat_lon_origin=ORIGIN)
    graph = parse_lanelet2_osm(data, origin=ORIGIN)

    lat_lon = {
        n.get("id"): (float(n.get("lat")), float(n.get("lon"))) for n in ET.fromstring(data).iter("node")
    }
    geod = pyproj.Geod(ellps="WGS84")
    d = graph.lanes["D"]
    (lat0, lon0), (lat1, lon1) = lat_lon["a1"], lat_lon["dr"]
    _, _, geodesic_m = geod.inv(lon0, lat0, lon1, lat1)
    assert np.linalg.norm(d.right_boundary[1] - d.right_boundary[0]) == pytest.approx(geodesic_m, abs=1e-3)
    assert lat_lon["b0"][0] > lat_lon["a0"][0]  # +y is north
    assert lat_lon["a1"][1] > lat_lon["a0"][1]  # +x is east


def test_origin_defaults_to_first_node_then_geo_reference() -> None:
    # First node a0 is the origin the lat/lon were made with, so the frame comes out the same.
    graph = parse_lanelet2_osm(build_osm(lat_lon_origin=ORIGIN))
    np.testing.assert_allclose(graph.lanes["A"].centerline, [[0, 1.75], [50, 1.75]], atol=1e-6)
    assert graph.origin_lat_lon == pytest.approx(ORIGIN)

    # Nodes made in a frame whose origin E lies 100 m east of a0: without a reference, a0 (the first
    # node) is still (0, 0) ...
    lon_e, lat_e = pyproj.Transformer.from_crs(tmerc(ORIGIN), "EPSG:4326", always_xy=True).transform(
        100.0, 0.0
    )
    nodes = {k: (x - 100.0, y) for k, (x, y) in NODES.items()}
    no_reference = parse_lanelet2_osm(build_osm(nodes=nodes, lat_lon_origin=(lat_e, lon_e)))
    # (1e-3: two transverse Mercators 100 m apart disagree by micrometres over a few metres.)
    np.testing.assert_allclose(no_reference.lanes["A"].centerline[0], [0, 1.75], atol=1e-3)
    # ... and with a <geoReference> naming E, E is the origin.
    header = f"<geoReference>+proj=tmerc +lat_0={lat_e!r} +lon_0={lon_e!r} +k=1</geoReference>"
    referenced = parse_lanelet2_osm(build_osm(nodes=nodes, lat_lon_origin=(lat_e, lon_e), header=header))
    np.testing.assert_allclose(referenced.lanes["A"].centerline[0], [-100, 1.75], atol=1e-6)
    assert referenced.origin_lat_lon == (lat_e, lon_e)


def test_two_way_lanelet_gets_a_reverse_lane() -> None:
    relations = {"A": lanelet_relation("B", "Aw", one_way="no"), "C": lanelet_relation("Cl", "Cr")}
    graph = parse_lanelet2_osm(build_osm(relations=relations))
    reverse = graph.lanes["A" + REVERSE_SUFFIX]
    np.testing.assert_allclose(reverse.centerline, [[50, 1.75], [0, 1.75]])
    np.testing.assert_allclose(reverse.left_boundary, [[50, 0], [0, 0]])
    assert graph.lanes["A"].successors == ["C"]
    assert reverse.successors == [] and reverse.predecessors == []
    assert graph.lanes["C"].predecessors == ["A"]


STRICT = MapImportOptions(strict=True)


def test_missing_right_bound() -> None:
    relations = {"A": ({"type": "lanelet"}, [("way", "B", "left")]), "R": lanelet_relation("Aw", "Rw")}
    with pytest.raises(MapImportError, match="exactly one right bound way") as err:
        parse_lanelet2_osm(build_osm(relations=relations), options=STRICT)
    assert err.value.where == {"lanelet": "A", "found": 0}
    report = ImportReport()
    assert sorted(parse_lanelet2_osm(build_osm(relations=relations), report=report).lanes) == ["R"]
    assert report.skipped == [{"element": "lanelet", "id": "A",
                               "reason": "lanelet must have exactly one right bound way (lanelet=A, found=0)"}]


def test_way_with_unknown_node() -> None:
    ways = dict(WAYS, B=["b0", "ghost"])
    with pytest.raises(MapImportError, match="way refers to unknown node") as err:
        parse_lanelet2_osm(build_osm(ways=ways), options=STRICT)
    assert err.value.where == {"way": "B", "node": "ghost"}
    # Tolerant: the way is left out, and so are the lanelets bounded by it (A and W), each named.
    report = ImportReport()
    assert sorted(parse_lanelet2_osm(build_osm(ways=ways), report=report).lanes) == ["C", "D", "R"]
    assert report.skipped[0] == {"element": "way", "id": "B", "reason": "refers to unknown node ghost"}
    assert sorted(e["id"] for e in report.skipped[1:]) == ["A", "W"]
    assert all("unknown way" in e["reason"] for e in report.skipped[1:])


def test_node_without_coordinates() -> None:
    data = re.sub(rb'<node id="c1" lat="[^"]*"', b'<node id="c1"', build_osm(lat_lon_origin=ORIGIN))
    with pytest.raises(MapImportError, match="neither lat/lon nor local_x/local_y") as err:
        parse_lanelet2_osm(data)
    assert err.value.where == {"node": "c1"}


def test_unparseable_speed_limit() -> None:
    relations = dict(RELATIONS, A=lanelet_relation("B", "Aw", speed_limit="fast"))
    with pytest.raises(MapImportError, match="speed_limit is not a speed") as err:
        parse_lanelet2_osm(build_osm(relations=relations), options=STRICT)
    assert err.value.where == {"lanelet": "A", "speed_limit": "fast"}
    report = ImportReport()
    assert parse_lanelet2_osm(build_osm(relations=relations), report=report).lanes["A"].speed_limit_mps is None
    assert report.repaired == [{"element": "lanelet", "id": "A",
                                "repair": "speed_limit 'fast' is not a speed: left out"}]


def test_closed_lanelet_is_reported_as_its_own_successor() -> None:
    nodes = {"p0": (0.0, 0.0), "p1": (10.0, 0.0), "q0": (0.0, 3.0), "q1": (10.0, 3.0)}
    ways = {"L": ["q0", "q1", "q0"], "R": ["p0", "p1", "p0"]}
    with pytest.raises(MapImportError, match="lane is its own successor"):
        parse_lanelet2_osm(build_osm(nodes=nodes, ways=ways, relations={"O": lanelet_relation("L", "R")}))


def test_not_an_osm_document() -> None:
    with pytest.raises(MapImportError, match="<osm> root"):
        parse_lanelet2_osm(b"<commonRoad/>")
