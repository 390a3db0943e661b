import io
import json
import tarfile

import pytest

from core.bundles.archive import read_verified_bundle
from core.models.registry import BASELINES
from tests.api.conftest import GEOFENCE, auth, wait_job, wait_log
from tests.support import straight_line_log, wait_for


@pytest.fixture(scope="module")
def alpha_logs(app_client, keys, areas, tmp_path_factory):
    d = tmp_path_factory.mktemp("joblogs")
    ids = []
    for i in range(3):
        path = straight_line_log(d / f"j{i}.mcap", n_tracks=3 + i, seconds=14.0, road_test_id=f"rt-job-{i}")
        r = app_client.post("/v1/areas/alpha/logs", headers=auth(keys["uploader"]), content=path.read_bytes())
        assert wait_log(app_client, keys["uploader"], "alpha", r.json()["id"])["status"] == "valid"
        ids.append(r.json()["id"])
    return ids


# A baseline-and-LSTM job: the learned model's ONNX/weights path end to end, in seconds.
FULL_JOB = {"models": [*BASELINES, "lstm", "semantic_lstm"],
            "config": {"models": {"lstm": {"epochs": 2, "hidden": 16, "embed": 8}}}}


def _start(client, key, **body):
    # Platform behaviour is what these tests check: the analytic baselines keep them fast.
    body.setdefault("models", list(BASELINES))
    return client.post("/v1/areas/alpha/jobs", headers=auth(key), json=body)


def test_job_config_errors_are_422_and_named(app_client, keys, alpha_logs):
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, models=["nope"])
    assert r.status_code == 422 and "unknown model 'nope'" in r.json()["message"]
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, config={"annotate": {"horizon": 3}})
    assert r.status_code == 422 and "horizon" in r.json()["message"]
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, stages=["train"])
    assert r.status_code == 422 and "prefix" in r.json()["message"]
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, config={"annotate": {"horizon_s": 1e6}})
    assert r.status_code == 422 and "annotate.horizon_s" in r.json()["message"]
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, config={"models": {"kalman": {"step_s": 0.2}}})
    assert r.status_code == 422 and "must equal annotate.step_s" in r.json()["message"]
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs[:1])
    assert r.status_code == 422 and "at least one training and one held-out log" in r.json()["message"]
    r = _start(app_client, keys["uploader"], log_ids=["not-a-log"])
    assert r.status_code == 422 and "not-a-log" in r.json()["message"]
    # NaN, infinities and overflowing numbers, which Python's JSON parser accepts, are config errors too.
    for token in ("NaN", "Infinity", "-Infinity", "1e400"):
        body = json.dumps({"models": ["constant_velocity", "lstm"], "log_ids": alpha_logs,
                           "config": {"models": {"lstm": {"epochs": "TOKEN"}}}}).replace('"TOKEN"', token)
        r = app_client.post("/v1/areas/alpha/jobs", headers={**auth(keys["uploader"]), "Content-Type":
                            "application/json"}, content=body)
        assert r.status_code == 422 and "epochs" in r.json()["message"], \
            (token, r.status_code, r.text)
    r = app_client.post("/v1/areas/alpha/jobs", headers={**auth(keys["uploader"]), "Content-Type": "application/json"},
                        content='{"models": ["constant_velocity"], "eval_fraction": NaN}')
    assert r.status_code == 422, r.text
    # Base areas: only areas the key sees, never the job's own, at most 8.
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, base_areas=["beta"])
    assert r.status_code == 404 and "beta" in r.json()["message"]
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, base_areas=["alpha"])
    assert r.status_code == 422 and "job's own area" in r.json()["message"]
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, base_areas=[f"a{i}" for i in range(9)])
    assert r.status_code == 422


def test_a_job_waits_for_a_map_still_being_validated(app_client, keys, areas):
    from storage.db import session_scope
    from storage.models import Area, MapVersion

    r = app_client.post("/v1/areas", headers=auth(keys["admin"]), json={
        "name": "pending-map", "geofence": GEOFENCE, "origin_lat": 34.14, "origin_lon": -118.36})
    assert r.status_code == 201, r.text
    with session_scope() as s:
        area_id = s.query(Area).filter_by(name="pending-map").one().id
        s.add(MapVersion(area_id=area_id, version=1, sha256="0" * 64, status="validating"))
    r = app_client.post("/v1/areas/pending-map/jobs", headers=auth(keys["admin"]), json={})
    assert r.status_code == 409 and r.json()["error"] == "map_pending", r.text
    assert "map version 1" in r.json()["message"] and r.json()["where"]["map_status"] == "validating"
    with session_scope() as s:
        s.query(MapVersion).filter_by(area_id=area_id).update({"status": "rejected", "reason": "test"})
    r = app_client.post("/v1/areas/pending-map/jobs", headers=auth(keys["admin"]), json={})
    assert r.status_code == 422 and "0 valid log(s)" in r.json()["message"], r.text  # on its own merits now


HOSTILE_RASTER = {"models": {"semantic_lstm": {"epochs": 10000, "raster_px": 1024, "batch_size": 65536,
                                               "width_mult": 4, "map_dim": 4096}}}


def test_a_job_past_its_compute_budget_is_refused_naming_the_estimate_and_the_limit(app_client, keys, alpha_logs):
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, models=["semantic_lstm"], config=HOSTILE_RASTER)
    assert r.status_code == 422 and r.json()["error"] == "over_budget", r.text
    body = r.json()
    assert "past the service's budget of 24 h" in body["message"] and "train semantic_lstm" in body["message"]
    assert body["where"]["estimate_hours"] > 1000 and body["where"]["budget_hours"] == 24
    # Cheap in time but not in memory: a batch of 4,096 rasters.
    big_batch = {"models": {"semantic_lstm": {"batch_size": 4096, "epochs": 1, "max_train_samples": 8}}}
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, models=["semantic_lstm"], config=big_batch)
    assert r.status_code == 422 and "GiB of activations" in r.json()["message"], r.text
    assert r.json()["where"]["model"] == "semantic_lstm"
    # An area's own budget, set by an admin only, overrides the service's; null gives it back.
    r = app_client.patch("/v1/areas/alpha", headers=auth(keys["uploader"]), json={"job_budget_hours": 0.01})
    assert r.status_code == 403
    r = app_client.patch("/v1/areas/alpha", headers=auth(keys["admin"]), json={"job_budget_hours": 0.01})
    assert r.status_code == 200 and r.json()["job_budget_hours"] == 0.01
    try:
        r = _start(app_client, keys["uploader"], log_ids=alpha_logs)  # the bundle alone is a minute
        assert r.status_code == 422 and "past the area's budget of 0.01 h" in r.json()["message"], r.text
    finally:
        r = app_client.patch("/v1/areas/alpha", headers=auth(keys["admin"]), json={"job_budget_hours": None})
        assert r.status_code == 200 and r.json()["job_budget_hours"] is None
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, stages=["validate"])
    assert r.status_code == 202, r.text
    job = wait_job(app_client, keys["uploader"], r.json()["id"])
    assert job["estimate_hours"] is not None and job["estimate_hours"] < 0.01  # what it was accepted under


def test_only_admins_override_the_onboard_dispatch(app_client, keys, alpha_logs):
    every_cv = {"onboard": {role: ["constant_velocity"] for role in ("vehicle_caution", "vehicle_normal",
                                                                    "vehicle_ignore", "pedestrian", "other")}}
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, config=every_cv, stages=["validate"])
    assert r.status_code == 403 and "config.onboard" in r.json()["message"]
    r = _start(app_client, keys["admin"], log_ids=alpha_logs, config=every_cv, stages=["validate"])
    assert r.status_code == 202, r.text
    wait_job(app_client, keys["admin"], r.json()["id"])


def test_full_job_bundle_etag_and_report(app_client, keys, alpha_logs, tmp_path):
    h = auth(keys["uploader"])
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, eval_log_ids=[alpha_logs[2]],
               **FULL_JOB)
    assert r.status_code == 202, r.text
    job = wait_job(app_client, keys["uploader"], r.json()["id"])
    assert job["state"] == "succeeded", job
    assert [s["name"] for s in job["stages"]] == ["validate", "annotate", "extract", "train", "tune",
                                                  "evaluate", "package"]
    assert all(s["state"] == "succeeded" and s["progress"] == 1.0 for s in job["stages"])
    annotate = next(s for s in job["stages"] if s["name"] == "annotate")
    assert annotate["counters"]["samples_annotated"] == (3 + 4 + 5) * 140

    vh = auth(keys["vehicle"])
    latest = app_client.get("/v1/areas/alpha/bundles/latest", headers=vh)
    assert latest.status_code == 200 and latest.json()["id"] == job["bundle_id"]
    etag = latest.headers["etag"]
    again = app_client.get("/v1/areas/alpha/bundles/latest", headers={**vh, "If-None-Match": etag})
    assert again.status_code == 304 and again.content == b""
    for header in (f"W/{etag}", f'"other", {etag}', "*"):
        assert app_client.get("/v1/areas/alpha/bundles/latest",
                              headers={**vh, "If-None-Match": header}).status_code == 304, header
    stale = app_client.get("/v1/areas/alpha/bundles/latest", headers={**vh, "If-None-Match": '"old"'})
    assert stale.status_code == 200

    archive = app_client.get(f"/v1/bundles/{job['bundle_id']}/archive", headers=vh)
    assert archive.status_code == 200
    path = tmp_path / "b.tar"
    path.write_bytes(archive.content)
    manifest, files = read_verified_bundle(path)
    # The area has no map: the semantic-map model is reported as skipped, not trained or bundled.
    assert manifest["area"] == "alpha" and set(manifest["models"]) == {"constant_velocity", "kalman", "lstm"}
    lstm = manifest["models"]["lstm"]
    assert lstm["backend"] == "onnx" and lstm["signature"]["inputs"][0]["shape"] == ["batch", 20, 6]
    assert set(lstm["artifacts"]) == {"model.onnx", "state_dict.pt"}
    assert all(path in files for path in lstm["artifacts"].values())
    assert [x["id"] for x in manifest["eval_logs"]] == [alpha_logs[2]]

    report = app_client.get(f"/v1/bundles/{job['bundle_id']}/report", headers=vh).json()
    # The served report is the bundle's, with today's deletion marks on its split (none deleted here).
    assert report["split"].pop("deleted_logs") == []
    assert all(e.pop("deleted") is False for e in report["split"]["train_logs"] + report["split"]["eval_logs"])
    assert report == json.loads(files["report.json"])
    assert "no map" in report["training"]["fit"]["semantic_lstm"]["skipped"]
    assert "semantic_lstm" not in report["metrics"]
    assert report["metrics"]["lstm"]["overall"][1]["count"] == cv_count(report)
    cv = {m["horizon_s"]: m for m in report["metrics"]["constant_velocity"]["overall"]}
    # Straight lines at constant speed: constant velocity is exact, the KF nearly so.
    assert cv[3.0]["count"] > 0 and cv[3.0]["ade_m"] < 1e-6
    kf = {m["horizon_s"]: m for m in report["metrics"]["kalman"]["overall"]}
    assert kf[3.0]["ade_m"] < 0.05
    assert report["tuning"]["kalman"]["chosen"] in report["config"]["tune"]["kalman_process_noise_grid"]
    with tarfile.open(fileobj=io.BytesIO(archive.content)) as tar:
        assert tar.getnames()[0] == "manifest.json"
    assert app_client.get(f"/v1/bundles/{job['bundle_id']}/report", headers=auth(keys["other"])).status_code == 404
    assert app_client.get(f"/v1/bundles/{job['bundle_id']}/report", headers=h).status_code == 200


def cv_count(report):
    return report["metrics"]["constant_velocity"]["overall"][1]["count"]


def test_versions_increase_and_stages_reuse_finished_work(app_client, keys, alpha_logs):
    before = app_client.get("/v1/areas/alpha/bundles", headers=auth(keys["uploader"])).json()
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, eval_log_ids=[alpha_logs[2]], **FULL_JOB)
    job = wait_job(app_client, keys["uploader"], r.json()["id"])
    assert job["state"] == "succeeded"
    stages = {s["name"]: s for s in job["stages"]}
    assert stages["annotate"]["counters"]["logs_reused"] == 3
    assert stages["train"]["counters"].get("reused") is True
    after = app_client.get("/v1/areas/alpha/bundles", headers=auth(keys["uploader"])).json()
    versions = [b["version"] for b in after]
    assert len(after) == len(before) + 1 and versions == sorted(versions, reverse=True)
    assert len(set(versions)) == len(versions)


def test_failed_stage_names_itself_and_retry_resumes_there(app_client, keys, alpha_logs, test_home):
    from storage import repositories as repo
    from storage.blobs import get_blob_store
    from storage.db import session_scope

    with session_scope() as s:
        row = repo.log_by_id(s, alpha_logs[0])
        key = row.blob_key
    store = get_blob_store()
    saved = store.get_bytes(key)
    store.delete(key)
    try:
        r = _start(app_client, keys["uploader"], log_ids=alpha_logs, eval_log_ids=[alpha_logs[1]],
                   config={"annotate": {"horizon_s": 6.0}, "evaluation": {"horizons_s": [1.0, 3.0]}})
        job = wait_job(app_client, keys["uploader"], r.json()["id"])
    finally:
        store.put_bytes(key, saved)
    assert job["state"] == "failed"
    assert job["reason"].startswith("stage annotate failed") and "blob not found" in job["reason"]
    r = app_client.post(f"/v1/jobs/{job['id']}/retry", headers=auth(keys["uploader"]))
    assert r.status_code == 202
    job = wait_job(app_client, keys["uploader"], job["id"])
    assert job["state"] == "succeeded", job
    stages = {s["name"]: s for s in job["stages"]}
    assert stages["validate"]["attempts"] == 1 and stages["annotate"]["attempts"] == 2


def test_cancel_stops_a_job(app_client, keys, alpha_logs):
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, config={"evaluation": {"stride_steps": 5}})
    job_id = r.json()["id"]
    c = app_client.post(f"/v1/jobs/{job_id}/cancel", headers=auth(keys["uploader"]))
    assert c.status_code == 200 and c.json()["state"] == "cancelled"
    # Whatever the worker was doing, the job stays cancelled and makes no bundle.
    wait_for(lambda: all(s["state"] != "running" for s in
                         app_client.get(f"/v1/jobs/{job_id}", headers=auth(keys["uploader"])).json()["stages"]),
             30, "no stage running")
    job = app_client.get(f"/v1/jobs/{job_id}", headers=auth(keys["uploader"])).json()
    assert job["state"] == "cancelled" and job["bundle_id"] is None
    again = app_client.post(f"/v1/jobs/{job_id}/cancel", headers=auth(keys["uploader"]))
    assert again.status_code == 409
    retried = app_client.post(f"/v1/jobs/{job_id}/retry", headers=auth(keys["uploader"]))
    assert retried.status_code == 202
    job = wait_job(app_client, keys["uploader"], job_id)
    assert job["state"] == "succeeded" and job["bundle_id"]
    done = app_client.post(f"/v1/jobs/{job_id}/retry", headers=auth(keys["uploader"]))
    assert done.status_code == 409


def test_worker_logs_are_json_lines_carrying_the_job_and_stage(app_client, keys, alpha_logs, test_home):
    r = _start(app_client, keys["uploader"], log_ids=alpha_logs, eval_log_ids=[alpha_logs[2]])
    job = wait_job(app_client, keys["uploader"], r.json()["id"])
    assert job["state"] == "succeeded", job
    records = []
    for line in (test_home / "api-worker.log").read_text(errors="replace").splitlines():
        if line.startswith("{"):
            records.append(json.loads(line))  # every structured line parses
    mine = [rec for rec in records if rec.get("job_id") == job["id"]]
    succeeded = {rec["stage"] for rec in mine if rec["message"].startswith("stage succeeded")}
    assert succeeded == {s["name"] for s in job["stages"]}
    assert all(rec["level"] in ("INFO", "WARNING", "ERROR") and rec["task_id"] and rec["timestamp"] for rec in mine)
