"""Small hand-built lane graphs and the path to the shared real data, for the map tests."""

from __future__ import annotations

import numpy as np
import pytest

from core.maps.model import Crosswalk, Junction, Lane, LaneGraph
from tests.conftest import SHARED_DATA

NGSIM_DIR = SHARED_DATA / "ngsim"


def ngsim_file(name: str) -> bytes:
    """Bytes of a shared NGSIM CommonRoad file; skips the test where the shared data is absent."""
    path = NGSIM_DIR / name
    if not path.exists():
        pytest.skip(f"shared NGSIM data not found at {path.resolve()} (only present in CI / dev machines)")
    return path.read_bytes()


def straight(x0: float, y0: float, x1: float, y1: float, n: int = 2) -> np.ndarray:
    return np.column_stack([np.linspace(x0, x1, n), np.linspace(y0, y1, n)])


def lane(lane_id: str, centerline: np.ndarray, width_m: float = 3.5, **kw: object) -> Lane:
    return Lane(id=lane_id, centerline=np.asarray(centerline, dtype=np.float64), width_m=width_m, **kw)


def two_way_road() -> LaneGraph:
    """An east-bound lane (y=0) and a west-bound lane (y=3.5) over x in [0, 100], each other's left
    neighbour, plus a second east-bound lane on the right (y=-3.5)."""
    east = lane("east", straight(0, 0, 100, 0, n=5), left_neighbor="west", left_same_direction=False)
    east.right_neighbor = "east_right"
    west = lane("west", straight(100, 3.5, 0, 3.5), left_neighbor="east", left_same_direction=False)
    east_right = lane("east_right", straight(0, -3.5, 100, -3.5), left_neighbor="east")
    return LaneGraph(lanes={"east": east, "west": west, "east_right": east_right})


def junction_graph() -> LaneGraph:
    """`in` (50 m, east) ends at a junction where it branches into left, straight and right turns of
    20 m each; only `straight` continues, into `out` (100 m)."""
    graph = LaneGraph(
        lanes={
            "in": lane("in", straight(0, 0, 50, 0), successors=["left", "straight", "right"]),
            "left": lane("left", straight(50, 0, 50, 20), predecessors=["in"], junction_id="J"),
            "straight": lane(
                "straight", straight(50, 0, 70, 0), predecessors=["in"], successors=["out"], junction_id="J"
            ),
            "right": lane("right", straight(50, 0, 50, -20), predecessors=["in"], junction_id="J"),
            "out": lane("out", straight(70, 0, 170, 0), predecessors=["straight"]),
        },
        junctions={"J": Junction("J", np.array([[50.0, -20.0], [70.0, -20.0], [70.0, 20.0], [50.0, 20.0]]))},
        crosswalks={"C": Crosswalk("C", np.array([[40.0, -5.0], [44.0, -5.0], [44.0, 5.0], [40.0, 5.0]]))},
    )
    return graph


def assert_graphs_equal(a: LaneGraph, b: LaneGraph) -> None:
    """Exact equality, field by field (dataclass == cannot compare numpy arrays)."""
    assert list(a.lanes) == list(b.lanes)
    assert list(a.junctions) == list(b.junctions)
    assert list(a.crosswalks) == list(b.crosswalks)
    assert a.origin_lat_lon == b.origin_lat_lon
    for lane_id, la in a.lanes.items():
        lb = b.lanes[lane_id]
        for name in Lane.__slots__:
            va, vb = getattr(la, name), getattr(lb, name)
            if isinstance(va, np.ndarray) or isinstance(vb, np.ndarray):
                assert va is not None and vb is not None, (lane_id, name)
                np.testing.assert_array_equal(va, vb, err_msg=f"{lane_id}.{name}")
            else:
                assert va == vb, (lane_id, name, va, vb)
    for key in a.junctions:
        np.testing.assert_array_equal(a.junctions[key].polygon, b.junctions[key].polygon)
    for key in a.crosswalks:
        np.testing.assert_array_equal(a.crosswalks[key].polygon, b.crosswalks[key].polygon)
