"""The sample predictions the evaluate stage records for the report page (core/pipeline/samples.py),
on simulated demo-area logs with their map: bounded, one window per behaviour first, drawn by the one
rasterizer around the right obstacle, with each model's own prediction and the generator's top-k."""

from __future__ import annotations

import base64
import json

import cv2
import numpy as np
import pytest

from core.evaluation.metrics import BEHAVIOUR_GROUPS
from core.features.annotate import annotate_tracks
from core.features.history import extract_history
from core.labels import annotate_with_features
from core.labels.lane_geometry import lane_geometry
from core.logs.tracks import tracks_from_log
from core.maps.index import MapIndex
from core.models.constant_velocity import ConstantVelocityModel
from core.models.kalman import KalmanModel
from core.pipeline.config import job_config
from core.pipeline.samples import SampleConfig, choose_rows, sample_document
from core.pipeline.steps import windows_for
from core.raster import RasterConfig, render_static_layer
from core.raster.source import SceneRasterSource
from core.raster.transforms import world_to_raster_points
from core.sim import demo_map, simulate
from core.trajectory.cost import APOLLO_DEFAULT

CFG = job_config(["constant_velocity", "kalman"], None)
RASTER = RasterConfig()


@pytest.fixture(scope="module")
def scene():
    graph = demo_map()
    index = MapIndex(graph)
    hist, labels, scenes, extra, logs = [], [], [], {"lane_sequence": [], "junction": []}, []
    for seed in (21, 22):
        log = simulate(seed, duration_s=30.0)
        logs.append(log)
        rt, tracks = log.metadata.road_test_id, tracks_from_log(log)
        hist.append(extract_history(rt, tracks, CFG.history))
        labels.append(annotate_tracks(rt, tracks, CFG.annotate))
        ann = annotate_with_features(rt, log, graph, index, CFG.labels)
        scenes.append(ann.labels)
        extra["lane_sequence"].append(ann.lane_features)
        extra["junction"].append(ann.exit_features)
    data, _ = windows_for(hist, labels, CFG, extra=extra, scenes=scenes)
    rasters = SceneRasterSource(render_static_layer(graph, RASTER), RASTER, [tracks_from_log(g) for g in logs])
    models = {"constant_velocity": ConstantVelocityModel(), "kalman": KalmanModel()}
    return data, rasters, lane_geometry(index), logs, models


def _document(scene, **kw):
    data, rasters, geom, logs, models = scene
    return sample_document(CFG, models, data, rasters, RASTER, geom, APOLLO_DEFAULT, logs, **kw)


def test_windows_are_bounded_moving_vehicles_one_per_behaviour_first(scene):
    data = scene[0]
    rows = choose_rows(data, 30, 4, 1.0)
    assert len(rows) == 4 and len(set(rows.tolist())) == 4
    assert (data.features["history"]["type"][rows] == 0).all() and data.future_valid[rows, :30].all()
    behaviour = data.labels["behaviour"]
    present = [name for name, codes in BEHAVIOUR_GROUPS.items()
               if np.isin(behaviour[choose_rows(data, 30, 100, 1.0)], codes).any()]
    shown = {name for name, codes in BEHAVIOUR_GROUPS.items() if np.isin(behaviour[rows], codes).any()}
    assert len(present) >= 2 and set(present[:4]) <= shown
    assert len(choose_rows(data, 30, 0, 1.0)) == 0


def test_each_sample_is_drawn_around_its_own_obstacle_by_the_rasterizer(scene):
    doc = _document(scene)
    view = SampleConfig().raster(RASTER)
    assert doc["missing"] == [] and doc["view"]["extent_m"] == view.extent_m
    for s in doc["samples"]:
        image = cv2.imdecode(np.frombuffer(base64.b64decode(s["raster_png"]), np.uint8), cv2.IMREAD_COLOR)
        assert image.shape == (view.output_px, view.output_px, 3)
        u, v = world_to_raster_points(np.asarray(s["world_to_raster"]), s["history_xy"][-1])
        assert abs(u - view.output_px / 2) < 0.01 and abs(v - view.ahead_m / view.extent_m * view.output_px) < 0.01
        b, g, r = image[int(v), int(u)]
        assert r > 150 and g < 60 and b < 60, "the target is drawn red at the centre of its raster"


def test_predictions_are_the_models_own_and_the_truth_is_the_label(scene):
    data, _, _, _, models = scene
    doc = _document(scene)
    steps = int(round(max(CFG.evaluation.horizons_s) / CFG.annotate.step_s))
    keys = list(zip(data.keys["road_test_id"], data.keys["obstacle_id"], data.keys["timestamp_ns"], strict=True))
    for s in doc["samples"]:
        row = keys.index((s["road_test_id"], s["obstacle_id"], s["timestamp_ns"]))
        one = data.take(np.array([row]))
        expected = models["kalman"].predict_data(one, steps)
        assert np.allclose(s["predictions"]["kalman"]["xy"], expected.points[0], atol=1e-3)
        assert np.allclose(s["predictions"]["kalman"]["cov"], expected.covariances[0], atol=1e-4)
        assert s["predictions"]["constant_velocity"]["cov"] is None
        valid = data.future_valid[row, :steps]
        assert np.allclose(s["future_xy"], data.future_xy[row, :steps][valid], atol=1e-3)


def test_generated_trajectories_are_the_top_k_most_probable_first(scene):
    for s in _document(scene)["samples"]:
        gen = s["generated"]
        probs = [g["probability"] for g in gen]
        assert 1 <= len(gen) <= CFG.generation.top_k and probs == sorted(probs, reverse=True)
        assert abs(sum(probs) - 1.0) < 1e-3
        start = np.asarray(s["history_xy"][-1])
        for g in gen:
            first = np.asarray(g["xy"][0])
            assert np.linalg.norm(first - start) < 3.0, "a trajectory starts at the obstacle, one step on"


def test_the_document_is_deterministic_and_small(scene):
    a, b = json.dumps(_document(scene)), json.dumps(_document(scene))
    assert a == b and len(a) < 600_000


def test_without_a_map_the_samples_keep_the_frame_and_say_what_is_missing(scene):
    data, _, _, _, models = scene
    doc = sample_document(CFG, models, data, None, RASTER)
    assert set(doc["missing"]) == {"raster", "generated"} and len(doc["samples"]) == SampleConfig().count
    view = SampleConfig().raster(RASTER)
    for s in doc["samples"]:
        assert s["raster_png"] is None and s["generated"] is None
        u, _ = world_to_raster_points(np.asarray(s["world_to_raster"]), s["history_xy"][-1])
        assert abs(u - view.output_px / 2) < 0.01


def test_a_multi_modal_models_modes_are_recorded_and_drawn(scene):
    from api.dashboard.sample_plots import sample_png
    from core.models.registry import model_class

    data, rasters, geom, logs, _ = scene
    data.with_map(demo_map())
    scene_model = model_class("scene").from_overrides({"hidden": 16, "heads": 2, "layers": 1})
    doc = sample_document(CFG, {"scene": scene_model}, data, rasters, RASTER, geom, APOLLO_DEFAULT, logs)
    steps = int(round(max(CFG.evaluation.horizons_s) / CFG.annotate.step_s))
    for s in doc["samples"]:
        pred = s["predictions"]["scene"]
        probs = pred["probabilities"]
        assert len(pred["modes"]) == 6 == len(probs) and probs == sorted(probs, reverse=True)
        assert abs(sum(probs) - 1.0) < 1e-3 and len(pred["modes"][0]) == steps
        assert np.allclose(pred["modes"][0], pred["xy"])  # the line drawn is the most probable mode
        png = sample_png(s, doc["step_s"], doc["view"]["output_px"], ["scene"])
        image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        assert image.shape[2] == 3 and image.shape[0] > 100
