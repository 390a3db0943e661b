"""Onboard dispatch by type and priority, with the semantic-map and pedestrian models: frame by frame on a
simulated log with an ego and its plans, the runtime gives each obstacle the annotation's priority, runs
the model its role names, and each model's output equals the offline model's on the same rows."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from core.errors import BundleError, ConfigError
from core.features.history import HistoryConfig, extract_history
from core.features.pedestrian import extract_pedestrian_neighbourhood
from core.labels.annotate import annotate_labels
from core.logs.tracks import tracks_from_log
from core.maps.index import MapIndex
from core.models.base import TrainingData
from core.onboard.dispatch import DispatchConfig
from core.onboard.predictor import HORIZON_STEPS, Predictor
from core.onboard.replay import Localization
from core.pipeline.config import job_config
from core.raster import RasterConfig, render_static_layer
from core.raster.source import SceneRasterSource
from core.raster.static_layer import StaticLayer
from core.sim import demo_map, simulate
from tests.core.onboard.bundles import TINY, untrained_models, write_onboard_bundle

ROLE_OF_PRIORITY = {0: "vehicle_normal", 1: "vehicle_caution", 2: "vehicle_ignore"}


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    torch.set_num_threads(1)
    models = untrained_models(TINY)
    path = write_onboard_bundle(tmp_path_factory.mktemp("onboard") / "b.tar", models)
    # Seed 9 has caution, normal and ignore vehicles (the ego passes some) and pedestrians.
    log = simulate(9, duration_s=10.0, n_vehicles=14, n_pedestrians=4)
    return path, models, log


def _offline(log):
    tracks = tracks_from_log(log)
    hist = extract_history("rt", tracks, HistoryConfig())
    ped = extract_pedestrian_neighbourhood("rt", tracks)
    graph = demo_map()
    labels = annotate_labels("rt", log, graph, MapIndex(graph))
    priority = {(str(o), int(t)): int(p) for o, t, p in
                zip(labels.obstacle_ids, labels.timestamps_ns, labels.columns["priority"], strict=True)}
    # Through its bytes, as the bundle ships the layer and the vehicle decodes it.
    layer = StaticLayer.from_bytes(render_static_layer(graph, RasterConfig()).to_bytes())
    return hist, ped, priority, SceneRasterSource(layer, RasterConfig(), [tracks])


def test_each_obstacle_gets_its_roles_model_and_the_offline_models_output(setup):
    path, models, log = setup
    hist, ped, priority, rasters = _offline(log)
    predictor = Predictor.from_bundle(path)
    predictor.inputs_for_every_model()  # the models compared below beside the dispatched ones
    localization = Localization(log)
    roles_seen: dict[str, set] = {}
    checked = 0
    for i, frame in enumerate(log.frames):
        rows = predictor.observe(frame, *localization.at(frame.timestamp_ns))
        preds = predictor.predict_rows(rows)
        for p in preds:
            roles_seen.setdefault(p.role, set()).add(p.model)
        ids = rows.history.obstacle_ids
        types = rows.history.columns["type"]
        t_ns = int(frame.timestamp_ns)
        expected = [("pedestrian" if t == 1 else "other") if t != 0 else ROLE_OF_PRIORITY[priority[(str(o), t_ns)]]
                    for o, t in zip(ids, types, strict=True)]
        assert [p.role for p in sorted(preds, key=lambda p: p.track_id)] == expected
        if i % 10 or i < 20:
            continue
        at = np.flatnonzero(hist.timestamps_ns == frame.timestamp_ns)
        assert [str(o) for o in hist.obstacle_ids[at]] == [str(o) for o in ids]
        feats = {"history": {k: v[at] for k, v in hist.columns.items()},
                 "pedestrian": {k: v[at] for k, v in ped.columns.items()}}
        data = TrainingData(feats, np.zeros((len(at), 0, 2)), np.zeros((len(at), 0), bool), 0.1,
                            keys={"obstacle_id": hist.obstacle_ids[at], "timestamp_ns": hist.timestamps_ns[at]},
                            log_index=np.zeros(len(at), np.int64), rasters=rasters)
        # The semantic-map model on every row: rasters drawn onboard from the buffers, offline from the log.
        ref = models["semantic_lstm_uncertainty"].predict_data(data, HORIZON_STEPS)
        run = predictor.run("semantic_lstm_uncertainty", rows)
        got, cov = run.points, run.covariances
        assert np.abs(got - ref.points).max() < 1e-3
        # float32 inference: covariances agree to 1e-4 of their scale (the variances reach 10² m² here).
        scale = np.abs(ref.covariances).max(axis=(-2, -1), keepdims=True)
        assert (np.abs(cov - ref.covariances) / scale).max() < 1e-4, (np.abs(cov - ref.covariances) / scale).max()
        # The pedestrian model on the pedestrians, its neighbours built from the buffers.
        peds = np.flatnonzero(types == 1)
        assert np.array_equal(rows.pedestrian["neighbour_type"], ped.columns["neighbour_type"][at])
        assert np.abs(rows.pedestrian["neighbour_xy"] - ped.columns["neighbour_xy"][at]).max() < 1e-4
        ref = models["pedestrian"].predict(feats, HORIZON_STEPS).points[peds]
        got = predictor.run("pedestrian", rows.take(peds)).points
        assert np.abs(got - ref).max() < 1e-3
        # The scene model on every row: neighbours and polylines selected onboard among the frame's
        # obstacles and the bundle's map, offline among the log's rows of that timestamp.
        framed = TrainingData(feats, np.zeros((len(at), 0, 2)), np.zeros((len(at), 0), bool), 0.1,
                              log_index=np.zeros(len(at), np.int64), frames=[hist], frame_rows=at,
                              lane_graphs=[demo_map()])
        ref = models["scene"].predict_data(framed, HORIZON_STEPS)
        got = predictor.run("scene", rows)
        assert np.abs(got.modes - ref.modes).max() < 1e-3 and np.abs(got.points - ref.points).max() < 1e-3
        assert np.abs(got.probabilities - ref.probabilities).max() < 1e-5
        assert rows.scene_rows.feeds()["lane_mask"].sum() > 0
        checked += 1
    assert checked >= 5
    # A bundle without a dispatch runs the default lists as they stand: the scene model first for vehicles.
    assert roles_seen == {"vehicle_caution": {"scene"}, "vehicle_normal": {"scene"},
                          "vehicle_ignore": {"constant_velocity"}, "pedestrian": {"pedestrian"}}


def test_a_vehicle_builds_the_inputs_of_its_dispatched_models_only(setup, tmp_path):
    _, models, log = setup
    path = write_onboard_bundle(tmp_path / "b.tar", models, onboard={
        "vehicle_caution": ["lstm"], "vehicle_normal": ["lstm"], "vehicle_ignore": ["kalman"],
        "pedestrian": ["constant_velocity"], "other": ["kalman"]})
    predictor = Predictor.from_bundle(path)
    frames = iter(log.frames)
    rows = predictor.observe(next(frames))
    # No raster, neighbourhood or scene inputs for models that serve no role.
    assert rows.agents is None and rows.pedestrian is None and rows.scene_rows is None
    predictor.inputs_for_every_model()
    rows = predictor.observe(next(frames))
    assert rows.agents is not None and rows.pedestrian is not None and rows.scene_rows is not None


def test_the_bundles_dispatch_decides(setup, tmp_path):
    _, models, log = setup
    path = write_onboard_bundle(tmp_path / "b.tar", models, generation=False,
                                onboard={"vehicle_caution": ["lstm"], "vehicle_normal": ["kalman"],
                                         "vehicle_ignore": ["kalman"], "pedestrian": ["constant_velocity"],
                                         "other": ["kalman"]})
    predictor = Predictor.from_bundle(path)
    localization = Localization(log)
    used = set()
    for frame in log.frames:
        used |= {(p.role, p.model) for p in predictor.predict(frame, *localization.at(frame.timestamp_ns))}
    assert used == {("vehicle_caution", "lstm"), ("vehicle_normal", "kalman"), ("vehicle_ignore", "kalman"),
                    ("pedestrian", "constant_velocity")}


def test_without_an_ego_every_vehicle_is_normal(setup):
    path, _, log = setup
    predictor = Predictor.from_bundle(path)
    roles = {p.role for frame in log.frames[:30] for p in predictor.predict(frame)}
    assert roles == {"vehicle_normal", "pedestrian"}


def test_a_role_the_bundle_cannot_serve_fails_the_load(setup, tmp_path):
    _, models, _ = setup
    only = {k: models[k] for k in ("lstm",)}
    path = write_onboard_bundle(tmp_path / "b.tar", only, generation=False)
    with pytest.raises(BundleError, match="serves onboard role 'vehicle_ignore'"):
        Predictor.from_bundle(path)


def test_dispatch_config_is_checked_where_it_is_set():
    with pytest.raises(ConfigError, match="cannot run"):
        job_config(None, {"onboard": {"vehicle_caution": ["semantic_lstm", "junction_exit"]}})
    with pytest.raises(ConfigError, match="non-empty"):
        DispatchConfig(pedestrian=())
    with pytest.raises(BundleError, match="map roles"):
        DispatchConfig.from_dict({"trucks": ["kalman"]})
    assert job_config(None, {"onboard": {"pedestrian": ["kalman"]}}).onboard.pedestrian == ("kalman",)


def test_the_full_runtime_imports_no_torch(setup):
    path, _, _ = setup
    code = "\n".join([
        "import sys", "from core.onboard.predictor import Predictor", "from core.onboard.replay import Localization",
        "from core.sim import simulate",
        f"p = Predictor.from_bundle({json.dumps(str(path))})", "p.inputs_for_every_model()",
        "log = simulate(9, duration_s=10.0, n_vehicles=14, n_pedestrians=4)", "loc = Localization(log)",
        "models = set()",
        "for f in log.frames:",
        "    rows = p.observe(f, *loc.at(f.timestamp_ns))",
        "    models |= {q.model for q in p.predict_rows(rows)}",
        "assert {'scene', 'pedestrian'} <= models, models",
        # Every other runner of the bundle too (the raster model, generation), on the last frame.
        "ran = {n for n in p.runners if len(p.run(n, rows).points) == len(rows)}",
        "assert {'semantic_lstm_uncertainty', 'generation', 'lstm'} <= ran, ran",
        "bad = [m for m in ('torch', 'fastapi', 'celery', 'sqlalchemy') if m in sys.modules]",
        "assert not bad, bad"])
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)


def _by_type(**ade_and_count):
    return {"by_type": {t: [{"horizon_s": 3.0, "count": n, "ade_m": a}] for t, (a, n) in ade_and_count.items()}}


def test_packaging_orders_each_roles_models_by_the_jobs_own_report():
    metrics = {"scene": _by_type(vehicle=(1.2, 500), pedestrian=(0.5, 40)),
               "generation": _by_type(vehicle=(0.9, 500)),
               "lstm": _by_type(vehicle=(1.5, 500)),
               "semantic_lstm_uncertainty": {"skipped": "no map"},
               "pedestrian": _by_type(pedestrian=(0.4, 20)),  # too few windows to count
               "kalman": _by_type(vehicle=(2.0, 500), pedestrian=(0.6, 40), bicycle=(0.2, 10), unknown=(0.3, 10))}
    ranked, rule = DispatchConfig().ranked(metrics)
    assert ranked.vehicle_normal == ("generation", "scene", "lstm", "kalman", "constant_velocity")
    assert ranked.vehicle_caution[:4] == ("generation", "scene", "lstm", "kalman")
    assert ranked.vehicle_caution[4:] == ("semantic_lstm_uncertainty", "semantic_lstm", "constant_velocity")
    # The pedestrian model measured on 20 windows only: the two measured ones go first.
    assert ranked.pedestrian == ("scene", "kalman", "pedestrian", "constant_velocity")
    # Bicycles and unknown obstacles together reach 20 windows: not enough, the listed order stands.
    assert ranked.other == DispatchConfig().other
    assert ranked.vehicle_ignore == DispatchConfig().vehicle_ignore
    assert rule["roles"]["vehicle_normal"]["measured"]["generation"] == {"ade_m": 0.9, "windows": 500}
    # What the manifest carries loads back as the same lists, never re-ranked on the vehicle.
    assert DispatchConfig.from_dict(ranked.as_dict()).as_dict() == ranked.as_dict()
    # A job that fixes its own order keeps it.
    fixed = DispatchConfig(vehicle_normal=("lstm", "generation"), rank_by_report=False)
    assert fixed.ranked(metrics)[0].vehicle_normal == ("lstm", "generation")
