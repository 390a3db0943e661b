"""Deleting a log on the running service, embedded and production: its blob and feature tables go, the
other log's stay, a bundle built from it keeps it in its manifest and its report marks it deleted, a log
that a running job reads is refused, and the same file can be uploaded again afterwards."""

from __future__ import annotations

import subprocess
import sys

import pytest

from api.cli.client import ClientError, FleetcastClient
from tests.support import straight_line_log, wait_for

GEOFENCE = [[-118.365, 34.135], [-118.355, 34.135], [-118.355, 34.145], [-118.365, 34.145]]


def _keys(service) -> list[str]:  # noqa: ANN001 - the e2e Service
    """Every blob key the service holds, on its backend."""
    if service.env.get("FLEETCAST_STORAGE_BACKEND") == "s3":
        import boto3

        s3 = boto3.client("s3", endpoint_url=service.env["FLEETCAST_S3_ENDPOINT_URL"], region_name="us-east-1",
                          aws_access_key_id="testing", aws_secret_access_key="testing")
        pages = s3.get_paginator("list_objects_v2").paginate(Bucket=service.env["FLEETCAST_S3_BUCKET"])
        return [o["Key"] for page in pages for o in page.get("Contents", [])]
    root = service.home / "storage"
    return [str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() and ".tmp" not in p.parts]


def _job(c: FleetcastClient, body: dict) -> dict:
    job = c.post("/v1/areas/del/jobs", body)
    return wait_for(lambda: (j := c.get(f"/v1/jobs/{job['id']}"))["state"] in ("succeeded", "failed", "cancelled")
                    and j, 300, "the job", interval_s=0.5)


def test_a_deleted_log_takes_its_derived_data_and_bundles_keep_their_provenance(service, tmp_path):
    c = FleetcastClient(service.url, service.key)
    c.post("/v1/areas", {"name": "del", "geofence": GEOFENCE, "origin_lat": 34.14, "origin_lon": -118.36})
    paths = [straight_line_log(tmp_path / f"l{i}.mcap", n_tracks=3, seconds=10.0, road_test_id=f"rt-del-{i}")
             for i in range(2)]
    logs = [c.upload_log("del", p) for p in paths]
    for row in logs:
        assert wait_for(lambda r=row: c.get(f"/v1/areas/del/logs/{r['id']}")["status"] == "valid", 60, "validation")
    gone, kept = logs
    job = _job(c, {"log_ids": [r["id"] for r in logs], "eval_log_ids": [kept["id"]], "models": ["constant_velocity"]})
    assert job["state"] == "succeeded", job
    before = _keys(service)
    assert any(gone["sha256"] in k and k.startswith("features/") for k in before)

    env = {**service.env, "FLEETCAST_URL": service.url, "FLEETCAST_API_KEY": service.key}
    done = subprocess.run([sys.executable, "-m", "api.cli.main", "logs", "delete", "del", gone["id"], "--yes"],
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and f"deleted log {gone['id']}" in done.stdout, done.stdout + done.stderr

    after = _keys(service)
    assert not [k for k in after if gone["sha256"] in k]  # its blob and every feature table
    assert [k for k in after if kept["sha256"] in k] == [k for k in before if kept["sha256"] in k]
    with pytest.raises(ClientError, match="404"):
        c.get(f"/v1/areas/del/logs/{gone['id']}")
    assert c._check(c.http.delete(f"/v1/areas/del/logs/{gone['id']}"), ok=(404,))

    report = c.get(f"/v1/bundles/{job['bundle_id']}/report")
    assert report["split"]["deleted_logs"] == [gone["id"]]
    marks = {e["id"]: e["deleted"] for e in report["split"]["train_logs"] + report["split"]["eval_logs"]}
    assert marks == {gone["id"]: True, kept["id"]: False}

    again = c.upload_log("del", paths[0])  # the same file is welcome again, as a new log
    assert again["id"] != gone["id"] and again["sha256"] == gone["sha256"]
    assert wait_for(lambda: c.get(f"/v1/areas/del/logs/{again['id']}")["status"] == "valid", 60, "validation")

    # A log that a queued or running job reads is refused, and nothing of it is removed.
    running = c.post("/v1/areas/del/jobs", {"log_ids": [again["id"], kept["id"]], "eval_log_ids": [kept["id"]],
                                            "models": ["constant_velocity"]})
    refused = c.http.delete(f"/v1/areas/del/logs/{kept['id']}")
    assert refused.status_code == 409 and running["id"] in refused.text, refused.text
    c.post(f"/v1/jobs/{running['id']}/cancel")
    assert c.get(f"/v1/areas/del/logs/{kept['id']}")["status"] == "valid"
