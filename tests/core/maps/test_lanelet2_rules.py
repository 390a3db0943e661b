"""Lanelet2 regulatory elements as lane regulations at their stop lines (core/maps/lanelet2_rules.py), and
their round trip through the JSON lane graph."""

from __future__ import annotations

import pytest

from core.errors import MapImportError
from core.maps.import_options import ImportReport, MapImportOptions
from core.maps.json_format import dump_lane_graph_json, parse_lane_graph_json
from core.maps.lanelet2 import parse_lanelet2_osm
from core.maps.model import Regulation
from tests.core.maps.intersection_osm import ARMS, STOP_LINE, intersection_osm

S = STOP_LINE[1]


def _rules(graph) -> dict[str, list[tuple[str, str, float]]]:
    return {k: [(r.id, r.kind, round(r.s_m, 6)) for r in lane.regulations]
            for k, lane in graph.lanes.items() if lane.regulations}


def test_an_all_way_stop_puts_each_incoming_lanelet_under_it_at_its_own_stop_line() -> None:
    graph = parse_lanelet2_osm(intersection_osm(rules="all_way_stop"))
    assert _rules(graph) == {f"{arm}-in": [("rule-all_way_stop", "all_way_stop", S)] for arm in ARMS}
    assert list(graph.junctions) == ["junction-e-left"]  # the rules change nothing else


def test_traffic_lights_and_right_of_way() -> None:
    lights = parse_lanelet2_osm(intersection_osm(rules="traffic_light"))
    assert _rules(lights) == {f"{arm}-in": [(f"rule-{arm}", "traffic_light", S)] for arm in ARMS}
    priority = parse_lanelet2_osm(intersection_osm(rules="right_of_way"))
    # The main road has priority (the rule at its lanelets' end); the side road yields at its stop lines.
    assert _rules(priority) == {"e-in": [("rule-right_of_way", "priority", 60.0)],
                                "w-in": [("rule-right_of_way", "priority", 60.0)],
                                "n-in": [("rule-right_of_way", "yield", S)],
                                "s-in": [("rule-right_of_way", "yield", S)]}


def test_an_element_naming_a_missing_lanelet_is_reported_or_strictly_refused() -> None:
    data = intersection_osm(rules="all_way_stop").replace(
        b'ref="s-in" role="yield"', b'ref="ghost" role="yield"')
    report = ImportReport()
    graph = parse_lanelet2_osm(data, report=report)
    assert "s-in" not in _rules(graph) and "e-in" in _rules(graph)
    assert {"element": "regulatory_element", "id": "rule-all_way_stop",
            "repair": "refers to lanelet ghost, which is not in the map"} in report.repaired
    with pytest.raises(MapImportError, match="lanelet ghost, which is not in the map"):
        parse_lanelet2_osm(data, options=MapImportOptions(strict=True))


def test_regulations_survive_the_json_lane_graph() -> None:
    graph = parse_lanelet2_osm(intersection_osm(rules="all_way_stop"))
    again = parse_lane_graph_json(dump_lane_graph_json(graph))
    assert _rules(again) == _rules(graph)
    assert dump_lane_graph_json(again) == dump_lane_graph_json(graph)


def test_a_regulation_off_its_lane_or_of_an_unknown_kind_is_invalid() -> None:
    graph = parse_lanelet2_osm(intersection_osm())
    graph.lanes["e-in"].regulations = [Regulation("r", "stop", 61.0)]
    with pytest.raises(MapImportError, match="must lie on the lane's centerline"):
        dump_lane_graph_json(graph)
    graph.lanes["e-in"].regulations = [Regulation("r", "roundabout", 1.0)]
    with pytest.raises(MapImportError, match="regulation kind is not one of"):
        dump_lane_graph_json(graph)


def test_stop_signs_are_stop_and_signs_that_are_neither_stop_nor_yield_are_reported() -> None:
    lights = intersection_osm(rules="traffic_light")
    stops = lights.replace(b'v="traffic_light"/>', b'v="traffic_sign"/><tag k="sign_type" v="usR1-1"/>')
    assert _rules(parse_lanelet2_osm(stops)) == {f"{arm}-in": [(f"rule-{arm}", "stop", S)] for arm in ARMS}
    other = lights.replace(b'v="traffic_light"/>', b'v="traffic_sign"/><tag k="sign_type" v="de274"/>')
    report = ImportReport()
    assert _rules(parse_lanelet2_osm(other, report=report)) == {}
    assert report.counts["repaired"] == 4 and "de274 is not a stop or yield sign" in report.repaired[0]["repair"]
