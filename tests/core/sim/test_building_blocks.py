"""Paths, speed profiles and the footprint-overlap check the simulator's scheduling relies on."""

from __future__ import annotations

import numpy as np
import pytest

from core.logs.contract import ObstacleType
from core.sim.demo_map import demo_map
from core.sim.paths import LaneChange, route_path
from core.sim.profiles import DT_S, MotionLimits, rolling_motion, stopping_motion
from core.sim.tracks import Track, tracks_overlap


def _box(x: float, y: float, heading: float, start: int = 0, n: int = 1, margin: float = 0.0) -> Track:
    xy = np.tile([x, y], (n, 1)).astype(float)
    return Track("t", ObstacleType.VEHICLE, 4.0, 2.0, start, xy, np.full(n, heading), np.zeros(n), margin)


@pytest.mark.parametrize(
    ("b", "overlap"),
    [
        (_box(0.0, 3.5, 0.0), False),  # the next lane
        (_box(4.5, 0.0, 0.0), False),  # just ahead, bumpers 0.5 m apart
        (_box(3.5, 0.0, 0.0), True),  # bumpers overlap
        (_box(2.5, 2.5, np.pi / 2), True),  # crossing, corner inside
        (_box(3.2, 2.9, np.pi / 4), False),  # diagonal, only the circumscribed circles meet
        (_box(0.0, 0.0, 0.0, start=5), False),  # same place, different time
    ],
)
def test_tracks_overlap_is_a_footprint_test(b, overlap):
    assert tracks_overlap(_box(0.0, 0.0, 0.0, n=3), b) is overlap


def test_margin_inflates_both_footprints():
    a, b = _box(0.0, 0.0, 0.0, margin=0.3), _box(4.5, 0.0, 0.0, margin=0.3)
    assert tracks_overlap(a, b)


def test_lane_change_path_shifts_one_lane_smoothly():
    graph = demo_map()
    path = route_path(graph, ["N_in_1", "N_in_0"], {0: LaneChange(start_s_m=20.0, length_m=40.0)})
    xy, heading = path.at(np.array([0.0, 20.0, 40.0, 60.0, path.length_m]))
    # N_in_1 is at x = -5.25 and N_in_0 at x = -1.75, both driving towards -y.
    np.testing.assert_allclose(xy[:, 0], [-5.25, -5.25, -3.5, -1.75, -1.75], atol=0.02)
    np.testing.assert_allclose(heading[[0, 1, 3, 4]], -np.pi / 2, atol=0.01)
    # Lateral velocity peaks mid-change at 15/8 of the average lateral rate of a quintic.
    _, h_mid = path.at(np.array([40.0]))
    assert np.tan(h_mid[0] + np.pi / 2) == pytest.approx(1.875 * 3.5 / 40.0, rel=0.05)


def test_route_steps_must_be_links_or_planned_changes():
    from core.errors import ConfigError

    with pytest.raises(ConfigError):
        route_path(demo_map(), ["N_in_1", "N_in_0"])  # a neighbour, but no lane change planned
    with pytest.raises(ConfigError):
        route_path(demo_map(), ["N_in_1", "S_out_1"])


def test_profiles_slow_for_the_turn_and_stop_at_the_line():
    graph = demo_map()
    path = route_path(graph, ["N_in_1", "J_N1_W1", "W_out_1"])
    limits = MotionLimits()
    rolling = rolling_motion(path, 12.0, limits)
    v_turn = np.interp(path.entry_s("J_N1_W1") + 5.0, rolling.s, rolling.v)
    assert v_turn < np.sqrt(limits.lateral_accel_mps2 * 6.75) + 0.3  # radius of the right turn
    accel = np.diff(rolling.v) / DT_S
    assert accel.max() <= limits.accel_mps2 + 0.05 and accel.min() >= -limits.decel_mps2 - 0.05
    jerk_bound = (limits.accel_mps2 + limits.decel_mps2) / limits.smoothing_s
    assert np.abs(np.diff(accel) / DT_S).max() <= jerk_bound + 1e-6
    stop_s = path.entry_s("J_N1_W1") - 8.0
    stopping = stopping_motion(path, 12.0, stop_s, limits)
    i = stopping.wait_index
    assert stopping.v[i] == 0.0 and stop_s - 1.0 < stopping.s[i] <= stop_s
    waited = stopping.with_wait(3.0)
    assert len(waited.s) == len(stopping.s) + 30
    assert np.all(waited.s[i : i + 31] == stopping.s[i])
    assert waited.s[-1] == pytest.approx(path.length_m, abs=1.5)
