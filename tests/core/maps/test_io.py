from __future__ import annotations

import gzip
import json

import pytest

from core.errors import MapImportError
from core.maps.io import detect_format, load_map, map_summary
from core.maps.json_format import dump_lane_graph_json
from tests.core.maps.helpers import junction_graph, ngsim_file
from tests.core.maps.osm_fixture import build_osm

COMMONROAD = (
    b'<?xml version="1.0" encoding="UTF-8"?>\n<!-- exported -->\n<commonRoad commonRoadVersion="2020a">'
    b'<lanelet id="1"><leftBound><point><x>0</x><y>3</y></point><point><x>10</x><y>3</y></point></leftBound>'
    b"<rightBound><point><x>0</x><y>0</y></point><point><x>10</x><y>0</y></point></rightBound></lanelet>"
    b"</commonRoad>"
)


def test_detects_each_format_from_its_content() -> None:
    fleetcast = dump_lane_graph_json(junction_graph())
    assert detect_format(fleetcast) == "fleetcast-json"
    assert detect_format(b"\xef\xbb\xbf\n  " + fleetcast) == "fleetcast-json"
    assert detect_format(COMMONROAD) == "commonroad"
    assert detect_format(gzip.compress(COMMONROAD)) == "commonroad"
    assert detect_format(build_osm()) == "lanelet2"


def test_load_map_dispatches_on_the_detected_format() -> None:
    assert sorted(load_map(dump_lane_graph_json(junction_graph())).lanes) == [
        "in",
        "left",
        "out",
        "right",
        "straight",
    ]
    assert list(load_map(gzip.compress(COMMONROAD)).lanes) == ["1"]
    assert "A" in load_map(build_osm()).lanes


def test_explicit_format_overrides_detection() -> None:
    with pytest.raises(MapImportError, match="<osm> root"):
        load_map(COMMONROAD, fmt="lanelet2")


def test_unknown_explicit_format() -> None:
    with pytest.raises(MapImportError, match="unknown map format") as err:
        load_map(COMMONROAD, fmt="opendrive")
    assert err.value.where == {"format": "opendrive", "supported": "fleetcast-json, commonroad, lanelet2"}


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"", "map is empty"),
        (b"PK\x03\x04 zip archive", "map format not recognised"),
        (b"<OpenDRIVE><header/></OpenDRIVE>", "neither <commonRoad> nor <osm>"),
        (gzip.compress(b'{"format_version": 1}'), "gzip-compressed maps are accepted only for CommonRoad"),
    ],
)
def test_undetectable_content(data: bytes, message: str) -> None:
    with pytest.raises(MapImportError, match=message):
        load_map(data)


def test_unknown_xml_root_is_named() -> None:
    with pytest.raises(MapImportError) as err:
        detect_format(b"<?xml version='1.0'?><OpenDRIVE/>")
    assert err.value.where == {"root": "OpenDRIVE"}


def test_map_summary_of_a_synthetic_graph() -> None:
    summary = map_summary(junction_graph())
    assert summary == {
        "lanes": 5,
        "junctions": 1,
        "crosswalks": 1,
        "regulations": 0,
        "total_lane_length_m": pytest.approx(50 + 20 + 20 + 20 + 100),
        "bbox": {"min_x": 0.0, "min_y": -20.0, "max_x": 170.0, "max_y": 20.0},
        "origin": None,
    }
    json.dumps(summary)  # it goes into API responses as is


def test_map_summary_of_lankershim() -> None:
    summary = map_summary(load_map(ngsim_file("USA_Lanker-1_10_T-1.xml.gz")))
    assert (summary["lanes"], summary["junctions"], summary["crosswalks"]) == (95, 1, 0)
    assert 1900 < summary["total_lane_length_m"] < 2000
    bbox = summary["bbox"]
    assert bbox["max_x"] - bbox["min_x"] == pytest.approx(105.05, abs=0.01)
    assert bbox["max_y"] - bbox["min_y"] == pytest.approx(142.75, abs=0.01)
