"""simulate_with_truth: the same log as simulate, plus ground truth that agrees with the log; parked
vehicles; and the per-step behaviour truth."""

from __future__ import annotations

import math

import numpy as np

from core.logs.contract import ObstacleType
from core.logs.writer import write_log
from core.sim import demo_map, simulate, simulate_with_truth
from core.sim.scenario import ScenarioConfig
from core.sim.truth import PARKED, PEDESTRIAN, behaviour_truth


def test_the_log_is_the_one_simulate_returns(tmp_path):
    cfg = ScenarioConfig(perception_range_m=80.0)
    write_log(tmp_path / "a.mcap", simulate(11, duration_s=20.0, config=cfg))
    write_log(tmp_path / "b.mcap", simulate_with_truth(11, duration_s=20.0, config=cfg).log)
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()


def test_truth_routes_exits_and_lane_changes_agree_with_the_map_and_the_log():
    graph = demo_map()
    result = simulate_with_truth(3, n_vehicles=30)
    seen = {o.track_id: o for f in result.log.frames for o in f.obstacles}
    assert set(seen) <= set(result.truth)
    changes = 0
    for truth in result.truth.values():
        if truth.manoeuvre == PEDESTRIAN:
            assert truth.type is ObstacleType.PEDESTRIAN and not truth.route
            continue
        route = truth.route
        assert truth.exit_lane == route[route.index(truth.junction_lane) + 1]
        assert graph.lanes[truth.junction_lane].junction_id == "J" and graph.lanes[truth.exit_lane].junction_id is None
        assert truth.junction_entry_step < truth.exit_step
        # At the exit step the vehicle is at the exit lane's start (the junction's edge).
        start = graph.lanes[truth.exit_lane].centerline[0]
        assert np.linalg.norm(truth.xy[truth.exit_step - truth.start_step] - start) < 1.5
        lc = truth.lane_change
        if lc is None:
            continue
        changes += 1
        assert (graph.lanes[lc.from_lane].left_neighbor if lc.direction == "left" else
                graph.lanes[lc.from_lane].right_neighbor) == lc.to_lane
        # At the crossing step the vehicle is half-way between the two centrelines.
        p = truth.xy[lc.cross_step - truth.start_step]
        d_from = np.min(np.linalg.norm(graph.lanes[lc.from_lane].centerline - p, axis=1))
        d_to = np.min(np.linalg.norm(graph.lanes[lc.to_lane].centerline - p, axis=1))
        assert abs(d_from - d_to) < 0.6
    assert changes >= 3


def test_parked_vehicles_stand_still_for_the_whole_log_and_nobody_hits_them():
    result = simulate_with_truth(3, duration_s=30.0, n_vehicles=20, config=ScenarioConfig(parked_vehicles=4))
    parked = [t for t in result.truth.values() if t.manoeuvre == PARKED]
    assert len(parked) == 4
    frames = result.log.frames
    for truth in parked:
        xy = np.array([(o.x, o.y) for f in frames for o in f.obstacles if o.track_id == truth.track_id])
        assert len(xy) == len(frames) and np.ptp(xy, axis=0).max() < 0.3  # noise only
    # The default adds none and leaves the other agents as they were.
    plain = simulate_with_truth(3, duration_s=30.0, n_vehicles=20)
    assert not any(t.manoeuvre == PARKED for t in plain.truth.values())
    assert {k for k, t in result.truth.items() if t.manoeuvre != PARKED} == set(plain.truth)
    # Nobody drives through them: centres stay farther apart than side by side in adjacent lanes.
    for p in parked:
        for m in result.truth.values():
            if m.manoeuvre in (PARKED, PEDESTRIAN):
                continue
            lo, hi = max(p.start_step, m.start_step), min(p.end_step, m.end_step)
            if lo < hi:
                a = p.xy[lo - p.start_step : hi - p.start_step]
                gap = np.linalg.norm(a - m.xy[lo - m.start_step : hi - m.start_step], axis=1)
                assert gap.min() > 2.8, (p.track_id, m.track_id)


def test_behaviour_truth_follows_the_noise_free_motion():
    result = simulate_with_truth(3, n_vehicles=30)
    names = set()
    for truth in result.truth.values():
        if truth.type is not ObstacleType.VEHICLE:
            continue
        b = behaviour_truth(truth, 30, math.radians(30), 1.0)
        assert np.all(b[len(b) - 30 :] == "")
        names |= set(b[: len(b) - 30])
        if truth.manoeuvre == "left":
            assert "turn_left" in b and "turn_right" not in b
        if truth.manoeuvre == "right":
            assert "turn_right" in b and "turn_left" not in b
        if truth.lane_change is not None:
            k = truth.lane_change.cross_step - truth.start_step
            assert b[k - 1] == f"lane_change_{truth.lane_change.direction}"
            assert b[k] != f"lane_change_{truth.lane_change.direction}"  # crossed: no longer ahead
    assert names >= {"straight", "turn_left", "turn_right", "lane_change_left", "lane_change_right"}
