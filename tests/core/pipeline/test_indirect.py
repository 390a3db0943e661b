"""The indirect pipeline on simulated demo-area logs with their map: θ tuned from held-in rows, then
generated trajectories evaluated per θ in the direct models' format."""

from __future__ import annotations

import numpy as np
import pytest

from core.features.annotate import annotate_tracks
from core.features.history import extract_history
from core.labels import annotate_with_features
from core.labels.lane_geometry import lane_geometry
from core.logs.tracks import tracks_from_log
from core.maps.index import MapIndex
from core.pipeline.config import job_config
from core.pipeline.indirect import (
    GENERATION_ROWS,
    ego_plans,
    evaluate_generation,
    tune_cost_weights,
    weights_from_tuning,
)
from core.pipeline.steps import windows_for
from core.sim import demo_map, simulate
from core.trajectory.ego_plan import plan_positions

CFG = job_config(["constant_velocity"], {"autotune": {"max_datums": 600, "steps": 200}})


@pytest.fixture(scope="module")
def demo_rows():
    graph = demo_map()
    index = MapIndex(graph)
    hist, labels, scenes, extra, logs = [], [], [], {"lane_sequence": [], "junction": []}, []
    for seed in (11, 12, 13):
        log = simulate(seed, duration_s=40.0, n_vehicles=16, n_pedestrians=2)
        logs.append(log)
        rt = log.metadata.road_test_id
        tracks = tracks_from_log(log)
        hist.append(extract_history(rt, tracks, CFG.history))
        labels.append(annotate_tracks(rt, tracks, CFG.annotate))
        ann = annotate_with_features(rt, log, graph, index, CFG.labels)
        scenes.append(ann.labels)
        extra["lane_sequence"].append(ann.lane_features)
        extra["junction"].append(ann.exit_features)
    data, _ = windows_for(hist, labels, CFG, extra=extra, scenes=scenes)
    return data, lane_geometry(index), logs


def test_tune_learns_theta_from_the_area_and_reports_what_it_used(demo_rows):
    data, geom, logs = demo_rows
    report = tune_cost_weights(CFG, {}, data, geom)
    assert "skipped" not in report, report
    theta = np.array(list(report["theta"].values()))
    assert theta.min() >= 0 and abs(theta.sum() - 1.0) < 1e-6
    assert report["temperature"] > 0
    assert report["datums"]["used"] > 100 and report["datums"]["validation"] > 0
    # Without the logs there are no ego plans: collision cannot be tuned and is filled, and says so.
    assert report["identifiable"] == {"acceleration": True, "centripetal": True, "collision": False}
    assert set(report["baselines"]) == {"apollo", "uniform"}
    # Sim drivers are smooth: the tuned θ must rank their futures first more often than uniform θ.
    assert report["rank_first"] >= report["baselines"]["uniform"]["rank_first"]


def test_generated_trajectories_are_evaluated_per_theta_like_the_direct_models(demo_rows):
    data, geom, logs = demo_rows
    report = tune_cost_weights(CFG, {}, data, geom)
    metrics = evaluate_generation(CFG, {}, data, geom, weights_from_tuning(report))
    assert set(metrics) == set(GENERATION_ROWS.values())
    tuned = metrics["generation"]
    assert tuned["windows"] == int((data.features["history"]["type"] == 0).sum())
    by_h = {m["horizon_s"]: m for m in tuned["overall"]}
    assert by_h[3.0]["count"] > 0 and np.isfinite(by_h[3.0]["ade_m"])
    # The generator follows the lanes the simulated cars drive: far better than a metre at 3 s.
    assert by_h[3.0]["ade_m"] < 1.0
    assert tuned["priors"] == {"junction_exit": "uniform", "lane_sequence": "uniform"}


def test_without_the_map_columns_the_indirect_pipeline_says_why(demo_rows):
    data, geom, logs = demo_rows
    bare = data.take(np.arange(len(data)))
    bare.labels, bare.sequences = None, None
    assert "map" in tune_cost_weights(CFG, {}, bare, geom)["skipped"]


def test_with_the_logs_ego_plans_make_collision_tunable_and_unsafe_truths_are_dropped(demo_rows):
    data, geom, logs = demo_rows
    plans = ego_plans(data, np.arange(len(data)), logs, CFG)
    covered = [p for p in plans if p is not None]
    assert len(covered) > 0.5 * len(plans)  # the simulated ego publishes a plan every frame
    report = tune_cost_weights(CFG, {}, data, geom, logs=logs)
    assert report["identifiable"]["collision"] is True
    metrics = evaluate_generation(CFG, {}, data, geom, weights_from_tuning(report), logs=logs)
    assert metrics["generation"]["windows"] == int((data.features["history"]["type"] == 0).sum())


def test_plan_positions_follow_the_latest_plan_and_leave_uncovered_times_empty():
    log = simulate(5, duration_s=10.0, n_vehicles=2, n_pedestrians=0)
    plan = log.plans[10]
    t = np.array([plan.timestamp_ns, plan.timestamp_ns - 10**12])  # the second precedes every plan
    out = plan_positions(log, t, 0.1, 80)
    assert np.allclose(out[0, 0], [plan.points[0].x, plan.points[0].y], atol=1e-6)
    assert np.isnan(out[1]).all()
