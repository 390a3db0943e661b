"""Lanelet2 maps as real ones come: bounds split over several ways, lanelets beyond repair, and lat/lon
nodes in a projection the map or the upload names."""

from __future__ import annotations

import numpy as np
import pyproj
import pytest

from core.errors import MapImportError
from core.maps.import_options import ImportReport, MapImportOptions
from core.maps.lanelet2 import parse_lanelet2_osm
from tests.core.maps.osm_fixture import NODES, RELATIONS, WAYS, build_osm, lanelet_relation

# A's and W's shared bound B, split at x = 25 into two ways: listed out of order, one drawn backwards.
SPLIT_NODES = dict(NODES, bm=(25.0, 3.5))
SPLIT_WAYS = {k: v for k, v in WAYS.items() if k != "B"} | {"B1": ["b1", "bm"], "B2": ["b0", "bm"]}
SPLIT = {"type": "lanelet", "subtype": "road"}
SPLIT_RELATIONS = dict(
    RELATIONS,
    A=(dict(SPLIT, speed_limit="50"), [("way", "B1", "left"), ("way", "B2", "left"), ("way", "Aw", "right")]),
    W=(SPLIT, [("way", "B2", "left"), ("way", "B1", "left"), ("way", "Cw", "right")]),
    # Beyond repair: its two left ways (A's right bound and R's right bound) never meet.
    Z=(SPLIT, [("way", "Aw", "left"), ("way", "Rw", "left"), ("way", "Cr", "right")]),
)


def test_a_split_bound_is_joined_and_a_broken_lanelet_skipped_each_reported() -> None:
    report = ImportReport()
    graph = parse_lanelet2_osm(build_osm(nodes=SPLIT_NODES, ways=SPLIT_WAYS, relations=SPLIT_RELATIONS),
                               report=report)
    assert sorted(graph.lanes) == ["A", "C", "D", "R", "W"]
    a = graph.lanes["A"]
    np.testing.assert_allclose(a.left_boundary, [[0, 3.5], [25, 3.5], [50, 3.5]])
    np.testing.assert_allclose(a.centerline[[0, -1]], [[0, 1.75], [50, 1.75]])
    assert a.width_m == pytest.approx(3.5)
    # The joined bound still makes A and W neighbours driving opposite ways, and A still splits into C and D.
    assert (a.left_neighbor, a.left_same_direction) == ("W", False)
    assert sorted(a.successors) == ["C", "D"]
    assert report.repaired == [
        {"element": "lanelet", "id": "A", "repair": "left bound joined from ways B1, B2"},
        {"element": "lanelet", "id": "W", "repair": "left bound joined from ways B2, B1"},
    ]
    assert report.skipped == [{"element": "lanelet", "id": "Z",
                               "reason": "the left bound's ways do not chain end to end (lanelet=Z, ways=Aw, Rw)"}]
    assert report.as_dict()["counts"] == {"repaired": 2, "skipped": 1}


def test_strict_mode_refuses_what_the_tolerant_import_repairs() -> None:
    relations = {k: v for k, v in SPLIT_RELATIONS.items() if k != "Z"}
    data = build_osm(nodes=SPLIT_NODES, ways=SPLIT_WAYS, relations=relations)
    report = ImportReport()
    assert "A" in parse_lanelet2_osm(data, report=report).lanes and not report.skipped
    with pytest.raises(MapImportError, match="exactly one left bound way") as err:
        parse_lanelet2_osm(data, options=MapImportOptions(strict=True))
    assert err.value.where == {"lanelet": "A", "found": 2}


def test_a_map_whose_every_lanelet_is_broken_is_still_rejected() -> None:
    relations = {"Z": SPLIT_RELATIONS["Z"]}
    report = ImportReport()
    with pytest.raises(MapImportError):
        parse_lanelet2_osm(build_osm(nodes=SPLIT_NODES, ways=SPLIT_WAYS, relations=relations), report=report)
    assert [e["id"] for e in report.skipped] == ["Z"]


# Karlsruhe lies in UTM zone 32N; the test map's frame starts at this UTM offset.
UTM = "EPSG:32632"
OFFSET = (456_000.0, 5_429_000.0)


def utm_osm(header: str = "") -> bytes:
    """The fixture map with lat/lon nodes that are, in UTM 32N, OFFSET plus their local metres."""
    to_wgs84 = pyproj.Transformer.from_crs(UTM, "EPSG:4326", always_xy=True)
    parts = [f'<?xml version="1.0"?><osm version="0.6">{header}']
    for node_id, (x, y) in NODES.items():
        lon, lat = to_wgs84.transform(OFFSET[0] + x, OFFSET[1] + y)
        parts.append(f'<node id="{node_id}" lat="{lat!r}" lon="{lon!r}"/>')
    for way_id, refs in WAYS.items():
        parts.append(f'<way id="{way_id}">' + "".join(f'<nd ref="{r}"/>' for r in refs) + "</way>")
    for rel_id, (tags, members) in {"A": lanelet_relation("B", "Aw")}.items():
        body = "".join(f'<member type="{t}" ref="{r}" role="{role}"/>' for t, r, role in members)
        parts.append(f'<relation id="{rel_id}">{body}' + "".join(f'<tag k="{k}" v="{v}"/>' for k, v in tags.items())
                     + "</relation>")
    return ("".join(parts) + "</osm>").encode()


@pytest.mark.parametrize("projection", [UTM, "+proj=utm +zone=32 +datum=WGS84 +units=m"])
def test_a_utm_projection_with_an_offset_puts_nodes_where_they_were_made(projection: str) -> None:
    options = MapImportOptions(projection=projection, offset_x=OFFSET[0], offset_y=OFFSET[1])
    graph = parse_lanelet2_osm(utm_osm(), options=options)
    np.testing.assert_allclose(graph.lanes["A"].centerline, [[0, 1.75], [50, 1.75]], atol=1e-6)
    lon, lat = pyproj.Transformer.from_crs(UTM, "EPSG:4326", always_xy=True).transform(*OFFSET)
    assert graph.origin_lat_lon == pytest.approx((lat, lon))
    # Without the projection, a transverse Mercator at the first node is off by UTM's scale (about 4e-4).
    guessed = parse_lanelet2_osm(utm_osm()).lanes["A"].centerline
    assert abs(np.linalg.norm(guessed[1] - guessed[0]) - 50.0) > 0.01


def test_the_files_georeference_is_its_projection() -> None:
    # UTM 32N written as its transverse Mercator, with the false easting and northing moved by the offset.
    header = f"<geoReference>+proj=tmerc +lat_0=0 +lon_0=9 +k=0.9996 +x_0={500_000 - OFFSET[0]!r} " \
             f"+y_0={-OFFSET[1]!r} +datum=WGS84 +units=m</geoReference>"
    graph = parse_lanelet2_osm(utm_osm(header))
    np.testing.assert_allclose(graph.lanes["A"].centerline, [[0, 1.75], [50, 1.75]], atol=1e-6)


def test_an_unreadable_georeference_falls_back_and_says_so() -> None:
    report = ImportReport()
    graph = parse_lanelet2_osm(utm_osm("<geoReference>+proj=nonsense</geoReference>"), report=report)
    assert "A" in graph.lanes
    assert report.repaired[0]["element"] == "geoReference" and "first node" in report.repaired[0]["repair"]


@pytest.mark.parametrize(("projection", "message"), [("+proj=nonsense", "not a coordinate reference system"),
                                                     ("EPSG:4326", "not a projected")])
def test_a_bad_projection_option_rejects_the_map_naming_it(projection: str, message: str) -> None:
    with pytest.raises(MapImportError, match=message) as err:
        parse_lanelet2_osm(utm_osm(), options=MapImportOptions(projection=projection))
    assert err.value.where["option"] == "projection"


def test_options_are_bounded() -> None:
    with pytest.raises(MapImportError, match="1 to 1000 characters"):
        MapImportOptions(projection="x" * 1001)
    with pytest.raises(MapImportError, match="finite"):
        MapImportOptions(offset_x=float("nan"))
    assert MapImportOptions.from_dict(MapImportOptions(True, UTM, 1.0, 2.0).as_dict()) == \
        MapImportOptions(True, UTM, 1.0, 2.0)
