"""Golden tests: on simulated scenes every label class is produced and agrees with the simulator's
ground truth (core.sim.truth), which knows each vehicle's route, lane change and exit without noise."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from core.features.annotate import annotate_tracks
from core.features.table import FeatureTable
from core.labels import Behaviour, LabelTable, Relation, Special
from core.logs.contract import ObstacleType
from core.logs.tracks import tracks_from_log
from core.maps.index import MapIndex
from core.sim import demo_map
from core.sim.truth import PARKED, behaviour_truth
from tests.core.labels.conftest import CONFIG

H = CONFIG.horizon_steps


def _vehicle_rows(scene):
    """(row, truth, index into the truth arrays) for every vehicle sample of the scene."""
    labels = scene.annotation.labels
    rows = np.arange(len(labels))
    steps = scene.step_of(rows)
    for row, step in zip(rows.tolist(), steps.tolist(), strict=True):
        truth = scene.sim.truth[str(labels.obstacle_ids[row])]
        if truth.type is ObstacleType.VEHICLE:
            yield row, truth, step - truth.start_step


def _poses_by_row(scene) -> np.ndarray:
    """(N, 3) x, y, heading of each label row, from the log's tracks in FeatureTable order."""
    tracks = tracks_from_log(scene.sim.log)
    return np.concatenate([np.stack([t.x, t.y, t.heading], axis=1) for _, t in sorted(tracks.items())])


def test_every_behaviour_class_matches_the_truth(scenes):
    agree: Counter = Counter()
    total: Counter = Counter()
    for scene in scenes:
        behaviour = scene.annotation.labels.columns["behaviour"]
        cache = {}
        for row, truth, i in _vehicle_rows(scene):
            if behaviour[row] == Behaviour.UNKNOWN:
                continue
            if truth.track_id not in cache:
                cache[truth.track_id] = behaviour_truth(
                    truth, H, CONFIG.turn_threshold_rad, CONFIG.stationary_max_displacement_m
                )
            expected = cache[truth.track_id][i]
            assert expected, "a sample with enough logged future has enough true future"
            total[expected] += 1
            agree[expected] += Behaviour(behaviour[row]).name.lower() == expected
    names = [b.name.lower() for b in Behaviour if b is not Behaviour.UNKNOWN]
    assert set(total) == set(names), total
    for name in names:
        assert total[name] >= 40, (name, total)
        assert agree[name] / total[name] >= 0.95, (name, agree[name], total[name])


def test_the_chosen_lane_sequence_is_the_route_driven(scenes):
    chosen, on_route, special, relations = 0, 0, 0, Counter()
    lane_change_side = Counter()
    for scene in scenes:
        c, side = scene.annotation.labels.columns, scene.annotation.labels.side
        for row, truth, _ in _vehicle_rows(scene):
            label = int(c["lane_sequence_label"][row])
            if label in (Special.NOT_ENOUGH_FUTURE, Special.NO_LANE):
                continue
            if label < 0:
                special += 1
                continue
            chosen += 1
            seq = side.sequence_lane_ids(int(c["lane_sequence_candidates"][row, label]))
            route = truth.route or [side.lanes[c["lane_index"][row]]]  # a parked car's route is its lane
            on_route += set(seq) <= set(route)
            rel = Relation(int(c["lane_sequence_relation"][row, label]))
            relations[rel] += 1
            if rel is not Relation.CURRENT:
                lane_change_side[(rel.name.lower(), truth.lane_change.direction if truth.lane_change else None)] += 1
    assert on_route / chosen >= 0.99, (on_route, chosen)
    assert special / (special + chosen) <= 0.05, (special, chosen)
    assert relations[Relation.LEFT] >= 20 and relations[Relation.RIGHT] >= 20, relations
    assert set(lane_change_side) == {("left", "left"), ("right", "right")}, lane_change_side


def test_lane_changes_are_labelled_once_finished(scenes):
    """A neighbour sequence is chosen only once the obstacle is within the finish fraction of its
    centreline at the horizon: the label flips from the current lane to the target lane late in the
    manoeuvre, and a lane change still in progress at the horizon is AMBIGUOUS."""
    seen = 0
    for scene in scenes:
        c = scene.annotation.labels.columns
        for row, truth, i in _vehicle_rows(scene):
            if truth.lane_change is None or c["lane_sequence_label"][row] < 0:
                continue
            label = c["lane_sequence_label"][row]
            rel = c["lane_sequence_relation"][row, label]
            cross_i = truth.lane_change.cross_step - truth.start_step
            if rel != Relation.CURRENT:
                seen += 1
                # Crossing within the horizon (one step of slack: at the crossing step itself the noisy
                # position can still be on the near side of the boundary).
                assert cross_i - H <= i <= cross_i + 1
    assert seen >= 40


def test_exit_lane_and_sector_match_the_route(scenes):
    labelled, right_lane, sectors = 0, 0, Counter()
    covered, coverable = 0, 0
    for scene in scenes:
        labels = scene.annotation.labels
        c, side = labels.columns, labels.side
        for row, truth, i in _vehicle_rows(scene):
            label = int(c["exit_label"][row])
            if label >= 0 and truth.exit_lane is not None:
                labelled += 1
                right_lane += side.lanes[c["exit_lane_index"][row]] == truth.exit_lane
                sectors[label] += 1
            if c["junction_index"][row] >= 0 and truth.exit_step is not None:
                step = truth.start_step + i
                last_seen = scene.step_of(np.flatnonzero(labels.obstacle_ids == truth.track_id)).max()
                if step < truth.exit_step <= min(step + CONFIG.exit_steps, last_seen):
                    coverable += 1
                    covered += label >= 0
    assert right_lane / labelled >= 0.98, (right_lane, labelled)
    assert covered / coverable >= 0.95, (covered, coverable)
    # Seen from 20 m before the junction, straight on is sector 0, a left exit ahead-left, a right one
    # ahead-right (the exit's start point, not its direction, decides, as in Apollo).
    assert sectors[0] > 0 and sum(sectors[k] for k in (1, 2, 3)) > 0 and sum(sectors[k] for k in (9, 10, 11)) > 0


def test_exit_one_hot_and_mask_are_consistent(scenes):
    for scene in scenes:
        c = scene.annotation.labels.columns
        label, onehot, mask, slots = c["exit_label"], c["exit_onehot"], c["exit_mask"], c["exit_slot_lanes"]
        assert onehot.shape == mask.shape == slots.shape == (len(label), 12)
        has = label >= 0
        assert np.all(onehot.sum(axis=1) == has)
        assert np.all(onehot[has, label[has]]) and not np.any(onehot & ~mask)
        assert np.array_equal(mask, slots >= 0)
        in_junction = c["junction_index"] >= 0
        assert np.all(mask.any(axis=1) <= in_junction)
        assert np.all((label == Special.NOT_APPLICABLE) == ~in_junction)
        assert np.all(c["scenario"][in_junction] == 1)
        # The exit taken is one of the available ones, and its sector holds an available exit.
        assert np.all(c["exit_lane_index"][has] >= 0)


def test_not_enough_future_exactly_at_track_ends(scenes):
    for scene in scenes:
        labels = scene.annotation.labels
        c = labels.columns
        for track_id in np.unique(labels.obstacle_ids):
            rows = np.flatnonzero(labels.obstacle_ids == track_id)
            t = labels.timestamps_ns[rows]
            late = t > t[-1] - int(CONFIG.horizon_s * 1e9) + 1
            assert np.all(c["behaviour"][rows[late]] == Behaviour.UNKNOWN)
            assert np.all(np.isin(c["lane_sequence_label"][rows[late]], [Special.NOT_ENOUGH_FUTURE, Special.NO_LANE]))
            assert not np.any(c["behaviour"][rows[~late]] == Behaviour.UNKNOWN)
            assert not np.any(c["lane_sequence_label"][rows[~late]] == Special.NOT_ENOUGH_FUTURE)


def test_parked_vehicles_are_stationary_on_their_lane(scenes):
    n = 0
    for scene in scenes:
        c = scene.annotation.labels.columns
        for row, truth, _ in _vehicle_rows(scene):
            if truth.manoeuvre != PARKED:
                continue
            n += 1
            assert c["lane_valid"][row]
            if c["behaviour"][row] != Behaviour.UNKNOWN:
                assert c["behaviour"][row] == Behaviour.STATIONARY
                label = c["lane_sequence_label"][row]
                assert label >= 0 and c["lane_sequence_relation"][row, label] == Relation.CURRENT
    assert n > 0


def test_vehicles_have_valid_lanes_and_pedestrians_none(scenes):
    for scene in scenes:
        labels = scene.annotation.labels
        c = labels.columns
        ped = c["type"] == 1
        assert ped.any() and not c["lane_valid"][ped].any()
        assert np.all(c["lane_sequence_label"][ped] == Special.NO_LANE)
        assert c["lane_valid"][~ped].mean() > 0.99
        assert np.all(np.abs(c["lane_lateral_m"][~ped & c["lane_valid"]]) < 1.75 + CONFIG.lane_valid_margin_m)


def test_tables_align_with_the_future_annotation(scenes):
    for scene in scenes:
        ann = scene.annotation
        futures = annotate_tracks(ann.labels.road_test_id, tracks_from_log(scene.sim.log))
        assert ann.labels.keys() == futures.keys() == ann.lane_features.keys() == ann.exit_features.keys()


def test_label_table_round_trips_with_its_side_table(scenes):
    labels = scenes[0].annotation.labels
    back = LabelTable.from_bytes(labels.to_bytes())
    assert back.side == labels.side and back.keys() == labels.keys()
    for name, col in labels.columns.items():
        assert np.array_equal(back.columns[name], col) and back.columns[name].dtype == col.dtype, name
    plain = FeatureTable.from_bytes(labels.to_bytes())  # any feature-table reader still reads the columns
    assert set(plain.columns) == set(labels.columns)
    part = labels.take(np.arange(10))
    assert isinstance(part, LabelTable) and part.side is labels.side


def test_lane_sequence_features_start_at_the_obstacle_projection(scenes):
    f = scenes[0].annotation.lane_features.columns
    c = scenes[0].annotation.labels.columns
    points, mask, offset = f["lane_seq_points"], f["lane_seq_mask"], f["lane_seq_offset"]
    n, k = c["lane_sequence_candidates"].shape
    assert points.shape == (n, k, CONFIG.lane_feature_points, 4)
    assert np.array_equal(mask, c["lane_sequence_candidates"] >= 0)
    side = scenes[0].annotation.labels.side
    first_lane = np.array([s[0] if s else -1 for s in side.sequences] + [-1])[c["lane_sequence_candidates"]]
    # Candidates that start on the assigned lane (others start on a lane that begins ahead of it).
    rows, cols = np.nonzero(mask & (first_lane == c["lane_index"][:, None]))
    lat, dh = offset[rows, cols, 0], offset[rows, cols, 1]
    np.testing.assert_allclose(lat, c["lane_lateral_m"][rows], atol=1e-5)
    # Station j is the lane point j spacings past the obstacle's projection, in the obstacle's frame
    # (checked against MapIndex's own interpolation; all these sequences' first lanes are long).
    index = MapIndex(demo_map())
    obs = _poses_by_row(scenes[0])
    for r, col in list(zip(rows.tolist(), cols.tolist(), strict=True))[::50]:
        lane_id = side.lanes[c["lane_index"][r]]
        for j in (0, 1):
            s_j = float(c["lane_s_m"][r]) + j * CONFIG.lane_feature_spacing_m
            if s_j > index.lane_length(lane_id):
                continue
            px, py = index.lane_point_at(lane_id, s_j)
            ox, oy, oh = obs[r]
            fwd = (px - ox) * np.cos(oh) + (py - oy) * np.sin(oh)
            left = -(px - ox) * np.sin(oh) + (py - oy) * np.cos(oh)
            assert points[r, col, j, :2] == pytest.approx([fwd, left], abs=2e-3), (r, j)
    np.testing.assert_allclose(points[rows, cols, 0, 2], -dh, atol=2e-3)
    # Later stations go ahead, one spacing apart along the lane.
    steps = np.linalg.norm(np.diff(points[rows, cols, :, :2], axis=1), axis=2)
    valid = f["lane_seq_points_valid"][rows, cols][:, 1:]
    assert np.median(steps[valid]) == pytest.approx(CONFIG.lane_feature_spacing_m, abs=0.05)
    assert not np.any(mask[~mask.any(axis=1)])


def test_curvature_feature_is_positive_on_left_turns_and_zero_on_straight_lanes(scenes):
    scene = scenes[0]
    f = scene.annotation.lane_features.columns
    c, side = scene.annotation.labels.columns, scene.annotation.labels.side
    kappa = f["lane_seq_points"][..., 0, 3]  # at the obstacle's projection
    first = np.array([s[0] for s in side.sequences] + [-1])[c["lane_sequence_candidates"]]
    lanes = np.array(side.lanes)
    left_turns = [side.lanes.index(x) for x in ("J_N0_E0", "J_E0_S0", "J_S0_W0", "J_W0_N0")]
    on_lane = (first == c["lane_index"][:, None]) & f["lane_seq_mask"]
    mid_turn = on_lane & np.isin(first, left_turns) & (c["lane_s_m"][:, None] > 3.0) & (c["lane_s_m"][:, None] < 15.0)
    straight = on_lane & ~np.char.startswith(lanes[np.maximum(first, 0)], "J_") & (c["lane_s_m"][:, None] > 5.0)
    assert mid_turn.sum() > 20 and straight.sum() > 1000
    assert np.max(np.abs(kappa[straight])) < 1e-6
    # The demo's left turns are near-circular arcs of about 20 m radius.
    assert 0.03 < np.median(kappa[mid_turn]) < 0.08


def test_exit_features_describe_the_slot_exits(scenes):
    scene = scenes[0]
    f, c = scene.annotation.exit_features.columns, scene.annotation.labels.columns
    assert np.array_equal(f["exit_mask"], c["exit_mask"])
    pts = f["exit_points"]
    np.testing.assert_allclose(pts[..., 2], np.hypot(pts[..., 0], pts[..., 1]), atol=1e-3)
    assert not pts[~f["exit_mask"]].any()
    # The slot an exit lane sits in is its sector: the bearing of its start point.
    rows, cols = np.nonzero(f["exit_mask"])
    bearing = np.degrees(np.arctan2(pts[rows, cols, 1], pts[rows, cols, 0])) % 360
    assert np.all(np.abs(((bearing - cols * 30 + 180) % 360) - 180) <= 15.0 + 1e-3)
