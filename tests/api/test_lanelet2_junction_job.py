"""A Lanelet2 four-way intersection, uploaded as a user would, gets its junction; the junction-exit model
then trains on logs driven through it and is evaluated on a held-out one (the real app and worker)."""

from __future__ import annotations

from core.logs.writer import write_log
from core.maps.lanelet2 import parse_lanelet2_osm
from tests.api.conftest import GEOFENCE, auth, upload_map, wait_job, wait_log
from tests.core.maps.intersection_osm import intersection_log, intersection_osm

TINY = {"epochs": 3, "batch_size": 32, "hidden": 16, "embed": 8}


def test_the_junction_exit_model_trains_on_logs_in_a_lanelet2_intersection(app_client, keys, tmp_path):
    h = auth(keys["admin"])
    r = app_client.post("/v1/areas", headers=h, json={"name": "crossing", "geofence": GEOFENCE,
                                                     "origin_lat": 34.14, "origin_lon": -118.36})
    assert r.status_code == 201, r.text
    version = upload_map(app_client, keys["admin"], "crossing", intersection_osm())
    assert version["status"] == "valid", version
    assert version["summary"]["junctions"] == 1 and version["summary"]["lanes"] == 20
    graph = parse_lanelet2_osm(intersection_osm())
    ids = []
    for seed in range(4):
        path = tmp_path / f"crossing-{seed}.mcap"
        write_log(path, intersection_log(graph, seed, road_test_id=f"rt-x{seed}"))
        row = app_client.post("/v1/areas/crossing/logs", headers=h, content=path.read_bytes()).json()
        assert wait_log(app_client, keys["admin"], "crossing", row["id"])["status"] == "valid", row
        ids.append(row["id"])
    job = app_client.post("/v1/areas/crossing/jobs", headers=h, json={
        "models": ["constant_velocity", "junction_exit"], "log_ids": ids, "eval_log_ids": ids[-1:],
        "config": {"models": {"junction_exit": TINY}}}).json()
    done = wait_job(app_client, keys["admin"], job["id"], timeout_s=300)
    assert done["state"] == "succeeded", done
    report = app_client.get(f"/v1/bundles/{done['bundle_id']}/report", headers=h).json()
    fit = report["training"]["fit"]["junction_exit"]
    assert fit["samples"] > 50, fit
    exits = report["metrics"]["junction_exit"]
    # Every held-out vehicle approaches the junction, so each has rows to score; the model is scored
    # against the same rows as the heading heuristic.
    assert exits["model"]["count"] == exits["baseline"]["count"] > 20, exits
    assert 0.0 <= exits["model"]["top1_accuracy"] <= 1.0
