from __future__ import annotations

import json
import re

import numpy as np
import pytest

from core.errors import MapImportError
from core.maps.json_format import dump_lane_graph_json, parse_lane_graph_json
from tests.conftest import REPO_ROOT
from tests.core.maps.helpers import assert_graphs_equal, junction_graph, lane, two_way_road


def _doc(*lanes: dict, **top: object) -> bytes:
    return json.dumps({"format_version": 1, "lanes": list(lanes), **top}).encode()


def test_round_trip_is_exact() -> None:
    graph = junction_graph()
    graph.origin_lat_lon = (34.139045, -118.362223)
    # Values that a decimal formatter with fixed digits would not reproduce.
    graph.lanes["in"].centerline = np.array([[0.1 + 0.2, 1 / 3], [50.0, 2.0**-40]])
    graph.lanes["in"].speed_limit_mps = 13.4112
    graph.lanes["in"].left_boundary = np.array([[0.0, 1.75], [25.0, 1.7500000000000002], [50.0, 1.75]])
    graph.lanes["in"].right_boundary = np.array([[0.0, -1.75], [50.0, -1.75]])
    graph.lanes["left"].left_neighbor = "right"
    graph.lanes["left"].left_same_direction = False

    data = dump_lane_graph_json(graph)
    back = parse_lane_graph_json(data)

    assert_graphs_equal(graph, back)
    assert dump_lane_graph_json(back) == data


def test_round_trip_keeps_neighbors_and_directions() -> None:
    back = parse_lane_graph_json(dump_lane_graph_json(two_way_road()))
    assert (back.lanes["east"].left_neighbor, back.lanes["east"].left_same_direction) == ("west", False)
    assert (back.lanes["east"].right_neighbor, back.lanes["east"].right_same_direction) == (
        "east_right",
        True,
    )
    assert back.lanes["east"].junction_id is None
    assert back.origin_lat_lon is None


def test_centerline_and_width_derived_from_bounds_with_different_vertices() -> None:
    # Bounds of a straight 4 m wide lane, vertices at different places along them: pairing point i
    # with point i would bend the centerline; arclength resampling keeps it straight.
    data = _doc(
        {
            "id": "a",
            "left_boundary": [[0, 4], [10, 4], [100, 4]],
            "right_boundary": [[0, 0], [60, 0], [90, 0], [100, 0]],
        }
    )
    a = parse_lane_graph_json(data).lanes["a"]
    np.testing.assert_allclose(a.centerline[:, 1], 2.0)
    np.testing.assert_allclose(a.centerline[:, 0], [0, 10, 60, 90, 100])
    assert a.width_m == pytest.approx(4.0)
    np.testing.assert_array_equal(a.left_boundary, [[0, 4], [10, 4], [100, 4]])


def test_derived_centerline_follows_a_curve() -> None:
    # Quarter circles of radius 10 (right) and 14 (left) around the origin, driven counter-clockwise.
    t = np.linspace(0, np.pi / 2, 19)
    right = np.column_stack([10 * np.cos(t), 10 * np.sin(t)])
    left = np.column_stack([14 * np.cos(t), 14 * np.sin(t)])
    data = _doc({"id": "curve", "left_boundary": left.tolist(), "right_boundary": right.tolist()})
    c = parse_lane_graph_json(data).lanes["curve"]
    np.testing.assert_allclose(np.linalg.norm(c.centerline, axis=1), 12.0, atol=1e-9)
    assert c.width_m == pytest.approx(4.0)


def test_given_width_and_centerline_win_over_bounds() -> None:
    data = _doc(
        {
            "id": "a",
            "centerline": [[0, 1], [10, 1]],
            "left_boundary": [[0, 4], [10, 4]],
            "right_boundary": [[0, 0], [10, 0]],
            "width_m": 3.0,
        }
    )
    a = parse_lane_graph_json(data).lanes["a"]
    np.testing.assert_array_equal(a.centerline, [[0, 1], [10, 1]])
    assert a.width_m == 3.0


@pytest.mark.parametrize(
    ("lane_json", "message"),
    [
        ({"id": "a", "centerline": [[0, 0], [1, 0]]}, "must contain ['width_m']"),
        ({"id": "a", "width_m": 3.0}, "needs a centerline or both left_boundary and right_boundary"),
        ({"id": "a", "left_boundary": [[0, 4], [10, 4]], "width_m": 3.0}, "needs a centerline or both"),
        (
            {"id": "a", "centerline": [[0, 0], [1, 0]], "left_boundary": [[0, 4], [10, 4]], "width_m": 3},
            "missing dependency right_boundary for left_boundary",
        ),
        (
            {"id": "a", "centerline": [[0, 0], [1, 0]], "width_m": 3, "colour": "red"},
            "must not contain {'colour'}",
        ),
        (
            {"id": "a", "centerline": [[0, 0], [1, 0]], "width_m": 3, "left_neighbor": {"id": "b"}},
            "same_direction",
        ),
        ({"id": "a", "centerline": [[0, 0, 0], [1, 0, 0]], "width_m": 3}, "must contain less than"),
        ({"id": "a", "centerline": [[0, 0], [1, 0]], "width_m": -1}, "must be bigger than 0"),
    ],
)
def test_schema_errors_name_the_lane(lane_json: dict, message: str) -> None:
    ok = {"id": "ok", "centerline": [[0, 0], [1, 0]], "width_m": 3}
    with pytest.raises(MapImportError) as err:
        parse_lane_graph_json(_doc(ok, lane_json))
    assert message in err.value.message
    assert err.value.where["lane"] == "a"
    assert err.value.where["field"].startswith("data.lanes[1]")


def test_wrong_format_version_is_rejected() -> None:
    with pytest.raises(MapImportError, match="format_version"):
        parse_lane_graph_json(json.dumps({"format_version": 2, "lanes": []}).encode())


def test_invalid_json_names_line_and_column() -> None:
    with pytest.raises(MapImportError) as err:
        parse_lane_graph_json(b'{\n  "format_version": 1,\n  "lanes": [,]\n}')
    assert err.value.where == {"line": 3, "column": 13}


def test_top_level_array_is_rejected() -> None:
    with pytest.raises(MapImportError, match="object at the top level"):
        parse_lane_graph_json(b"[]")


def test_duplicate_lane_id_is_rejected() -> None:
    dup = {"id": "a", "centerline": [[0, 0], [1, 0]], "width_m": 3}
    with pytest.raises(MapImportError, match="duplicate lane id") as err:
        parse_lane_graph_json(_doc(dup, dup))
    assert err.value.where == {"lane": "a"}


def test_nan_coordinates_pass_the_schema_but_not_validation() -> None:
    with pytest.raises(MapImportError, match="non-finite") as err:
        parse_lane_graph_json(
            b'{"format_version":1,"lanes":[{"id":"a","centerline":[[0,0],[NaN,1]],"width_m":3}]}'
        )
    assert err.value.where == {"field": "centerline", "point": 1, "lane": "a"}


def test_dump_refuses_an_invalid_graph() -> None:
    graph = two_way_road()
    graph.lanes["east"].successors = ["nowhere"]
    with pytest.raises(MapImportError, match="successor refers to unknown lane"):
        dump_lane_graph_json(graph)


def test_dump_writes_only_finite_json() -> None:
    graph = two_way_road()
    graph.lanes["extra"] = lane("extra", np.array([[0.0, 9.0], [5.0, 9.0]]), width_m=2.5)
    text = dump_lane_graph_json(graph).decode()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text)["lanes"][-1]["width_m"] == 2.5


def test_the_example_in_the_docs_is_a_valid_map() -> None:
    doc = (REPO_ROOT / "docs" / "map-format.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```json\n(.*?)```", doc, flags=re.S)
    assert blocks, "docs/map-format.md has no ```json example"
    graph = parse_lane_graph_json(blocks[0].encode())
    assert len(graph.lanes) >= 3 and graph.junctions and graph.crosswalks
    # The example lane given by its bounds gets its centerline from them.
    assert any(lane.left_boundary is not None for lane in graph.lanes.values())
