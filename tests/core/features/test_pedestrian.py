"""Pedestrian neighbourhood features on hand-built tracks whose answers can be worked out on paper."""

import math

import numpy as np
import pytest

from core.errors import ConfigError
from core.features.history import extract_history
from core.features.pedestrian import (
    NO_NEIGHBOUR,
    PedestrianNeighbourhoodConfig,
    extract_pedestrian_neighbourhood,
)
from core.logs.contract import TYPE_CODES
from tests.support import ArrayTrack

T0_NS = 10**9
STEP_NS = 100_000_000
VEHICLE, PEDESTRIAN, BICYCLE = TYPE_CODES["vehicle"], TYPE_CODES["pedestrian"], TYPE_CODES["bicycle"]





def track(kind: str, steps, x, y, heading=0.0) -> ArrayTrack:
    """Samples at T0 + step * 100 ms; x, y, heading: a number or one value per step."""
    steps = np.asarray(steps)
    n = len(steps)
    full = [np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)).copy() for v in (x, y, heading)]
    return ArrayTrack(T0_NS + steps * STEP_NS, full[0], full[1], full[2], np.zeros(n), np.zeros(n), kind)


def row(table, track_id: str, step: int) -> int:
    hits = np.flatnonzero((table.obstacle_ids == track_id) & (table.timestamps_ns == T0_NS + step * STEP_NS))
    assert len(hits) == 1
    return int(hits[0])


def test_relative_history_is_in_the_pedestrians_frame():
    # The pedestrian stands at (10, 5) facing +y (heading pi/2): its x axis is the map's +y, its y axis
    # (left) the map's -x. A car drives along x = 13 (3 m to the pedestrian's right) from y = 3 to 5.
    steps = np.arange(21)
    tracks = {
        "ped": track("pedestrian", steps, 10.0, 5.0, math.pi / 2),
        "car": track("vehicle", steps, 13.0, 3.0 + 0.1 * steps),
    }
    table = extract_pedestrian_neighbourhood("rt", tracks, PedestrianNeighbourhoodConfig(neighbours=1))
    r = row(table, "ped", 20)
    ahead = -2.0 + 0.1 * np.arange(1, 21)  # the car's y minus 5, over the 20 steps up to step 20
    want = np.stack([ahead, np.full(20, -3.0)], axis=1)
    np.testing.assert_allclose(table.columns["neighbour_xy"][r, 0], want, atol=1e-6)
    assert table.columns["neighbour_valid"][r, 0].all()
    assert table.columns["neighbour_type"][r, 0] == VEHICLE
    assert table.columns["neighbour_xy"].dtype == np.float32


def test_rotation_for_a_diagonal_heading():
    # Facing north-east, a neighbour 1 m east is ahead-right: (cos 45, -sin 45).
    tracks = {"p": track("pedestrian", [0], 0.0, 0.0, math.pi / 4), "q": track("unknown", [0], 1.0, 0.0)}
    table = extract_pedestrian_neighbourhood("rt", tracks, PedestrianNeighbourhoodConfig(history_steps=1))
    np.testing.assert_allclose(table.columns["neighbour_xy"][row(table, "p", 0), 0, 0],
                               [math.sqrt(0.5), -math.sqrt(0.5)], atol=1e-7)


def test_neighbours_are_ordered_by_distance_and_capped_at_k():
    tracks = {
        "ped": track("pedestrian", [0, 1], 0.0, 0.0),
        "far": track("vehicle", [0, 1], 9.0, 0.0),
        "near": track("bicycle", [0, 1], 0.0, -2.0),
        "mid": track("pedestrian", [0, 1], 3.0, 4.0),  # 5 m
    }
    two = extract_pedestrian_neighbourhood("rt", tracks, PedestrianNeighbourhoodConfig(neighbours=2))
    r = row(two, "ped", 1)
    np.testing.assert_allclose(two.columns["neighbour_xy"][r, :, -1], [[0.0, -2.0], [3.0, 4.0]])
    assert two.columns["neighbour_type"][r].tolist() == [BICYCLE, PEDESTRIAN]
    many = extract_pedestrian_neighbourhood("rt", tracks, PedestrianNeighbourhoodConfig(neighbours=5))
    r = row(many, "ped", 1)
    assert many.columns["neighbour_type"][r].tolist() == [BICYCLE, PEDESTRIAN, VEHICLE, NO_NEIGHBOUR,
                                                          NO_NEIGHBOUR]
    assert not many.columns["neighbour_valid"][r, 3:].any() and not many.columns["neighbour_xy"][r, 3:].any()
    # "mid" is a pedestrian too: its nearest is "ped" (5 m) before "near" (sqrt(9 + 36) m).
    r = row(many, "mid", 0)
    np.testing.assert_allclose(many.columns["neighbour_xy"][r, :3, -1], [[-3.0, -4.0], [-3.0, -6.0], [6.0, -4.0]])


def test_ties_go_to_the_smaller_track_id():
    tracks = {"p": track("pedestrian", [0], 0.0, 0.0), "b": track("vehicle", [0], -1.0, 0.0),
              "a": track("bicycle", [0], 1.0, 0.0)}
    table = extract_pedestrian_neighbourhood("rt", tracks, PedestrianNeighbourhoodConfig(history_steps=1))
    assert table.columns["neighbour_type"][row(table, "p", 0)].tolist()[:2] == [BICYCLE, VEHICLE]


def test_masks_follow_each_neighbours_own_history():
    # At step 30 the pedestrian's 2 s window is steps 11..30. "late" appears at step 25; "gappy" misses
    # steps 15..20 (0.7 s, more than max_gap_s): no position between its samples at 14 and 21.
    tracks = {
        "ped": track("pedestrian", np.arange(31), 0.0, 0.0),
        "late": track("vehicle", np.arange(25, 31), 1.0, 0.0),
        "gappy": track("vehicle", np.r_[0:15, 21:31], 2.0, 0.0),
    }
    table = extract_pedestrian_neighbourhood("rt", tracks, PedestrianNeighbourhoodConfig(neighbours=2))
    r = row(table, "ped", 30)
    valid = table.columns["neighbour_valid"][r]
    window = np.arange(11, 31)
    assert valid[0].tolist() == (window >= 25).tolist()  # "late", 1 m away, is nearest
    assert valid[1].tolist() == ((window <= 14) | (window >= 21)).tolist()
    assert not table.columns["neighbour_xy"][r, 0][~valid[0]].any()


def test_only_agents_in_the_same_frame_are_neighbours():
    # "gone" stood right next to the pedestrian until step 4; at step 5 only "there" (10 m) is present.
    tracks = {
        "ped": track("pedestrian", np.arange(6), 0.0, 0.0),
        "gone": track("vehicle", np.arange(5), 0.5, 0.0),
        "there": track("vehicle", np.arange(6), 10.0, 0.0),
    }
    table = extract_pedestrian_neighbourhood("rt", tracks)
    at4, at5 = row(table, "ped", 4), row(table, "ped", 5)
    np.testing.assert_allclose(table.columns["neighbour_xy"][at4, :2, -1], [[0.5, 0.0], [10.0, 0.0]])
    np.testing.assert_allclose(table.columns["neighbour_xy"][at5, 0, -1], [10.0, 0.0])
    assert table.columns["neighbour_type"][at5].tolist() == [VEHICLE] + [NO_NEIGHBOUR] * 7


def test_other_types_get_all_invalid_rows_aligned_with_the_other_tables():
    tracks = {
        "car": track("vehicle", np.arange(8), np.arange(8) * 1.0, 0.0),
        "ped": track("pedestrian", np.arange(3, 8), 2.0, 1.0),
    }
    table = extract_pedestrian_neighbourhood("rt-5", tracks)
    history = extract_history("rt-5", tracks)
    assert table.keys() == history.keys()
    k, h = 8, 20
    assert table.columns["neighbour_xy"].shape == (13, k, h, 2)
    assert table.columns["neighbour_valid"].shape == (13, k, h)
    cars = table.obstacle_ids == "car"
    assert not table.columns["neighbour_valid"][cars].any()
    assert (table.columns["neighbour_type"][cars] == NO_NEIGHBOUR).all()
    assert table.columns["neighbour_valid"][~cars, 0, -1].all()


def test_no_tracks_gives_an_empty_table_with_the_column_shapes():
    table = extract_pedestrian_neighbourhood("rt", {}, PedestrianNeighbourhoodConfig(neighbours=3, history_steps=4))
    assert len(table) == 0
    assert table.columns["neighbour_xy"].shape == (0, 3, 4, 2)
    assert table.columns["neighbour_type"].shape == (0, 3)


@pytest.mark.parametrize(
    "bad",
    [{"neighbours": 0}, {"neighbours": 2.5}, {"history_steps": 0}, {"step_s": 0.0}, {"step_s": "0.1"},
     {"max_gap_s": -1.0}, {"neighbours": True}],
)
def test_config_values_are_checked(bad):
    with pytest.raises(ConfigError):
        PedestrianNeighbourhoodConfig(**bad)
