"""Shared-vehicle detection and grouping on hand-made tracks."""

from __future__ import annotations

import numpy as np

from core.grouping import connected_groups
from core.importers.overlap import AlignedTrack, shared_vehicles


def _track(tid: str, steps: range, xy: np.ndarray) -> AlignedTrack:
    return AlignedTrack(tid, np.asarray(steps, dtype=np.int64), np.asarray(xy, dtype=float))


def _moving(tid: str, steps: range, x0: float = 0.0, speed: float = 8.0, y: float = 0.0) -> AlignedTrack:
    k = np.asarray(steps, dtype=float)
    return _track(tid, steps, np.column_stack([x0 + speed * 0.1 * k, np.full(len(k), y)]))


def test_a_time_shifted_copy_is_found_with_its_shift():
    a = [_moving("a1", range(0, 60)), _moving("a2", range(0, 60), y=3.5, x0=40.0)]
    # b starts 2.5 s later: its step j is a's step j + 25.
    b = [_moving("b1", range(0, 40), x0=8.0 * 2.5), _moving("b9", range(0, 40), y=-3.5)]
    (found,) = shared_vehicles(a, b, 0.1)
    assert (found.track_a, found.track_b, found.step_shift, found.n_common_steps) == ("a1", "b1", -25, 35)


def test_a_copy_more_than_the_tolerance_away_is_not_the_same_vehicle():
    a = [_moving("a1", range(0, 60))]
    b = [_moving("b1", range(0, 60), y=0.15)]
    assert shared_vehicles(a, b, 0.1) == []


def test_standing_vehicles_do_not_link_scenarios():
    parked = np.tile([5.0, 5.0], (50, 1))
    a = [_track("p", range(0, 50), parked)]
    b = [_track("p", range(0, 50), parked)]
    assert shared_vehicles(a, b, 0.1) == []


def test_paths_that_cross_are_not_a_shared_vehicle():
    a = [_moving("east", range(0, 60))]
    k = np.arange(60, dtype=float)
    b = [_track("north", range(0, 60), np.column_stack([np.full(60, 24.0), -24.0 + 0.8 * k]))]
    assert shared_vehicles(a, b, 0.1) == []


def test_a_track_that_diverges_after_a_common_stretch_does_not_match():
    a = [_moving("a", range(0, 40))]
    xy = _moving("b", range(0, 40)).xy.copy()
    xy[20:, 1] += np.linspace(0.2, 2.0, 20)  # same start, then a different lane
    assert shared_vehicles(a, [_track("b", range(0, 40), xy)], 0.1) == []


def test_connected_groups():
    names = ["d", "a", "c", "b", "e"]
    assert connected_groups(names, [("a", "b"), ("c", "b"), ("e", "d")]) == [["a", "b", "c"], ["d", "e"]]
    assert connected_groups(["x", "y"], []) == [["x"], ["y"]]
