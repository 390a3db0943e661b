"""INTERACTION files, imported with `fleetcast import interaction`, are accepted by the API and a job runs
on them: the map with its junction, the logs valid, and the models trained and evaluated."""

from __future__ import annotations

from core.importers.interaction import import_interaction
from tests.api.conftest import GEOFENCE, auth, upload_map, wait_job, wait_log
from tests.core.importers.interaction_fixture import location_osm, write_recording


def test_a_job_runs_on_an_imported_interaction_location(app_client, keys, tmp_path):
    (tmp_path / "DR_TEST_Crossing.osm").write_bytes(location_osm())
    tracks = [write_recording(tmp_path, n, seed=10 + n) for n in range(3)]
    done = import_interaction(tracks, tmp_path / "DR_TEST_Crossing.osm", tmp_path / "imported")
    h = auth(keys["admin"])
    r = app_client.post("/v1/areas", headers=h, json={"name": "interaction", "geofence": GEOFENCE,
                                                     "origin_lat": 0.0, "origin_lon": 0.0})
    assert r.status_code == 201, r.text
    version = upload_map(app_client, keys["admin"], "interaction", done.map_path.read_bytes())
    assert version["status"] == "valid" and version["summary"]["junctions"] == 1, version
    ids = []
    for path in done.logs:
        row = app_client.post(f"/v1/areas/interaction/logs?filename={path.name}", headers=h,
                              content=path.read_bytes()).json()
        assert wait_log(app_client, keys["admin"], "interaction", row["id"])["status"] == "valid", row
        ids.append(row["id"])
    job = app_client.post("/v1/areas/interaction/jobs", headers=h, json={
        "models": ["constant_velocity", "junction_exit", "pedestrian"], "log_ids": ids, "eval_log_ids": ids[-1:],
        "config": {"models": {"junction_exit": {"epochs": 2, "hidden": 16, "embed": 8},
                              "pedestrian": {"epochs": 1, "hidden": 16}}}}).json()
    finished = wait_job(app_client, keys["admin"], job["id"], timeout_s=300)
    assert finished["state"] == "succeeded", finished
    report = app_client.get(f"/v1/bundles/{finished['bundle_id']}/report", headers=h).json()
    cv = {m["horizon_s"]: m["count"] for m in report["metrics"]["constant_velocity"]["overall"]}
    assert cv[3.0] > 20, cv
    assert report["metrics"]["junction_exit"]["model"]["count"] > 10
    by_type = report["metrics"]["constant_velocity"]["by_type"]
    assert {"vehicle", "pedestrian"} <= set(by_type)
