from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from core.errors import MapImportError
from core.maps.io import validate_lane_graph
from core.maps.model import LaneGraph
from tests.core.maps.helpers import junction_graph


def _set(lane_id: str, **fields: object) -> Callable[[LaneGraph], None]:
    def mutate(graph: LaneGraph) -> None:
        for name, value in fields.items():
            setattr(graph.lanes[lane_id], name, value)

    return mutate


CASES = [
    (_set("in", successors=["left", "ghost"]), "successor refers to unknown lane", {"successor": "ghost"}),
    (_set("out", predecessors=["ghost"]), "predecessor refers to unknown lane", {"predecessor": "ghost"}),
    (_set("in", left_neighbor="ghost"), "left_neighbor refers to unknown lane", {"left_neighbor": "ghost"}),
    (
        _set("in", right_neighbor="ghost"),
        "right_neighbor refers to unknown lane",
        {"right_neighbor": "ghost"},
    ),
    (_set("in", junction_id="K"), "junction_id refers to unknown junction", {"junction_id": "K"}),
    (_set("in", successors=["in"]), "lane is its own successor", {}),
    (_set("in", predecessors=["in"]), "lane is its own predecessor", {}),
    (_set("in", left_neighbor="in"), "lane is its own left_neighbor", {}),
    (_set("in", centerline=np.array([[0.0, 0.0]])), "centerline has fewer than 2 points", {"points": 1}),
    (_set("in", centerline=np.zeros((0, 2))), "centerline has fewer than 2 points", {"points": 0}),
    (
        _set("in", centerline=np.array([[0.0, 0.0], [np.nan, 1.0]])),
        "centerline has a non-finite",
        {"point": 1},
    ),
    (
        _set("in", centerline=np.array([[np.inf, 0.0], [1.0, 1.0]])),
        "centerline has a non-finite",
        {"point": 0},
    ),
    (_set("in", centerline=np.array([[1.0, 1.0], [1.0, 1.0]])), "centerline has zero length", {}),
    (_set("in", centerline=np.array([0.0, 1.0, 2.0])), "centerline must be an (N, 2) array", {}),
    (_set("in", width_m=0.0), "width_m must be a positive number", {"width_m": 0.0}),
    (_set("in", width_m=-3.5), "width_m must be a positive number", {"width_m": -3.5}),
    (_set("in", width_m=float("nan")), "width_m must be a positive number", {}),
    (_set("in", speed_limit_mps=0.0), "speed_limit_mps must be a positive number", {}),
    (_set("in", left_boundary=np.array([[0.0, 1.0], [50.0, 1.0]])), "only one boundary", {}),
    (
        _set("in", left_boundary=np.array([[0.0, 1.0], [np.nan, 1.0]]), right_boundary=np.zeros((2, 2))),
        "left_boundary has a non-finite",
        {},
    ),
]


@pytest.mark.parametrize(("mutate", "message", "where"), CASES)
def test_lane_errors_name_the_lane(mutate: Callable[[LaneGraph], None], message: str, where: dict) -> None:
    graph = junction_graph()
    validate_lane_graph(graph)  # the unmodified graph is valid, so the mutation is what fails
    mutate(graph)
    with pytest.raises(MapImportError) as err:
        validate_lane_graph(graph)
    assert message in err.value.message
    assert err.value.where["lane"] in ("in", "out")
    for key, value in where.items():
        assert err.value.where[key] == value


def test_junction_polygon_with_too_few_points() -> None:
    graph = junction_graph()
    graph.junctions["J"].polygon = np.array([[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(MapImportError, match="polygon has fewer than 3 points") as err:
        validate_lane_graph(graph)
    assert err.value.where["junction"] == "J"


def test_crosswalk_polygon_with_nan() -> None:
    graph = junction_graph()
    graph.crosswalks["C"].polygon[2, 0] = np.nan
    with pytest.raises(MapImportError, match="polygon has a non-finite") as err:
        validate_lane_graph(graph)
    assert err.value.where == {"field": "polygon", "point": 2, "crosswalk": "C"}


def test_lane_stored_under_another_id() -> None:
    graph = junction_graph()
    graph.lanes["in"].id = "inbound"
    with pytest.raises(MapImportError, match="stored under a different id"):
        validate_lane_graph(graph)


def test_map_without_lanes() -> None:
    with pytest.raises(MapImportError, match="map has no lanes"):
        validate_lane_graph(LaneGraph(lanes={}))


def test_origin_outside_wgs84_range() -> None:
    graph = junction_graph()
    graph.origin_lat_lon = (-118.36, 34.14)  # lon, lat swapped
    with pytest.raises(MapImportError, match="origin is not a WGS84"):
        validate_lane_graph(graph)
