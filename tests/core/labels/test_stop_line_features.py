"""The lane-sequence features carry the next stop line ahead on each candidate sequence: its distance and
its rule (core/labels/lane_features.py), from a Lanelet2 map's regulations."""

from __future__ import annotations

import numpy as np
import pytest

from core.labels import LabelConfig, annotate_with_features
from core.maps.index import MapIndex
from core.maps.lanelet2 import parse_lanelet2_osm
from core.maps.model import REGULATION_KINDS
from tests.core.maps.intersection_osm import intersection_log, intersection_osm


@pytest.mark.parametrize(("rules", "kind"), [("all_way_stop", "all_way_stop"), ("traffic_light", "traffic_light")])
def test_approaching_vehicles_see_the_distance_to_the_stop_line_and_its_rule(rules: str, kind: str) -> None:
    graph = parse_lanelet2_osm(intersection_osm(rules=rules))
    log = intersection_log(graph, seed=1, seconds=20.0)
    index = MapIndex(graph)
    ann = annotate_with_features("rt", log, graph, index, LabelConfig())
    f = ann.lane_features.columns
    stop_m, rule, mask = f["lane_seq_stop_m"], f["lane_seq_stop_rule"], f["lane_seq_mask"]
    code = 1 + REGULATION_KINDS.index(kind)
    seen = rule[mask]
    assert (seen == code).any() and set(np.unique(seen).tolist()) <= {0, code}
    assert (stop_m[mask & (rule == 0)] == 0).all()
    # An east-bound vehicle before its line (at x = -11 on the incoming lanelet, 59 m along it): on every
    # candidate sequence the next stop is that line, this far ahead.
    where = {(o.track_id, fr.timestamp_ns): (o.x, o.y) for fr in log.frames for o in fr.obstacles}
    labels = ann.labels
    checked = 0
    for row in range(len(labels)):
        x, y = where[(str(labels.obstacle_ids[row]), int(labels.timestamps_ns[row]))]
        if -60.0 < x < -15.0 and -3.0 < y < -0.5:
            assert (rule[row][mask[row]] == code).all(), row
            np.testing.assert_allclose(stop_m[row][mask[row]], -11.0 - x, atol=0.2)
            checked += 1
    assert checked > 20


def test_a_map_without_regulations_has_no_stop_features() -> None:
    graph = parse_lanelet2_osm(intersection_osm())
    log = intersection_log(graph, seed=1, seconds=10.0)
    f = annotate_with_features("rt", log, graph, MapIndex(graph), LabelConfig()).lane_features.columns
    assert not f["lane_seq_stop_rule"].any() and not f["lane_seq_stop_m"].any()
