"""The scene model: its shared numpy inputs (neighbours, lane polylines and their relations), an
untrained network predicting constant velocity, learning, and ONNX parity with torch."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from core.maps.model import Crosswalk, Lane, LaneGraph
from core.models.base import TrainingData
from core.models.scene.inputs import (
    AGENT_CHANNELS,
    NONE,
    PIECE_CHANNELS,
    POSE_CHANNELS,
    agent_features,
    lane_features,
    map_polylines,
    scene_rows,
    select_agents,
    select_lanes,
)
from tests.core.models.neural_data import arc_rows

pytest.importorskip("torch")


def _two_lane_road() -> LaneGraph:
    """Two parallel eastbound lanes 3.5 m apart, each followed by a successor, and a crosswalk."""
    lanes = {
        "a": Lane("a", np.array([[0.0, 0.0], [50.0, 0.0]]), 3.5, successors=["a2"], left_neighbor="b"),
        "a2": Lane("a2", np.array([[50.0, 0.0], [100.0, 0.0]]), 3.5, predecessors=["a"], junction_id="j"),
        "b": Lane("b", np.array([[0.0, 3.5], [50.0, 3.5]]), 3.5, right_neighbor="a"),
    }
    cw = {"c": Crosswalk("c", np.array([[60.0, -2.0], [63.0, -2.0], [63.0, 6.0], [60.0, 6.0]]))}
    return LaneGraph(lanes, crosswalks=cw)


def test_polylines_cut_lanes_and_mark_relations_to_the_targets_lane():
    poly = map_polylines(_two_lane_road(), piece_m=10.0, points=5)
    # 50 m lanes in 10 m pieces: 5 each, plus one crosswalk outline.
    assert len(poly) == 16 and poly.crosswalk.sum() == 1
    assert np.allclose(poly.points[0, :, 0], [0, 2.5, 5, 7.5, 10])
    origin, heading = np.array([[20.0, 0.2]]), np.array([0.0])
    picked, own = select_lanes(poly, origin, heading, 16, 100.0)
    assert poly.lane_ids[own[0]] == "a"
    # Facing west on the same spot, it is on no lane (lanes are directed).
    assert select_lanes(poly, origin, np.array([np.pi]), 16, 100.0)[1][0] == NONE
    feeds = lane_features(poly, picked, own, origin, heading, 5)
    assert feeds["lane_mask"].sum() == 16
    pose = {name: feeds["lane_pose"][0, :, i] for i, name in enumerate(POSE_CHANNELS)}
    piece = {name: feeds["pieces"][feeds["lane_index"][0], 0, i] for i, name in enumerate(PIECE_CHANNELS)}
    lane_of = {poly.lane_ids[i]: i for i in range(len(poly.lane_ids))}
    for slot, s in enumerate(picked[0]):
        name = "crosswalk" if poly.lane[s] == NONE else poly.lane_ids[poly.lane[s]]
        assert pose["same"][slot] == (name == "a")
        assert pose["successor"][slot] == (name == "a2") == piece["junction"][slot]
        assert pose["left"][slot] == (name == "b")
        assert piece["crosswalk"][slot] == (name == "crosswalk")
    # The nearest piece is the target's own, the one that ends where it is (10 m to 20 m along lane a;
    # of the two that touch it, the first): its centroid (15, 0) is 5 m behind and 0.2 m to the right,
    # and it points the target's way.
    assert poly.lane[picked[0, 0]] == lane_of["a"]
    assert np.allclose(feeds["lane_pose"][0, 0, :4] * [10, 10, 1, 1], [-5.0, -0.2, 1.0, 0.0])
    # In its own frame the piece runs along x, centred on its middle point.
    own_piece = feeds["pieces"][feeds["lane_index"][0, 0]]
    assert np.allclose(own_piece[:, 0] * 10, [-5, -2.5, 0, 2.5, 5]) and np.allclose(own_piece[:, 1:4], [0, 1, 0])
    # Beyond the radius nothing is picked.
    assert (select_lanes(poly, np.array([[500.0, 500.0]]), heading, 4, 50.0)[0] == NONE).all()


def test_lane_inputs_are_the_same_wherever_the_scene_lies_and_each_piece_is_sent_once():
    """The pieces are in their own frames and their poses in the targets': moving and turning the whole
    scene (map and targets together) changes no input. Targets that read the same piece share it."""
    road = _two_lane_road()
    origin, heading = np.array([[20.0, 0.2], [24.0, 3.4]]), np.array([0.0, 0.1])
    angle, shift = 2.0, np.array([-300.0, 120.0])
    turn = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])

    def moved(line: np.ndarray) -> np.ndarray:
        return line @ turn.T + shift

    lanes = {k: replace(v, centerline=moved(v.centerline)) for k, v in road.lanes.items()}
    elsewhere = LaneGraph(lanes, crosswalks={k: Crosswalk(k, moved(c.polygon)) for k, c in road.crosswalks.items()})
    feeds, picks = [], []
    for graph, xy, yaw in ((road, origin, heading), (elsewhere, moved(origin), heading + angle)):
        poly = map_polylines(graph, piece_m=10.0, points=5)
        picked, own = select_lanes(poly, xy, yaw, 6, 100.0)
        feeds.append(lane_features(poly, picked, own, xy, yaw, 5))
        picks.append(picked)
    for k in feeds[0]:
        assert np.allclose(feeds[0][k], feeds[1][k], atol=1e-5), k
    # Two targets side by side read the same nearby pieces: each is in `pieces` once.
    picked = picks[0]
    assert len(feeds[0]["pieces"]) == len(np.unique(picked[picked >= 0])) < feeds[0]["lane_mask"].sum()


def test_neighbours_are_the_nearest_of_the_same_frame_in_the_targets_frame():
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [3.0, 0.0], [1.0, 0.0], [100.0, 0.0]])
    frame = np.array([0, 0, 0, 1, 0])
    picked = select_agents(xy, frame, np.array([0]), 3, 50.0)
    # Row 3 is nearer but in another frame; row 4 is beyond the radius.
    assert picked.tolist() == [[2, 1, NONE]]
    h = 3
    history = {"history_xy": np.repeat(xy[:, None], h, axis=1), "history_valid": np.ones((5, h), bool),
               "history_rel_heading": np.zeros((5, h)), "heading": np.array([np.pi / 2, 0, 0, 0, 0]),
               "history_speed": np.full((5, h), 5.0), "type": np.array([0, 1, 0, 0, 0], np.int8)}
    feats, mask = agent_features(history, picked, xy[:1], np.array([np.pi / 2]))
    assert mask.tolist() == [[1.0, 1.0, 0.0]]
    col = {name: i for i, name in enumerate(AGENT_CHANNELS)}
    # The target faces north: a neighbour 10 m east is 10 m to its right, heading 90° clockwise of it.
    assert feats[0, 1, -1, col["rel_x"]] == pytest.approx(0.0, abs=1e-6)
    assert feats[0, 1, -1, col["rel_y"]] == pytest.approx(-1.0)
    assert feats[0, 1, -1, col["sin_rel_heading"]] == pytest.approx(-1.0)
    assert feats[0, 1, -1, col["is_pedestrian"]] == 1.0 and feats[0, 0, -1, col["is_vehicle"]] == 1.0
    assert (feats[0, 2] == 0).all()


def _framed(data: TrainingData) -> TrainingData:
    """Rows as frames of their logs: each row its own frame (one timestamp per row), as the pipeline
    gives a table per log with every sample."""
    from core.features.table import FeatureTable

    tables, rows = [], np.zeros(len(data), np.int64)
    for log in range(int(data.log_index.max()) + 1):
        sel = np.flatnonzero(data.log_index == log)
        cols = {k: v[sel] for k, v in data.features["history"].items()}
        tables.append(FeatureTable(f"log{log}", data.keys["obstacle_id"][sel], np.arange(len(sel), dtype=np.int64),
                                   cols))
        rows[sel] = np.arange(len(sel))
    data.frames, data.frame_rows = tables, rows
    return data


def _tiny(**extra):
    from core.models.registry import model_class

    return model_class("scene").from_overrides({"hidden": 16, "heads": 2, "layers": 1, "agents": 2, "lanes": 4,
                                                "lane_points": 4, "steps": 20, "batch_size": 32, **extra})


def test_an_untrained_scene_model_predicts_constant_velocity_and_training_beats_it():
    data = _framed(arc_rows(n=384, future=20))
    model = _tiny(epochs=25, learning_rate=3e-3, patience=25)
    before = model.predict_data(data, 20)
    speed = data.features["history"]["history_speed"][:, -1]
    cv = data.features["history"]["history_xy"][:, -1, None] + \
        data.features["history"]["velocity"][:, None] * np.arange(1, 21)[None, :, None] * 0.1
    assert np.abs(before.points - cv).max() < 0.05 * max(1.0, speed.max())
    assert before.modes.shape == (384, 6, 20, 2) and np.allclose(before.probabilities.sum(1), 1.0)
    cv_ade = np.linalg.norm(cv - data.future_xy, axis=-1).mean()
    stats = model.fit(data)
    assert stats["epochs_run"] > 1
    after = model.predict_data(data, 20)
    ade = np.linalg.norm(after.points - data.future_xy, axis=-1).mean()
    best = np.linalg.norm(after.modes - data.future_xy[:, None], axis=-1).mean(-1).min(1).mean()
    # Arcs: constant velocity drifts off every curved row; the model reads the turn from the history.
    assert ade < 0.6 * cv_ade, (ade, cv_ade)
    assert best <= ade
    # Most probable first.
    assert (np.diff(after.probabilities, axis=1) <= 1e-12).all()


def test_mirroring_flips_the_chosen_rows_left_to_right_and_twice_is_none():
    import torch

    from core.models.scene.model import mirror_batch

    g = torch.Generator().manual_seed(0)
    batch = {"history": torch.randn(3, 5, 6, generator=g),
             "agents": torch.randn(3, 2, 5, len(AGENT_CHANNELS), generator=g),
             "pieces": torch.randn(5, 3, len(PIECE_CHANNELS), generator=g),
             "lane_index": torch.randint(0, 5, (3, 4), generator=g),
             "lane_pose": torch.randn(3, 4, len(POSE_CHANNELS), generator=g),
             "target": torch.randn(3, 7, 2, generator=g)}
    rows = torch.tensor([True, False, True])
    once = mirror_batch(batch, rows)
    y, left, right = POSE_CHANNELS.index("rel_y"), POSE_CHANNELS.index("left"), POSE_CHANNELS.index("right")
    assert torch.equal(once["lane_pose"][0, ..., y], -batch["lane_pose"][0, ..., y])
    assert torch.equal(once["lane_pose"][0, ..., left], batch["lane_pose"][0, ..., right])
    assert torch.equal(once["target"][2, :, 1], -batch["target"][2, :, 1])
    assert torch.equal(once["target"][2, :, 0], batch["target"][2, :, 0])
    # The pieces are shared: a mirrored row reads a mirrored copy (y negated), an unchosen row the original.
    read = once["pieces"][once["lane_index"]]
    before = batch["pieces"][batch["lane_index"]]
    py = PIECE_CHANNELS.index("y")
    assert torch.equal(read[0, ..., py], -before[0, ..., py]) and torch.equal(read[1], before[1])
    for k in ("history", "agents", "lane_pose", "target"):
        assert torch.equal(once[k][1], batch[k][1]), k  # an unchosen row is untouched
        assert torch.equal(mirror_batch(once, rows)[k], batch[k]), k
    twice = mirror_batch(once, rows)
    assert torch.equal(twice["pieces"][twice["lane_index"]], before)


def test_an_interrupted_scene_fit_with_mirroring_and_averaging_resumes_to_the_same_weights():
    from core.models.scene.model import SceneModel
    from tests.core.models.test_neural_trajectory import assert_resumes_to_the_same_weights

    cfg = {"hidden": 16, "heads": 2, "layers": 1, "agents": 2, "lanes": 4, "lane_points": 4, "steps": 20,
           "batch_size": 32, "epochs": 3, "mirror": 0.5, "average_epochs": 1.0}
    assert_resumes_to_the_same_weights(SceneModel, cfg, _framed(arc_rows(n=96, future=20)))


def test_scene_onnx_graph_matches_torch():
    from core.models.onnx_session import run_onnx
    from core.models.scene.inputs import map_polylines

    data = _framed(arc_rows(n=64, future=20))
    model = _tiny(epochs=1)
    model.fit(data)
    # A map the rows drive through, so the lane inputs are not all empty.
    graph = LaneGraph({"l": Lane("l", np.array([[-60.0, 0.0], [60.0, 0.0]]), 3.5),
                       "m": Lane("m", np.array([[0.0, -60.0], [0.0, 60.0]]), 3.5)})
    poly = map_polylines(graph, model.config.lane_piece_m, model.config.lane_points)
    hist = data.frames[0].columns
    rows = scene_rows(hist, np.arange(len(hist["type"])), np.zeros(len(hist["type"]), np.int64), poly, 2, 40.0, 4,
                      50.0, 4)
    feeds = rows.feeds()
    assert feeds["lane_mask"].sum() > 0 and feeds["agent_mask"].sum() > 0
    # The pieces axis is its own: the graph must not tie it to the batch.
    assert len(feeds["pieces"]) != len(feeds["history"])
    modes, probs = model.predict_feeds(feeds)
    got_modes, got_probs = run_onnx(model.artifacts()["model.onnx"], feeds)
    assert got_modes.shape == modes.shape and np.abs(got_modes - modes).max() < 1e-4
    assert np.abs(got_probs - probs).max() < 1e-5
    sig = model.params["signature"]
    assert [i["name"] for i in sig["inputs"]] == list(feeds)
    assert [i["shape"][1:] for i in sig["inputs"]] == [list(v.shape[1:]) for v in feeds.values()]


def test_logs_on_different_maps_each_read_their_own_lanes():
    """A base job's rows come from several areas: each log's targets select among its own map's
    polylines, and the concatenation shifts every index onto one polyline set (relations stay per map)."""
    from core.models.scene.model import rows_of

    rows = arc_rows(n=64, future=20)
    hist = rows.features["history"]
    # Row 0 (log 0) drives east on lane "a" of the first map, row 1 (log 1) north on lane "x" of the second.
    for row, (xy, heading) in enumerate([((20.0, 0.2), 0.0), ((10.3, 5.0), np.pi / 2)]):
        hist["history_xy"][row, -1], hist["heading"][row] = xy, heading
    data = _framed(rows)
    config = _tiny().config
    road = _two_lane_road()
    # The second map crosses the first's place north to south: the same rows select other polylines on it.
    far = LaneGraph({"x": Lane("x", np.array([[10.0, -60.0], [10.0, 60.0]]), 3.5, successors=["y"]),
                     "y": Lane("y", np.array([[10.0, 60.0], [10.0, 120.0]]), 3.5, predecessors=["x"])})
    logs = int(data.log_index.max()) + 1
    assert logs >= 2
    data.lane_graphs = [road if i % 2 == 0 else far for i in range(logs)]
    merged = rows_of(data, config)
    for graph in (road, far):
        alone = rows_of(data.take(np.arange(len(data))).with_map(graph), config)
        mine = np.flatnonzero(np.isin(data.log_index, [i for i in range(logs) if data.lane_graphs[i] is graph]))
        # The same polylines, by their map-frame points, and the same own lane, by id.
        want = np.where(alone.lanes[mine, :, None, None] >= 0, alone.poly.points[alone.lanes[mine]], np.nan)
        got = np.where(merged.lanes[mine, :, None, None] >= 0, merged.poly.points[merged.lanes[mine]], np.nan)
        assert np.array_equal(want, got, equal_nan=True)
        own_alone = [alone.poly.lane_ids[i] if i >= 0 else None for i in alone.own_lane[mine]]
        own_merged = [merged.poly.lane_ids[i].split(":", 1)[1] if i >= 0 else None for i in merged.own_lane[mine]]
        assert own_alone == own_merged
    assert [merged.poly.lane_ids[i] for i in merged.own_lane[:2]] == ["0:a", "1:x"]
    # No relation crosses maps, and each map's block is its own relation matrix.
    n_road = len(map_polylines(road, config.lane_piece_m, config.lane_points).lane_ids)
    assert (merged.poly.relation[:n_road, n_road:] == 0).all() and (merged.poly.relation[n_road:, :n_road] == 0).all()
    feeds = merged.feeds()
    assert feeds["lane_pose"].shape[0] == len(data) and np.isfinite(feeds["lane_pose"]).all()
    present = feeds["lane_mask"] > 0
    assert np.array_equal(feeds["pieces"][feeds["lane_index"][present]], merged.poly.shape[merged.lanes[present]])


def test_soft_score_targets_favour_the_mode_that_is_close_all_along():
    # Mode 0 runs 0.2 m beside the truth all along; mode 1 swings 2 m out and comes back to the truth's
    # endpoint; mode 2 is far. Winner-takes-all, which picks by endpoint, raises mode 1's score; the soft
    # target, by mean distance, raises mode 0's: the better single guess.
    import torch

    from core.models.scene.net import multimodal_loss

    t = torch.arange(1, 11, dtype=torch.float32)
    truth = torch.stack([t, torch.zeros_like(t)], -1).unsqueeze(0)  # (1, 10, 2)
    lateral = (torch.full_like(t, 0.2), 2.0 * torch.sin(torch.pi * t / 10), torch.full_like(t, 5.0))
    modes = torch.stack([torch.stack([t, y], -1) for y in lateral]).unsqueeze(0)  # (1, 3, 10, 2)
    valid = torch.ones(1, 10)

    def favoured(temperature: float) -> int:
        logits = torch.zeros(1, 3, requires_grad=True)
        multimodal_loss(modes, logits, truth, valid, 1.0, score_temperature_m=temperature).backward()
        return int((-logits.grad.sum(0)).argmax())  # the mode whose score the loss raises most

    assert favoured(0.3) == 0
    assert favoured(0.0) == 1
