"""Priority rules on hand-built frames of the demo map, the no-ego fallback, and the simulated scenes."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

from core.labels import LabelConfig, Priority, annotate_labels
from core.logs.contract import (
    DriveLog,
    EgoPose,
    Obstacle,
    ObstacleType,
    PerceptionFrame,
    PlannedPoint,
    PlannedTrajectory,
)
from tests.core.labels.conftest import CONFIG

T0 = 1_000_000_000
EGO = (-40.0, -1.75, 0.0, 10.0)  # on W_in_0 driving east towards the junction (x in [-12, 12])


def _car(track_id: str, x: float, y: float, heading: float, speed: float, kind=ObstacleType.VEHICLE) -> Obstacle:
    size = (0.5, 0.6) if kind is ObstacleType.PEDESTRIAN else (4.5, 1.8)
    return Obstacle(track_id, kind, x, y, heading, speed * math.cos(heading), speed * math.sin(heading), *size)


def _log(obstacles: list[Obstacle], ego=EGO, plan: bool = True, pose_dt_ns: int = 0) -> DriveLog:
    x, y, h, v = ego
    poses = [EgoPose(T0 + pose_dt_ns, x, y, h, v * math.cos(h), v * math.sin(h))]
    points = [
        PlannedPoint(0.1 * i, x + v * 0.1 * i * math.cos(h), y + v * 0.1 * i * math.sin(h), h, v) for i in range(81)
    ]
    plans = [PlannedTrajectory(T0, points)] if plan else []
    return DriveLog(frames=[PerceptionFrame(T0, obstacles)], ego_poses=poses, plans=plans)


def _priorities(demo, log: DriveLog, config: LabelConfig = CONFIG) -> dict[str, Priority]:
    graph, index = demo
    table = annotate_labels("hand", log, graph, index, config)
    return {str(o): Priority(int(p)) for o, p in zip(table.obstacle_ids, table.columns["priority"], strict=True)}


HAND_BUILT = [
    _car("crossing_ahead", -10.0, -20.0, math.pi / 2, 8.0),  # its 3 s path crosses the plan
    _car("adjacent_lane", -30.0, -5.25, 0.0, 10.0),  # parallel, a lane to the right
    _car("behind_leaving", -60.0, 1.75, math.pi, 10.0),  # oncoming, already past the ego
    _car("behind_closing", -55.0, -5.25, 0.0, 12.0),  # behind, but catching up in the next lane
    _car("crossing_far", 35.0, -30.0, math.pi / 2, 12.0),  # crosses the plan 80 m away
    _car("in_junction", 5.0, 8.0, math.pi, 0.0),  # standing in the junction the ego is entering
    _car("pedestrian_stepping_in", -20.0, -6.0, math.pi / 2, 1.4, ObstacleType.PEDESTRIAN),
    _car("pedestrian_on_sidewalk", -20.0, -9.0, 0.0, 1.4, ObstacleType.PEDESTRIAN),
]


def test_hand_built_frame_follows_the_documented_rules(demo):
    got = _priorities(demo, _log(HAND_BUILT))
    assert got == {
        "crossing_ahead": Priority.CAUTION,
        "adjacent_lane": Priority.NORMAL,
        "behind_leaving": Priority.IGNORE,
        "behind_closing": Priority.NORMAL,
        "crossing_far": Priority.NORMAL,
        "in_junction": Priority.CAUTION,
        "pedestrian_stepping_in": Priority.CAUTION,
        "pedestrian_on_sidewalk": Priority.NORMAL,
    }


def test_junction_rule_needs_the_ego_to_be_entering_it(demo):
    far_ego = (-80.0, -1.75, 0.0, 10.0)  # the junction is 68 m ahead: beyond the 30 m lookahead
    got = _priorities(demo, _log([_car("in_junction", 5.0, 8.0, math.pi, 0.0)], ego=far_ego))
    assert got == {"in_junction": Priority.NORMAL}


def test_without_a_plan_the_egos_constant_velocity_path_stands_in(demo):
    got = _priorities(demo, _log(HAND_BUILT[:2], plan=False))
    assert got == {"crossing_ahead": Priority.CAUTION, "adjacent_lane": Priority.NORMAL}


def test_at_most_six_caution_obstacles_per_frame_the_nearest(demo):
    crossing = [_car(f"c{k}", -30.0 + 4.0 * k, -20.0, math.pi / 2, 8.0) for k in range(8)]
    got = _priorities(demo, _log(crossing))
    dist = {o.track_id: math.hypot(o.x - EGO[0], o.y - EGO[1]) for o in crossing}
    nearest = sorted(dist, key=dist.get)[:6]
    assert {t for t, p in got.items() if p is Priority.CAUTION} == set(nearest)
    assert sum(p is Priority.NORMAL for p in got.values()) == 2


def test_log_without_ego_is_all_normal_and_says_so(demo):
    graph, index = demo
    log = _log(HAND_BUILT)
    log.ego_poses, log.plans = [], []
    table = annotate_labels("no-ego", log, graph, index, CONFIG)
    assert np.all(table.columns["priority"] == Priority.NORMAL)
    assert not table.columns["priority_has_ego"].any()


def test_a_pose_too_far_in_time_counts_as_no_ego(demo):
    graph, index = demo
    late = _log(HAND_BUILT, pose_dt_ns=int(0.5e9))  # the only pose is 0.5 s off the frame
    table = annotate_labels("late", late, graph, index, CONFIG)
    assert not table.columns["priority_has_ego"].any()
    assert np.all(table.columns["priority"] == Priority.NORMAL)


def test_simulated_caution_obstacles_cross_the_egos_plan(scenes, demo):
    """Every priority class occurs; caution obstacles are, by their true motion, about to cross the
    ego's plan or inside the junction it enters; ignored ones are behind it and moving away."""
    graph, _ = demo
    junction = Polygon(graph.junctions["J"].polygon)
    counts: Counter = Counter()
    crossing = 0
    for scene in scenes:
        labels, log = scene.annotation.labels, scene.sim.log
        c = labels.columns
        steps = scene.step_of(np.arange(len(labels)))
        for row in np.flatnonzero(c["priority"] != Priority.NORMAL):
            truth = scene.sim.truth[str(labels.obstacle_ids[row])]
            i = steps[row] - truth.start_step
            pose = log.ego_poses[steps[row]]
            if c["priority"][row] == Priority.IGNORE:
                counts["ignore"] += 1
                d = truth.xy[i] - (pose.x, pose.y)
                assert d @ (math.cos(pose.heading), math.sin(pose.heading)) < -CONFIG.ego_length_m / 2 + 0.2
                continue
            counts["caution"] += 1
            plan = LineString([(p.x, p.y) for p in log.plans[steps[row]].points])
            future = shapely.points(truth.xy[i : i + 31])
            crosses = shapely.distance(plan, future).min() < CONFIG.ego_width_m / 2 + _half_width(truth) + 1.0
            crossing += bool(crosses or junction.contains(Point(*truth.xy[i])))
    assert counts["ignore"] > 100 and counts["caution"] > 100
    assert crossing / counts["caution"] >= 0.85, (crossing, counts)


def _half_width(truth) -> float:
    return 0.3 if truth.type is ObstacleType.PEDESTRIAN else 1.0
